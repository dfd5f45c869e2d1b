"""The operator's drive command: accelerate, coast, brake, stand.

The seed's script drives the truck at 0.5 m/s^2 for 2 s, lets it coast,
brakes it at 0.5 m/s^2 from 5.49 s to 7.49 s and lets it stand. This module
makes that manoeuvre a parameterized, piecewise-constant acceleration command

.. math::

    a(t) = \\begin{cases}
        a_{acc} & t_a \\le t < t_a + T_a \\\\
        -a_{brake} & t_b \\le t < t_b + T_b \\\\
        0 & \\text{otherwise}
    \\end{cases}

(the two phases may not overlap). Switching times are resolved to
:data:`TIME_RESOLUTION`: a time within 1 ns of a switch counts as at or after
it, so that a master computing t = t0 + k h lands on the switch even when
k h is one rounding error short of it.
"""

from __future__ import annotations

from dataclasses import dataclass

from .parameters import ParameterError, check_finite, check_nonnegative

#: Times closer than this to a switching time count as reaching it, s.
TIME_RESOLUTION: float = 1e-9


@dataclass(frozen=True)
class Manoeuvre:
    """An accelerate-coast-brake manoeuvre (defaults: the seed's script).

    Parameters
    ----------
    acceleration : float
        Acceleration during the first phase, m/s^2 (seed: 0.5).
    acceleration_start : float
        Start of the acceleration phase, s (seed: 0).
    acceleration_duration : float
        Length of the acceleration phase, s (seed: 2).
    deceleration : float
        Deceleration during braking, m/s^2, positive for braking (seed: 0.5).
    braking_start : float
        Start of braking, s (seed: 5.49).
    braking_duration : float
        Length of braking, s (seed: 2, so braking ends at 7.49 s).
    """

    acceleration: float = 0.5
    acceleration_start: float = 0.0
    acceleration_duration: float = 2.0
    deceleration: float = 0.5
    braking_start: float = 5.49
    braking_duration: float = 2.0

    def __post_init__(self):
        check_finite("acceleration", self.acceleration, "m/s2")
        check_finite("acceleration_start", self.acceleration_start, "s")
        check_nonnegative("acceleration_duration", self.acceleration_duration, "s")
        check_finite("deceleration", self.deceleration, "m/s2")
        check_finite("braking_start", self.braking_start, "s")
        check_nonnegative("braking_duration", self.braking_duration, "s")
        if self.braking_start < self.acceleration_end - TIME_RESOLUTION:
            raise ParameterError(
                f"braking_start = {self.braking_start!r} s: braking must not start before "
                f"the acceleration phase ends at {self.acceleration_end!r} s"
            )

    @property
    def acceleration_end(self) -> float:
        """End of the acceleration phase, s."""
        return self.acceleration_start + self.acceleration_duration

    @property
    def braking_end(self) -> float:
        """End of braking, s; after it the truck stands (if speeds balance)."""
        return self.braking_start + self.braking_duration

    def steps(self) -> tuple[tuple[float, float], ...]:
        """The command as a sum of steps: ((t_i, delta_a_i), ...).

        a(t) = sum of delta_a_i over all t_i <= t. Used by references that
        superpose step responses.
        """
        return (
            (self.acceleration_start, self.acceleration),
            (self.acceleration_end, -self.acceleration),
            (self.braking_start, -self.deceleration),
            (self.braking_end, self.deceleration),
        )

    def acceleration_at(self, time: float) -> float:
        """Commanded acceleration at ``time``, m/s^2 (right-continuous)."""
        t = time + TIME_RESOLUTION
        if self.acceleration_start <= t < self.acceleration_end:
            return self.acceleration
        if self.braking_start <= t < self.braking_end:
            return -self.deceleration
        return 0.0

    def velocity_at(self, time: float) -> float:
        """Velocity the command would give a rigid truck starting at rest, m/s."""
        return sum(da * max(0.0, time - ti) for ti, da in self.steps())

    def is_finished(self, time: float) -> bool:
        """True once the last switch (end of braking) has passed."""
        return time + TIME_RESOLUTION >= max(self.braking_end, self.acceleration_end)
