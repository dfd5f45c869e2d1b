"""The engines of the performance benchmark do the same work (issue 24: like for like).

``cosim.studies.engine_timing`` times each engine on the dashpot archive recording
the same signals. Its figures are printed by ``python -m cosim.studies.bench_sweep``
(speed is not asserted here: machines are shared and noisy). What is asserted is
that the work is the same: every engine records the same signals, and they agree.

References and tolerances:
- our master in the SSP mode and the bare fmpy loop are the same algorithm
  (Gauss-Seidel, zero-order hold) on the same FMUs: equal bit for bit;
- ecos and libcosim are Jacobi (a one-step delay on the coupling): within 2% of the
  peak of each signal of the Gauss-Seidel run (tests/test_ssp.py bounds the
  difference of the algorithms the same way);
- the numpy floor is the exact discrete solution of the same closed loop: within
  2% of the peak deflection of the co-simulations (their exchange error).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from cosim.studies.engine_timing import ENGINES, SIGNALS, measure

STOP = 1.0


@pytest.fixture(scope="module")
def runs(archives):
    return {e: measure(e, archives["dashpot"], STOP, with_data=True) for e in ENGINES}


def test_every_engine_reports_positive_finite_figures(runs):
    for engine, figures in runs.items():
        for key in ("stepping", "whole"):
            cpu, wall = figures[key]
            assert math.isfinite(cpu) and cpu > 0 and math.isfinite(wall) and wall > 0, engine
        # a whole run includes its stepping (CPU within rounding of the clocks)
        assert figures["whole"][1] >= figures["stepping"][1], engine


def test_every_engine_records_the_same_signals_and_they_agree(runs):
    n = round(STOP / 1e-3)
    reference = runs["master_ssp"]["data"]
    assert reference.shape == (n, len(SIGNALS))
    assert np.array_equal(runs["fmpy"]["data"], reference)
    peak = np.max(np.abs(reference), axis=0)
    for engine in ("master", "ecos", "libcosim"):
        data = runs[engine]["data"]
        assert data.shape == reference.shape, engine
        assert np.all(np.abs(data - reference) <= 0.02 * peak), engine
    plant = [i for i, s in enumerate(SIGNALS) if s.startswith("plant.")]
    floor = runs["numpy"]["data"]
    assert floor.shape == (n, len(plant))
    deflection = SIGNALS.index("plant.deflection")
    assert np.max(np.abs(floor[:, deflection] - reference[:, deflection])) <= 0.02 * peak[
        deflection]


def test_our_master_says_which_step_loop_ran(runs):
    # read back from the run's timings (cosim.step_loop): the C loop, where it can be built
    assert runs["master"]["loop"] == "c" and runs["master_ssp"]["loop"] == "c"
    assert all("loop" not in runs[e] for e in ("fmpy", "ecos", "libcosim", "numpy"))


def test_a_baseline_without_its_build_is_refused_in_one_line(tmp_path, capsys):
    from cosim.studies.bench_sweep import main

    with pytest.raises(SystemExit) as stop:
        main(["--skip-study", "--baseline", str(tmp_path)])
    assert stop.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert f"--baseline {tmp_path}: no build/dashpot.ssp in it" in err


def test_an_ecos_recorder_that_is_not_one_is_refused(archives):
    from cosim.engines import run_ecos
    from cosim.fmu import CosimError

    with pytest.raises(CosimError, match=r"ecos recorder 'json': choose python or csv"):
        run_ecos(archives["dashpot"], "seed_default", 1e-3, 0.01, ["plant.deflection"],
                 recorder="json")


def test_a_baseline_engine_runs_on_the_other_checkouts_fmus(archives, tmp_path):
    # the same build as a "baseline" checkout: the child runs there with its fmu_src
    # first on the path, and gives the same recorded numbers
    import shutil

    from cosim.studies.bench_sweep import BASELINE, pinned

    here = archives["dashpot"].parent
    checkout = tmp_path / "checkout"
    shutil.copytree(here, checkout / "build")
    shutil.copytree(Path(__file__).resolve().parents[1] / "fmu_src", checkout / "fmu_src",
                    ignore=shutil.ignore_patterns("__pycache__"))
    figures = pinned("master" + BASELINE, here, 0.01, baseline=checkout)
    assert figures["loop"] == "c" and figures["stepping"][0] > 0


def test_the_instructions_inside_the_fmus_are_read_from_callgrinds_annotation():
    # the shape of `callgrind_annotate --inclusive=yes` lines (valgrind 3.19): count,
    # share, file:function, [object]; a function listed with and without its source
    # file counts once (the larger), a host's own fmi2 wrapper and the calls made
    # once a run do not count
    from cosim.studies.bench_sweep import fmu_call_instructions

    annotated = "\n".join([
        "2,446,922,054 (100.0%)  PROGRAM TOTALS",
        "    7,351,114 ( 0.30%)  ???:fmi2DoStep [/tmp/x/binaries/linux64/LumpedPlant.so]",
        "    7,268,548 ( 0.29%)  /src/fmu_src/fmi_runtime/mastsway_fmi2.c:fmi2DoStep",
        "   87,660,904 ( 3.52%)  ???:fmi2GetReal [/tmp/x/binaries/linux64/Dashpot.so]",
        "      615,395 ( 0.02%)  /src/fmu_src/fmi_runtime/mastsway_fmi2.c:fmi2SetReal "
        "[/tmp/x/binaries/linux64/Dashpot.so]",
        "  184,808,813 ( 7.42%)  ???:fmi2Instantiate [/tmp/x/binaries/linux64/LumpedPlant.so]",
        "    9,000,000 ( 0.40%)  ???:fmi2DoStep'2 [/usr/lib/libhost.so]",
        "    1,000,000 ( 0.04%)  ???:PyObject_Call [/usr/lib/libpython3.11.so.1.0]",
    ])
    assert fmu_call_instructions(annotated) == 7_351_114 + 87_660_904 + 615_395
    assert fmu_call_instructions("") == 0


def test_every_timed_archive_records_four_signals_and_another_is_refused():
    """Like for like across archives (cosim.studies.bench_sweep --archives): the same
    three plant signals and the archive's correction; an archive without a list is
    refused naming it, as is the numpy floor of another archive than the dashpot's."""
    from cosim.studies.engine_timing import OTHER_SIGNALS, recorded_signals

    for archive in ("dashpot", *OTHER_SIGNALS):
        signals = recorded_signals(archive)
        assert len(signals) == 4 and signals[:3] == SIGNALS[:3], archive
    with pytest.raises(ValueError, match="'shaper_zv'"):
        recorded_signals("shaper_zv")
    with pytest.raises(ValueError, match="observer_lqg"):
        measure("numpy", "build/observer_lqg.ssp", 0.01)


def test_the_sensor_archive_records_the_same_signals_in_every_engine(build_dir, archives):
    """observer_lqg.ssp, 0.2 s: our master in SSP mode and libcosim find and record
    the four signals at every step, finite."""
    from cosim.studies.engine_timing import recorded_signals

    got = {e: measure(e, archives["observer_lqg"], 0.2, with_data=True)["data"]
           for e in ("master_ssp", "libcosim")}
    assert got["master_ssp"].shape == got["libcosim"].shape == (200, 4)
    assert len(recorded_signals("observer_lqg")) == 4
    assert all(np.all(np.isfinite(data)) for data in got.values())


def test_the_modes_benchmark_runs_the_continuous_plant_with_its_modes(build_dir):
    """cosim.studies.bench_modes: a run per plant, its stepping CPU positive and the C
    loop's; the n_modes it sets is the one that ran (read back from the FMU)."""
    from cosim.master import cosimulate
    from cosim.studies.bench_modes import measure
    from cosim.variants import load_variant

    got = measure(build_dir, "open_loop", 2, 0.05)
    assert got["cpu"] > 0 and got["loop"] == "c"
    v = load_variant("open_loop").with_plant("ContinuousPlant")
    result = cosimulate(v.system(build_dir, {"plant.n_modes": 2}), 1e-3, 0.01)
    assert result.parameters["plant.n_modes"] == 2
