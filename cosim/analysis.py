"""Linear analysis of the variants with python-control.

For each variant the closed loop is assembled in continuous time from the
same physics functions the FMUs use (limits inactive), with the parameters
the variant gives its FMUs (:mod:`mastsway.configure`). That model gives the
poles and the sway damping, and it is the monolithic reference the
co-simulations are checked against.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import control
import numpy as np

from mastsway import dashpot as dashpot_physics
from mastsway import proof_mass as pma_physics
from mastsway.configure import (
    dashpot_from_parameters,
    operator_from_parameters,
    plant_from_parameters,
    proof_mass_from_parameters,
)
from mastsway.dashpot import Dashpot
from mastsway.lumped import DriveMode, LumpedMast, StateSpace, state_space

from .variants import Variant, load_variant


@dataclass
class LinearVariant:
    """A variant's closed loop as a linear model, with what drives it."""

    name: str
    model: StateSpace
    mast: LumpedMast
    drive_mode: DriveMode
    initial_state: np.ndarray
    manoeuvre: Any  # mastsway.manoeuvre.Manoeuvre
    vehicle_mass: float
    #: The input shaper between operator and plant (continuous-time impulses), if any.
    shaper: Any = None
    #: The variant's components this model leaves out (the sensors, observer and drive
    #: of a sensor-based variant), by model identifier.
    left_out: tuple[str, ...] = ()
    #: What the model holds, in words ("the plant", "the plant and its Dashpot").
    holds: str = "the plant"

    @property
    def note(self) -> str | None:
        """What this model is and is not, for a variant it does not hold whole (else None).

        The sensors (Accelerometer, WheelEncoder), the SwayObserver and the
        TractionDrive are not in it: ``observer_lqg``'s model is the plant with its
        feedforward shaper (the sway damping is open loop's: its LQG feedback acts only
        in the co-simulation), ``observer_dashpot``'s the Dashpot on the exact
        velocities through an ideal drive (``dashpot_scheduled``'s loop without the lag,
        not the Dashpot on the observer's estimates through the drive).
        """
        if not self.left_out:
            return None
        shaper = " and its feedforward shaper" if self.shaper is not None else ""
        return (
            f"the linear model leaves out its {', '.join(self.left_out)}: it is {self.holds}"
            f"{shaper}; the loop through the sensors, the observer and the drive is "
            "co-simulated only"
        )

    def command_steps(self) -> list[tuple[float, float]]:
        """The plant's command as steps (t_i, delta a_i): the manoeuvre's, shaped.

        A shaper turns each step of the manoeuvre into one step per impulse,
        A_j delta a at t_i + t_j (the continuous-time impulses of
        :mod:`mastsway.shaper`, independent of the FMU's grid).
        """
        steps = list(self.manoeuvre.steps())
        if self.shaper is None:
            return steps
        return [
            (t + tj, a * da)
            for t, da in steps
            for a, tj in zip(self.shaper.amplitudes, self.shaper.times)
        ]

    @property
    def drive_input(self) -> str:
        """The model's input the operator's command drives: force or acceleration."""
        return "drive_force" if self.drive_mode is DriveMode.FORCE else "drive_acceleration"

    @property
    def command_scale(self) -> float:
        """Drive input per m/s2 of the operator's command: the vehicle mass for a force."""
        return self.vehicle_mass if self.drive_mode is DriveMode.FORCE else 1.0

    def control_system(self, output: str = "deflection") -> control.StateSpace:
        """SISO python-control system from the active drive input to ``output``."""
        i, j = self.model.output_index(output), self.model.input_index(self.drive_input)
        return control.ss(
            self.model.A, self.model.B[:, [j]], self.model.C[[i]], self.model.D[[i]][:, [j]]
        )

    def poles(self) -> np.ndarray:
        return np.linalg.eigvals(self.model.A)

    def sway_damping(self) -> float:
        """Smallest damping ratio among the oscillatory poles (the sway mode)."""
        return sway_damping_of(self.poles())

    def response(self, times: np.ndarray, output: str = "deflection") -> np.ndarray:
        """Exact response to the operator's manoeuvre and the initial state.

        Superposes python-control step responses at the switching times (exact
        for a piecewise-constant input) and the initial-condition response.
        """
        times = np.asarray(times, dtype=float)
        scale = self.command_scale
        system = self.control_system(output)
        y = np.zeros_like(times)
        for t_i, da in self.command_steps():
            if da == 0.0:
                continue
            mask = times >= t_i - 1e-9
            shifted = np.maximum(times[mask] - t_i, 0.0)
            if shifted.size and shifted[0] > 1e-9:
                # a step between the given times (a shaper's impulse): python-control
                # would start the response at the first time, so integrate exactly
                response = _unit_step_response(system, shifted)
            else:
                response = np.asarray(control.step_response(system, T=shifted).outputs)
            y[mask] += scale * da * response.reshape(-1)
        x0 = np.zeros(self.model.A.shape[0])
        x0[: len(self.initial_state)] = self.initial_state
        if np.any(x0):
            y += np.asarray(
                control.initial_response(system, T=times - times[0], X0=x0).outputs
            ).reshape(-1)
        return y


def _unit_step_response(system: control.StateSpace, times: np.ndarray) -> np.ndarray:
    """Response to a unit step at t = 0, at ``times`` (> 0, uniformly spaced), exact.

    x(t) from the matrix exponential of [[A, B], [0, 0]] (scipy's ``expm``):
    at the first time directly, then one uniform step at a time.
    """
    import scipy.linalg
    import scipy.signal

    A, B, C, D = (np.asarray(m, dtype=float) for m in (system.A, system.B, system.C, system.D))
    n = A.shape[0]
    M = np.zeros((n + 1, n + 1))
    M[:n, :n], M[:n, n:] = A, B
    first = scipy.linalg.expm(M * times[0])[:n, n]
    if times.size == 1:
        return (C @ first + D[:, 0]).reshape(1, -1)
    h = times[1] - times[0]
    if not np.allclose(np.diff(times), h, rtol=1e-9, atol=1e-12):
        raise ValueError("times must be uniformly spaced")
    E = scipy.linalg.expm(M * h)
    _, y, _ = scipy.signal.dlsim((E[:n, :n], E[:n, n:], C, D, h), np.ones(times.size), x0=first)
    return y.reshape(-1)


def sway_damping_of(poles: np.ndarray) -> float:
    """Smallest damping ratio among the poles with an imaginary part."""
    oscillatory = poles[np.abs(poles.imag) > 1e-9]
    if oscillatory.size == 0:
        return 1.0
    return float(np.min(-oscillatory.real / np.abs(oscillatory)))


def _parameters(variant: Variant, model: str, overrides: dict | None) -> dict:
    return variant.parameters_of(model, overrides)


#: Components the linear model of a variant does not hold (:attr:`LinearVariant.note`):
#: the sensors, the observer and the traction drive of a sensor-based variant (a reach
#: variant's model holds its ram's linear part and its LQR, not its filter).
NOT_IN_THE_LINEAR_MODEL = ("TractionDrive", "Accelerometer", "WheelEncoder", "SwayObserver")


def linear_variant(variant: str | Variant, overrides: dict | None = None) -> LinearVariant:
    """The closed loop of a variant (plant with the controller it holds)."""
    variant = load_variant(variant) if not isinstance(variant, Variant) else variant
    identifiers = {identifier for _, identifier, _ in variant.components}
    mast, drive_mode, initial = plant_from_parameters(
        _parameters(variant, "LumpedPlant", overrides)
    )
    manoeuvre, vehicle_mass = operator_from_parameters(_parameters(variant, "Operator", overrides))
    holds = "the plant (open loop's damping)"
    if "Dashpot" in identifiers:
        dashpot, _ = dashpot_from_parameters(_parameters(variant, "Dashpot", overrides))
        model = dashpot_physics.closed_loop(mast, drive_mode, dashpot)
        holds = "the plant with its Dashpot on the exact velocities through an ideal drive"
        if dashpot.lag_time_constant > 0:
            holds += f" with a {1e3 * dashpot.lag_time_constant:g} ms lag"
    elif "ProofMassActuator" in identifiers:
        pma, stroke0 = proof_mass_from_parameters(
            _parameters(variant, "ProofMassActuator", overrides)
        )
        model = pma_physics.closed_loop(mast, drive_mode, pma)
        initial = np.concatenate([initial, stroke0])
    elif "ReachLqg" in identifiers:
        from mastsway.configure import (
            reach_lqg_from_parameters,
            reach_plant_from_parameters,
            reach_ram_from_parameters,
        )
        from mastsway.reach_lqg import closed_loop

        reach, drive_mode, _, start = reach_plant_from_parameters(
            _parameters(variant, "ReachPlant", overrides)
        )
        ram = reach_ram_from_parameters(_parameters(variant, "ReachRam", overrides))
        design = reach_lqg_from_parameters(_parameters(variant, "ReachLqg", overrides))[0]
        model = closed_loop(reach, ram, design)
        mast = reach.locked()
        initial = np.concatenate([start, [0.0, 0.0]])  # the valve's flow, the oil column
        from mastsway.reach_lqg import TUNED_ABSORBER

        law = "tuned-absorber law" if design.feedback_law == TUNED_ABSORBER else "LQR"
        holds = (
            "the reach plant with its ram's valve and oil column (no limits) under the "
            f"ReachLqg's {law} on the exact states (not its filter)"
        )
    else:
        model = state_space(mast, drive_mode)
    shaper = None
    if "InputShaper" in identifiers:
        from mastsway.configure import input_shaper_from_parameters

        _, shaper, _, _ = input_shaper_from_parameters(
            _parameters(variant, "InputShaper", overrides)
        )
    # in the order of the signal's path (drive, sensors, observer), whatever the variant's
    models = {m for _, m, _ in variant.components}
    left_out = tuple(m for m in NOT_IN_THE_LINEAR_MODEL if m in models)
    return LinearVariant(
        variant.name,
        model,
        mast,
        drive_mode,
        initial,
        manoeuvre,
        vehicle_mass,
        shaper,
        left_out,
        holds,
    )


def dashpot_sway_damping(
    mast: LumpedMast, drive_mode: DriveMode, gain: float, lag: float = 0.0
) -> float:
    """Sway damping ratio of plant + dashpot with gain g and drive lag tau."""
    model = dashpot_physics.closed_loop(mast, drive_mode, Dashpot(gain, 1e9, lag))
    return sway_damping_of(np.linalg.eigvals(model.A))


def best_dashpot_gain(mast: LumpedMast, drive_mode: DriveMode, lag: float) -> tuple[float, float]:
    """(gain N s/m, damping ratio) maximising the sway damping with drive lag ``lag``.

    The design of :func:`mastsway.dashpot.best_gain`, which the scheduled
    dashpot FMU computes itself.
    """
    design = dashpot_physics.best_gain(mast, drive_mode, lag)
    return design.gain, design.damping_ratio


def dashpot_root_locus(
    mast: LumpedMast,
    drive_mode: DriveMode,
    path: str | Path,
    lag: float = 0.0,
    gains: np.ndarray | None = None,
) -> Path:
    """Root locus of the sway poles over the dashpot gain (python-control).

    The loop F_c = g y' is positive feedback of y' in python-control's
    convention (u = -k y), so the locus is drawn for L(s) = -G(s), G from
    F_c to y'.
    """
    import matplotlib

    matplotlib.use("Agg")

    plant = dashpot_physics.closed_loop(mast, drive_mode, Dashpot(0.0, 1e9, lag))
    i_u = plant.states.index("tractor_control_force") if lag > 0 else None
    if lag > 0:
        # With a lag the controller's input is the lag's command: b = e_F / tau.
        B = np.zeros((plant.A.shape[0], 1))
        B[i_u, 0] = 1.0 / lag
    else:
        full = state_space(mast, drive_mode)
        B = full.B[:, [full.input_index("tractor_control_force")]]
    c = np.zeros((1, plant.A.shape[0]))
    c[0, plant.states.index("deflection_rate")] = 1.0
    loop = -control.ss(plant.A, B, c, [[0.0]])
    from .reports.root_locus_figure import plot_root_locus

    # the seed's gain (the dashpot variant's) and, with a lag, the best one for it (what
    # dashpot_scheduled designs at this point)
    marked = {"dashpot (the seed's gain)": 5000.0}
    if lag > 0:
        best = best_dashpot_gain(mast, drive_mode, lag)[0]
        marked[f"dashpot_scheduled (the best for the {lag * 1e3:g} ms lag)"] = best
    title = f"Dashpot root locus, {drive_mode.name.lower()} mode" + (
        f", drive lag {lag * 1e3:g} ms" if lag > 0 else ", ideal drive"
    )
    return plot_root_locus(
        loop,
        lambda g: np.linalg.eigvals(plant.A + g * B @ c),
        path,
        title,
        marked,
        view_gain=3 * max(marked.values()),
    )


# --- plant and controllers as separate LTI blocks, joined by python-control ---------
def _plant_block(variant: Variant, overrides: dict | None) -> control.StateSpace:
    """The variant's plant (lumped or continuous) as a named LTI block."""
    identifiers = {identifier for _, identifier, _ in variant.components}
    if "ContinuousPlant" in identifiers:
        from mastsway import continuous
        from mastsway.configure import continuous_plant_from_parameters

        mast, drive_mode, _ = continuous_plant_from_parameters(
            _parameters(variant, "ContinuousPlant", overrides)
        )
        ss = continuous.state_space(mast, drive_mode)
    else:
        mast, drive_mode, _ = plant_from_parameters(_parameters(variant, "LumpedPlant", overrides))
        ss = state_space(mast, drive_mode)
    return control.ss(
        ss.A, ss.B, ss.C, ss.D, inputs=list(ss.inputs), outputs=list(ss.outputs), name="plant"
    )


def _controller_block(variant: Variant, overrides: dict | None):
    """The controller of a variant as an LTI block (limits inactive), its input names."""
    identifiers = {identifier for _, identifier, _ in variant.components}
    if "Dashpot" in identifiers:
        d, _ = dashpot_from_parameters(_parameters(variant, "Dashpot", overrides))
        inputs = ["tractor_velocity", "tip_velocity"]
        row = np.array([[-d.gain, d.gain]])
        if d.lag_time_constant == 0.0:
            block = control.ss(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((1, 0)), row)
        else:
            tau = d.lag_time_constant
            block = control.ss([[-1.0 / tau]], row / tau, [[1.0]], [[0.0, 0.0]])
        return block, inputs, "tractor_control_force"
    if "ProofMassActuator" in identifiers:
        pma, _ = proof_mass_from_parameters(_parameters(variant, "ProofMassActuator", overrides))
        integrator = pma_physics.StrokeIntegrator(pma)
        A, B = integrator._linear
        fb = pma.feedback_row()
        C = np.array([[pma.stiffness + fb[2], pma.damping + fb[3]]])
        D = np.array([[0.0, fb[0], fb[1]]])
        return (
            control.ss(A, B, C, D),
            ["tip_acceleration", "deflection", "deflection_rate"],
            "tip_force",
        )
    return None, [], None


def interconnected(
    variant: str | Variant, overrides: dict | None = None
) -> control.InterconnectedSystem | None:
    """Plant and controller joined by python-control's ``interconnect``.

    The controller reads ``<signal>_measured = <signal> + d_<signal>``, so the
    system's inputs are the perturbations d of the controller's inputs and its
    output is the deflection. An assembly independent of the hand-built
    closed loops of :mod:`mastsway.dashpot` and :mod:`mastsway.proof_mass`.
    """
    variant = load_variant(variant) if not isinstance(variant, Variant) else variant
    block, inputs, output = _controller_block(variant, overrides)
    if block is None:
        return None
    controller = control.ss(
        block.A,
        block.B,
        block.C,
        block.D,
        inputs=[f"{s}_measured" for s in inputs],
        outputs=[output],
        name="controller",
    )
    sums = [
        control.summing_junction(inputs=[s, f"d_{s}"], output=f"{s}_measured", name=f"sum_{s}")
        for s in inputs
    ]
    return control.interconnect(
        [_plant_block(variant, overrides), controller, *sums],
        inplist=[f"d_{s}" for s in inputs],
        outlist=["deflection"],
        check_unused=False,
    )


def jacobi_delay_bound(
    variant: str | Variant, result, overrides: dict | None = None, margin: float = 1.5
) -> float:
    """Bound on |deflection(Jacobi) - deflection(Gauss-Seidel)|, m.

    With the plant first, Gauss-Seidel and Jacobi differ only in what the
    controller reads: the plant's outputs at t_{k+1} or at t_k, i.e. a
    perturbation d_j of each controller input u_j with
    |d_j| <= max_k |u_j(t_{k+1}) - u_j(t_k)|. Through the linear closed loop
    the deflection then changes by at most
    sum_j ||g_j||_1 max|d_j|, g_j the impulse response from d_j to the
    deflection (:func:`interconnected`). With an input shaper, Jacobi also
    delays the shaped command by one step: a perturbation of the plant's
    command bounded by its largest step-to-step change, through the closed
    loop from the command to the deflection. ``result`` is the Gauss-Seidel
    run (it must record the controller's inputs and the shaper's output);
    ``margin`` covers the neglected O(h^2) terms.
    """
    variant = load_variant(variant) if not isinstance(variant, Variant) else variant
    times = np.linspace(0.0, 120.0, 120001)
    bound = 0.0
    shapers = [name for name, model, _ in variant.components if model == "InputShaper"]
    if shapers and "LumpedPlant" in {m for _, m, _ in variant.components}:
        linear = linear_variant(variant, overrides)
        (l1,) = impulse_l1_norms(linear.control_system(), times)
        scale = linear.command_scale
        command = np.asarray(result[f"{shapers[0]}.shaped_acceleration"])
        bound += l1 * scale * float(np.max(np.abs(np.diff(command))))
    system = interconnected(variant, overrides)
    if system is None:
        return margin * bound
    _, inputs, _ = _controller_block(variant, overrides)
    for name, l1 in zip(inputs, impulse_l1_norms(system, times)):
        signal = np.asarray(result[f"plant.{name}"])
        bound += l1 * float(np.max(np.abs(np.diff(signal))))
    return margin * bound


def impulse_l1_norms(system, times: np.ndarray) -> list[float]:
    """The L1 norm of the impulse response of a single-output linear system, per input.

    ``g_j(t) = C exp(A t) B_j`` (what python-control's ``impulse_response``
    gives a continuous-time system; a feedthrough D is an impulse it leaves
    out, as here) sampled on the uniform grid ``times`` from 0, and
    ``integral |g_j| dt`` by the trapezoid rule on that grid. The samples are
    ``C Phi^k B`` with ``Phi = exp(A h)``, computed in blocks of ``b ~ sqrt(N)``
    steps, ``Phi^(i b + k) = (Phi^b)^i Phi^k``: about 2 sqrt(N) matrix products
    in Python instead of N (the test compares it with python-control).
    """
    from scipy.linalg import expm

    a, b, c = (np.atleast_2d(np.asarray(m, dtype=float)) for m in (system.A, system.B, system.C))
    if c.shape[0] != 1:
        raise ValueError(f"impulse_l1_norms: one output expected, the system has {c.shape[0]}")
    times = np.asarray(times, dtype=float)
    h, n = float(times[1] - times[0]), len(times)
    if not np.allclose(np.diff(times), h, rtol=1e-9, atol=0.0) or times[0] != 0.0:
        raise ValueError("impulse_l1_norms: times must be a uniform grid from 0")
    phi = expm(a * h)
    size = math.isqrt(n) + 1
    first = np.empty((size, a.shape[0], b.shape[1]))  # Phi^k B, k < size
    x = b.copy()
    for k in range(size):
        first[k] = x
        x = phi @ x
    jump = np.linalg.matrix_power(phi, size)
    rows = np.empty((n, b.shape[1]))
    left = c.copy()  # C (Phi^size)^i
    for start in range(0, n, size):
        count = min(size, n - start)
        rows[start : start + count] = np.einsum("i,kij->kj", left[0], first[:count])
        left = left @ jump
    return [float(np.trapezoid(np.abs(rows[:, j]), times)) for j in range(b.shape[1])]


# -- the observer's noise floor ------------------------------------------------------


def lqg_noise_covariance(
    design,
    step_size: float,
    accelerometer_sigma: float,
    encoder_resolution: float,
    bias_drift: float,
) -> np.ndarray:
    r"""Stationary covariance of the true sway (y, y') that the sensors' noise leaves
    under ``observer_lqg``'s loop, in the observer's own model.

    The truth is the model of :class:`mastsway.observer.ObserverDesign` (the
    lumped mast at the design's omega, zeta, the drive's lag tau, the samples as
    old as the design assumes), the truck standing after a manoeuvre, the
    feedforward zero: what is left to move the mast is the feedback acting on
    the noise. Per step h, with the filter's converged gain L (the measurement
    update of the time-varying filter once its covariance has settled) and the
    LQR gain K:

    .. math::

        u_k &= -K\,E\,(\hat z_k, r_k) \\
        z_{k+1} &= \Phi z_k + \Gamma u_k + (0, \dots, 0, w_{b,k}) \\
        \hat z_{k+1} &= \Phi\,(\hat z_k + L\,(C'(z_k - \hat z_k) + v_k)) + \Gamma u_k \\
        r_{k+1} &= \Phi_r r_k + \Gamma_a a_{d,k} + \Gamma_u u_k

    (E the unpredicted part, :attr:`mastsway.observer.ObserverState.error`;
    r the reference model). The noise: the accelerometer's white sample noise
    (``accelerometer_sigma``, m/s^2), the encoder's rounding as white noise of
    variance d^2 / 12 (``encoder_resolution`` d, m), the bias's random walk
    (density ``bias_drift``, m/s^2/sqrt(s)); the drive's report is exact. The
    loop does not care where the truck is, how fast it goes or what the bias is,
    only how far the estimate and the reference are from them: in those
    differences the system is stable, and its covariance solves the discrete
    Lyapunov equation P = F P F^T + G S G^T (scipy).

    Returns
    -------
    numpy.ndarray
        2 x 2 covariance of (y, y'), m^2, m^2/s, m^2/s^2.
    """
    import scipy.linalg

    h = float(step_size)
    phi, gamma, qd, _, r = design.discrete(h)
    phi_r, gamma_a, gamma_u = design.reference_discrete(h)
    c, _ = design.delayed_measurement(h)
    prior = scipy.linalg.solve_discrete_are(phi.T, c.T, qd, r)
    gain = np.linalg.solve(c @ prior @ c.T + r, c @ prior).T
    k = design.feedback_gain()
    # X = (z: 0-5, z^: 6-11, r: 12-16)
    n = 17
    z, zh, ref = slice(0, 6), slice(6, 12), slice(12, 17)
    e = np.zeros((5, n))
    for i in range(4):
        e[i, 6 + i], e[i, 12 + i] = 1.0, -1.0
    e[4, 16] = 1.0
    u = -(k @ e)
    f = np.zeros((n, n))
    f[z, z] = phi
    f[zh, zh] = phi @ (np.eye(6) - gain @ c)
    f[zh, z] = phi @ gain @ c
    f[ref, ref] = phi_r
    f[ref, 4] += gamma_a
    f[z] += np.outer(gamma, u)
    f[zh] += np.outer(gamma, u)
    f[ref] += np.outer(gamma_u, u)
    g = np.zeros((n, 3))
    g[zh, :2] = (phi @ gain)[:, :2]
    g[5, 2] = 1.0
    noise = np.diag([encoder_resolution**2 / 12.0, accelerometer_sigma**2, bias_drift**2 * h])
    # differences: x - x_ref, v - v_ref, y, y', a_d, z^ - z, r_y, r_y', r_a (b dropped)
    t = np.zeros((14, n))
    t[0, 0], t[0, 12], t[1, 1], t[1, 13] = 1.0, -1.0, 1.0, -1.0
    t[2, 2] = t[3, 3] = t[4, 4] = 1.0
    for i in range(6):
        t[5 + i, 6 + i], t[5 + i, i] = 1.0, -1.0
    t[11:, 14:] = np.eye(3)
    s = np.zeros((n, 14))
    s[:5, :5] = np.eye(5)
    s[6:12, 5:11] = np.eye(6)
    s[6:11, :5] += np.eye(5)
    s[14:, 11:] = np.eye(3)
    # the loop is blind to a common shift of (x, x^, x_ref), (v, v^, v_ref) and (b, b^)
    shifts = np.zeros((n, 3))
    shifts[[0, 6, 12], 0] = shifts[[1, 7, 13], 1] = shifts[[5, 11], 2] = 1.0
    if np.max(np.abs(t @ f @ shifts)) > 1e-9 * np.max(np.abs(f)):
        raise ValueError("the loop depends on where the truck is: the reduction does not hold")
    reduced = t @ f @ s
    if np.max(np.abs(np.linalg.eigvals(reduced))) >= 1.0:
        raise ValueError("the observer's loop is not stable in its own model")
    cov = scipy.linalg.solve_discrete_lyapunov(reduced, t @ g @ noise @ g.T @ t.T)
    return cov[2:4, 2:4]


def residual_amplitude_covariance(cov: np.ndarray, omega: float, zeta: float) -> np.ndarray:
    r"""Covariance of (x, (x' + sigma x) / w_d), whose length is the residual amplitude
    A_r of :mod:`cosim.metrics`, from that of (y, y') (static deflection 0)."""
    sigma = zeta * omega
    wd = omega * math.sqrt(1.0 - zeta * zeta)
    m = np.array([[1.0, 0.0], [sigma / wd, 1.0 / wd]])
    return m @ np.asarray(cov) @ m.T


def amplitude_exceedance(cov2: np.ndarray, level: float) -> float:
    r"""P(|x| > level) for x zero-mean Gaussian in the plane with covariance ``cov2``.

    With eigenvalues l1, l2 of the covariance, in polar coordinates the radial
    integral is closed, leaving one over the angle (scipy.integrate.quad):

    .. math:: P(|x| \le r) = \frac{1}{2\pi\sqrt{l_1 l_2}} \int_0^{2\pi}
              \frac{1 - e^{-r^2 q(\theta)/2}}{q(\theta)}\,d\theta, \quad
              q = \frac{\cos^2\theta}{l_1} + \frac{\sin^2\theta}{l_2}

    (for l1 = l2 the Rayleigh law 1 - exp(-r^2 / 2 l)).
    """
    import scipy.integrate

    l1, l2 = np.linalg.eigvalsh(np.asarray(cov2, dtype=float))
    if level <= 0.0:
        return 1.0
    if l1 <= 0.0:
        raise ValueError(f"covariance {cov2!r} is not positive definite")

    def inside(theta):
        q = math.cos(theta) ** 2 / l1 + math.sin(theta) ** 2 / l2
        return -math.expm1(-level * level * q / 2.0) / q

    value, _ = scipy.integrate.quad(inside, 0.0, 2.0 * math.pi, limit=200)
    return min(1.0, max(0.0, 1.0 - value / (2.0 * math.pi * math.sqrt(l1 * l2))))


def amplitude_quantile(cov2: np.ndarray, p: float) -> float:
    """The level |x| stays below with probability ``p`` (:func:`amplitude_exceedance`)."""
    import scipy.optimize

    top = 10.0 * math.sqrt(float(np.trace(cov2)))
    return scipy.optimize.brentq(
        lambda r: amplitude_exceedance(cov2, r) - (1.0 - p), 0.0, top, xtol=1e-14 * top
    )
