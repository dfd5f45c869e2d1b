"""Identification of f_n and zeta from free-decay records (issue 7, item 1).

Reference: the plant FMU's own free decay at every Table A2 row, whose
f_n and zeta are known (they are the FMU's parameters), with white noise
added at 30 dB and 10 dB signal-to-noise ratio (seeded). The issue's targets
for the recommended method at 30 dB: f_n within 0.5%, zeta within 5%.
"""

import json
import subprocess
import sys

import numpy as np
import pytest

from cosim.identify import (benchmark, benchmark_rows_table, benchmark_table, free_decay,
                            with_noise, write_benchmark_csv)
from mastsway.identification import METHODS, RECOMMENDED, identify, with_tip_mass
from mastsway.parameters import SEED_DEFAULT_CONDITION, ParameterError, TruckParameters


@pytest.fixture(scope="module")
def rows(build_dir):
    return benchmark(build_dir)


def test_recommended_method_meets_the_targets_at_30_db(rows):
    mine = [r for r in rows if r[2] == RECOMMENDED and r[1] == 30.0]
    assert len(mine) == 12
    assert all(r[3] is not None for r in mine)
    assert max(abs(r[3]) for r in mine) < 0.005
    assert max(abs(r[4]) for r in mine) < 0.05


def test_every_method_gives_an_estimate_for_every_row(rows):
    print("\n" + benchmark_table(rows))
    assert all(r[3] is not None and np.isfinite(r[3]) for r in rows)
    # and the better methods stay useful at 10 dB
    for method in ("least_squares", "era"):
        sel = [r for r in rows if r[2] == method and r[1] == 10.0]
        assert max(abs(r[3]) for r in sel) < 0.01


def test_errors_are_reported_for_every_row_and_method(rows, tmp_path):
    # The issue: every row, both noise levels, every method, in a table.
    text = benchmark_rows_table(rows)
    print("\n" + text)
    lines = text.splitlines()[2:]
    assert len(lines) == 12 * 2
    assert all(len(line.split()) == 2 + 3 * len(METHODS) for line in lines)  # x / y per method
    path = write_benchmark_csv(rows, tmp_path / "b.csv")
    assert len(path.read_text().splitlines()) == 1 + 12 * 2 * len(METHODS)


def test_noise_free_record_is_identified_to_high_accuracy(build_dir):
    t, y = free_decay(build_dir, SEED_DEFAULT_CONDITION)
    results = identify(t, y)
    for method in ("least_squares", "era"):
        assert results[method].natural_frequency == pytest.approx(0.5812, rel=1e-6)
        assert results[method].damping_ratio == pytest.approx(0.0239, rel=1e-5)
    # the seed's method, on clean data, to the seed's precision
    assert results["log_decrement"].natural_frequency == pytest.approx(0.5812, rel=2e-3)
    assert results["log_decrement"].damping_ratio == pytest.approx(0.0239, rel=1e-3)


def test_stiffness_and_damping_with_the_tip_mass(build_dir):
    t, y = free_decay(build_dir, SEED_DEFAULT_CONDITION)
    e = with_tip_mass(identify(t, y)["least_squares"], TruckParameters().tip_mass)
    # seed Table 1: 1.87e4 N/m and 245 N s/m
    assert float(f"{e.stiffness:.2e}") == 1.87e4
    assert round(e.damping) == 245


def test_too_few_cycles_is_refused():
    t = np.arange(0, 1.5, 0.01)  # less than one cycle of 0.58 Hz
    y = 0.05 * np.exp(-0.1 * t) * np.cos(2 * np.pi * 0.58 * t)
    with pytest.raises(ParameterError, match="peaks|zero crossings|cycles"):
        identify(t, y)


def test_a_signal_that_does_not_decay_is_refused():
    t = np.arange(0, 30, 0.01)
    y = 0.05 * np.exp(+0.05 * t) * np.cos(2 * np.pi * 0.58 * t)
    with pytest.raises(ParameterError, match="does not decay"):
        identify(t, y)


def test_nonuniform_or_nonfinite_time_is_refused():
    t = np.cumsum(np.r_[0.0, np.full(99, 0.01)])
    t[50] += 0.003
    with pytest.raises(ParameterError, match="uniform steps"):
        identify(t, np.sin(t))
    with pytest.raises(ParameterError, match="NaN"):
        identify(np.arange(100) * 0.01, np.r_[np.zeros(99), np.nan])


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "cosim", *args], capture_output=True,
                          text=True, timeout=300)


def test_command_line_table_and_json(build_dir, tmp_path):
    t, y = free_decay(build_dir, SEED_DEFAULT_CONDITION)
    record = tmp_path / "decay.csv"
    noisy = with_noise(y, 30.0, np.random.default_rng(1))
    record.write_text("time [s],plant.deflection [m]\n"
                      + "".join(f"{float(a)!r},{float(b)!r}\n" for a, b in zip(t, noisy)))
    done = run_cli("identify", str(record), "--tip-mass", "1404.55637")
    assert done.returncode == 0, done.stderr
    for method in METHODS:
        assert method in done.stdout
    assert "<- recommended" in done.stdout
    done = run_cli("identify", str(record), "--json")
    report = json.loads(done.stdout)
    assert report["recommended"] == RECOMMENDED
    assert report["methods"][RECOMMENDED]["natural_frequency"] == pytest.approx(0.5812, rel=5e-3)


def test_a_tip_acceleration_record_is_identified_the_same(build_dir, tmp_path):
    # The issue allows a record of the tip acceleration instead of the deflection:
    # on a clamped base it is the same damped sinusoid (times -w^2, phase shifted).
    t, a = free_decay(build_dir, SEED_DEFAULT_CONDITION, signal="tip_acceleration")
    record = tmp_path / "accel.csv"
    record.write_text("time [s],plant.tip_acceleration [m/s2]\n"
                      + "".join(f"{float(x)!r},{float(y)!r}\n" for x, y in zip(t, a)))
    report = json.loads(run_cli("identify", str(record), "--json").stdout)
    assert report["column"] == "plant.tip_acceleration"
    best = report["methods"][RECOMMENDED]
    assert best["natural_frequency"] == pytest.approx(0.5812, rel=1e-5)  # Table A2
    assert best["damping_ratio"] == pytest.approx(0.0239, rel=1e-4)


@pytest.mark.parametrize("content,message", [
    ("time\n1\n2\n", "at least two columns"),
    ("time,deflection\n0,0.1\n0.01,abc\n", "line 3: not a number"),
    ("time,deflection\n", "a header and at least two columns"),
])
def test_malformed_csv_is_one_clear_line(tmp_path, content, message):
    bad = tmp_path / "bad.csv"
    bad.write_text(content)
    done = run_cli("identify", str(bad))
    assert done.returncode == 1
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], done.stderr


def test_identify_finds_the_free_decay_in_the_demo_record(build_dir, tmp_path):
    """issue 15: `cosim identify results/open_loop.csv` on the demo's own record (30 s at 1 ms,
    the operator brakes until 7.49 s) finds the decay after the last change of the drive input
    and recovers Table A2's seed-default f_n = 0.5812 Hz to 0.1% and zeta = 0.0239 to 2%
    (the plant's parameters; tolerances of the issue)."""
    import subprocess
    import sys
    demo = subprocess.run([sys.executable, "-m", "cosim", "run", "--variant", "open_loop",
                           "--build", str(build_dir), "--out", str(tmp_path)],
                          capture_output=True, text=True)
    assert demo.returncode == 0, demo.stderr
    (record,) = tmp_path.glob("open_loop/open_loop.csv")
    done = subprocess.run([sys.executable, "-m", "cosim", "identify", str(record)],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert "free decay 7.49-30 s (after the last change of operator.drive_acceleration)" \
        in done.stdout
    from cosim.identify import run
    best = run(record)["methods"]["least_squares"]
    assert best["natural_frequency"] == pytest.approx(0.5812, rel=1e-3)
    assert best["damping_ratio"] == pytest.approx(0.0239, rel=2e-2)
    # the same with the window chosen by hand, and without the drive column (longest decay)
    chosen = run(record, start=10.0, stop=25.0)
    assert chosen["window"] == {"start": 10.0, "stop": 25.0, "chosen": "--start/--stop"}
    assert chosen["methods"]["least_squares"]["natural_frequency"] == pytest.approx(0.5812,
                                                                                    rel=1e-3)
    lines = [line for line in record.read_text().splitlines() if not line.startswith("#")]
    header = lines[0].split(",")
    keep = [0, header.index("plant.deflection [m]")]
    bare = tmp_path / "bare.csv"
    bare.write_text("\n".join(",".join(line.split(",")[i] for i in keep) for line in lines))
    found = run(bare)
    assert found["window"]["chosen"] == "the longest decaying stretch"
    assert found["window"]["start"] > 7.49  # braking ends at 7.49 s
    assert found["methods"]["least_squares"]["natural_frequency"] == pytest.approx(0.5812,
                                                                                   rel=1e-3)
