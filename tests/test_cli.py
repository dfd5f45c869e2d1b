"""The command line that README documents: figures, files, errors.

The CLI runs in a subprocess, as a user would run it.
"""

import argparse
import csv
import json
import subprocess
import sys

import pytest


def run_cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "cosim", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=600)


def test_run_json_prints_metrics_and_writes_files(build_dir, tmp_path):
    done = run_cli("run", "--variant", "open_loop", "--drive-mode", "force", "--step", "1e-2",
                   "--stop", "20", "--build", str(build_dir), "--out", str(tmp_path), "--json",
                   "--figure")
    assert done.returncode == 0, done.stderr
    metrics = json.loads(done.stdout)
    assert metrics["variant"] == "open_loop"
    assert 0.05 < metrics["peak_deflection"] < 0.1
    assert 0.0 < metrics["residual_amplitude"] <= metrics["peak_deflection"]
    assert metrics["residual_percent_of_braking"] == pytest.approx(
        100 * metrics["residual_amplitude"] / metrics["braking_deflection"], rel=1e-12)
    (folder,) = tmp_path.iterdir()  # one folder for the run (variant + hash of the overrides)
    assert folder.name.startswith("open_loop-")
    csv_path = folder / "open_loop.csv"
    assert (folder / "open_loop.png").stat().st_size > 10_000
    with csv_path.open() as f:
        comment = f.readline()
        assert comment.startswith("# mastsway ") and "variant open_loop" in comment
        assert "plant.drive_mode=0" in comment and "step 0.01 s" in comment
        header = next(csv.reader(f))
        rows = list(csv.reader(f))
    assert header[0] == "time [s]"
    assert "plant.deflection [m]" in header and "plant.tip_acceleration [m/s2]" in header
    assert len(rows) == 2001
    peak = max(abs(float(r[header.index("plant.deflection [m]")])) for r in rows)
    assert peak == pytest.approx(metrics["peak_deflection"], rel=1e-15)


def test_run_draws_its_figure_only_when_asked(build_dir, tmp_path):
    # The figure is as much CPU as a 15 s run (matplotlib's import and the PNG), so
    # `cosim run` draws it with --figure only; without it a figure an earlier run of
    # the same configuration left is removed, never shown beside another run's CSV.
    common = ["run", "--variant", "open_loop", "--step", "1e-2", "--stop", "2",
              "--build", str(build_dir), "--out", str(tmp_path)]
    done = run_cli(*common, "--figure")
    assert done.returncode == 0, done.stderr
    (folder,) = tmp_path.iterdir()
    assert (folder / "open_loop.png").stat().st_size > 10_000
    assert done.stdout.splitlines()[-1].endswith("open_loop.png")
    done = run_cli(*common, "--force")
    assert done.returncode == 0, done.stderr
    assert sorted(p.name for p in folder.iterdir() if not p.name.startswith(".")) == [
        "open_loop.csv"]
    assert done.stdout.splitlines()[-1] == f"wrote {folder / 'open_loop.csv'}"


def test_demo_prints_figures_and_writes_csv_and_png(build_dir, tmp_path):
    # 1 ms: the observer variants refuse a step longer than their sensors' sample period
    done = run_cli("demo", "--step", "1e-3", "--stop", "10", "--build", str(build_dir),
                   "--out", str(tmp_path))
    assert done.returncode == 0, done.stderr
    assert "residual" in done.stdout and "settling" in done.stdout and "% a/w2" in done.stdout
    variants = ("open_loop", "dashpot", "pma_passive", "pma_active", "dashpot_scheduled",
                "shaper_zv", "shaper_dashpot", "observer_lqg", "observer_dashpot")
    for name in variants:
        assert name in done.stdout
        assert (tmp_path / f"{name}.csv").stat().st_size > 1000, name
    assert (tmp_path / "deflection.png").stat().st_size > 20_000


@pytest.mark.parametrize("variant", ["dashpot", "pma_active"])
def test_run_variant_json(build_dir, tmp_path, variant):
    done = run_cli("run", "--variant", variant, "--step", "1e-2", "--stop", "10", "--build",
                   str(build_dir), "--out", str(tmp_path), "--json")
    assert done.returncode == 0, done.stderr
    metrics = json.loads(done.stdout)
    assert metrics["peak_controller_force"] > 0
    assert (metrics["peak_stroke"] is not None) == (variant == "pma_active")


def test_analyze_reports_damping_and_best_gain(tmp_path):
    done = run_cli("analyze", "--out", str(tmp_path), "--json")
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    zeta = {name: v["sway_damping_ratio"] for name, v in report["variants"].items()}
    assert zeta["open_loop"] == pytest.approx(0.0239, rel=1e-9)  # Table A1's zeta, clamped mode
    assert zeta["dashpot"] > zeta["pma_active"] > zeta["open_loop"]
    assert report["variants"]["pma_passive"]["added_damping_per_metre_of_stroke"] > 0
    assert report["dashpot_best_gain"]["lag_time_constant"] == 0.08
    assert (tmp_path / "root_locus_lag.png").stat().st_size > 20_000


def test_unknown_variant_and_bad_override(build_dir, tmp_path):
    done = run_cli("run", "--variant", "nope", "--build", str(build_dir), "--out", str(tmp_path))
    assert done.returncode == 1 and "unknown variant 'nope'" in done.stderr
    done = run_cli("run", "--set", "plant.no_such_parameter=1", "--step", "1e-2", "--stop", "1",
                   "--build", str(build_dir), "--out", str(tmp_path))
    assert done.returncode == 1
    assert "no_such_parameter" in done.stderr and len(done.stderr.strip().splitlines()) == 1


def test_missing_fmu_is_one_line_and_nonzero_exit(tmp_path):
    done = run_cli("run", "--build", str(tmp_path / "nowhere"), "--out", str(tmp_path))
    assert done.returncode == 1
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith("error: plant: FMU file") and "make build" in lines[0]


def test_corrupt_fmu_is_a_clear_error(build_dir, tmp_path):
    (tmp_path / "LumpedPlant.fmu").write_bytes(b"this is not a zip archive")
    (tmp_path / "Operator.fmu").write_bytes((build_dir / "Operator.fmu").read_bytes())
    done = run_cli("run", "--build", str(tmp_path), "--out", str(tmp_path / "out"))
    assert done.returncode == 1
    assert done.stderr.strip().startswith("error: plant: ") and "not a valid FMU" in done.stderr


def test_step_that_does_not_divide_the_run_is_refused(build_dir, tmp_path):
    done = run_cli("run", "--step", "0.3", "--stop", "1", "--build", str(build_dir),
                   "--out", str(tmp_path))
    assert done.returncode == 1
    assert "not a whole number of steps" in done.stderr


def test_every_sub_command_has_a_handler():
    # Each sub-command the parser offers is carried out by one function.
    from cosim.__main__ import COMMANDS, _parser

    parser = _parser()
    choices = next(a for a in parser._actions
                   if isinstance(a, argparse._SubParsersAction)).choices
    assert set(choices) == set(COMMANDS)
    for name in choices:
        assert run_cli(name, "--help").returncode == 0, name


@pytest.fixture(scope="module")
def ssp_archives(build_dir, tmp_path_factory):
    from cosim.ssp import write_archive
    from cosim.variants import load_variant
    out = tmp_path_factory.mktemp("ssps")
    return {"dashpot": write_archive(out / "dashpot.ssp", [load_variant("dashpot")], build_dir)}


def test_runs_of_different_parameter_sets_keep_both_results(ssp_archives, tmp_path):
    """issue 15: one folder per configuration, named after it; the same again needs --force;
    the CSV's first line and the figure's title name the configuration."""
    import mastsway
    archive = ssp_archives["dashpot"]
    base = ("run", str(archive), "--step", "1e-2", "--stop", "2", "--out", str(tmp_path))
    for point in ("h300in_load750lb", "h180in_load0lb"):
        done = run_cli(*base, "--parameters", point)
        assert done.returncode == 0, done.stderr
    folders = sorted(p.name for p in tmp_path.iterdir() if not p.name.startswith("."))
    assert folders == [f"{archive.stem}-h180in_load0lb", f"{archive.stem}-h300in_load750lb"]
    for name in folders:
        (csv_file,) = (tmp_path / name).glob("*.csv")
        first = csv_file.read_text().splitlines()[0]
        # what was asked, then what ran (read back from the FMUs: the set's load)
        assert first.startswith(f"# mastsway {mastsway.__version__}, variant {archive.stem}, "
                                f"set {name.split('-')[1]}, overrides none, step 0.01 s; ran: ")
        load = {"h180in_load0lb": "payload 0 lb", "h300in_load750lb": "payload 750 lb"}
        assert load[name.split("-")[1]] in first
    again = run_cli(*base, "--parameters", "h180in_load0lb")
    assert again.returncode == 1
    assert again.stderr.count("\n") == 1 and "--force" in again.stderr
    assert f"{archive.stem}-h180in_load0lb" in again.stderr
    assert run_cli(*base, "--parameters", "h180in_load0lb", "--force").returncode == 0


def test_overrides_get_their_own_folder_and_title(build_dir, tmp_path):
    from cosim.run_outputs import describe_run, overrides_hash
    base = ("run", "--variant", "dashpot", "--step", "1e-2", "--stop", "2", "--build",
            str(build_dir), "--out", str(tmp_path))
    assert run_cli(*base).returncode == 0
    assert run_cli(*base, "--set", "controller.gain=4000").returncode == 0
    hashed = f"dashpot-{overrides_hash({'controller.gain': 4000})}"
    assert sorted(p.name for p in tmp_path.iterdir() if not p.name.startswith(".")) == [
        "dashpot", hashed]
    assert "controller.gain=4000" in describe_run("dashpot", None, {"controller.gain": 4000},
                                                 1e-2)


# --- issue 33: help, analyze, the demo's figure ---------------------------------------
def _subparsers():
    from cosim.__main__ import _parser

    parser = _parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return parser, sub.choices


def test_help_is_plain_text_and_says_every_options_default():
    parser, subparsers = _subparsers()
    assert "``" not in parser.format_help()  # the module docstring without RST markup
    for name, sub in subparsers.items():
        text = sub.format_help()
        assert "``" not in text, name
        assert sub.description, f"{name}: no description"
        for action in sub._actions:
            if isinstance(action, argparse._HelpAction) or not action.option_strings:
                continue
            flag = isinstance(action, (argparse._StoreTrueAction, argparse._StoreFalseAction))
            assert action.help, f"{name} {action.option_strings}: no description"
            shown = sub._get_formatter()._expand_help(action)
            if not (flag or action.required):
                assert "default" in shown, f"{name} {action.option_strings}: no default said"
    # the --set example does not suggest a mass without its frequency (issue 33)
    run_help = subparsers["run"].format_help()
    assert "plant.payload_mass=" not in run_help
    assert "plant.payload_mass alone changes the mass, not the frequency" in " ".join(
        run_help.split())
    assert "payload_mass=0" not in parser.format_help()


def test_help_on_the_command_line_is_plain(tmp_path):
    for args in (["--help"], ["run", "--help"], ["schedule", "--help"]):
        done = run_cli(*args)
        assert done.returncode == 0 and "``" not in done.stdout, args


def test_analyze_says_what_a_sensor_based_variants_linear_model_is(tmp_path, capsys):
    from cosim.__main__ import main

    assert main(["analyze", "--out", str(tmp_path)]) == 0
    lines = {line.split()[0]: line for line in capsys.readouterr().out.splitlines()}
    # observer_lqg's zeta is open loop's: its model holds the plant and its shaper only
    assert "sway damping ratio 0.0239 (the linear model leaves out its TractionDrive, " \
           "Accelerometer, WheelEncoder, SwayObserver: it is the plant (open loop's damping) " \
           "and its feedforward shaper" in lines["observer_lqg"]
    assert "it is the plant with its Dashpot on the exact velocities through an ideal drive" \
        in lines["observer_dashpot"]
    for name in ("open_loop", "dashpot_scheduled", "shaper_zv", "pma_active"):
        assert "leaves out" not in lines[name], name


def test_the_demo_figure_shows_what_its_title_says(build_dir, tmp_path, monkeypatch, capsys):
    import cosim.plotting
    from cosim.__main__ import main
    from cosim.reports.demo import DEMO_PLOTTED
    from cosim.variants import variant_names

    drawn = []
    real_save = cosim.plotting.save

    def keep(fig, path):
        drawn.append(fig)
        fig.canvas.draw()  # the layout, as saved
        return real_save(fig, path)

    monkeypatch.setattr(cosim.plotting, "save", keep)
    # 1 ms: the observer variants refuse a step longer than their sensors' sample period
    assert main(["demo", "--step", "1e-3", "--stop", "10", "--build", str(build_dir),
                 "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert ("* observer_dashpot, observer_lqg, reach_absorber, reach_lqg: sway zeta of a "
            "linear model without") \
        in out
    (fig,) = drawn
    top, low = fig.axes
    title = fig._suptitle.get_text()
    assert (f"mast deflection of {len(DEMO_PLOTTED)} of the {len(variant_names())} variants"
            in title)
    for ax in (top, low):
        labels = [line.get_label() for line in ax.get_lines() if not line.get_label()[0] == "_"]
        names = [label.split(" ")[0] for label in labels]
        assert sorted(n for n in names if n in DEMO_PLOTTED) == sorted(DEMO_PLOTTED)
        lines = {line.get_label().split(" ")[0]: line for line in ax.get_lines()}
        for recommended in ("dashpot_scheduled", "observer_lqg"):  # wide and on top
            line = lines[recommended]
            others = [v for k, v in lines.items() if k in DEMO_PLOTTED and k != recommended
                      and k not in ("dashpot_scheduled", "observer_lqg")]
            assert line.get_linewidth() > max(o.get_linewidth() for o in others)
            assert line.get_zorder() > max(o.get_zorder() for o in others)
        assert not ax.texts  # no note inside the axes for the release line to cross
    assert "tip behind" in top.get_ylabel()
    legend = top.get_legend().get_window_extent()
    assert legend.x0 >= top.get_window_extent().x1  # beside the axes, over no curve


def test_the_shading_says_braking_where_the_truck_slows_down():
    # The warehouse cycle reverses (its 4th move: -0.5 m/s^2, then +0.6 m/s^2): the shading
    # went by the command's sign and called the reverse's start braking.
    import numpy as np

    from cosim.plotting import new_figure, shade_command
    from mastsway.manoeuvre import NAMED

    warehouse = NAMED["warehouse"]
    fig, ax = new_figure()
    shade_command(ax, warehouse, 60.0)
    spans = [p for p in ax.patches]
    assert len(spans) == len(warehouse.phases())
    for patch, (start, stop, value) in zip(spans, warehouse.phases()):
        speed = [abs(warehouse.velocity_at(t)) for t in (start, stop)]
        slowing = speed[1] < speed[0]
        grey = float(np.mean(patch.get_facecolor()[:3]))
        assert (grey < 0.9) == slowing, (start, value)  # dark: braking
    labels = ax.get_legend_handles_labels()[1]
    assert labels == ["accelerating", "braking"]
