"""The proof-mass actuator's native step and the continuous plant's energy in C, against Python.

The ProofMassActuator steps in C (fmu_src/proof_mass/native_proof_mass.c) after its
first step at a step size, every branch of ``mastsway.proof_mass.StrokeIntegrator``
included: the unsaturated law over the step, the 16 substeps when the generator force
saturates, the end stops (bisection, impact, rebound, contact), a destabilising gain
whose map overflows. Its maps are ``mastsway.proof_mass.foh_maps``, written out in
Python and C alike; these tests hold the C to the Python path
(``MASTSWAY_FMU_NO_VALUE_BUFFER=1``) bit for bit, with every branch shown to have been
taken, the shipped ``pma_*`` variants end to end included, and the maps to scipy's
matrix exponential. The ContinuousPlant's mechanical energy and momentum are computed
by its native step (fmu_src/continuous_plant/native_continuous_plant.c, after the
plants' shared linear step) as in-order sums, those of
``mastsway.continuous.energy_and_momentum``: to the Python path's bit, with no call
into Python for them, and to numpy's quadratic form within its rounding.
"""

from __future__ import annotations

import math
import os
import sys
import threading
from collections import Counter

import numpy as np
import pytest

from cosim.fmu import FmuComponent
from mastsway.parameters import ParameterError

from test_native_step import _counted
from test_value_buffer import _slave_object
from tiers import sizes

PMA = "ProofMassActuator"
PMA_INPUTS = ["tip_acceleration", "deflection", "deflection_rate"]
PMA_OUTPUTS = ["tip_force", "stroke", "stroke_rate", "generator_force"]

#: Configurations that take each branch of the stroke step, with the inputs' scale
#: (tip acceleration m/s2, deflection m, deflection rate m/s) and the step size.
BRANCHES = {
    "passive": ({"control_mode": 0}, (0.5, 0.01, 0.02), 1e-3),
    "velocity feedback": ({"control_mode": 1, "velocity_gain": 300.0}, (0.5, 0.01, 0.02), 1e-3),
    "active": ({"control_mode": 2}, (0.5, 0.01, 0.02), 1e-3),
    "force limit": ({"control_mode": 2, "force_limit": 20.0}, (0.5, 0.02, 0.05), 1e-3),
    "dead stops": ({"control_mode": 0, "stroke_limit": 0.004, "restitution": 0.0},
                   (30.0, 0.01, 0.02), 1e-3),
    "bouncing stops": ({"control_mode": 2, "stroke_limit": 0.004, "restitution": 0.7},
                       (30.0, 0.01, 0.02), 1e-3),
    "stops and limit": ({"control_mode": 2, "stroke_limit": 0.004, "restitution": 0.3,
                         "force_limit": 20.0}, (30.0, 0.02, 0.05), 1e-3),
    # test_proof_mass's destabilising gain: over 0.1 s the unsaturated law's map
    # overflows, and every step takes the substeps with the force held
    "overflowing map": ({"control_mode": 2, "proof_mass": 1.0, "tuning_rule": 0,
                         "spring_stiffness": 0.0, "damper_coefficient": 0.0,
                         "gain_deflection": 0.0, "gain_deflection_rate": 0.0,
                         "gain_stroke": 0.0, "gain_stroke_rate": 7098.0, "force_limit": 1.0,
                         "stroke_limit": 1.0, "initial_stroke_rate": 0.05}, (0.0, 0.0, 0.0),
                        0.1),
}


def _pma_run(fmu_paths, monkeypatch, native, parameters, scale, h, steps=300, seed=5,
             restore=(100, 200), read_after_set=False):
    """Real outputs (and the impact count) after each step of random inputs, ramped on
    two steps of three, natively or on the Python path; the state saved at step
    ``restore[0]`` is set again at ``restore[1]`` (the run goes on from there)."""
    if not native:
        monkeypatch.setenv("MASTSWAY_FMU_NO_VALUE_BUFFER", "1")
    c = FmuComponent.load(fmu_paths[PMA], f"pma {'native' if native else 'python'}")
    try:
        c.initialize(0.0, 1e3, parameters)  # the switch is read when it ends
        monkeypatch.delenv("MASTSWAY_FMU_NO_VALUE_BUFFER", raising=False)
        calls = _counted(c, ("do_step", "_publish", "_stroke_kernel", "get_integer"))
        inputs = c.value_references(PMA_INPUTS)
        outputs = c.value_references(PMA_OUTPUTS)
        impacts_vr = c.variable("end_stop_impacts").valueReference
        rng = np.random.default_rng(seed)
        trace, saved, t, k = [], None, 0.0, 0
        phase = rng.uniform(0.0, 2.0 * math.pi, 3)
        while k < steps:
            # a 10 Hz sway with noise: the stroke swings, where white noise would not move it
            values = ((np.sin(20.0 * math.pi * t + phase) + rng.normal(0.0, 0.2, 3))
                      * scale).tolist()
            if not read_after_set:
                c.set_reals(inputs, values)
                if k % 3:
                    c.set_input_derivatives(inputs, (rng.normal(0.0, 20.0, 3) * scale).tolist())
            if k == restore[0]:
                saved = (t, c.slave.getFMUstate())
            if k == restore[1] and saved is not None:
                t = saved[0]
                c.slave.setFMUstate(saved[1])
                c.slave.freeFMUstate(saved[1])
                saved = None
            c.do_step(t, h)
            t += h
            k += 1
            if read_after_set:  # a host that sets the inputs after the step (ecos)
                c.set_reals(inputs, values)
            # the Integer output after every step too, as a host recording it reads it
            trace.append(c.get_reals(inputs + outputs)
                         + list(c.slave.getInteger([impacts_vr])))
        impacts = c.get("end_stop_impacts")
        return np.array(trace), impacts, calls
    finally:
        c.close()


@pytest.mark.parametrize("branch", list(BRANCHES))
def test_every_branch_of_the_stroke_step_runs_in_c_to_the_python_paths_bit(
        fmu_paths, monkeypatch, branch):
    parameters, scale, h = BRANCHES[branch]
    native, impacts, calls = _pma_run(fmu_paths, monkeypatch, True, parameters, scale, h)
    python, python_impacts, python_calls = _pma_run(fmu_paths, monkeypatch, False,
                                                    parameters, scale, h)
    assert np.array_equal(native, python)  # the impact count after each step included
    assert impacts == python_impacts == native[-1, -1]
    # one step in Python at the start and one after the restore, each asking for the
    # kernel (and publishing, as the restore does); every other step the C's, and the
    # Integer output read from the value buffer, never through Python
    assert calls == {"do_step": 2, "_publish": 3, "_stroke_kernel": 2, "get_integer": 0}, calls
    assert python_calls["do_step"] == 300
    # the branch really was taken
    stroke, stroke_rate, force = native[:, 4], native[:, 5], native[:, 6]
    limit = parameters.get("force_limit", 1000.0)
    stops = parameters.get("stroke_limit", 0.25)
    assert np.all(np.isfinite(native)) and np.all(np.abs(stroke) <= stops)
    assert np.all(np.abs(force) <= limit)
    if "stops" in branch:
        assert impacts >= 5, impacts
        assert np.max(np.abs(stroke)) > 0.5 * stops
        if parameters["restitution"] == 0.0:  # dead stops: the proof mass rides the tip
            assert np.any((np.abs(stroke) == stops) & (stroke_rate == 0.0))
    elif branch != "overflowing map":
        assert impacts == 0
    if "limit" in branch or branch == "overflowing map":
        assert np.max(np.abs(force)) == limit  # saturated: the substeps
    elif "stops" not in branch:
        assert np.max(np.abs(force)) < limit  # the unsaturated law over every step
    if branch == "overflowing map":
        from mastsway.proof_mass import foh_maps

        a = (0.0, 1.0, 0.0, 7098.0)  # s'' = 7098 s' with the law closed
        with pytest.raises(ParameterError, match="overflows"):
            foh_maps(a, ((0.0, 0.0, 0.0), (-1.0, 0.0, 0.0)), h)
    if branch == "passive":
        assert np.all(force == 0.0)


def test_a_proof_mass_read_after_its_inputs_are_set_calls_no_python(fmu_paths, monkeypatch):
    # ecos's order: the outputs that follow the inputs directly (tip_force on the tip's
    # acceleration and, with the law, on the deflection) are computed in C when read
    parameters, scale, h = BRANCHES["stops and limit"]
    runs, impacts, calls = [], [], []
    for native in (True, False):
        trace, count, counted = _pma_run(fmu_paths, monkeypatch, native, parameters, scale, h,
                                         steps=200, restore=(-1, -1), read_after_set=True)
        runs.append(trace)
        impacts.append(count)
        calls.append(counted)
    assert np.array_equal(runs[0], runs[1]) and impacts[0] == impacts[1] > 0
    assert calls[0] == {"do_step": 1, "_publish": 1, "_stroke_kernel": 1, "get_integer": 0}
    assert calls[1]["do_step"] == 200
    assert len({tuple(r) for r in runs[0][:, 3:4].tolist()}) > 150  # tip_force followed


def test_a_jittered_step_size_keeps_the_proof_mass_native_and_exact(fmu_paths, monkeypatch):
    # libcosim's integer-nanosecond points give 1 ms give or take a few ulps: each step
    # resolves to 1 ms (mastsway_fmi.resolved_step), as the Python step takes it
    times = [k * 1e-3 for k in range(1001)]
    steps = [b - a for a, b in zip(times, times[1:])]
    assert len(set(steps)) > 5
    parameters, scale, _ = BRANCHES["stops and limit"]
    runs, calls = {}, {}
    for label, native in (("native", True), ("python", False), ("exact", True)):
        if not native:
            monkeypatch.setenv("MASTSWAY_FMU_NO_VALUE_BUFFER", "1")
        c = FmuComponent.load(fmu_paths[PMA], f"jitter pma {label}")
        try:
            c.initialize(0.0, 10.0, parameters)
            monkeypatch.delenv("MASTSWAY_FMU_NO_VALUE_BUFFER", raising=False)
            calls[label] = _counted(c, ("do_step",))
            inputs = c.value_references(PMA_INPUTS)
            outputs = c.value_references(PMA_OUTPUTS)
            rng = np.random.default_rng(2)
            trace = []
            for k in range(1000):
                c.set_reals(inputs, (rng.normal(0.0, 1.0, 3) * scale).tolist())
                c.do_step(times[k], steps[k] if label != "exact" else 1e-3)
                trace.append(c.get_reals(outputs))
            runs[label] = np.array(trace)
        finally:
            c.close()
    assert calls["native"]["do_step"] == 1 and calls["python"]["do_step"] == 1000
    assert np.array_equal(runs["native"], runs["python"])
    assert np.array_equal(runs["native"], runs["exact"])


def test_the_stroke_maps_are_the_matrix_exponentials(fmu_paths):
    # mastsway.proof_mass.foh_maps against foh_discretize (scipy's expm of the
    # augmented matrix): the actuator's own systems and random ones
    from mastsway.configure import proof_mass_from_parameters
    from mastsway.lumped import foh_discretize
    from mastsway.proof_mass import StrokeIntegrator, foh_maps

    systems = []
    for parameters, _, _ in BRANCHES.values():
        integrator = StrokeIntegrator(proof_mass_from_parameters(parameters)[0])
        systems += [integrator._linear, integrator._held]
    rng = np.random.default_rng(3)
    systems += [(rng.normal(size=(2, 2)) * 10.0 ** rng.uniform(-3, 2), rng.normal(size=(2, 3)))
                for _ in range(200)]
    checked = 0
    for a, b in systems:
        for tau in (1e-4, 1e-3 / 16, 1e-3, 0.037, 0.1):
            try:
                expected = np.hstack(foh_discretize(a, b, tau))
            except ParameterError:
                with pytest.raises(ParameterError, match="overflows"):
                    foh_maps(a.ravel().tolist(), b.tolist(), tau)
                continue
            phi, gamma0, gamma1 = foh_maps(a.ravel().tolist(), b.tolist(), tau)
            got = np.hstack([np.reshape(phi, (2, 2)), gamma0, gamma1])
            # relative to the largest entry: both are backward stable (scaling and
            # squaring); scipy's own error reaches 1e-13 at 1-norms of some 100
            np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12 * np.max(np.abs(expected)))
            checked += 1
    assert checked > 900


def _python_calls_while_running(variant, build_dir, overrides, stop):
    """run_variant, counting the calls into the actuator's Python (those from outside
    it: the runtime's, the master's) after its first step."""
    from cosim.variants import run_variant

    after, stepped = Counter(), [False]

    def its(frame):
        me = frame.f_locals.get("self") if frame is not None else None
        return me is not None and type(me).__name__ == PMA

    def profile(frame, event, arg):
        if its(frame) and not its(frame.f_back):
            if event == "call" and stepped[0]:
                after[frame.f_code.co_name] += 1
            elif event == "return" and frame.f_code.co_name == "_step_and_publish":
                stepped[0] = True

    sys.setprofile(profile)
    threading.setprofile(profile)
    try:
        run = run_variant(variant, 1e-3, stop, build_dir, overrides)
    finally:
        sys.setprofile(None)
        threading.setprofile(None)
    return run, after


PMA_VARIANTS = [("pma_passive", None), ("pma_active", None), ("pma_passive_scheduled", None),
                ("pma_active_scheduled", None),
                # a scheduled point of its own, and limits that act (test_proof_mass's)
                ("pma_active_scheduled", {"actuator.fork_height": 6.0, "actuator.payload_mass": 0.0,
                                          "plant.fork_height": 6.0, "plant.payload_mass": 0.0,
                                          "plant.mast_parameter_source": 2}),
                ("pma_active", {"actuator.stroke_limit": 0.03, "actuator.force_limit": 80.0,
                                "actuator.restitution": 0.3})]


@pytest.mark.parametrize("stop", sizes(8.0, 30.0, " s"))
@pytest.mark.parametrize(("variant", "overrides"), PMA_VARIANTS,
                         ids=[v + (" point" if o and "plant.fork_height" in o else
                                   " limits" if o else "") for v, o in PMA_VARIANTS])
def test_the_pma_variants_run_natively_to_the_python_paths_bit(build_dir, monkeypatch, variant,
                                                               overrides, stop):
    from cosim.variants import run_variant

    native, calls = _python_calls_while_running(variant, build_dir, overrides, stop)
    monkeypatch.setenv("MASTSWAY_FMU_NO_VALUE_BUFFER", "1")
    python = run_variant(variant, 1e-3, stop, build_dir, overrides)
    monkeypatch.delenv("MASTSWAY_FMU_NO_VALUE_BUFFER")
    assert set(native.result.columns) == set(python.result.columns)
    for name, values in native.result.columns.items():
        assert np.array_equal(values, python.result.columns[name]), name
    # after its first step (in Python, which then asks for the kernel) the actuator's
    # steps, sets and reads are C's: no call into its Python until the run's end
    assert calls == {"_stroke_kernel": 1, "terminate": 1}, calls
    stroke = native.result.columns["actuator.stroke"]
    force = native.result.columns["actuator.generator_force"]
    if overrides and "actuator.stroke_limit" in overrides:  # the limits acted
        assert np.max(np.abs(stroke)) == 0.03 and np.max(np.abs(force)) == 80.0
    assert os.environ.get("MASTSWAY_FMU_NO_VALUE_BUFFER") is None
    assert math.isfinite(float(np.max(np.abs(stroke))))


# -- the continuous plant: its energy and momentum in C (native_continuous_plant.c) ----
CP = "ContinuousPlant"
CP_INPUTS = ["drive_force", "drive_acceleration", "tractor_control_force", "tip_force"]
#: (n_modes, drive_mode): every size the FMU takes at its ends and between, both drives
CP_CASES = [(1, 1), (4, 1), (8, 1), (1, 0), (8, 0)]


def _cp_run(fmu_paths, monkeypatch, native, n_modes, drive_mode, steps=300,
            read_after_set=False):
    """Every Real output after each step of random inputs, ramped on two steps of
    three, natively or on the Python path; the state saved at step 100 is set again at
    step 200 (the run goes on from there). ``read_after_set``: the inputs are set after
    each step, then the outputs read (ecos's order), and no state is restored."""
    if not native:
        monkeypatch.setenv("MASTSWAY_FMU_NO_VALUE_BUFFER", "1")
    c = FmuComponent.load(fmu_paths[CP], f"cp {'native' if native else 'python'}")
    try:
        c.initialize(0.0, 1e3, {"n_modes": n_modes, "drive_mode": drive_mode})
        monkeypatch.delenv("MASTSWAY_FMU_NO_VALUE_BUFFER", raising=False)
        calls = _counted(c, ("do_step", "_publish", "_publish_lazy", "_continuous_kernel"))
        inputs = c.value_references(CP_INPUTS)
        outputs = [v.valueReference for v in c.model_description.modelVariables
                   if v.causality == "output" and v.type == "Real"]
        rng = np.random.default_rng(7 + n_modes)
        scale = np.array([3000.0, 0.5, 300.0, 200.0])
        trace, saved, t = [], None, 0.0
        for k in range(steps):
            if read_after_set:
                c.do_step(t, 1e-3)
                t += 1e-3
            c.set_reals(inputs, (rng.normal(0.0, 1.0, 4) * scale).tolist())
            if k % 3:
                c.set_input_derivatives(inputs, (rng.normal(0.0, 10.0, 4) * scale).tolist())
            if not read_after_set:
                if k == 100:
                    saved = (t, c.slave.getFMUstate())
                if k == 200:
                    t = saved[0]
                    c.slave.setFMUstate(saved[1])
                    c.slave.freeFMUstate(saved[1])
                c.do_step(t, 1e-3)
                t += 1e-3
            trace.append(c.get_reals(outputs))
        slave = _slave_object(c.name)
        return np.array(trace), calls, (slave._state.tolist(), slave._mass_rows,
                                        slave._stiffness_rows)
    finally:
        c.close()


@pytest.mark.parametrize(("n_modes", "drive_mode"), CP_CASES,
                         ids=[f"{n} modes, drive {d}" for n, d in CP_CASES])
def test_the_continuous_plants_energy_and_momentum_are_computed_in_c_to_the_python_paths_bit(
        fmu_paths, monkeypatch, n_modes, drive_mode):
    native, calls, (state, m_rows, k_rows) = _cp_run(fmu_paths, monkeypatch, True, n_modes,
                                                     drive_mode)
    python, python_calls, (python_state, _, _) = _cp_run(fmu_paths, monkeypatch, False,
                                                         n_modes, drive_mode)
    assert np.array_equal(native, python)
    assert state == python_state
    # one Python step at the start and one after the restore (each asking for the
    # kernel); nothing published by Python for the energy or the momentum
    assert calls == {"do_step": 2, "_publish": 3, "_publish_lazy": 0,
                     "_continuous_kernel": 2}, calls
    assert python_calls["do_step"] == 300
    # the last read is the in-order form of the last state, which is numpy's form
    # within its rounding: E = 1/2 v'Mv + 1/2 r'Kr, p = M[0] v
    m, k = np.array(m_rows), np.array(k_rows)
    n = m.shape[0]
    x = np.array(state)
    r, v = np.r_[x[0], x[2:1 + n]], np.r_[x[1], x[1 + n:]]
    energy, momentum = native[-1, -2], native[-1, -1]
    assert energy == pytest.approx(0.5 * v @ m @ v + 0.5 * r @ k @ r, rel=1e-12)
    assert abs(momentum - m[0] @ v) <= 1e-12 * (np.abs(m[0]) @ np.abs(v))
    # the energy moved at every step (the restore's step repeats step 100's)
    assert energy > 0.0 and len(set(native[:, -2].tolist())) >= 299


@pytest.mark.parametrize("n_modes", [1, 8])
def test_continuous_outputs_read_after_their_inputs_are_set_call_no_python(
        fmu_paths, monkeypatch, n_modes):
    # ecos's order: the outputs that follow the inputs directly (the accelerations, the
    # applied drive force) are y + D (u - u_step), computed in C when read
    native, calls, _ = _cp_run(fmu_paths, monkeypatch, True, n_modes, 1, steps=200,
                               read_after_set=True)
    python, python_calls, _ = _cp_run(fmu_paths, monkeypatch, False, n_modes, 1, steps=200,
                                      read_after_set=True)
    assert np.array_equal(native, python)
    assert calls == {"do_step": 1, "_publish": 1, "_publish_lazy": 0,
                     "_continuous_kernel": 1}, calls
    assert python_calls["do_step"] == 200
    # the outputs did follow the inputs: reads after a set differ from the step's rows
    assert len({tuple(r) for r in native[:, 2:3].tolist()}) == 200


def test_a_continuous_kernel_answer_the_checks_refuse_keeps_the_steps_in_python(fmu_paths):
    # the energy's part of the answer (after the linear step's): each bad one declined
    c = FmuComponent.load(fmu_paths[CP], "checked continuous plant")
    try:
        c.initialize(0.0, 10.0, {"n_modes": 4})
        slave = _slave_object(c.name)
        good_kernel = slave._continuous_kernel
        calls = _counted(c, ("do_step",))
        inputs = c.value_references(["drive_acceleration"])
        input_slot = slave._INPUT_SLOTS["drive_acceleration"]
        bad = {
            "short": lambda good: good[:-1],
            "null address": lambda good: good[:-4] + [0] + good[-3:],
            "another n": lambda good: good[:-3] + [good[-3] + 1] + good[-2:],
            "no n": lambda good: good[:-3] + [0] + good[-2:],
            "an input's slot for the energy": lambda good: good[:-2] + [input_slot, good[-1]],
            "no slot": lambda good: good[:-1] + [-1],
            "the linear step's answer alone": lambda good: good[:-4],
        }
        t, h = 0.0, 1e-3
        for label, make in [*bad.items(), ("good", lambda good: good)]:
            slave._continuous_kernel = lambda step_size, _make=make: _make(good_kernel(step_size))
            h = 0.5e-3 if h == 1e-3 else 1e-3  # a new step size: asked again
            before = calls["do_step"]
            for _ in range(3):
                c.set_reals(inputs, [0.3])
                c.do_step(t, h)
                t += h
            assert calls["do_step"] - before == (1 if label == "good" else 3), label
    finally:
        c.close()


def test_the_integer_output_is_read_from_the_buffer_only_as_an_integer(fmu_paths):
    # The value buffer holds the impact count as a double beside the Real outputs: a
    # getReal of it, or a getInteger of a Real output, still takes the Python path and
    # is refused there with the slave's message (FMI 2.0: a variable is read by its type).
    from fmpy.fmi1 import FMICallException

    c = FmuComponent.load(fmu_paths[PMA], "pma types")
    try:
        c.initialize(0.0, 1.0, {})
        c.do_step(0.0, 1e-3)
        impacts = c.variable("end_stop_impacts").valueReference
        (force,) = c.value_references(["tip_force"])
        assert c.slave.getInteger([impacts]) == [0]
        with pytest.raises(FMICallException):
            c.slave.getReal([impacts])
        with pytest.raises(FMICallException):
            c.slave.getInteger([force])
    finally:
        c.close()
