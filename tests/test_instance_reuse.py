"""FMU instances kept from case to case (a study's worker) and taken back through
fmi2Reset give the numbers of new instances, bit for bit.

Reference: every case run on new instances (``reuse_instances`` off, no FMU
cache: each FMU extracted, loaded and instantiated for its case, as ``cosim
run`` does). With reuse on, the same cases run on instances kept from the
cases before them, in two orders, with a case that fails mid-run (the plant
refuses an infinite input derivative) and one refused at initialization
between them; each is compared with its reference column by column (the bytes
of every recorded signal) and parameter by parameter (what ran, read back from
the FMUs). That the instances were taken back is asserted too (the master's
``timings["reused"]``), so a run that silently made new ones would fail here.
A failed fmi2Reset falls back to a new instance (the same numbers) or fails
the case in one line.
"""

from __future__ import annotations

import pytest

from cosim import fmu
from cosim.fmu import CosimError, FmuComponent
from cosim.studies.study import parse_study, schedule_point_overrides
from cosim.studies.sweep import clear_fmu_cache, run_cases, use_fmu_cache
from cosim.variants import load_variant, run_variant

STEP, STOP = 1e-3, 3.0
#: (variant, plant, fork height m, payload kg, more overrides): several FMUs and
#: plants, scheduled designs at different points, a sensor-based loop with seeded noise.
CASES = [
    ("dashpot_scheduled", "LumpedPlant", 7.0, 500.0, {"controller.frequency_error": 0.1}),
    ("dashpot_scheduled", "LumpedPlant", 5.0, 1200.0, {"controller.lag_time_constant": 0.12}),
    ("dashpot", "LumpedPlant", 8.0, 0.0, {"controller.gain": 8000.0}),
    ("shaper_dashpot", "LumpedPlant", 6.0, 300.0, {}),
    ("observer_lqg", "LumpedPlant", 6.35, 453.59, {}),
    ("pma_active", "LumpedPlant", 9.0, 1000.0, {}),
    ("dashpot_scheduled", "ContinuousPlant", 7.5, 800.0, {}),
]
#: Fails mid-run: the force grows without limit; the dashpot's command overflows and its
#: impulse return refuses the state that leaves (without the return, the plant refused
#: the force's infinite rate a step later).
MID_RUN_FAILURE = (
    "dashpot",
    "LumpedPlant",
    8.0,
    0.0,
    {"controller.gain": 1e300, "controller.force_limit": 1e308},
)
#: Refused when initialization ends.
INIT_FAILURE = ("dashpot_scheduled", "LumpedPlant", 7.0, 500.0, {"controller.frequency_error": 5.0})


def _run(case, build_dir):
    """(result or error line, timings) of one case."""
    name, plant, h, load, more = case
    variant = load_variant(name).with_plant(plant)
    overrides = {**schedule_point_overrides(variant, h, load), **more}
    timings: dict = {}
    try:
        run = run_variant(variant, STEP, STOP, build_dir, overrides, timings=timings)
    except CosimError as error:
        return str(error), timings
    return run.result, timings


def _same(a, b) -> None:
    """Two results the same to the bit (every column's bytes, every parameter)."""
    assert not isinstance(a, str) and not isinstance(b, str), (a, b)
    assert a.time.tobytes() == b.time.tobytes()
    assert list(a.columns) == list(b.columns)
    for name in a.columns:
        assert a.columns[name].tobytes() == b.columns[name].tobytes(), name
    assert list(a.parameters) == list(b.parameters)
    for name, value in a.parameters.items():
        other = b.parameters[name]
        assert type(value) is type(other) and repr(value) == repr(other), name


@pytest.fixture(scope="module")
def fresh(build_dir):
    """Every case on new instances: the reference."""
    assert not fmu.reusing_instances()
    return {case[:4] + (tuple(case[4].items()),): _run(case, build_dir)[0]
            for case in [*CASES, MID_RUN_FAILURE, INIT_FAILURE]}


def _key(case):
    return case[:4] + (tuple(case[4].items()),)


@pytest.fixture
def reusing(build_dir):
    """The FMU cache of a study's worker, with its instances kept; freed after."""
    use_fmu_cache(build_dir)
    fmu.reuse_instances(True)
    try:
        yield
    finally:
        clear_fmu_cache()
    assert fmu.kept_instances() == 0 and not fmu.reusing_instances()


def test_fresh_reference_has_its_failures(fresh):
    assert "the impulse return's state (S, J, r, r') became non-finite" in fresh[
        _key(MID_RUN_FAILURE)]
    assert "frequency_error = 5.0: must lie in" in fresh[_key(INIT_FAILURE)]
    assert all(not isinstance(fresh[_key(c)], str) for c in CASES)


@pytest.mark.parametrize("order", ["forward", "reverse"])
def test_reused_instances_give_the_numbers_of_new_ones(fresh, build_dir, reusing, order):
    cases = list(CASES) if order == "forward" else list(reversed(CASES))
    # failures between the cases: the instances after them are taken back from an error
    cases[2:2] = [MID_RUN_FAILURE]
    cases[5:5] = [INIT_FAILURE, MID_RUN_FAILURE]
    cases += cases[:3]  # and the first ones again, on instances of later cases
    seen: set = set()
    reused = 0
    for case in cases:
        got, timings = _run(case, build_dir)
        want = fresh[_key(case)]
        if isinstance(want, str):
            assert got == want  # the same one line
        else:
            _same(got, want)
            variant = load_variant(case[0]).with_plant(case[1])
            # every instance of an FMU and name met before came through fmi2Reset
            expected = sum((n, m) in seen for n, m, _ in variant.components)
            assert timings["reused"] == expected, case
            assert timings["components"] == len(variant.components)
            reused += timings["reused"]
        seen |= {(n, m) for n, m, _ in load_variant(case[0]).with_plant(case[1]).components}
    assert reused >= 15  # the test reused, and did not pass by making new ones


def test_a_failed_reset_falls_back_to_a_new_instance(fresh, build_dir, reusing, monkeypatch):
    case = CASES[0]
    _run(case, build_dir)  # keeps its three instances
    assert fmu.kept_instances() == 3
    real = FmuComponent.reset
    refused = []

    def reset(self):
        if self.name == "controller":
            refused.append(self.name)
            self.slave.reset = lambda: (_ for _ in ()).throw(
                fmu.FMICallException("fmi2Reset", 3)
            )
        return real(self)

    monkeypatch.setattr(FmuComponent, "reset", reset)
    got, timings = _run(case, build_dir)
    assert refused == ["controller"]
    assert timings["reused"] == 2  # the plant and the operator; a new controller
    _same(got, fresh[_key(case)])
    monkeypatch.setattr(FmuComponent, "reset", real)
    got, timings = _run(case, build_dir)  # the new controller is kept in turn
    assert timings["reused"] == 3
    _same(got, fresh[_key(case)])


def test_a_failed_reset_and_load_fail_the_case_in_one_line(build_dir, reusing, monkeypatch):
    case = CASES[2]
    _run(case, build_dir)

    def refuse(self):
        raise CosimError(f"{self.name}: reset failed: refused")

    def no_load(cls, path, name, limit=None):
        raise CosimError(f"{name}: FMU file {path} does not exist (run `make build`)")

    monkeypatch.setattr(FmuComponent, "reset", refuse)
    monkeypatch.setattr(FmuComponent, "load", classmethod(no_load))
    kept = {key[2]: component for key, component in fmu._KEPT.items()}
    got, _ = _run(case, build_dir)
    assert isinstance(got, str) and "\n" not in got
    assert got.startswith("plant: FMU file") and "does not exist" in got
    # the refused instance is freed, not kept; the others were not asked for
    assert kept["plant"]._closed and "plant" not in {key[2] for key in fmu._KEPT}


def test_an_instance_is_handed_out_once_and_kept_only_for_its_folder(
    build_dir, reusing, tmp_path
):
    import shutil

    folder = tmp_path / "build"
    folder.mkdir()
    path = folder / "Operator.fmu"
    shutil.copy(build_dir / "Operator.fmu", path)
    use_fmu_cache(folder)
    first = FmuComponent.acquire(path, "operator")
    second = FmuComponent.acquire(path, "operator")  # none kept: a new one
    assert first is not second and not first.reused and not second.reused
    first.release()
    second.release()  # the later one replaces the earlier (one kept per name)
    assert fmu.kept_instances() == 1 and first._closed and not second._closed
    third = FmuComponent.acquire(path, "operator")
    assert third is second and third.reused and fmu.kept_instances() == 0
    other = FmuComponent.acquire(path, "op2")  # another name: its own instance
    assert other is not third and not other.reused
    other.release()
    # the FMU extracted again (its file changed): the instances of the old folder go
    before = fmu._EXTRACTED[path.resolve()][0]
    with open(path, "ab") as handle:  # one byte more: another size
        handle.write(b"\0")
    use_fmu_cache(folder)
    assert fmu._EXTRACTED[path.resolve()][0] != before
    assert other._closed and fmu.kept_instances() == 0
    third.release()  # taken from the old folder: closed, not kept
    assert third._closed and fmu.kept_instances() == 0


def test_without_reuse_nothing_is_kept(build_dir):
    use_fmu_cache(build_dir)
    try:
        _, timings = _run(CASES[0], build_dir)
        _, timings = _run(CASES[0], build_dir)
        assert timings["reused"] == 0 and fmu.kept_instances() == 0
    finally:
        clear_fmu_cache()


STUDY = """
name = "reuse"
variants = ["dashpot_scheduled", "shaper_dashpot"]
step_size = 1e-3
stop_time = 2.0
[points]
kind = "grid"
fork_height_in = [200, 340]
payload_lb = [2500]
[sweep]
"controller.frequency_error" = [0.15, 5.0, -0.2]
"""


def test_a_study_gives_the_same_rows_with_and_without_reuse(build_dir):
    study = parse_study(STUDY)
    task = study.task(build_dir)

    def rows(reuse):
        done = run_cases(study.cases, task, study.settings, workers=1, fmu_dir=build_dir,
                         progress=False, reuse=reuse)
        return [{k: v for k, v in r.items() if k not in ("wall_time", "worker")}
                for r in done.rows]

    new, kept = rows(False), rows(True)
    assert len(new) == len(study.cases) and new == kept
    errors = [r["error"] for r in new if r["error"]]
    assert errors and all("frequency_error = 5.0" in e for e in errors)
    assert all(r["ran_fork_height"] == r["fork_height"] for r in new if not r["error"])
    assert fmu.kept_instances() == 0 and not fmu.reusing_instances()


def test_the_benchmark_reads_each_cases_set_up_from_its_run(build_dir):
    # bench_sweep's part 4: what it prints per case is the master's timings of that case
    from cosim.studies.bench_sweep import measure_setup

    kept, new = measure_setup(True, build_dir, 2), measure_setup(False, build_dir, 2)
    assert [c["reused"] for c in kept["cases"]] == [3, 3]  # the three FMUs taken back
    assert [c["reused"] for c in new["cases"]] == [0, 0]
    for case in kept["cases"]:
        assert case["load_cpu"] == 0.0 and case["steps_cpu"] > 0.0
        assert case["setup_cpu"] >= case["instantiate_cpu"] + case["initialize_cpu"] - 1e-9
    assert all(c["load_cpu"] > 0.0 for c in new["cases"])
    assert kept["loop"] == ["c"] and fmu.kept_instances() == 0 and not fmu.reusing_instances()
