"""Every stop of every manoeuvre scored, at every step size, and one release for every
variant (issue 33, metrics items).

References:
- the stops of the shipped manoeuvres, added up by hand from their definitions in
  ``mastsway.manoeuvre``: seed 5.49 + 2 = 7.49 s; harsh 5.49 + 1 = 6.49 s; double
  7.49 and 7.49 + 0.2 + 7.49 = 15.18 s; warehouse (from 1 s, 7 s stands, each move's
  braking end) 1 + 5.5 = 6.5, 6.5 + 7 + 7.2 = 20.7, 20.7 + 7 + 2.25 = 29.95,
  29.95 + 7 + 5 + 5/3 = 43.617 and 43.617 + 7 + 2.8 = 53.417 s; jerk_limited (from
  1 s: a 0.5 s ramp, 1.75 s at 0.8 m/s^2, a ramp, 2 s cruising, a ramp, 1 s at
  1.2 m/s^2, a ramp) 1 + 6.75 = 7.75 and 7.75 + 6 + 6.75 = 20.5 s; inching (from 1 s,
  0.3 s moves, 1.5 s stands) 1.3, 3.1 and 4.9 s; joystick (``mastsway.manoeuvre.joystick_walk``: 3 s walks, braking rounded up to
  10 ms, 6 s stands) 4.56, 14.55 and 23.96 s, read from its rows; a sampled run has each
  at the first communication point at or after it (the Operator's right-continuous
  command), so within one step;
- the tolerance on "at rest" (``cosim.metrics.rest_tolerance``): each switch of the
  command acts up to one step h late on the grid, so a command that stops leaves at
  most h sum |delta a| in the sampled velocity (the warehouse's 4th braking, 5/3 s,
  leaves 2e-4 m/s at 1 ms, 8e-4 m/s at 2 ms: computed here from the samples); a truck
  left creeping at 1 cm/s is above it at every step tried (h sum |delta a| = 4e-3 m/s
  at 2 ms for that move);
- release (``cosim.metrics``, "Release and delay"): the end of the driver's command for
  every variant, the shaper_* rows and observer_lqg alike; so the settling of a shaper
  row counts from the operator's release, and for ``shaper_dashpot``, whose mast is
  still outside the band when its command ends, it is the delay plus the settling
  counted from the end of the shaped command, to one step (1 ms).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from cosim.__main__ import main
from cosim.api import simulate
from cosim.fmu import CosimError
from cosim.metrics import RESIDUAL_DELAY, SETTLING_BAND, rest_tolerance, settling_time, stops
from cosim.scenarios import command_stops, manoeuvre_spec
from cosim.studies.study import parse_study
from mastsway.manoeuvre import NAMED, CommandTable

STEPS = (0.5e-3, 1e-3, 2e-3)
#: The stops of the shipped manoeuvres, s (module docstring).
EXACT = {
    "seed": (7.49,),
    "harsh": (6.49,),
    "double": (7.49, 15.18),
    "warehouse": (6.5, 20.7, 29.95, 43.6 + 1 / 60, 53.4 + 1 / 60),
    "jerk_limited": (7.75, 20.5),
    "inching": (1.3, 3.1, 4.9),
    "joystick": (4.56, 14.55, 23.96),
}
#: Stops whose stand is shorter than 2 s (not measured): the double's 0.2 s stand and
#: the inching's 1.5 s ones.
SHORT_STANDS = {"double": 1, "inching": 2}


def sampled(command, step: float, end: float):
    """The command as the Operator FMU plays it: a(t_k) held over each step."""
    t = np.arange(int(round(end / step)) + 1) * step
    return t, np.array([command.acceleration_at(x) for x in t])


def test_the_shipped_manoeuvres_are_the_ones_listed_here():
    assert set(EXACT) == set(NAMED)
    for name, times in EXACT.items():
        assert command_stops(NAMED[name]) == pytest.approx(times, abs=1e-12), name


@pytest.mark.parametrize("step", STEPS, ids=lambda h: f"{1e3 * h:g}ms")
@pytest.mark.parametrize("name", sorted(EXACT))
def test_every_stop_is_found_in_the_sampled_command(name, step):
    command = NAMED[name]
    t, a = sampled(command, step, EXACT[name][-1] + 3.0)
    found = stops(t, a)
    assert len(found) == len(EXACT[name])
    for stop, exact in zip(found, EXACT[name]):
        assert exact - 1e-9 <= stop.release < exact + step + 1e-9
        assert stop.stopped


@pytest.mark.parametrize("step", STEPS, ids=lambda h: f"{1e3 * h:g}ms")
def test_the_tolerance_is_what_the_grid_leaves(step):
    # the warehouse's 4th move (reverse at 0.5 m/s^2 for 2 s, brake 0.6 m/s^2 for 5/3 s)
    t, a = sampled(NAMED["warehouse"], step, 46.0)
    v = np.concatenate(([0.0], np.cumsum(a[:-1] * np.diff(t))))
    # the samples of the 3rd stop and the 4th (the first grid point at or after each)
    third, fourth = np.searchsorted(t, np.array(EXACT["warehouse"][2:4]) - 1e-9)
    left = abs(v[fourth] - v[third])
    assert left > 1e-9  # what the 1e-9 m/s tolerance of before refused
    assert left <= step * 0.6 + 1e-12  # one change of 0.6 m/s^2 a fraction of a step late
    assert left <= rest_tolerance(step, 0.5 + 0.5 + 0.6 + 0.6)


@pytest.mark.parametrize("step", STEPS, ids=lambda h: f"{1e3 * h:g}ms")
def test_a_truck_left_creeping_is_not_stopped(step):
    # 0.5 m/s^2 for 2 s, braking 0.5 m/s^2 for 1.98 s: 1 cm/s left, no stop
    creep = CommandTable((0.0, 2.0, 5.0, 6.98), (0.5, 0.0, -0.5, 0.0))
    t, a = sampled(creep, step, 10.0)
    (only,) = stops(t, a)
    assert not only.stopped
    assert rest_tolerance(step, 2.0) < 0.01


@pytest.mark.parametrize("step", STEPS, ids=lambda h: f"{1e3 * h:g}ms")
@pytest.mark.parametrize("name", sorted(EXACT))
def test_a_run_scores_every_stop_of_every_manoeuvre(build_dir, name, step):
    stop = math.ceil(EXACT[name][-1] + RESIDUAL_DELAY + 0.5)  # a whole number of steps
    sim = simulate("open_loop", manoeuvre=name, step=step, stop=stop, build=build_dir)
    m = sim.run.metrics
    assert m.stop_count == len(EXACT[name])
    # every stand long enough is measured (the double's first stand is 0.2 s)
    assert m.measured_stops == len(EXACT[name]) - SHORT_STANDS.get(name, 0)
    for s, exact in zip(m.stops, EXACT[name]):
        assert exact - 1e-9 <= s["release_time"] < exact + step + 1e-9
    assert "cut" not in sim.ran["text"]


@pytest.mark.parametrize("step", STEPS, ids=lambda h: f"{1e3 * h:g}ms")
def test_a_stop_before_the_manoeuvre_ends_is_said_on_the_ran_line(build_dir, step, capsys,
                                                                   tmp_path):
    # the issue: `--manoeuvre warehouse` at the default --stop 30 cut two stops silently
    assert main(["run", "--manoeuvre", "warehouse", "--step", str(step), "--build",
                 str(build_dir), "--out", str(tmp_path)]) == 0
    ran = capsys.readouterr().out.splitlines()[0]
    assert ran.startswith("ran: ")
    assert ("manoeuvre warehouse (cut: the run stops at 30 s, before 2 of its 5 stops, at "
            "43.62, 53.42 s: not scored)") in ran
    sim = simulate("open_loop", manoeuvre="warehouse", step=step, stop=30.0, build=build_dir)
    assert sim.ran["manoeuvre"]["cut_stops"] == pytest.approx(EXACT["warehouse"][3:])
    assert sim.run.metrics.stop_count == 3


def test_the_benchmark_refuses_a_stop_before_the_last_stop_is_scored(build_dir, capsys):
    assert main(["benchmark", "--manoeuvre", "warehouse", "--variants", "open_loop",
                 "--build", str(build_dir)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert ("--stop 13 s: manoeuvre warehouse's last stop is at 53.42 s and its residual "
            "2 s later; give --stop 55.42 or more") in err


def test_a_study_notes_the_stops_its_stop_time_leaves_out():
    study = parse_study('variants = ["open_loop"]\nstop_time = 30.0\n[points]\nkind = "grid"\n'
                        'fork_height = ["300in"]\npayload = ["750lb"]\n'
                        '[scenario]\nmanoeuvre = ["seed", "warehouse"]\n')
    (note,) = [n for n in study.notes if n.startswith("stop_time")]
    assert note.startswith("stop_time 30 s: manoeuvre warehouse's stops at 29.95, 43.62, "
                           "53.42 s are not scored")


NOT_AT_REST = {
    # the table: the truck reverses for ever (its last row holds -0.8 m/s^2)
    "reverses": ("time [s],acceleration [m/s2]\n0,0.6\n2,0\n6,-0.8\n",
                 "its last row (6 s, -0.8 m/s2) holds -0.8 m/s2 for ever"),
    # ends at 0 m/s^2, but cruising at 1.2 - 0.8 = 0.4 m/s
    "cruises": ("time [s],acceleration [m/s2]\n0,0.6\n2,0\n6,-0.4\n8,0\n",
                "from 8 s the truck cruises at 0.4 m/s"),
}


@pytest.mark.parametrize("step", STEPS, ids=lambda h: f"{1e3 * h:g}ms")
@pytest.mark.parametrize("case", sorted(NOT_AT_REST))
def test_a_manoeuvre_that_does_not_end_at_rest_is_refused(build_dir, capsys, tmp_path, case,
                                                          step):
    text, expected = NOT_AT_REST[case]
    table = tmp_path / f"{case}.csv"
    table.write_text(text)
    assert main(["run", "--manoeuvre", str(table), "--step", str(step), "--stop", "12",
                 "--build", str(build_dir), "--out", str(tmp_path / "out")]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"--manoeuvre {table}: does not end at rest: " in err
    assert expected in err
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())
    with pytest.raises(CosimError, match="does not end at rest"):  # a study, the API
        parse_study(f'variants = ["open_loop"]\n[points]\nkind = "grid"\n'
                    f'fork_height = ["300in"]\npayload = ["750lb"]\n'
                    f'[scenario]\nmanoeuvre = "{table}"\n')
    with pytest.raises(CosimError, match="does not end at rest"):
        manoeuvre_spec(CommandTable((0.0, 2.0, 6.0), (0.6, 0.0, -0.8)))
    # a trailing zero row after the stop is at rest
    fine = tmp_path / "fine.csv"
    fine.write_text("time [s],acceleration [m/s2]\n0,0.6\n2,0\n6,-0.6\n8,0\n10,0\n")
    assert manoeuvre_spec(str(fine)).command.times[-1] == 10.0


def test_a_go_stop_set_by_hand_that_does_not_stop_is_refused(build_dir):
    with pytest.raises(CosimError, match=r"the manoeuvre of --set operator.deceleration: does "
                                         r"not end at rest: from 7.49 s the truck cruises at "
                                         r"0.4 m/s"):
        simulate("open_loop", set={"operator.deceleration": 0.3}, stop=1.0, build=build_dir)


# --- release and delay: one definition ------------------------------------------------
DELAYED = ("shaper_zv", "shaper_zvd", "shaper_ei", "shaper_dashpot", "observer_lqg")


@pytest.mark.parametrize("variant", DELAYED)
def test_release_is_the_drivers_for_every_variant(build_dir, variant):
    sim = simulate(variant, stop=12.0, build=build_dir)
    m = sim.run.metrics
    assert m.stop_count == 1
    assert m.release_time == pytest.approx(7.49)  # the Operator's, not the shaped command's
    assert m.command_end_delay > 0.5  # the plant's command ends later (informational)
    band = SETTLING_BAND * m.braking_deflection
    assert m.settling_time == settling_time(sim.time, sim["plant.deflection"], 7.49, band)


def test_a_shaper_rows_settling_includes_its_delay(build_dir):
    sim = simulate("shaper_dashpot", stop=12.0, build=build_dir)
    m = sim.run.metrics
    band = SETTLING_BAND * m.braking_deflection
    shaped_end = m.release_time + m.command_end_delay
    after = settling_time(sim.time, sim["plant.deflection"], shaped_end, band)
    assert after > 0  # still outside the band when the shaped command ends
    assert m.settling_time == pytest.approx(m.command_end_delay + after, abs=1e-3 + 1e-9)


def test_the_definition_is_stated_once_and_the_tables_follow_it(build_dir, capsys, tmp_path):
    import cosim.metrics
    from cosim.reports.run_report import METRICS_NOTE
    from cosim.reports.benchmark_report import summary_table
    from cosim.studies.benchmark import cases, run_cases

    doc = cosim.metrics.__doc__
    assert doc.count("Release and delay (one definition for every variant)") == 1
    assert "release: the end of the driver's command, for every variant" in METRICS_NOTE
    assert "a shaper's delay is inside it" in METRICS_NOTE
    rows = run_cases(cases(["shaper_zv"], ["h300in_load750lb"], ["nominal"]), 1e-2, 10.0,
                     build_dir)
    assert "release: the end of the driver's command, for every variant" in summary_table(rows)
    assert main(["run", "--variant", "shaper_zv", "--stop", "12", "--build", str(build_dir),
                 "--out", str(tmp_path), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["release_time"] == pytest.approx(7.49) and report["command_end_delay"] > 0


def test_a_run_without_a_stop_says_so(build_dir, capsys):
    # what the refusals leave: an archive's own table, or run_variant called directly
    from cosim.reports.run_report import no_stop_notes
    from cosim.variants import run_variant

    run = run_variant("open_loop", 1e-2, 10.0, build_dir, {"operator.deceleration": 0.3})
    (only,) = run.metrics.stops
    assert not only["stopped"]
    assert no_stop_notes(run.metrics) == [
        "note: the command never leaves the truck at rest: no stop to score; the figures are "
        "taken from the end of its last command, at 7.49 s, with the truck still moving"]


def test_an_archive_whose_stop_time_cuts_stops_says_so(build_dir, capsys, tmp_path):
    assert main(["export", "--variant", "open_loop", "--manoeuvre", "warehouse", "--build",
                 str(build_dir), "--out", str(tmp_path / "w.ssp")]) == 0
    assert capsys.readouterr().out.rstrip().endswith(
        "; its default experiment stops at 30 s, before 2 of the manoeuvre's 5 stops, at "
        "43.62, 53.42 s (--stop)")
