"""Your truck in one command: the scenario given once, in units, applied to every
component, never silently ignored (issue 21).

References:
- the long way: every component and mode switch set by hand with ``--set`` must give
  the same run, bit for bit in every recorded column, as the scenario options;
- the issue's figures, measured by hand at 250 in / 1000 lb with a 100 ms drive:
  dashpot_scheduled 0.099% of a/w^2 and 0.77 s, open loop 45.9% (three significant
  figures, as quoted);
- the same command played by the Operator (a table) and built by a shaper gives the
  plant the same numbers (exactly), and each run is scored from its driver's command
  (cosim.metrics, "Release and delay"): the table's two stops, the shaper's driver's one;
- libcosim and ecos, on an exported archive, against our master's Jacobi mode (1e-9 m,
  the three-engine tolerance of test_ssp.py);
- the archive route (``cosim run X.ssp --parameters SET``) for ``--variant
  --parameters SET``: the set's f_n and zeta equal the schedule's at its row to 1e-12
  (test_schedule.py), so the runs agree to 1e-12 of the peak deflection.
"""

from __future__ import annotations

import csv
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from cosim.__main__ import main
from cosim.api import simulate
from cosim.fmu import CosimError
from cosim.scenarios import Scenario, manoeuvre_spec, quantity, read_manoeuvre_csv
from cosim.studies.study import parse_study, run_study_case
from mastsway.manoeuvre import DOUBLE, HARSH, CommandTable, Manoeuvre
from mastsway.parameters import TruckParameters

REPO = Path(__file__).resolve().parent.parent
STOP = 12.0  # residual at 9.49 s, the band held from 7.49 s


def read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    with path.open() as f:
        rows = [r for r in csv.reader(f) if r and not r[0].startswith("#")]
    return rows[0], np.array([[float(x) for x in r] for r in rows[1:]])


def cli_run(capsys, tmp_path, build_dir, *options, name="out"):
    out = tmp_path / name
    code = main(["run", "--stop", str(STOP), "--build", str(build_dir), "--out", str(out),
                 "--json", *options])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    (csv_file,) = out.glob("*/*.csv")
    return json.loads(captured.out), csv_file


# --- the acceptance ---------------------------------------------------------------
def test_the_scenario_is_the_long_way_bit_for_bit(capsys, tmp_path, build_dir):
    short, short_csv = cli_run(capsys, tmp_path, build_dir, "--variant", "dashpot_scheduled",
                               "--fork-height", "250in", "--payload", "1000lb",
                               "--drive-lag", "100ms", name="short")
    h, load = 250 * 0.0254, 1000 * 0.45359  # the seed's factors (mastsway.units)
    total = TruckParameters().replace(payload_mass=load).total_mass
    by_hand = [f"plant.mast_parameter_source=2", f"plant.fork_height={h!r}",
               f"plant.payload_mass={load!r}", f"controller.fork_height={h!r}",
               f"controller.payload_mass={load!r}", "controller.lag_time_constant=0.1",
               f"operator.vehicle_mass={total!r}"]
    long, long_csv = cli_run(capsys, tmp_path, build_dir, "--variant", "dashpot_scheduled",
                             *[a for s in by_hand for a in ("--set", s)], name="long")
    names, values = read_csv(short_csv)
    assert read_csv(long_csv)[0] == names
    assert np.array_equal(read_csv(long_csv)[1], values)  # every recorded column
    # the figures, measured by hand at that point
    assert short["residual_percent_of_braking"] == pytest.approx(0.099, abs=5e-4)
    assert short["settling_time"] == pytest.approx(0.77, abs=5e-3)
    assert short["peak_corrective_acceleration"] <= 0.45
    # what ran, read back from the FMUs, in SI and in the user's units
    assert short["ran"]["fork_height"] == {"m": h, "in": pytest.approx(250.0)}
    assert short["ran"]["design_point"]["controller"]["payload"]["lb"] == pytest.approx(1000)
    assert short["ran"]["drive_lag"]["s"] == 0.1
    assert "fork height 250 in (6.35 m)" in short["ran"]["text"]
    assert short_csv.parent.name == "dashpot_scheduled-h250in_load1000lb-lag100ms"
    assert "ran: fork height 250 in (6.35 m); payload 1000 lb" in short_csv.read_text()[:400]
    open_loop, _ = cli_run(capsys, tmp_path, build_dir, "--variant", "open_loop",
                           "--fork-height", "250in", "--payload", "1000lb", name="open")
    assert open_loop["residual_percent_of_braking"] == pytest.approx(45.9, abs=0.05)


def test_simulate_equals_cosim_run_bit_for_bit(capsys, tmp_path, build_dir):
    report, csv_file = cli_run(capsys, tmp_path, build_dir, "--variant", "dashpot_scheduled",
                               "--fork-height", "6.35m", "--payload", "453.59kg",
                               "--drive-lag", "0.1s", "--manoeuvre", "harsh")
    sim = simulate("dashpot_scheduled", fork_height="6.35m", payload="453.59kg",
                   drive_lag="0.1s", manoeuvre="harsh", stop=STOP, build=build_dir)
    names, values = read_csv(csv_file)
    assert np.array_equal(values[:, 0], sim.time)
    for i, name in enumerate(names[1:], 1):
        assert np.array_equal(values[:, i], sim[name.split(" [")[0]]), name
    mine = sim.metrics
    for key, value in report.items():
        if key not in ("warnings",):
            assert mine[key] == value, key
    assert sim.name == "dashpot_scheduled-h6.35m_load453.59kg-lag0.1s-harsh"


def test_a_dataframe_when_pandas_is_there(build_dir):
    import pandas as pd  # a test dependency (pyproject.toml); optional for users

    sim = simulate("open_loop", stop=1.0, step=1e-2, build=build_dir)
    frame = sim.to_dataframe()
    assert isinstance(frame, pd.DataFrame) and np.array_equal(frame.index, sim.time)


# --- nothing silently ignored -------------------------------------------------------
@pytest.mark.parametrize("options,message", [
    (["--variant", "open_loop", "--parameters", "nonsense"], "--parameters 'nonsense': choose"),
    (["--variant", "dashpot_scheduled", "--set", "plant.fork_height=6.35"],
     "--set plant.fork_height = 6.35: does not act in this run: it acts when "
     "plant.mast_parameter_source = 2, and plant.mast_parameter_source = 0"),
    (["--variant", "dashpot", "--set", "controller.fork_height=6.35"],
     "it acts when controller.gain_source = 1 or controller.force_limit_source = 1"),
    (["--variant", "dashpot_scheduled", "--set", "controller.gain=4000"],
     "--set controller.gain = 4000: does not act"),
    (["--variant", "dashpot_scheduled", "--fork-height", "250in",
      "--set", "controller.payload_mass=0"], "--set controller.payload_mass: set by the scenario"),
    (["--variant", "dashpot", "--drive-lag", "100ms", "--set",
      "controller.lag_time_constant=0.2"], "--set controller.lag_time_constant: set by the scen"),
    (["--variant", "open_loop", "--drive-lag", "100ms"], "variant open_loop has no drive model"),
    # what --drive-lag sets in today's variants (cosim.variants.drive_lag_models)
    (["--variant", "open_loop", "--drive-lag", "100ms"],
     "--drive-lag sets the TractionDrive's lag_time_constant in observer_dashpot, "
     "observer_lqg, reach_absorber, reach_lqg and the Dashpot's lag_time_constant in dashpot, "
     "dashpot_scheduled, shaper_dashpot"),
    # a switch given by hand that stops a scenario option from acting
    (["--variant", "observer_lqg", "--drive-lag", "100ms", "--set", "drive.drive_order=2"],
     "--drive-lag (sets drive.lag_time_constant): does not act in this run: it acts when "
     "drive.drive_order = 1, and --set drive.drive_order = 2"),
    (["--variant", "dashpot_scheduled", "--payload", "1000lbz"], "did you mean 'lb'?"),
    (["--variant", "dashpot_scheduled", "--fork-height", "100ms"],
     "(ms is a time; this option takes a length)"),
    (["--variant", "open_loop", "--design-payload", "0lb"],
     "--design-payload: variant open_loop has no component designed for an operating point"),
    (["--variant", "dashpot_scheduled", "--fork-height", "250"], "give the unit"),
    (["--variant", "dashpot_scheduled", "--fork-height", "250 furlong"], "unit 'furlong'"),
    (["--variant", "dashpot_scheduled", "--fork-height", "100in"],
     "--fork-height 100 in (2.54 m): outside the operating-point schedule, 180 in"),
    (["--variant", "dashpot_scheduled", "--payload", "-1kg"], "--payload -1 kg: outside"),
    (["--variant", "dashpot_scheduled", "--manoeuvre", "zigzag"],
     "--manoeuvre 'zigzag': choose from seed, harsh, double, warehouse"),
    (["--variant", "open_loop", "--parameters", "h180in_load0lb", "--fork-height", "200in"],
     "give either it or --fork-height"),
    (["build/open_loop.ssp", "--fork-height", "250in"], "apply to --variant runs"),
])
def test_what_would_not_act_is_refused_in_one_line(options, message, capsys, tmp_path,
                                                   build_dir):
    if options[0].endswith(".ssp"):
        # its own archive: build_dir's open_loop.ssp is the one the other tests read
        archive = tmp_path / "open_loop.ssp"
        options = [str(archive)] + options[1:]
        from cosim.ssp import write_archive
        from cosim.variants import load_variant
        write_archive(archive, [load_variant("open_loop")], build_dir, [])
    code = main(["run", *options, "--stop", "1", "--step", "1e-2", "--build", str(build_dir),
                 "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 1 and len(err.strip().splitlines()) == 1, err
    assert message in " ".join(err.split()), err
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").rglob("*.csv"))


def test_parameters_with_a_variant_run_that_set(capsys, tmp_path, build_dir):
    # The issue: `--variant open_loop --parameters h180in_load0lb` ran the seed default.
    report, csv_file = cli_run(capsys, tmp_path, build_dir, "--variant", "open_loop",
                               "--parameters", "h180in_load0lb")
    assert csv_file.parent.name == "open_loop-h180in_load0lb"
    assert report["ran"]["payload"]["kg"] == 0.0
    assert report["ran"]["fork_height"]["in"] == pytest.approx(180.0)
    from mastsway.configure import parameter_sets
    table = parameter_sets()["h180in_load0lb"]["LumpedPlant"]["natural_frequency"]  # Table A2
    assert report["ran"]["sway_frequency_hz"] == pytest.approx(table, rel=1e-12)
    # the archive's route to that set: the same plant to rounding
    from cosim.ssp import run_ssp, write_archive
    from cosim.variants import load_variant
    archive = write_archive(tmp_path / "ol.ssp", [load_variant("open_loop")], build_dir)
    by_set = run_ssp(archive, None, "h180in_load0lb", 1e-3, STOP,  # --variant's coupling
                     input_extrapolation=True, algorithm="gauss-seidel")
    _, values = read_csv(csv_file)
    y = by_set.result["plant.deflection"]
    assert np.max(np.abs(values[:, 1 + _column(csv_file, "plant.deflection")] - y)) <= (
        1e-12 * np.max(np.abs(y)))


def _column(csv_file: Path, name: str) -> int:
    names, _ = read_csv(csv_file)
    return [n.split(" [")[0] for n in names[1:]].index(name)


def test_every_scheduled_component_is_told_the_point(build_dir):
    # Forgetting the controller used to keep its 360 in / 1500 lb design silently.
    for variant, instances in (("dashpot_scheduled", ["controller"]),
                               ("shaper_dashpot", ["controller", "shaper"]),
                               ("pma_active_scheduled", ["actuator"]),
                               ("observer_lqg", ["controller", "shaper"])):
        # a step the sensors' 1 kHz serves (the observer refuses one that loses samples)
        step = 1e-3 if variant == "observer_lqg" else 1e-2
        sim = simulate(variant, fork_height="200in", payload="500lb", stop=0.1, step=step,
                       build=build_dir)
        ran = sim.run.result.parameters
        assert ran["plant.mast_parameter_source"] == 2
        for instance in instances:
            assert ran[f"{instance}.fork_height"] == ran["plant.fork_height"] == 200 * 0.0254
            assert ran[f"{instance}.payload_mass"] == ran["plant.payload_mass"]
    # a wrong load sensor: the design is told 1500 lb, the truck carries 3000 lb
    sim = simulate("dashpot_scheduled", fork_height="360in", payload="3000lb",
                   design_payload="1500lb", stop=0.1, step=1e-2, build=build_dir)
    ran = sim.run.result.parameters
    assert ran["plant.payload_mass"] == pytest.approx(3000 * 0.45359)
    assert ran["controller.payload_mass"] == pytest.approx(1500 * 0.45359)
    assert "told_h360in_load1500lb" in sim.name
    # the unscheduled proof mass is tuned to the point, as the parameter sets tune it
    from mastsway.configure import parameter_sets
    sim = simulate("pma_passive", parameters="h240in_load1500lb", stop=0.1, step=1e-2,
                   build=build_dir)
    tuned = parameter_sets()["h240in_load1500lb"]["ProofMassActuator"]
    assert sim.run.result.parameters["actuator.target_frequency"] == pytest.approx(
        tuned["target_frequency"], rel=1e-9)


# --- manoeuvres ---------------------------------------------------------------------
def test_named_manoeuvres_are_what_they_say():
    assert manoeuvre_spec("seed").command == Manoeuvre()
    harsh = manoeuvre_spec("harsh").command
    assert harsh == HARSH and (harsh.acceleration, harsh.deceleration) == (1.0, 1.0)
    assert (harsh.acceleration_duration, harsh.braking_duration) == (1.0, 1.0)
    double = manoeuvre_spec("double").command
    phases = double.phases()
    assert len(phases) == 4 and phases[2][0] - phases[1][1] == pytest.approx(0.2)  # the stand
    assert double.velocity_at(100.0) == pytest.approx(0.0, abs=1e-12)
    warehouse = manoeuvre_spec("warehouse").command
    assert 50.0 < warehouse.duration < 60.0 and len(warehouse.phases()) == 10
    assert warehouse.velocity_at(60.0) == pytest.approx(0.0, abs=1e-12)  # ends at rest
    jerk = manoeuvre_spec("jerk_limited").command
    assert {0.8, -0.8, 1.2, -1.2} <= set(jerk.accelerations)  # out and back
    assert max(map(abs, jerk.accelerations)) == 1.2
    assert jerk.velocity_at(30.0) == pytest.approx(0, abs=1e-12)
    steps = np.diff(jerk.accelerations)
    assert np.max(np.abs(steps)) <= 0.125 * 1.2 + 1e-12  # no jump: 0.5 s ramps of 10 stairs
    inching = manoeuvre_spec("inching").command
    assert inching.phases()[:2] == ((1.0, 1.15, 0.6), (1.15, 1.3, -0.6))
    assert len(inching.phases()) == 6 and inching.velocity_at(10.0) == pytest.approx(0, abs=1e-12)
    joystick = manoeuvre_spec("joystick").command
    assert max(abs(a) for a in joystick.accelerations) <= 1.0
    assert joystick.accelerations[-1] == 0.0
    assert joystick.velocity_at(joystick.duration) == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("text,message", [
    ("", "empty"),
    ("speed,acceleration\n0,1\n", "header"),
    ("time [ms],acceleration [m/s2]\n0,1\n", "header"),
    ("time,acceleration\n0,1\n0,2\n", "row 2: time = 0.0 s: times must increase"),
    # numbers are plain ASCII decimals: nan, inf, 1_0 and other scripts' digits are
    # refused by the parser, naming the line
    ("time,acceleration\n0,1\n1,nan\n", "line 3: '1,nan': expected two numbers"),
    ("time,acceleration\n0,1\n1,inf\n", "line 3: '1,inf': expected two numbers"),
    ("time,acceleration\n0,0_5\n", "line 2: '0,0_5': expected two numbers"),
    ("time,acceleration\n1_0,0\n", "line 2: '1_0,0': expected two numbers"),
    ("time,acceleration\n0,\u0665\n", "line 2: '0,\u0665': expected two numbers"),
    ("time,acceleration\n0,1e999\n", "line 2: '0,1e999': expected two numbers"),
    ("time,acceleration\n0,1\n1,2,3\n", "line 3: '1,2,3': expected two numbers"),
    ("time,acceleration\n-1,1\n", "time = -1.0 s"),
    ("time,acceleration\n0,100\n", "within +-50 m/s2"),
    ("time,acceleration\n" + "".join(f"{i},0\n" for i in range(100_001)), "100001 rows"),
])
def test_a_manoeuvre_table_is_checked_as_untrusted_input(text, message, tmp_path):
    path = tmp_path / "drive.csv"
    path.write_text(text)
    with pytest.raises(CosimError, match=re.escape(message)) as info:
        read_manoeuvre_csv(path)
    assert "\n" not in str(info.value)


def test_a_manoeuvre_file_too_big_is_refused_before_it_is_read(tmp_path):
    path = tmp_path / "huge.csv"
    with path.open("wb") as f:
        f.truncate(9 * 2**20)  # sparse: nothing is written
    with pytest.raises(CosimError, match="more than 8388608"):
        read_manoeuvre_csv(path)


def _double_table_csv(tmp_path) -> Path:
    path = tmp_path / "two_cycles.csv"
    rows = zip(DOUBLE.times, DOUBLE.accelerations)
    path.write_text("# two go-stops\ntime [s],acceleration [m/s2]\n"
                    + "".join(f"{t!r},{a!r}\n" for t, a in rows))
    return path


# the double's table is the CSV's: its named route runs in the long tier
@pytest.mark.parametrize("manoeuvre", ["harsh", pytest.param("double", marks=pytest.mark.long),
                                       "csv"])
def test_a_manoeuvre_runs_the_same_in_cosim_run_a_study_and_three_engines(
        manoeuvre, build_dir, tmp_path):
    from cosim.engines import run_ecos, run_fmpy, run_libcosim
    from cosim.ssp import SCENARIO_SET

    spec = str(_double_table_csv(tmp_path)) if manoeuvre == "csv" else manoeuvre
    stop = 17.0  # the double's second stop is at 15.18 s
    sim = simulate("dashpot_scheduled", fork_height="300in", payload="750lb",
                   manoeuvre=spec, stop=stop, build=build_dir, zero_order_hold=True,
                   algorithm="jacobi")
    expected_stops = {"harsh": 1, "double": 2, "csv": 2}[manoeuvre]
    assert sim.run.metrics.stop_count == expected_stops
    # a study with the same scenario: the same row
    study = parse_study(f'variants = ["dashpot_scheduled"]\nstep_size = 1e-3\n'
                        f'stop_time = {stop}\n[points]\nkind = "grid"\n'
                        f'fork_height = ["300in"]\npayload = ["750lb"]\n'
                        f'[scenario]\nmanoeuvre = "{spec}"')
    (case,) = study.cases
    row = run_study_case(case, 1e-3, stop, build_dir, study.metrics)
    by_api = simulate("dashpot_scheduled", fork_height="300in", payload="750lb",
                      manoeuvre=spec, stop=stop, build=build_dir)
    assert row["residual_percent_of_braking"] == by_api.metrics["residual_percent_of_braking"]
    assert row["ran_manoeuvre"] == {"csv": "double"}.get(manoeuvre, manoeuvre)
    # an exported archive carries the table: libcosim and ecos play it
    archive = tmp_path / "mine.ssp"
    assert main(["export", "--variant", "dashpot_scheduled", "--fork-height", "300in",
                 "--payload", "750lb", "--manoeuvre", spec, "--stop", str(stop),
                 "--build", str(build_dir), "--out", str(archive)]) == 0
    ours = run_fmpy(archive, SCENARIO_SET, 1e-3, stop, ["plant.deflection"],
                    algorithm="jacobi")[:, 0]
    assert np.array_equal(ours, sim["plant.deflection"])  # the archive is the scenario
    libcosim = run_libcosim(archive, SCENARIO_SET, 1e-3, stop, ["plant.deflection"])[:, 0]
    ecos = run_ecos(archive, SCENARIO_SET, 1e-3, stop, ["plant.deflection"])[:, 0]
    assert np.max(np.abs(libcosim[1:] - ours[1:])) < 1e-9
    assert np.max(np.abs(ecos - ours)) < 1e-9


def test_a_command_built_by_a_shaper_is_scored_from_the_drivers_release(build_dir):
    # A ZV shaper tuned to an undamped 1/(2 * 7.69 s) mode splits the seed go-stop into
    # two half-size go-stops 7.69 s apart, a 0.2 s stand between them; the Operator can
    # play the same command as a table. The plant receives the same numbers; what is
    # scored is the driver's command (cosim.metrics, "Release and delay"): through the
    # shaper the driver released once, at 7.49 s, and the shaper's second go-stop (its
    # delay, 7.69 s) is inside that stop's settling; the Operator playing the table
    # released twice.
    from cosim.metrics import SETTLING_BAND, settling_time

    half = CommandTable(DOUBLE.times, tuple(0.5 * a for a in DOUBLE.accelerations))
    shaped = simulate("shaper_zv", set={"shaper.tuning_source": 0,
                                        "shaper.frequency": 1 / (2 * 7.69),
                                        "shaper.damping_ratio": 0.0},
                      stop=17.0, build=build_dir)
    played = simulate("open_loop", manoeuvre=half, stop=17.0, build=build_dir)
    assert np.array_equal(shaped["shaper.shaped_acceleration"],
                          played["operator.drive_acceleration"])
    assert np.array_equal(shaped["plant.deflection"], played["plant.deflection"])
    a, b = shaped.run.metrics, played.run.metrics
    assert a.stop_count == 1 and b.stop_count == 2
    assert a.release_time == pytest.approx(7.49)
    assert [s["release_time"] for s in b.stops] == pytest.approx([7.49, 15.18])
    assert b.stops[0]["measured"] is False  # a 0.2 s stand: no residual 2 s later
    assert a.command_end_delay == pytest.approx(7.69, abs=1e-9)
    (stop,) = a.stops
    assert stop["stand_end"] == 17.0  # the driver stands from 7.49 s to the end
    # the settling from the driver's release, the shaper's go-stop inside it
    band = SETTLING_BAND * stop["braking_deflection"]
    assert a.settling_time == settling_time(shaped.time, shaped["plant.deflection"], 7.49, band)
    assert a.max_deflection_after_release == pytest.approx(
        np.max(np.abs(shaped["plant.deflection"][shaped.time >= 7.49 - 1e-9])), rel=1e-12)


def test_per_stop_metrics_of_the_double(build_dir, capsys, tmp_path):
    report, _ = cli_run(capsys, tmp_path, build_dir, "--variant", "open_loop",
                        "--manoeuvre", "double", "--stop", "18")
    assert report["stop_count"] == 2 and report["measured_stops"] == 1
    first, second = report["stops"]
    assert first["residual_amplitude"] is None and second["residual_amplitude"] > 0
    assert report["residual_amplitude"] == second["residual_amplitude"]  # the worst measured
    assert report["release_time"] == pytest.approx(15.18)


# --- studies ------------------------------------------------------------------------
def test_a_study_holds_open_loop_and_a_controller_in_one_file():
    study = parse_study('variants = ["open_loop", "dashpot_scheduled"]\n'
                        '[points]\nkind = "grid"\nfork_height = ["200in", "6.35m"]\n'
                        'payload = ["0lb", "453.59kg"]\n'
                        '[scenario]\ndrive_lag = ["40ms", "120ms"]\n'
                        '[sweep]\n"controller.frequency_error" = [-0.1, 0.1]\n')
    # open loop: the 4 points (no drive model, no controller); the dashpot: 4 x 2 x 2
    assert sum(c.variant == "open_loop" for c in study.cases) == 4
    assert sum(c.variant == "dashpot_scheduled" for c in study.cases) == 4 * 2 * 2
    assert any("controller.frequency_error: skipped where variant open_loop has no instance"
               in n for n in study.notes)
    assert "scenario key drive_lag: does not act on open_loop, which runs without it" in (
        study.notes)
    heights = sorted({round(c.fork_height / 0.0254, 9) for c in study.cases})
    assert heights == [200.0, 250.0]


@pytest.mark.parametrize("text,message", [
    ('[sweep]\n"plant.mast_parameter_source" = [0]',
     "'sweep.plant.mast_parameter_source': set by the scenario"),
    ('[sweep]\n"plant.fork_height" = [6.0]', "'sweep.plant.fork_height': set by the scenario"),
    ('[sweep]\n"controller.gain" = [4000]', "sweep key controller.gain = 4000.0: does not act"),
    ('[scenario]\ndrive_lag = ["100"]', "give the unit"),
    ('[scenario]\nwind = ["1m"]', "'scenario.wind': unknown"),
    ('[points]\nkind = "random"\ncount = 1000000000', "more than 1000000 cases"),
])
def test_a_study_key_that_would_not_act_is_refused(text, message):
    with pytest.raises(CosimError, match=re.escape(message)):
        parse_study('variants = ["dashpot_scheduled"]\n[points]\nkind = "grid"\n'
                    'fork_height = ["200in"]\npayload = ["0lb"]\n' + text
                    if not text.startswith("[points]") else
                    'variants = ["dashpot_scheduled"]\n' + text)


def test_study_rows_say_what_ran(build_dir):
    study = parse_study('variants = ["dashpot_scheduled"]\nstep_size = 1e-2\n'
                        'stop_time = 1.0\n[points]\nkind = "grid"\n'
                        'fork_height = ["200in", "300in"]\npayload = ["500lb"]\n'
                        '[scenario]\ndrive_lag = "60ms"\ndesign_payload = "0lb"\n')
    for case in study.cases:
        row = run_study_case(case, study.step_size, study.stop_time, build_dir, study.metrics)
        assert row["ran_fork_height"] == row["fork_height"] == case.fork_height
        assert row["ran_payload_mass"] == row["payload_mass"]
        assert row["ran_drive_lag"] == row["drive_lag"] == 0.06
        assert row["ran_design_payload_mass"] == row["design_payload"] == 0.0
        assert row["ran_mast_parameter_source"] == 2


def test_quantities_carry_their_units():
    assert quantity("250in", "length", "x").si == pytest.approx(6.35)
    assert quantity("6350 mm", "length", "x").si == pytest.approx(6.35)
    assert quantity("1000lb", "mass", "x").si == pytest.approx(453.59)
    assert quantity("100ms", "time", "x").si == pytest.approx(0.1)
    assert quantity("250in", "length", "x").shown() == "250 in (6.35 m)"
    for bad in ("250", "in", "nan in", "1e400in", 250.0, True):
        with pytest.raises(CosimError):
            quantity(bad, "length", "--fork-height")
    assert Scenario().is_empty() and not Scenario.from_options(drive_lag="1s").is_empty()
    assert math.isclose(Scenario.from_parameter_set("h180in_load0lb").truck_point()[0],
                        180 * 0.0254)


@pytest.mark.parametrize("spelling,canonical,kind", [
    ("1000lbs", "1000lb", "mass"), ("1000Lb", "1000lb", "mass"), ("1000 LB", "1000lb", "mass"),
    ("1000 pounds", "1000lb", "mass"), ("250IN", "250in", "length"),
    ("250 in", "250in", "length"), ("250 inches", "250in", "length"),
    ("20.8333 ft", "20.8333ft", "length"), ("20.8333 feet", "20.8333ft", "length"),
    ("6.35 M", "6.35m", "length"), ("100MS", "100ms", "time"), ("0.1 sec", "0.1s", "time"),
])
def test_common_spellings_of_the_units_are_taken(spelling, canonical, kind):
    assert quantity(spelling, kind, "x") == quantity(canonical, kind, "x")


def test_every_command_takes_heights_and_loads_alike(capsys, tmp_path, build_dir):
    # run (the API is cosim run's), export, a study and `cosim schedule`: the same
    # spellings, the same point (issue 33: `schedule --heights 290in` was refused)
    spelled = {"fork_height": "290 IN", "payload": "1000lbs"}
    a = Scenario.from_options(**spelled).truck_point()
    assert a == Scenario.from_options(fork_height="290in", payload="1000lb").truck_point()
    study = parse_study('variants = ["open_loop"]\n[points]\nkind = "grid"\n'
                        'fork_height = ["290 IN"]\npayload = ["1000lbs"]\n')
    (case,) = study.cases
    assert (case.fork_height, case.payload_mass) == pytest.approx(a, rel=1e-15)
    assert main(["export", "--variant", "dashpot_scheduled", "--fork-height", "290 IN",
                 "--payload", "1000lbs", "--build", str(build_dir), "--out",
                 str(tmp_path / "mine.ssp")]) == 0
    capsys.readouterr()
    assert main(["schedule", "--heights", "290in,290IN,7.366m,290", "--loads",
                 "1000lbs,1000 Lb,453.59kg,1000"]) == 0
    grid = capsys.readouterr().out.split("calibrated schedule, f_n")[-1].splitlines()
    rows = [line.split() for line in grid if line.strip().startswith("290 in")]
    assert len(rows) == 4 and len({tuple(r) for r in rows}) == 1  # four spellings, one row
    assert len(set(rows[0][2:])) == 3  # 1000 lb four ways: one cell, "f / zeta" (3 fields)
    with pytest.raises(SystemExit) as usage:  # argparse's usage error
        main(["schedule", "--heights", "290furlong", "--loads", "0"])
    assert usage.value.code == 2
    assert "unit 'furlong' is not one of m, cm, mm, in, ft (or a bare number in inches" in (
        capsys.readouterr().err)


def test_an_extrapolated_point_is_named_on_the_ran_line(capsys, tmp_path, build_dir):
    # Issue 33: at 290 in / 2400 lb, above the 1500 lb Table A2 measured at 300 in (the
    # neighbouring heights are 240 in, measured to 3000 lb, and 300 in), `cosim
    # schedule` marks the point * and the ran line said nothing.
    code = main(["run", "--variant", "dashpot_scheduled", "--fork-height", "290in",
                 "--payload", "2400lb", "--stop", "1", "--step", "1e-2", "--build",
                 str(build_dir), "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert code == 0
    ran = out.splitlines()[0]
    assert ("sway 0.7553 Hz, zeta 0.0411 (extrapolated: 2400 lb is above the 1500 lb Table A2 "
            "measured at 300 in; there the schedule holds the correction to f_n and zeta at "
            "their 1500 lb values)") in ran
    assert "controller designed for 290 in (7.366 m), 2400 lb (1088.62 kg) (extrapolated" in ran
    sim = simulate("dashpot_scheduled", fork_height="290in", payload="2400lb", stop=1.0,
                   step=1e-2, build=build_dir)
    assert sim.ran["extrapolated"]["limit"]["lb"] == pytest.approx(1500.0)
    assert sim.ran["extrapolated"]["measured_at"]["in"] == [pytest.approx(300.0)]
    assert main(["schedule", "--heights", "290", "--loads", "2400"]) == 0
    assert "0.7553 / 0.0411*" in capsys.readouterr().out  # the same point, marked there
    inside = simulate("dashpot_scheduled", fork_height="290in", payload="1000lb", stop=1.0,
                      step=1e-2, build=build_dir)
    assert "extrapolated" not in inside.ran["text"] and "extrapolated" not in inside.ran


# --- README's "Your truck" ------------------------------------------------------------
def _truck_section() -> str:
    text = (REPO / "README.md").read_text()
    start = text.index("## Your truck")
    return text[start:text.index("\n## ", start + 1)]


def _blocks(markdown: str) -> list[tuple[str, str]]:
    """(language, text) of each fenced block."""
    out, language, lines = [], None, []
    for line in markdown.splitlines():
        if line.startswith("```"):
            if language is None:
                language, lines = line[3:].strip(), []
            else:
                out.append((language, "\n".join(lines)))
                language = None
        elif language is not None:
            lines.append(line)
    return out


def test_readmes_your_truck_commands_print_what_readme_says(capsys, tmp_path, build_dir):
    from test_clone_readme import shell_commands

    section = _truck_section()
    commands = shell_commands(section)
    assert len(commands) == 2 and all("--fork-height 250in" in c for c in commands)
    (expected,) = [text for language, text in _blocks(section) if language == ""]
    printed = []
    for command in commands:
        argv = command.split()[3:]  # after ".venv/bin/python -m cosim"
        code = main(argv + ["--out", str(tmp_path / "out"), "--build", str(build_dir)])
        out = capsys.readouterr().out
        assert code == 0
        lines = out.splitlines()
        printed += [lines[0]] + [line for line in lines if line.startswith(argv[2])]
    assert printed == expected.strip().splitlines()


def test_readmes_python_example_runs_and_prints_its_figures(monkeypatch, capsys, build_dir):
    import cosim.api

    (code,) = [text for language, text in _blocks(_truck_section()) if language == "python"]
    monkeypatch.setattr(cosim.api, "DEFAULT_BUILD_DIR", build_dir)
    exec(compile(code, "README.md", "exec"), {})
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("fork height 250 in (6.35 m); payload 1000 lb")
    assert out[1] == "0.099 % of a/w^2, settled in 0.77 s"


def test_the_plain_fmpy_example_is_cosim_run(build_dir):
    # cosim/examples/fmpy_dashpot.py uses fmpy alone; our master in plain Gauss-Seidel
    # (--zero-order-hold) is the same algorithm: the same numbers, bit for bit.
    import subprocess
    import sys

    done = subprocess.run([sys.executable, str(REPO / "cosim" / "examples" / "fmpy_dashpot.py"),
                           str(build_dir)], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    theirs = [float(line.split("=")[2].split()[0]) for line in done.stdout.splitlines()]
    sim = simulate("dashpot_scheduled", fork_height="250in", payload="1000lb",
                   drive_lag="100ms", stop=15, zero_order_hold=True, build=build_dir)
    assert theirs == list(sim["plant.deflection"][1000::1000])
