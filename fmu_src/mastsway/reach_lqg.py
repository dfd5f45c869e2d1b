r"""Scheduled LQG through the reach ram: the truck's sensors in, the ram's speed out.

The feedback is :func:`mastsway.reach_control.ram_lqr`'s, on an estimate of its states
instead of the states themselves. The estimate is a Kalman filter on the design model
of :func:`mastsway.reach_control.ram_model` with the mast-head accelerometer's bias b
appended (and two states of the co-simulation, below), x = (y, y', s, s', q, w, b):

.. math:: \dot x = A x + b_u u + b_a a_t + G \nu

u the controller's own command (the ram speed it asks), a_t the tractor's acceleration
as the drive reports it, and the process noise nu white accelerations on the sway
(``sway_noise_psd``: forces and modes the lumped model misses) and on the valve's flow
(``flow_noise_psd``: the valve's mismatch), and the bias's random walk
(``accelerometer_bias_drift_psd``). The measurements are the mast-head accelerometer,
which feels the mast top's absolute acceleration, and the ram's stroke sensor:

.. math:: m_a = \ddot x_m + b + v_a
          = \frac{-k y - c \dot y + c_r \dot s - k_h w}{m_m} + b + v_a, \qquad
          m_s = s + v_s

var(v_a) = ``accelerometer_noise``^2, var(v_s) = ``position_noise``^2 +
``position_resolution``^2 / 12 (the rounding as white noise).

The ram's force in m_a. In co-simulation the plant holds the ram's force of a step's
start over the step (``ReachPlant.fmu`` takes ``ram_force`` as an input), so the
acceleration it reports at the step's end, which the accelerometer samples, has the
force of the step's start, F_(k-1) = k_h w_(k-1) - c_r s'_(k-1), not the force the
states of t_k give: at 1 ms the two differ by up to 0.26 m/s^2 (50 times the sample's
noise) on the seed manoeuvre, because the oil column's force moves fast. With
``force_hold`` 1 (the default) the filter models that: the step is the co-simulated
loop's (the plant under the held force F_k, the valve under the held command, w = X -
s after both), with a state f = F_(k-1) appended, f_(k+1) = k_h w_k - c_r s'_k; and
the accelerometer's first-order low-pass (``accelerometer_bandwidth`` B, as its FMU
filters the plant's acceleration of the step's end held) as a state a_f:

.. math:: a_f \leftarrow T + (a_f - T) e^{-2 \pi B h}, \quad
          T = \frac{-k y - c \dot y - f}{m_m}, \qquad m_a = a_f + b + v_a

x = (y, y', s, s', q, w, b, f, a_f) (:data:`STATES`). With ``force_hold`` 0, T is the
acceleration of the states of the sample's instant and the step the continuous
loop's (a truck's accelerometer, or a plant coupled to its ram continuously). With
both modelled the model predicts the co-simulation to rounding
(``tests/test_reach_lqg.py``); without, the filter took the difference for sway and
bias (1-3 mm of deflection error, the bias half learnt).

Timing. The samples read at the start of step k (t_k) are of the state at t_(k-d),
d = ``sample_delay`` (0: the sensors stepped after the plant and before this
controller in a Gauss-Seidel loop, as ``cosim/variants/reach_lqg.toml`` orders them;
1: a Jacobi master, every sensor's output a step old). The ram applies the command
this step publishes over this step (``command_timing`` 0: the ram stepped after it)
or over the next one (1: Jacobi). The defaults are Jacobi's (1, 1): the archives run
so in libcosim, ecos and ours, and a loop fresher than the filter assumes costs the
LQR little (Gauss-Seidel with (1, 1): 3.3% of a/w^2 at the seed default, against
3.5% with (0, 0)), where a staler one makes it unstable (Jacobi with (0, 0): 152% at
300 in / 750 lb, against 2.3% with (1, 1)). Per step, with a_k the drive's report read at t_k
(the acceleration the plant holds over the step) and U_j the command the ram applies
over step j:

.. math:: \hat x_{k-d} \leftarrow \hat x_{k-d} + L_j (m_k - C \hat x_{k-d}), \qquad
          \hat x_k = \Phi \hat x_{k-1} + \Gamma_u U_{k-1} + \Gamma_a a_{k-1}
          \;\text{(when } d = 1\text{)},

.. math:: \hat x_{k+1} = \Phi \hat x_k + \Gamma_u U_k + \Gamma_a a_k

with the command, the LQR about the equilibrium the drive's report holds
(:func:`mastsway.reach_control.equilibrium`) within the ram's speed limit,

.. math:: U = \mathrm{clip}(-K \hat z + k_{ff} a_k, -v_{max}, v_{max})

of \hat z = \hat x_k for U_k (timing 0, published this step) or of \hat x_{k+1} for
U_(k+1) (timing 1), clipped so that the valve's flow, the command's first-order lag,
never reaches the flow limit the linear model leaves out. The gains L_j are those of
the Riccati recursion from the initial covariance (the states at rest known, the bias
within ``initial_bias_std``): with every sample used, the sequence does not depend on
the data, so it is computed once per step size, up to the step where it is within
:data:`GAIN_TOLERANCE` of the steady-state gain (the discrete algebraic Riccati
equation's, :func:`stationary_covariance`), which the steps after it keep. The first
steps learn the bias fast, the later ones filter the noise.

Everything the step sums is summed left to right
(:func:`mastsway.observer.in_order_dot`), as the native step
(``fmu_src/reach_lqg/native_reach_lqg.c``) sums it.

Pure functions of numpy and scipy, SI units.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from .observer import in_order_dot
from .parameters import NumericalError, ParameterError, check_nonnegative, check_positive
from .reach import ReachMast
from .reach_control import DEFAULT_FORCE_BANDWIDTH, absorber_law, ram_lqr, ram_model
from .reach_ram import ReachRam

#: The filter's states, in order: :data:`mastsway.reach_control.STATES`, the bias, the
#: ram's force of the last step's start and the accelerometer's low-passed acceleration.
STATES = (
    "deflection",
    "deflection_rate",
    "stroke",
    "stroke_rate",
    "flow",
    "compression",
    "bias",
    "held_force",
    "filtered_acceleration",
)
N = len(STATES)
#: The values of ``feedback_law``: the LQR, or the payload as a tuned absorber.
LQR, TUNED_ABSORBER = 0, 1
#: The gain sequence ends where each gain is within this of the steady-state gain's
#: (relative to the largest entry of each column): the steady-state gain then. At the
#: default design and 1 ms the sequence ends after 156 steps; the gains then near the
#: steady state's over minutes (the bias's variance, below its steady value, grows back
#: by the drift).
GAIN_TOLERANCE = 1e-2
#: ... or after this many seconds of steps, whichever is sooner.
GAIN_HORIZON = 30.0
#: Default process noise: the sway's, m/s^2/sqrt(Hz), and the valve's flow mismatch as a
#: ram speed rate, m/s^2/sqrt(Hz): of the grid sway 0.004-0.04 x flow 0.003-0.02 (with
#: the effort and stroke weights 0.1-1 x 0.01-0.1), the one with the least worst
#: residual over the corners of Table A2 and 250 in / 1000 lb, seed and harsh
#: manoeuvres, but 360 in unladen, where the law, not the filter, limits
#: (``python -m cosim.studies.reach_lqg --grid``: 4.5%, cosim/studies/README.md). The
#: SwayObserver's 0.04 let the sensors' noise through the ram at 8 Hz (a 150 N force);
#: the smaller flow noise 0.003 made some settings ring (83-194%).
DEFAULT_SWAY_NOISE = 0.01
DEFAULT_FLOW_NOISE = 0.02
#: Default LQR weights: the design of reach_actuator's grid that settles soonest at three
#: of its four corners with the default ram, seed manoeuvre (cosim/studies/README.md).
DEFAULT_EFFORT_WEIGHT = 0.1
DEFAULT_STROKE_WEIGHT = 0.01
#: The state's memory: the prior estimate of the next samples' instant (N), the
#: estimate the outputs show (N, of the step's end), the command the ram applied over
#: the last step, the drive report of the last step, the command published, the index
#: of the next gain.
MEMORY = N + N + 4
#: Where in :data:`MEMORY` the estimate shown, the commands and the index are.
AHEAD, U_LAST, A_LAST, PUBLISHED, INDEX = N, 2 * N, 2 * N + 1, 2 * N + 2, 2 * N + 3


@dataclass(frozen=True)
class ReachLqgDesign:
    """What the controller is designed from.

    Attributes
    ----------
    mast : ReachMast
        The reach plant at the operating point the controller is told.
    ram : mastsway.reach_ram.ReachRam
        The ram it drives (valve order 1: its valve_time_constant, oil_stiffness,
        ram_damping and speed_limit are used).
    effort_weight, stroke_weight : float
        The LQR's rho and q_s (:func:`mastsway.reach_control.ram_lqr`).
    accelerometer_noise : float
        Standard deviation of one accelerometer sample, m/s^2.
    bias_drift : float
        Its bias's random-walk density, m/s^2/sqrt(s) (0: a constant bias).
    stroke_noise : float
        Standard deviation of one stroke sample, noise and rounding, m.
    sway_noise, flow_noise : float
        Process noise densities (module docstring).
    initial_bias_std : float
        Standard deviation of the bias at the start, m/s^2.
    force_hold : bool
        Whether the accelerometer feels the ram's force of the last step's start
        (module docstring).
    accelerometer_bandwidth : float
        Its first-order low-pass, Hz (the Accelerometer's bandwidth).
    feedback_law : int
        :data:`LQR` (:func:`mastsway.reach_control.ram_lqr`, the weights) or
        :data:`TUNED_ABSORBER` (:func:`mastsway.reach_control.absorber_law`,
        ``force_bandwidth`` Hz).
    """

    mast: ReachMast
    ram: ReachRam
    effort_weight: float = DEFAULT_EFFORT_WEIGHT
    stroke_weight: float = DEFAULT_STROKE_WEIGHT
    accelerometer_noise: float = 5.5e-3
    bias_drift: float = 2e-4
    stroke_noise: float = 3.5e-5
    sway_noise: float = DEFAULT_SWAY_NOISE
    flow_noise: float = DEFAULT_FLOW_NOISE
    initial_bias_std: float = 0.05
    force_hold: bool = True
    accelerometer_bandwidth: float = 250.0
    feedback_law: int = LQR
    force_bandwidth: float = DEFAULT_FORCE_BANDWIDTH

    def __post_init__(self):
        check_positive("accelerometer_noise", self.accelerometer_noise, "m/s2")
        check_positive("stroke_noise", self.stroke_noise, "m")
        check_nonnegative("bias_drift", self.bias_drift, "m/s2/sqrt(s)")
        check_positive("sway_noise", self.sway_noise, "m/s2/sqrt(Hz)")
        check_positive("flow_noise", self.flow_noise, "m/s2/sqrt(Hz)")
        check_nonnegative("initial_bias_std", self.initial_bias_std, "m/s2")
        check_positive("accelerometer_bandwidth", self.accelerometer_bandwidth, "Hz")
        if self.feedback_law not in (LQR, TUNED_ABSORBER):
            raise ParameterError(
                f"feedback_law = {self.feedback_law!r}: 0 (LQR) or 1 (tuned absorber)"
            )

    def continuous(self):
        """(A, B = [b_u, b_a], C, G) of the module docstring's model without the held
        force (x = the first seven :data:`STATES`), C the measurements of the force of
        the sample's instant."""
        a6, b_u, b_a = ram_model(self.mast, self.ram)
        a = np.zeros((7, 7))
        a[:6, :6] = a6
        b = np.zeros((7, 2))
        b[:6, 0], b[:6, 1] = b_u, b_a
        m = self.mast
        c = np.zeros((2, 7))
        c[0, :6] = (
            np.array(
                [-m.stiffness, -m.damping, 0.0, self.ram.ram_damping, 0.0, -self.ram.oil_stiffness]
            )
            / m.mast_top_mass
        )
        c[0, 6] = 1.0
        c[1, 2] = 1.0
        g = np.zeros((7, 3))
        g[1, 0] = self.sway_noise
        g[4, 1] = self.flow_noise
        g[6, 2] = self.bias_drift
        return a, b, c, g

    def discrete(self, step_size: float):
        """(Phi, Gamma (N x 2: u, a_t), Q_d, C, R) over ``step_size`` of x =
        :data:`STATES`, inputs held, exact (Van Loan for Q_d). With ``force_hold`` the
        step is the co-simulated loop's (module docstring): the plant's four states
        under the ram's force of the step's start, F_k = k_h w_k - c_r s'_k, held; the
        valve's flow and its integral X under the command held; w = X - s after both.
        Without, the continuous loop's. Q_d is the continuous loop's either way."""
        h = check_positive("step_size", step_size, "s")
        a, b, c7, g = self.continuous()
        e = scipy.linalg.expm(np.block([[a * h, b * h], [np.zeros((2, 9))]]))
        van = scipy.linalg.expm(np.block([[-a * h, g @ g.T * h], [np.zeros((7, 7)), a.T * h]]))
        qd7 = van[7:, 7:].T @ van[:7, 7:]
        phi, gamma, qd = np.zeros((N, N)), np.zeros((N, 2)), np.zeros((N, N))
        phi[:7, :7], gamma[:7] = e[:7, :7], e[:7, 7:]
        qd[:7, :7] = 0.5 * (qd7 + qd7.T)
        ram, m = self.ram, self.mast
        force = np.zeros(N)  # F(x) = k_h w - c_r s'
        force[3], force[5] = -ram.ram_damping, ram.oil_stiffness
        if self.force_hold:
            phi[:6], gamma[:6] = _held_force_step(m, ram, force, h)
        phi[7] = force  # f_(k+1) = F(x_k)
        tip = np.zeros(N)  # the plant's mast-top acceleration the accelerometer gets
        if self.force_hold:
            tip[:2] = np.array([-m.stiffness, -m.damping]) / m.mast_top_mass
            tip[7] = -1.0 / m.mast_top_mass
        else:
            tip[:6] = c7[0, :6]
        # its low-pass over the step, the plant's value of the step's end held:
        # a_f <- T + (a_f - T) alpha, T = tip . x_(k+1)
        alpha = math.exp(-2.0 * math.pi * self.accelerometer_bandwidth * h)
        phi[8] = (1.0 - alpha) * (tip @ phi)
        phi[8, 8] += alpha
        gamma[8] = (1.0 - alpha) * (tip @ gamma)
        c = np.zeros((2, N))
        c[0, 6] = c[0, 8] = 1.0  # m_a = a_f + b
        c[1, :7] = c7[1]
        r = np.diag([self.accelerometer_noise**2, self.stroke_noise**2])
        return phi, gamma, qd, c, r

    def feedback(self):
        """The law on the first six states and a_t (a
        :class:`mastsway.reach_control.RamLqr`): the LQR of
        :func:`mastsway.reach_control.ram_lqr` or the tuned absorber of
        :func:`mastsway.reach_control.absorber_law` (``feedback_law``)."""
        if self.feedback_law == TUNED_ABSORBER:
            return absorber_law(self.mast, self.ram, self.force_bandwidth)
        return ram_lqr(self.mast, self.ram, self.effort_weight, self.stroke_weight)

    def gains(self, step_size: float) -> np.ndarray:
        """The Kalman gains L_j (module docstring), j = 0 .. J - 1, as a J x N x 2
        array, the last the steady-state gain.

        Raises
        ------
        NumericalError
            If the Riccati equation has no stabilising solution or the recursion does
            not stay finite.
        """
        return _gains(self, float(step_size))


def _held_force_step(mast: ReachMast, ram: ReachRam, force: np.ndarray, h: float):
    """The rows of (y, y', s, s', q, w) in (Phi, Gamma) of one co-simulated step
    (:meth:`ReachLqgDesign.discrete`): the plant exact under F = ``force`` . x and a_t
    held, the valve exact under u held."""
    k, c, m_m, m_r = mast.stiffness, mast.damping, mast.mast_top_mass, mast.reach_mass
    # the plant (y, y', s, s') with inputs (F, a_t): y'' = (-k y - c y' - F) / m_m - a_t,
    # s'' = F / m_r - (-k y - c y' - F) / m_m
    ap = np.zeros((4, 4))
    ap[0, 1] = ap[2, 3] = 1.0
    ap[1, :2] = ap[3, :2] = np.array([-k, -c]) / m_m
    ap[3, :2] *= -1.0
    bp = np.array([[0.0, 0.0], [-1.0 / m_m, -1.0], [0.0, 0.0], [1.0 / m_r + 1.0 / m_m, 0.0]])
    ep = scipy.linalg.expm(np.block([[ap * h, bp * h], [np.zeros((2, 6))]]))
    phi_p, gamma_f, gamma_a = ep[:4, :4], ep[:4, 4], ep[:4, 5]
    # the valve (q, X) with u held: q' = (u - q) / tau, X' = q
    tau = ram.valve_time_constant
    av = np.array([[-1.0 / tau, 0.0], [1.0, 0.0]])
    ev = scipy.linalg.expm(
        np.block([[av * h, np.array([[1.0 / tau], [0.0]]) * h], [np.zeros((1, 3))]])
    )
    phi = np.zeros((6, N))
    gamma = np.zeros((6, 2))
    phi[:4, :4] = phi_p
    phi[:4] += np.outer(gamma_f, force)
    gamma[:4, 1] = gamma_a
    phi[4, 4], gamma[4, 0] = ev[0, 0], ev[0, 2]
    # w_(k+1) = X_(k+1) - s_(k+1) = w_k + s_k + (X_(k+1) - X_k) - s_(k+1)
    phi[5, 5] += 1.0
    phi[5, 2] += 1.0
    phi[5, 4] += ev[1, 0]
    gamma[5, 0] += ev[1, 2]
    phi[5] -= phi[2]
    gamma[5] -= gamma[2]
    return phi, gamma


def stationary_covariance(phi, c, qd, r, iterations: int = 60) -> np.ndarray:
    r"""The filter's stationary prior covariance P, the solution of the discrete
    algebraic Riccati equation

    .. math:: P = \Phi P \Phi^T - \Phi P C^T (C P C^T + R)^{-1} C P \Phi^T + Q_d

    by the structure-preserving doubling algorithm (Chu, Fan and Lin 2005): with
    A_0 = Phi^T, G_0 = C^T R^-1 C, H_0 = Q_d,

    .. math:: W = (I + G_k H_k)^{-1}, \quad A_{k+1} = A_k W A_k, \quad
              G_{k+1} = G_k + A_k W G_k A_k^T, \quad H_{k+1} = H_k + A_k^T H_k W A_k

    H_k -> P, each iteration doubling the horizon (the filter's slowest mode, the bias,
    near 0.9997 a step at 1 ms, is within rounding after about 20). Matrix products only,
    not scipy's ``solve_discrete_are``: its QZ step gave gains 3e-11 apart under
    scipy 1.17 and 1.18, and the controller's outputs 2e-11 m apart in two Pythons
    (tests/test_relocation.py); the products agree to rounding. The tests hold it to
    scipy's to 1e-9.

    Raises
    ------
    NumericalError
        If it does not converge to a finite, symmetric solution.
    """
    n = phi.shape[0]
    a = phi.T.copy()
    g = c.T @ np.linalg.solve(r, c)
    h = qd.copy()
    eye = np.eye(n)
    for _ in range(iterations):
        w = np.linalg.inv(eye + g @ h)
        a, g, h_next = a @ w @ a, g + a @ w @ g @ a.T, h + a.T @ h @ w @ a
        if not np.all(np.isfinite(h_next)):
            break
        done = np.max(np.abs(h_next - h)) <= 1e-15 * np.max(np.abs(h_next))
        h = h_next
        if done:
            return 0.5 * (h + h.T)
    raise NumericalError("the filter's Riccati equation did not converge (doubling)")


@functools.lru_cache(maxsize=16)
def _gains(design: ReachLqgDesign, h: float) -> np.ndarray:
    phi, _, qd, c, r = design.discrete(h)
    try:
        p_inf = stationary_covariance(phi, c, qd, r)
    except np.linalg.LinAlgError as error:
        raise NumericalError(f"the filter's Riccati equation has no solution ({error})") from None
    l_inf = p_inf @ c.T @ np.linalg.inv(c @ p_inf @ c.T + r)
    scale = np.max(np.abs(l_inf), axis=0)
    p = np.zeros((N, N))
    p[6, 6] = design.initial_bias_std**2
    out = []
    for _ in range(max(1, round(GAIN_HORIZON / h))):
        gain = p @ c.T @ np.linalg.inv(c @ p @ c.T + r)
        if not np.all(np.isfinite(gain)):
            raise NumericalError("the filter's gain recursion is not finite")
        if np.all(np.abs(gain - l_inf) <= GAIN_TOLERANCE * scale):
            break
        out.append(gain)
        p = phi @ (p - gain @ c @ p) @ phi.T + qd
        p = 0.5 * (p + p.T)
    out.append(l_inf)
    result = np.array(out)
    result.flags.writeable = False
    return result


class ReachLqgState:
    """The controller while it runs: the estimate, the last commands, the gain's index.

    Parameters
    ----------
    design : ReachLqgDesign
    initial_bias : float
        The bias estimate at the start, m/s^2.
    sample_delay, command_timing : int
        d and the command's timing (module docstring), each 0 or 1.
    """

    def __init__(
        self,
        design: ReachLqgDesign,
        initial_bias: float = 0.0,
        sample_delay: int = 1,
        command_timing: int = 1,
    ):
        if sample_delay not in (0, 1) or command_timing not in (0, 1):
            raise ParameterError(
                f"sample_delay = {sample_delay!r}, command_timing = {command_timing!r}: each 0 or 1"
            )
        self.design = design
        self.sample_delay, self.command_timing = int(sample_delay), int(command_timing)
        law = design.feedback()
        self.gain, self.feedforward = law.gain, law.feedforward
        self.speed_limit = design.ram.speed_limit
        self.memory = np.zeros(MEMORY)
        self.memory[6] = self.memory[AHEAD + 6] = float(initial_bias)
        self._models: dict[float, tuple] = {}

    def model(self, h: float):
        """(Phi, Gamma_u, Gamma_a, C, gains) at step ``h`` as lists (the step's
        arithmetic), made once per step size."""
        got = self._models.get(h)
        if got is None:
            phi, gamma, _, c, _ = self.design.discrete(h)
            gains = self.design.gains(h)
            got = (phi.tolist(), gamma[:, 0].tolist(), gamma[:, 1].tolist(), c.tolist(), gains)
            self._models[h] = got
        return got

    def step(
        self,
        h: float,
        measured_acceleration: float,
        measured_stroke: float,
        delivered_acceleration: float,
    ) -> None:
        """One step of ``h`` (module docstring), the samples read at its start.

        Raises
        ------
        NumericalError
            If the estimate or the command would not be finite (the state unchanged).
        """
        phi, g_u, g_a, c, gains = self.model(h)
        mem = self.memory
        index = min(int(mem[INDEX]), len(gains) - 1)  # a state restored from another h
        gain = gains[index]
        prior = mem[0:N].tolist()
        measured = (measured_acceleration, measured_stroke)
        innovation = [measured[i] - in_order_dot(c[i], prior) for i in range(2)]
        x = [prior[i] + (gain[i][0] * innovation[0] + gain[i][1] * innovation[1]) for i in range(N)]
        if self.sample_delay == 1:  # the samples' instant is the last step's start
            u_last, a_last = float(mem[U_LAST]), float(mem[A_LAST])
            x = [in_order_dot(phi[i], x) + g_u[i] * u_last + g_a[i] * a_last for i in range(N)]
        a = delivered_acceleration
        if self.command_timing == 0:  # the command of x_k, applied over this step
            u = self._command(x, a)
        else:  # the command published last step is applied over this one
            u = float(mem[PUBLISHED])
        ahead = [in_order_dot(phi[i], x) + g_u[i] * u + g_a[i] * a for i in range(N)]
        published = u if self.command_timing == 0 else self._command(ahead, a)
        if not (all(math.isfinite(v) for v in ahead) and math.isfinite(published)):
            raise NumericalError(
                f"the estimate is not finite after the samples {measured_acceleration!r} "
                f"m/s2, {measured_stroke!r} m and the drive's {delivered_acceleration!r} m/s2"
            )
        mem[0:N] = x if self.sample_delay == 1 else ahead
        mem[AHEAD : AHEAD + N] = ahead
        mem[U_LAST], mem[A_LAST], mem[PUBLISHED] = u, a, published
        mem[INDEX] = float(min(index + 1, len(gains) - 1))

    def _command(self, z, drive_acceleration: float) -> float:
        """clip(-K z + k_ff a, -v_max, v_max) (Python's max and min)."""
        u = in_order_dot(self.gain, z) + self.feedforward * drive_acceleration
        limit = self.speed_limit
        return min(max(u, -limit), limit)

    def state(self) -> dict:
        """The dynamic state (fmi2GetFMUstate)."""
        return {"memory": self.memory.tolist()}

    def restore(self, d: dict) -> None:
        """Back to a :meth:`state` (fmi2SetFMUstate), in the same memory (a native step
        holds its address).

        Raises
        ------
        ValueError
            For a state that is not one of this controller's.
        """
        memory = np.array(d["memory"], dtype=float)
        index = memory[INDEX] if memory.shape == (MEMORY,) else math.nan
        if not (np.all(np.isfinite(memory)) and index >= 0 and index == int(index)):
            raise ValueError("not a state of the reach LQG")
        self.memory[:] = memory


def check_design(design: ReachLqgDesign, step_size: float) -> None:
    """Refuse a design whose filter or feedback fails in floating point, naming it."""
    try:
        design.feedback()
        design.gains(step_size)
    except (NumericalError, np.linalg.LinAlgError, ValueError) as error:
        raise ParameterError(f"the reach LQG design at step {step_size!r} s: {error}") from None


#: The outputs of :func:`closed_loop`.
LOOP_OUTPUTS = (
    "tractor_position",
    "tractor_velocity",
    "deflection",
    "deflection_rate",
    "stroke",
    "stroke_rate",
)


def closed_loop(mast: ReachMast, ram: ReachRam, design: ReachLqgDesign):
    """The linear loop of the reach plant ``mast`` and its ram's linear part ``ram``
    (:func:`mastsway.reach_control.ram_model`: no limits) under the design's LQR on the
    exact states, driven by the tractor's acceleration a_d (acceleration mode):
    states (x_t, v_t, y, y', s, s', q, w), z' = (A + b_u K) z + (b_a + b_u k_ff) a_d.

    What ``cosim analyze`` and the demo's damping column hold for a reach variant: not
    its filter, its sensors, its drive or the co-simulation's held force.

    Returns
    -------
    mastsway.lumped.StateSpace
        Input ``drive_acceleration``; outputs :data:`LOOP_OUTPUTS`.
    """
    from .lumped import StateSpace

    a6, b_u, b_a = ram_model(mast, ram)
    law = design.feedback()
    gain = np.array(law.gain)
    a = np.zeros((8, 8))
    a[0, 1] = 1.0
    a[2:, 2:] = a6 + np.outer(b_u, gain)
    b = np.zeros((8, 1))
    b[1, 0] = 1.0
    b[2:, 0] = b_a + b_u * law.feedforward
    rows = {
        "tractor_position": 0,
        "tractor_velocity": 1,
        "deflection": 2,
        "deflection_rate": 3,
        "stroke": 4,
        "stroke_rate": 5,
    }
    c = np.zeros((len(LOOP_OUTPUTS), 8))
    for i, name in enumerate(LOOP_OUTPUTS):
        c[i, rows[name]] = 1.0
    states = ("tractor_position", "tractor_velocity", *STATES[:6])
    return StateSpace(
        a, b, c, np.zeros((len(LOOP_OUTPUTS), 1)), states, ("drive_acceleration",), LOOP_OUTPUTS
    )
