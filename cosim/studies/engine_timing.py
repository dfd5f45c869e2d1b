"""One run of one engine on an archive, timed like for like (issue 24).

Every engine runs the same work: ``build/dashpot.ssp`` (or another archive of
:data:`OTHER_SIGNALS`) at its default parameter set, ``STOP`` s at 1 ms, recording
the same signals (:func:`recorded_signals`) at every step, and reports two figures,
per communication step:

- **stepping**: the step loop alone, the signals read and stored (loading,
  instantiation, initialization and the first exchange excluded);
- **whole**: the whole run from the archive, loading and freeing included
  (not the Python interpreter's start or the imports).

Engines (:data:`ENGINES`):

``master``
    our master as ``cosim run`` drives a variant: Gauss-Seidel with input ramps
    (fmi2SetRealInputDerivatives), on the archive's system;
``master_ssp``
    our master on the archive as the other engines run it: Gauss-Seidel, zero-order
    hold (``python -m cosim engines``);
``fmpy``
    a bare fmpy loop (FMU2Slave getReal / setReal / doStep on the connections,
    one getReal of the recorded signals per FMU and step), Gauss-Seidel, zero-order
    hold;
``ecos``, ``libcosim``
    the C++ engines through ecospy and libcosimpy (Jacobi: their algorithm), the
    signals read through their Python API after every step;
``ecos_csv``
    ecos recording with its own CSV writer (C++) during one ``step(n)`` call: no
    Python between its steps, as in our master's C loop;
``numpy``
    the floor: the same closed loop (plant, dashpot with its lag) as one linear
    discrete model (:func:`cosim.analysis.linear_variant`), the next state and the
    recorded plant signals by one mat-vec a step, the operator's command looked up
    beforehand.

:func:`measure` returns CPU (``time.process_time``, every thread of the process:
ecos's and libcosim's worker threads count) and wall time (``time.perf_counter``).
The caller pins the process to one core (``bench_sweep`` runs each measurement in
a child process with ``os.sched_setaffinity``), so wall time is that of one core.
"""

from __future__ import annotations

from functools import partial
from pathlib import Path

import numpy as np

from ..engines import _clock, _since  # (CPU of every thread, wall) now / since

STEP = 1e-3
#: What every engine records at every step.
SIGNALS = (
    "plant.deflection",
    "plant.tractor_velocity",
    "plant.tip_velocity",
    "controller.tractor_control_force",
)
ENGINES = ("master", "master_ssp", "fmpy", "ecos", "ecos_csv", "libcosim", "numpy")

#: What every engine records on another archive than the dashpot's: the same three
#: plant signals and the archive's correction (four signals, as on the dashpot's).
OTHER_SIGNALS = {
    "dashpot_scheduled": SIGNALS,
    "observer_lqg": (*SIGNALS[:3], "drive.corrective_acceleration"),
    "observer_dashpot": (*SIGNALS[:3], "drive.corrective_acceleration"),
}


def recorded_signals(archive: str) -> tuple[str, ...]:
    """The signals every engine records on ``archive`` (an archive's stem)."""
    if archive == "dashpot":
        return SIGNALS
    if archive not in OTHER_SIGNALS:
        raise ValueError(f"archive {archive!r}: timed on dashpot, {', '.join(OTHER_SIGNALS)} only")
    return OTHER_SIGNALS[archive]


def _master(ssp: Path, stop: float, ramps: bool) -> dict:
    from ..master import cosimulate
    from ..ssp import load_system

    whole = _clock()
    system = load_system(ssp)
    timings: dict = {}
    try:
        result = cosimulate(
            system.system,
            STEP,
            stop,
            record=list(recorded_signals(ssp.stem)),
            input_extrapolation=ramps,
            timings=timings,
        )
    finally:
        system.close()
    data = np.column_stack([result[s] for s in recorded_signals(ssp.stem)])
    return {
        "stepping": (timings["steps_cpu"], timings["steps_wall"]),
        "whole": _since(whole),
        "data": data,
        "loop": timings["loop"],
    }


def _fmpy(ssp: Path, stop: float) -> dict:
    from ..fmu import FmuComponent
    from ..ssp import load_system

    whole = _clock()
    loaded = load_system(ssp)
    system = loaded.system
    comps = {}
    try:
        for s in system.components:
            comps[s.name] = FmuComponent.load(s.fmu, s.name)
        for s in system.components:
            comps[s.name].initialize(0.0, stop, s.parameters)
        wiring: dict[str, dict[str, tuple[list, list]]] = {name: {} for name in comps}
        for c in system.connections:
            (src, out), (dst, inp) = c.split()
            refs = wiring[dst].setdefault(src, ([], []))
            refs[0].append(comps[src].variable(out).valueReference)
            refs[1].append(comps[dst].variable(inp).valueReference)
        recorded: dict[str, list[int]] = {}
        signals = recorded_signals(ssp.stem)
        for signal in signals:
            name, var = signal.split(".", 1)
            recorded.setdefault(name, []).append(comps[name].variable(var).valueReference)
        plan = [
            (
                comps[name].slave,
                [(comps[src].slave, o, i) for src, (o, i) in wiring[name].items()],
                recorded.get(name, []),
            )
            for name in comps
        ]
        n = round(stop / STEP)
        data = np.empty((n + 1, len(signals)))
        stepping = _clock()
        for k in range(n):
            t = k * STEP
            row, j = data[k + 1], 0
            for slave, inputs, outputs in plan:
                for source, outs, ins in inputs:
                    slave.setReal(ins, source.getReal(outs))
                slave.doStep(t, STEP)
                if outputs:
                    values = slave.getReal(outputs)
                    row[j : j + len(values)] = values
                    j += len(values)
        steps = _since(stepping)
    finally:
        for component in comps.values():
            component.close()
        loaded.close()
    return {"stepping": steps, "whole": _since(whole), "data": data}


def _engine(run, ssp: Path, stop: float) -> dict:
    """``run`` (:func:`cosim.engines.run_ecos` or ``run_libcosim``) at the default set."""
    from ..ssp import DEFAULT_SET

    timings: dict = {}
    data = run(ssp, DEFAULT_SET, STEP, stop, list(recorded_signals(ssp.stem)), timings=timings)
    return {**timings, "data": data}


def _numpy(ssp: Path, stop: float) -> dict:
    import scipy.linalg

    from ..analysis import linear_variant

    if ssp.stem != "dashpot":
        raise ValueError(f"the numpy floor is the dashpot's closed loop, not {ssp.stem}'s")

    whole = _clock()
    lv = linear_variant("dashpot")
    model = lv.model
    inp = model.input_index(lv.drive_input)
    a, b = model.A, model.B[:, inp]
    n_x = a.shape[0]
    m = np.zeros((n_x + 1, n_x + 1))
    m[:n_x, :n_x], m[:n_x, n_x] = a * STEP, b * STEP
    e = scipy.linalg.expm(m)
    phi, gamma = e[:n_x, :n_x], e[:n_x, n_x]
    outputs = [s.split(".", 1)[1] for s in SIGNALS if s.startswith("plant.")]
    c = model.C[[model.output_index(o) for o in outputs]]
    scale = lv.command_scale
    n = round(stop / STEP)
    command = [scale * lv.manoeuvre.acceleration_at(k * STEP) for k in range(n)]
    # one mat-vec a step gives the next state and the recorded signals at once:
    # [x'; y'] = [[Phi, Gamma], [C Phi, C Gamma]] [x; u]
    step = np.block([[phi, gamma[:, None]], [c @ phi, (c @ gamma)[:, None]]])
    z = np.zeros(n_x + 1)
    z[: len(lv.initial_state)] = lv.initial_state
    data = np.empty((n + 1, len(outputs)))
    stepping = _clock()
    for k in range(n):
        z[n_x] = command[k]
        out = step @ z
        z[:n_x] = out[:n_x]
        data[k + 1] = out[n_x:]
    steps = _since(stepping)
    return {"stepping": steps, "whole": _since(whole), "data": data}


def measure(engine: str, ssp: str | Path, stop: float, with_data: bool = False) -> dict:
    """{"stepping": (cpu, wall), "whole": (cpu, wall)} per step of ``engine`` (module doc).

    ``with_data``: also "data", the recorded signals (rows 1..n, the steps' ends; the
    numpy floor records the plant's signals only).
    """
    from ..engines import run_ecos, run_libcosim

    run = {
        "master": lambda s, t: _master(s, t, True),
        "master_ssp": lambda s, t: _master(s, t, False),
        "fmpy": _fmpy,
        "ecos": lambda s, t: _engine(run_ecos, s, t),
        "ecos_csv": lambda s, t: _engine(partial(run_ecos, recorder="csv"), s, t),
        "libcosim": lambda s, t: _engine(run_libcosim, s, t),
        "numpy": _numpy,
    }[engine]
    n = round(stop / STEP)
    out = run(Path(ssp), stop)
    data = out.pop("data")
    loop = out.pop("loop", None)  # our master's: which step loop ran (cosim.step_loop)
    figures: dict = {key: (cpu / n, wall / n) for key, (cpu, wall) in out.items()}
    if loop is not None:
        figures["loop"] = loop
    if with_data:
        figures["data"] = data[1:]
    return figures
