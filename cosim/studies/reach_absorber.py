"""``python -m cosim.studies.reach_absorber``: what the payload as a tuned absorber could do.

The tuned-mass view of the reach actuator (issue 36): the reach ram holds the reach
carriage (forks and payload, m_r) on a virtual spring and damper against the mast top
(m_m, on the mast's spring k), F_ram = -(k_a s + c_a s'), tuned by Den Hartog's rule
for an undamped primary:

    mu = m_r / m_m,   w_p = sqrt(k / m_m),   w_a = w_p / (1 + mu),
    zeta_a = sqrt(3 mu / (8 (1 + mu)^3)),   k_a = m_r w_a^2,   c_a = 2 zeta_a m_r w_a

with an *ideal* ram (the force as asked: no valve, flow, pressure or stroke limits)
and exact measurements, on the reach plant (:mod:`mastsway.reach`, acceleration
mode: the tractor follows the driver's command, nothing through the drive). Per
Table A2 point it prints the tuning, the closed loop's least damping ratio, and for
the seed manoeuvre (1 ms steps, scipy's matrix exponential, 13 s) the residual and
settling of the mast top's deflection by :mod:`cosim.metrics` (release + 2 s, 5% of
a/w^2, w the measured sway of the whole tip) and the stroke, ram force and stroke
rate it asks. This is a bound on the passive view, before any ram limit: it says how
far the tuned-mass design is from the targets (settled <= 0.5 s after release) and
what an active design (LQG on the reach plant) must add.

    python -m cosim.studies.reach_absorber [--manoeuvre seed|harsh]
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from ..helpformat import PlainHelpFormatter, plain
from ..metrics import SwayReference, compute_metrics


def absorber_run(point, manoeuvre, step: float = 1e-3, stop: float = 13.0) -> dict:
    """The tuned absorber at ``point`` (an :class:`mastsway.parameters.OperatingPoint`)."""
    from mastsway.reach import reach_mast
    from mastsway.reach_control import den_hartog

    mast = reach_mast(point.truck())
    k_a, c_a = den_hartog(mast.mast_top_mass, mast.reach_mass, mast.stiffness)
    gain = np.zeros(6)
    gain[4], gain[5] = -k_a, -c_a  # F_ram = -(k_a s + c_a s')
    result = state_feedback_run(mast, gain, manoeuvre, step, stop)
    result["f_a"] = math.sqrt(k_a / mast.reach_mass) / (2 * math.pi)
    return result


def state_feedback_run(
    mast,
    gain: np.ndarray,
    manoeuvre,
    step: float = 1e-3,
    stop: float = 13.0,
    feedforward: float = 0.0,
) -> dict:
    """The reach plant ``mast`` (acceleration mode) with an ideal ram force
    F_ram = gain . z + feedforward a_d, z = (x_t, v_t, y, y', s, s'), a_d the
    driver's command (kg: ``feedforward``), driven by ``manoeuvre``: exact
    steps of the linear closed loop (the command held over each step). Returns the
    mass ratio, the least damping ratio of its oscillatory poles, the residual and
    settling by :mod:`cosim.metrics`, and the largest stroke, ram force and stroke
    rate it asks."""
    from mastsway.lumped import DriveMode, sway_mode, zoh_discretize
    from mastsway.reach import INPUTS, OUTPUTS, state_space

    model = state_space(mast, DriveMode.ACCELERATION)
    ram = INPUTS.index("ram_force")
    drive = INPUTS.index("drive_acceleration")
    a = model.A + np.outer(model.B[:, ram], gain)
    c = model.C + np.outer(model.D[:, ram], gain)
    b_drive = model.B[:, drive] + feedforward * model.B[:, ram]
    d_drive = model.D[:, drive] + feedforward * model.D[:, ram]
    poles = np.linalg.eigvals(a)
    oscillatory = poles[np.abs(poles.imag) > 1e-9]
    least = float(np.min(-oscillatory.real / np.abs(oscillatory))) if oscillatory.size else 1.0
    phi, gamma = zoh_discretize(a, b_drive[:, None], step)
    n = round(stop / step)
    t = np.arange(n + 1) * step
    command = np.array([manoeuvre.acceleration_at(x) for x in t])
    x = np.zeros(6)
    states = np.empty((n + 1, 6))
    for k in range(n + 1):
        states[k] = x
        x = phi @ x + gamma[:, 0] * command[k]
    out = states @ c.T + np.outer(command, d_drive)
    y = out[:, OUTPUTS.index("deflection")]
    yd = out[:, OUTPUTS.index("deflection_rate")]
    stroke = out[:, OUTPUTS.index("stroke")]
    rate = out[:, OUTPUTS.index("stroke_rate")]
    force = out[:, OUTPUTS.index("ram_force_applied")]
    w, zeta = sway_mode(mast.locked(), DriveMode.ACCELERATION)
    a_max = float(np.max(np.abs(command)))
    reference = SwayReference(
        manoeuvre.braking_end, w, zeta, a_max / w**2, a_max, mast.tractor_mass
    )
    m = compute_metrics(t, y, yd, reference, driver_command=command)
    return {
        "mu": mast.reach_mass / mast.mast_top_mass,
        "least_damping": least,
        "residual": m.residual_percent_of_braking,
        "settling": m.settling_time,
        "stroke": float(np.max(np.abs(stroke))),
        "force": float(np.max(np.abs(force))),
        "rate": float(np.max(np.abs(rate))),
    }


def main(argv: list[str] | None = None) -> int:
    from mastsway.manoeuvre import NAMED
    from mastsway.schedule import table_a2_points

    parser = argparse.ArgumentParser(
        prog="python -m cosim.studies.reach_absorber",
        description=plain(__doc__),
        formatter_class=PlainHelpFormatter,
    )
    parser.add_argument("--manoeuvre", default="seed", choices=("seed", "harsh"))
    args = parser.parse_args(argv)
    manoeuvre = NAMED[args.manoeuvre]
    print(
        f"the payload as a tuned absorber (Den Hartog), ideal ram, {args.manoeuvre} "
        "manoeuvre, 1 ms, 13 s; residual % of a/w^2 at release + 2 s, settling from release"
    )
    print(
        f"  {'point':20s} {'mu':>5s} {'f_a Hz':>7s} {'zeta min':>8s} {'resid %':>8s} "
        f"{'settle s':>8s} {'stroke mm':>9s} {'force N':>8s} {'rate m/s':>8s}"
    )
    for point in table_a2_points():
        r = absorber_run(point, manoeuvre)
        print(
            f"  {point.name:20s} {r['mu']:5.2f} {r['f_a']:7.3f} {r['least_damping']:8.3f} "
            f"{r['residual']:8.3f} {r['settling']:8.2f} {1e3 * r['stroke']:9.1f} "
            f"{r['force']:8.0f} {r['rate']:8.3f}",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
