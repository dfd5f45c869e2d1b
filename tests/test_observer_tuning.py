"""The observer tuning study's bookkeeping: its cases and its Pareto front.

Reference: the definitions in cosim/studies/observer_tuning.py's docstring (a
design is on the front when no other design of the grid is at least as good in
both worst residuals and better in one; it meets when all four targets hold,
cosim/studies/benchmark.py TARGETS). The co-simulations themselves are the
benchmark's (tests/test_benchmark.py); here the rows are made up.
"""

from __future__ import annotations

from cosim.studies.observer_tuning import design_parameters, study_cases, summarize


def test_each_design_runs_every_point_with_seeds_and_both_frequency_errors():
    pairs = study_cases(
        efforts=(0.01, 0.02),
        sway_noises=(0.01,),
        seeds=3,
        conditions=["h360in_load0lb", "h180in_load3000lb"],
    )
    assert len(pairs) == 2 * 2 * (3 + 2)
    case = pairs[0][1]
    assert dict(case.parameters) == {
        "controller.effort_weight": 0.01,
        "controller.sway_noise_psd": 0.01**2,
        "accelerometer.seed": 1.0,
    }
    robust = [c for _, c in pairs if c.frequency_error]
    assert {c.frequency_error for c in robust} == {-0.25, 0.25}
    assert {c.manoeuvre for c in robust} == {"harsh"}
    assert dict(design_parameters(0.04, 0.02))["controller.sway_noise_psd"] == 0.02**2


def _rows(nominal, robust, settling=0.8, robust_settling=1.2):
    return [
        {
            "study": "nominal",
            "residual_percent_of_braking": v,
            "settling_time": settling,
            "peak_corrective_acceleration": 0.1,
        }
        for v in nominal
    ] + [
        {
            "study": "frequency_error",
            "residual_percent_of_braking": v,
            "settling_time": robust_settling,
            "peak_corrective_acceleration": 0.2,
        }
        for v in robust
    ]


def test_the_front_and_the_targets():
    designs, rows = [], []
    for design, nominal, robust in (
        ((0.01, 0.01), [0.1, 0.3], [1.0]),  # worst 0.3 / 1.0: on the front
        ((0.02, 0.01), [0.1, 0.15], [1.6]),  # 0.15 / 1.6: on the front
        ((0.04, 0.01), [0.2, 0.35], [1.7]),  # beaten by both: not on it
    ):
        r = _rows(nominal, robust)
        designs += [design] * len(r)
        rows += r
    lines = summarize(designs, rows)
    assert [ln["pareto"] for ln in lines] == [True, True, False]
    assert [ln["nominal_worst"] for ln in lines] == [0.3, 0.15, 0.35]
    assert [ln["nominal_over"] for ln in lines] == [1, 0, 1]
    assert not any(ln["meets"] for ln in lines)
    met = summarize([(1, 1)] * 3, _rows([0.1, 0.2], [1.5]))
    assert met[0]["meets"] and met[0]["pareto"]
    slow = summarize([(1, 1)] * 3, _rows([0.1, 0.2], [1.5], robust_settling=1.6))
    assert not slow[0]["meets"]


def _runs():
    rows = []
    for (rho, q), nominal, robust in (
        ((0.01, 0.01), [0.1, 0.3], [1.0]),
        ((0.02, 0.01), [0.1, 0.15], [1.6]),
    ):
        for r in _rows(nominal, robust):
            rows.append(
                {
                    "effort_weight": rho,
                    "sway_noise": q,
                    "accelerometer_seed": "1.0",
                    "condition": "h360in_load0lb",
                    "frequency_error": 0.0,
                    "manoeuvre": "seed",
                    **r,
                }
            )
    return rows


def test_the_report_is_written_whole_and_read_back(tmp_path, capsys):
    from cosim.studies.observer_tuning import main, read_rows, report

    rows = _runs()
    assert report(rows, tmp_path) == 0
    first = capsys.readouterr().out
    assert (tmp_path / "observer_tuning.png").stat().st_size > 0
    assert read_rows(tmp_path / "observer_tuning.csv") == rows
    # --report draws the same table again from the CSV, without running anything
    assert main(["--report", "--out", str(tmp_path)]) == 0
    assert capsys.readouterr().out.splitlines()[:-1] == first.splitlines()[:-1]


def test_a_failed_figure_leaves_neither_file(tmp_path, monkeypatch):
    import pytest

    from cosim.studies import observer_tuning

    def broken(lines, path):
        raise RuntimeError("disk gone")

    monkeypatch.setattr(observer_tuning, "plot", broken)
    with pytest.raises(RuntimeError):
        observer_tuning.report(_runs(), tmp_path)
    assert not list(tmp_path.glob("observer_tuning.*"))


def test_a_report_from_a_bad_csv_is_one_line(tmp_path, capsys):
    from cosim.studies.observer_tuning import main

    assert main(["--report", "--out", str(tmp_path)]) == 1
    assert "observer_tuning.csv: cannot read" in capsys.readouterr().err
    (tmp_path / "observer_tuning.csv").write_text("a,b\n1,2\n")
    assert main(["--report", "--out", str(tmp_path)]) == 1
    assert "not a tuning study's rows (no column effort_weight)" in capsys.readouterr().err


def test_a_case_parameter_no_fmu_takes_is_refused_naming_it():
    import pytest

    from cosim.fmu import CosimError
    from cosim.studies.benchmark import Case
    from cosim.variants import load_variant

    variant = load_variant("observer_lqg")
    Case("observer_lqg", "h360in_load0lb", parameters=design_parameters(0.02, 0.04)).overrides(
        variant
    )
    for key, expected in (
        ("controller.efort_weight", "SwayObserver has no parameter 'efort_weight'"),
        ("observer.effort_weight", "observer_lqg has no component 'observer'"),
    ):
        case = Case("observer_lqg", "h360in_load0lb", parameters=((key, 1.0),))
        with pytest.raises(CosimError, match=expected):
            case.overrides(variant)
