"""The master's C step loop (cosim.step_loop) against its Python loop.

The two loops make the same FMI calls with the same numbers in the same
order, so every recorded value must agree to the bit (no tolerance: a
difference would mean different arithmetic or a different call sequence).
They must fail with the same one-line message, and the choice of loop must
be stated, never guessed.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from cosim import step_loop
from cosim.errors import CosimError
from cosim.master import Connection, cosimulate
from cosim.variants import load_variant

#: A plant with a lag-free controller, one with a proof mass and a scheduled law,
#: the observer loop (sensors, drive, observer, shaper) and the continuous mast.
VARIANTS = ["dashpot", "pma_active_scheduled", "observer_lqg", "shaper_zvd"]
#: 2.5 s at 1 ms: 2500 steps, so the C loop runs two whole chunks and a part one.
STOP, STEP = 2.5, 1e-3


def _both(system, **options):
    runs = {}
    for loop in ("python", "c"):
        timings: dict = {}
        runs[loop] = (cosimulate(system, STEP, STOP, timings=timings, loop=loop, **options),
                      timings)
    return runs


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("ramps", [True, False], ids=["ramps", "hold"])
@pytest.mark.parametrize("name", VARIANTS)
def test_the_c_loop_records_the_python_loops_numbers_to_the_bit(build_dir, name, ramps,
                                                                algorithm):
    assert STOP / STEP > 2 * step_loop.CHUNK
    runs = _both(load_variant(name).system(build_dir), input_extrapolation=ramps,
                 algorithm=algorithm)
    (python, python_timings), (c, c_timings) = runs["python"], runs["c"]
    assert (python.loop, c.loop) == ("python", "c")
    assert (python_timings["loop"], c_timings["loop"]) == ("python", "c")
    assert np.array_equal(python.time, c.time)
    assert python.columns.keys() == c.columns.keys()
    for column in python.columns:
        assert np.array_equal(python.columns[column], c.columns[column]), column


def test_the_continuous_plant_too(build_dir):
    system = load_variant("dashpot").system(build_dir)
    system = dataclasses.replace(system, components=tuple(
        dataclasses.replace(spec, fmu=build_dir / "ContinuousPlant.fmu")
        if spec.name == "plant" else spec for spec in system.components))
    runs = _both(system, input_extrapolation=True)
    for column in runs["python"][0].columns:
        assert np.array_equal(runs["python"][0][column], runs["c"][0][column]), column


def test_a_failing_step_is_the_same_line_from_either_loop(build_dir):
    # a finite acceleration whose force overflows (vehicle_mass x 1e306 m/s^2 = inf N):
    # from 0.5 s on the plant is given an infinite force and refuses it in its step
    system = load_variant("dashpot").system(build_dir)
    system = dataclasses.replace(system, components=tuple(
        dataclasses.replace(spec, parameters={"acceleration": 1e306, "acceleration_start": 0.5})
        if spec.name == "operator" else spec for spec in system.components))
    messages = {}
    for loop in ("python", "c"):
        with pytest.raises(CosimError) as error:
            cosimulate(system, STEP, STOP, loop=loop)
        messages[loop] = str(error.value)
    assert messages["c"] == messages["python"]
    assert messages["c"].startswith("plant: doStep(t=0.5 s) failed: input drive_force"), messages[
        "c"]


def test_a_loop_that_names_no_loop_is_refused_in_one_line(build_dir, monkeypatch):
    system = load_variant("dashpot").system(build_dir)
    with pytest.raises(CosimError, match=r"loop = 'fortran': choose from auto, c, python"):
        cosimulate(system, STEP, 0.01, loop="fortran")
    monkeypatch.setenv("MASTSWAY_LOOP", "fast")
    with pytest.raises(CosimError, match=r"MASTSWAY_LOOP = 'fast': choose from"):
        cosimulate(system, STEP, 0.01)
    monkeypatch.setenv("MASTSWAY_LOOP", "python")
    assert cosimulate(system, STEP, 0.01).loop == "python"


def test_without_a_usable_library_auto_says_it_ran_python_and_c_is_refused(build_dir,
                                                                          monkeypatch):
    monkeypatch.delenv("MASTSWAY_LOOP", raising=False)
    monkeypatch.setattr(step_loop, "_LIBRARY", ["_step_loop.so is not built: reinstall"])
    system = load_variant("dashpot").system(build_dir)
    timings: dict = {}
    result = cosimulate(system, STEP, 0.01, timings=timings)
    assert result.loop == "python"
    assert timings["loop"] == ("python (the C step loop is not available: _step_loop.so is "
                               "not built: reinstall)")
    with pytest.raises(CosimError, match=r"loop = 'c': the C step loop is not available: "
                                         r"_step_loop.so is not built: reinstall"):
        cosimulate(system, STEP, 0.01, loop="c")


def test_a_failed_build_is_a_reason_not_a_traceback(tmp_path):
    # a source that does not compile: the install stops with the file and the compiler's
    # words, and leaves no library behind
    from cosim import step_loop_build

    bad = tmp_path / "step_loop.c"
    bad.write_text("this is not C;\n")
    with pytest.raises(RuntimeError, match=r"compiling step_loop.c failed: .*error"):
        step_loop_build.build(tmp_path / "out", bad)
    assert list((tmp_path / "out").iterdir()) == [], "no half-built library is left"


def test_with_an_fmu_that_is_not_ours_the_loop_releases_the_gil_and_agrees(build_dir,
                                                                           monkeypatch):
    # an FMU not built here gets the GIL released around the C loop, as ctypes releases
    # it around each call of the Python loop; ours take it back in their runtime, so the
    # same numbers come out either way
    from cosim.fmu import FmuComponent

    system = load_variant("dashpot").system(build_dir)
    held = cosimulate(system, STEP, 0.5, loop="c")
    monkeypatch.setattr(FmuComponent, "runs_python", property(lambda self: False))
    released = cosimulate(system, STEP, 0.5, loop="c")
    for column in held.columns:
        assert np.array_equal(held[column], released[column]), column


def test_the_fmus_c_functions_come_from_one_accessor(fmu_paths, monkeypatch):
    # the C loop takes the FMUs' function addresses through FmuComponent.fmi_function,
    # the one reader of fmpy's typed table (not public API), with the library's own
    # symbol as the fallback
    import ctypes

    from cosim.fmu import FmuComponent

    c = FmuComponent.load(fmu_paths["Dashpot"], "functions")
    try:
        typed = c.fmi_function("fmi2DoStep")
        address = ctypes.cast(typed, ctypes.c_void_p).value
        assert address == ctypes.cast(getattr(c.slave.dll, "fmi2DoStep"), ctypes.c_void_p).value
        monkeypatch.setattr(c.slave, "_functions", None)  # an fmpy without the table
        assert ctypes.cast(c.fmi_function("fmi2DoStep"), ctypes.c_void_p).value == address
        with pytest.raises(CosimError, match=r"functions: its library exports no fmi2Nothing"):
            c.fmi_function("fmi2Nothing")
    finally:
        monkeypatch.undo()
        c.close()
