"""The command line that README documents: figures, files, errors.

The CLI runs in a subprocess, as a user would run it.
"""

import csv
import json
import subprocess
import sys

import pytest


def run_cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "cosim", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=600)


def test_run_json_prints_metrics_and_writes_files(build_dir, tmp_path):
    done = run_cli("run", "--drive-mode", "force", "--step", "1e-2", "--stop", "20",
                   "--build", str(build_dir), "--out", str(tmp_path), "--json")
    assert done.returncode == 0, done.stderr
    metrics = json.loads(done.stdout)
    assert metrics["run"] == "open_loop_force"
    assert 0.05 < metrics["peak_deflection"] < 0.1
    assert 0.0 < metrics["residual_amplitude"] <= metrics["peak_deflection"]
    csv_path = tmp_path / "open_loop_force.csv"
    assert (tmp_path / "open_loop_force.png").stat().st_size > 10_000
    with csv_path.open() as f:
        header = next(csv.reader(f))
        rows = list(csv.reader(f))
    assert header[0] == "time [s]"
    assert "plant.deflection [m]" in header and "plant.tip_acceleration [m/s2]" in header
    assert len(rows) == 2001
    peak = max(abs(float(r[header.index("plant.deflection [m]")])) for r in rows)
    assert peak == pytest.approx(metrics["peak_deflection"], rel=1e-15)


def test_demo_prints_figures_and_writes_csv_and_png(build_dir, tmp_path):
    done = run_cli("demo", "--step", "1e-2", "--build", str(build_dir), "--out", str(tmp_path))
    assert done.returncode == 0, done.stderr
    assert "peak deflection [mm]" in done.stdout and "residual sway [mm]" in done.stdout
    assert "open_loop_acceleration" in done.stdout and "open_loop_force" in done.stdout
    for name in ("open_loop_acceleration.csv", "open_loop_force.csv", "deflection.png"):
        assert (tmp_path / name).stat().st_size > 1000, name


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
