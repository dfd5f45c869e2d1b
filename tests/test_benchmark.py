"""The benchmark of every variant at every operating point (`python -m cosim benchmark`).

References: a benchmark row must be the same co-simulation as running the
variant at that parameter set by hand (cosim.variants.run_variant), and for
the open loop the linear sway damping must be the condition's own damping
ratio (the lumped plant in acceleration mode is the clamped mast: its
poles are -zeta w_n +- j w_n sqrt(1 - zeta^2)). Spreading the cases over
processes must not change a bit.
"""

import csv

import numpy as np
import pytest

from cosim.__main__ import main
from cosim.benchmark import (COLUMNS, Case, cases, run_case, run_cases, table, worst,
                             worst_table, write_csv)
from cosim.fmu import CosimError
from cosim.analysis import linear_variant
from cosim.variants import load_variant
from mastsway.configure import parameter_sets

STEP, STOP = 1e-2, 8.0  # short runs: the claims here do not depend on the length


def test_every_variant_at_every_parameter_set_by_default():
    all_cases = cases()
    assert len(all_cases) == 4 * len(parameter_sets())
    assert all_cases[0] == Case("open_loop", "seed_default", "LumpedPlant")
    both = cases(conditions=["seed_default"], plants=["LumpedPlant", "ContinuousPlant"])
    assert {c.plant for c in both} == {"LumpedPlant", "ContinuousPlant"}
    assert cases(["dashpot", "dashpot"], ["seed_default", "seed_default"]) == \
        [Case("dashpot", "seed_default")]  # a name given twice runs once


@pytest.mark.parametrize("kwargs,message", [({"variants": ["nope"]}, "variant 'nope'"),
                                            ({"conditions": ["h1in"]}, "condition 'h1in'"),
                                            ({"plants": ["Rigid"]}, "plant 'Rigid'"),
                                            ({"variants": []}, "no variant given"),
                                            ({"conditions": []}, "no condition given")])
def test_unknown_names_are_refused(kwargs, message):
    with pytest.raises(CosimError, match=message):
        cases(**kwargs)


def test_a_row_is_the_co_simulation_at_that_condition(build_dir):
    # Reference: the monolithic linear closed loop at that parameter set
    # (python-control, cosim.analysis). Limits stay inactive here (stroke 45 mm
    # of 150); at 10 ms the co-simulation is within 2e-4 of the peak
    # (`python -m cosim convergence`), so 1e-3 leaves a margin.
    case = Case("pma_active", "h240in_load1500lb")
    row = run_case(case, STEP, STOP, build_dir)
    variant = load_variant("pma_active")
    linear = linear_variant(variant, variant.condition(case.condition))
    times = np.arange(0.0, STOP + STEP / 2, STEP)
    assert row["peak_deflection"] == pytest.approx(np.max(np.abs(linear.response(times))),
                                                   rel=1e-3)
    assert row["linear_sway_damping"] == pytest.approx(linear.sway_damping(), rel=1e-12)
    assert row["natural_frequency"] == pytest.approx(1.0814, rel=1e-12)  # Table A2
    assert row["damping_ratio"] == pytest.approx(0.0577, rel=1e-12)
    assert row["fork_height"] == pytest.approx(240 * 0.0254)
    assert row["payload_mass"] == pytest.approx(1500 * 0.45359)


def test_open_loop_damping_is_the_conditions_damping_ratio(build_dir):
    rows = run_cases(cases(["open_loop"]), STEP, 1.0, build_dir)
    for row in rows:
        assert row["linear_sway_damping"] == pytest.approx(row["damping_ratio"], rel=1e-9)


def test_the_seed_default_is_its_table_a2_row(build_dir):
    # Table A1 + script defaults and the scheduled 360 in / 1500 lb row are one truck.
    a, b = run_cases(cases(["pma_active"], ["seed_default", "h360in_load1500lb"]), STEP, STOP,
                     build_dir)
    for key in ("peak_deflection", "residual_amplitude", "peak_stroke", "linear_sway_damping"):
        assert a[key] == pytest.approx(b[key], rel=1e-9), key


def test_controllers_add_damping_at_every_operating_point(build_dir):
    # The seed's purpose, checked everywhere in Table A2 (linear closed loops).
    rows = run_cases(cases(), STEP, 1.0, build_dir)
    by = {(r["condition"], r["variant"]): r["linear_sway_damping"] for r in rows}
    for (condition, variant), zeta in by.items():
        if variant != "open_loop":
            assert zeta > by[(condition, "open_loop")], (condition, variant)


def test_processes_give_the_same_rows(build_dir):
    todo = cases(["open_loop", "dashpot"], ["seed_default", "h180in_load0lb"],
                 ["LumpedPlant", "ContinuousPlant"])
    assert run_cases(todo, STEP, 3.0, build_dir, workers=2) == \
        run_cases(todo, STEP, 3.0, build_dir)


def test_csv_has_every_column_and_the_table_every_condition(build_dir, tmp_path):
    rows = run_cases(cases(conditions=["seed_default", "h300in_load750lb"],
                           plants=["LumpedPlant", "ContinuousPlant"]), STEP, STOP, build_dir)
    path = write_csv(rows, tmp_path / "b.csv")
    with path.open() as f:
        read = list(csv.DictReader(f))
    assert list(read[0]) == list(COLUMNS) and len(read) == len(rows) == 16
    continuous = [r for r in read if r["plant"] == "ContinuousPlant"]
    assert all(r["linear_sway_damping"] == "" for r in continuous)  # lumped only
    text = table(rows)
    assert "h300in_load750lb" in text and "continuous" in text
    longest = worst(rows)
    assert len(longest) == 8  # 4 variants x 2 plants
    lines = worst_table(rows).splitlines()[1:]
    assert len(lines) == 8
    for line, ((variant, plant), row) in zip(lines, longest.items()):
        assert line.split()[:2] == [variant, {"LumpedPlant": "lumped",
                                              "ContinuousPlant": "continuous"}[plant]]
        assert line.endswith(f"at {row['condition']}")


def test_command_line(build_dir, tmp_path, capsys):
    assert main(["benchmark", "--variants", "open_loop,dashpot", "--conditions",
                 "seed_default", "--step", "0.01", "--stop", "6", "--out", str(tmp_path),
                 "--build", str(build_dir)]) == 0
    out = capsys.readouterr().out
    assert "2 runs" in out and (tmp_path / "benchmark.csv").exists()
    assert main(["benchmark", "--conditions", "nowhere", "--build", str(build_dir)]) == 1
    assert "condition 'nowhere'" in capsys.readouterr().err
    a_file = tmp_path / "benchmark.csv"  # --out must be a folder: refused before any run
    assert main(["benchmark", "--variants", "open_loop", "--conditions", "seed_default",
                 "--out", str(a_file / "sub"), "--build", str(build_dir)]) == 1
    assert "--out" in capsys.readouterr().err
