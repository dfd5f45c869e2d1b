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


def linear_variant(variant: str | Variant, overrides: dict | None = None) -> LinearVariant:
    """The closed loop of a variant (plant with the controller it holds)."""
    variant = load_variant(variant) if not isinstance(variant, Variant) else variant
    identifiers = {identifier for _, identifier, _ in variant.components}
    mast, drive_mode, initial = plant_from_parameters(
        _parameters(variant, "LumpedPlant", overrides)
    )
    manoeuvre, vehicle_mass = operator_from_parameters(_parameters(variant, "Operator", overrides))
    if "Dashpot" in identifiers:
        dashpot, _ = dashpot_from_parameters(_parameters(variant, "Dashpot", overrides))
        model = dashpot_physics.closed_loop(mast, drive_mode, dashpot)
    elif "ProofMassActuator" in identifiers:
        pma, stroke0 = proof_mass_from_parameters(
            _parameters(variant, "ProofMassActuator", overrides)
        )
        model = pma_physics.closed_loop(mast, drive_mode, pma)
        initial = np.concatenate([initial, stroke0])
    else:
        model = state_space(mast, drive_mode)
    shaper = None
    if "InputShaper" in identifiers:
        from mastsway.configure import input_shaper_from_parameters

        _, shaper, _, _ = input_shaper_from_parameters(
            _parameters(variant, "InputShaper", overrides)
        )
    return LinearVariant(
        variant.name, model, mast, drive_mode, initial, manoeuvre, vehicle_mass, shaper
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

    marked = {"chosen": 5000.0}
    if lag > 0:
        marked[f"best with {lag * 1e3:g} ms lag"] = best_dashpot_gain(mast, drive_mode, lag)[0]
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
