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

(the two phases may not overlap). Any other drive profile is a
:class:`CommandTable`: a piecewise-constant acceleration given as rows
(t_i, a_i), a_i held from t_i to t_{i+1} (zero before the first row, the last
value after the last), such as the named manoeuvres of :data:`NAMED` (two
go-stops, a warehouse cycle) or a measured profile read from a CSV file.
Switching times are resolved to :func:`time_slack` (1 ns, or 1e-9 of the time
beyond 1 s): a time that close before a switch counts as at or after it, so
that a master computing t = t0 + k h, or one keeping time as t += h, lands on
the switch even when its time is a few rounding errors short of it.

Both kinds answer the same questions (``acceleration_at``, ``velocity_at``,
``steps``, ``phases``, ``is_finished``), so the Operator FMU, the linear
references and the figures treat them alike.
"""

from __future__ import annotations

import bisect
import math
import random
from dataclasses import dataclass, field

from .parameters import ParameterError, check_finite, check_nonnegative
from .units import parse_decimal

#: Times closer than this to a switching time count as reaching it, s, near t = 0; at
#: larger times this much of |t| (:func:`time_slack`).
TIME_RESOLUTION: float = 1e-9


def time_slack(time: float) -> float:
    """How far short of an instant a time may fall and still count as reaching it, s.

    ``TIME_RESOLUTION max(1 s, |t|)``: the FMU runtime's own tolerance for a
    communication point that follows on from the last (1e-9 of max(1 s, t)), so
    that every host time the runtime accepts as continuous lands on the same
    sample, switch or impulse: a master computing t0 + k h, and one keeping time as
    t += h (OMSimulator; 60 s of 0.5 ms steps drift by about 4e-10 s), alike.
    Clocks of the sensors, the Operator and the InputShaper use it.

    >>> time_slack(0.5), time_slack(10.0)
    (1e-09, 1e-08)
    """
    return TIME_RESOLUTION * max(1.0, abs(time))


#: Most rows a command table may have (a measured profile: 1000 s at 10 ms).
MAX_TABLE_ROWS: int = 100_000
#: Largest |acceleration| a command may ask for, m/s^2 (5 g: far beyond any tyre).
MAX_COMMAND_ACCELERATION: float = 50.0
#: Latest row time of a command table, s (about 11.6 days).
MAX_TABLE_TIME: float = 1.0e6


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
        """Commanded acceleration at ``time``, m/s^2 (right-continuous, to
        :func:`time_slack`: a switch that far after ``time`` counts as reached)."""
        t = time + time_slack(time)
        if self.acceleration_start <= t < self.acceleration_end:
            return self.acceleration
        if self.braking_start <= t < self.braking_end:
            return -self.deceleration
        return 0.0

    def velocity_at(self, time: float) -> float:
        """Velocity the command would give a rigid truck starting at rest, m/s.

        The sum over :meth:`steps` of delta_a_i max(0, t - t_i), written out (the
        Operator FMU reads it every step; the same terms in the same order).
        """
        a, d = self.acceleration, self.deceleration
        # max(0, s) written as a conditional (the same value, NaN and -0 included: it
        # is read every step)
        s1 = time - self.acceleration_start
        s2 = time - self.acceleration_end
        s3 = time - self.braking_start
        s4 = time - self.braking_end
        return (
            0
            + a * (s1 if s1 > 0.0 else 0.0)
            + -a * (s2 if s2 > 0.0 else 0.0)
            + -d * (s3 if s3 > 0.0 else 0.0)
            + d * (s4 if s4 > 0.0 else 0.0)
        )

    def is_finished(self, time: float) -> bool:
        """True once the last switch (end of braking) has passed."""
        return time + time_slack(time) >= max(self.braking_end, self.acceleration_end)

    def phases(self) -> tuple[tuple[float, float, float], ...]:
        """The stretches of non-zero command: ((start, end, acceleration), ...)."""
        return tuple(
            (start, end, value)
            for start, end, value in (
                (self.acceleration_start, self.acceleration_end, self.acceleration),
                (self.braking_start, self.braking_end, -self.deceleration),
            )
            if value != 0.0 and end > start
        )

    def table(self) -> CommandTable:
        """The same command as a :class:`CommandTable` (phases and the zeros between)."""
        rows: list[tuple[float, float]] = []
        for start, end, value in self.phases():
            if rows and rows[-1][0] == start:
                rows[-1] = (start, value)
            else:
                rows.append((start, value))
            rows.append((end, 0.0))
        return CommandTable(tuple(t for t, _ in rows), tuple(a for _, a in rows))


@dataclass(frozen=True)
class CommandTable:
    """A piecewise-constant acceleration command: a_i held from t_i to t_{i+1}.

    Zero before ``times[0]``; ``accelerations[-1]`` after the last row (a table
    that ends at rest ends with a zero). The rows are checked as untrusted
    input: at most :data:`MAX_TABLE_ROWS`, times finite, in [0,
    :data:`MAX_TABLE_TIME`] s and strictly increasing, accelerations finite
    and within +-:data:`MAX_COMMAND_ACCELERATION` m/s^2.

    Parameters
    ----------
    times : tuple of float
        t_i, s.
    accelerations : tuple of float
        a_i, m/s^2.

    Examples
    --------
    >>> table = CommandTable.from_text("0,0.5;2,0;5.49,-0.5;7.49,0")
    >>> table.acceleration_at(1.0), table.acceleration_at(6.0), table.acceleration_at(8.0)
    (0.5, -0.5, 0.0)
    >>> CommandTable.from_text(table.to_text()) == table
    True
    """

    times: tuple[float, ...]
    accelerations: tuple[float, ...]
    _velocities: tuple[float, ...] = field(default=(), init=False, repr=False, compare=False)

    def __post_init__(self):
        for name in ("times", "accelerations"):  # numbers as floats (bool is not a number)
            values = tuple(getattr(self, name))
            object.__setattr__(
                self,
                name,
                tuple(
                    float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else v
                    for v in values
                ),
            )
        n = len(self.times)
        if n != len(self.accelerations):
            raise ParameterError(
                f"manoeuvre table: {n} times but {len(self.accelerations)} accelerations"
            )
        if n == 0:
            raise ParameterError("manoeuvre table: no rows (at least one: time, acceleration)")
        if n > MAX_TABLE_ROWS:
            raise ParameterError(f"manoeuvre table: {n} rows, more than {MAX_TABLE_ROWS}")
        previous = -math.inf
        for i, (t, a) in enumerate(zip(self.times, self.accelerations)):
            if not (isinstance(t, float) and math.isfinite(t) and 0.0 <= t <= MAX_TABLE_TIME):
                raise ParameterError(
                    f"manoeuvre table row {i + 1}: time = {t!r} s: must be a finite number "
                    f"in [0, {MAX_TABLE_TIME:g}] s"
                )
            if t <= previous:
                raise ParameterError(
                    f"manoeuvre table row {i + 1}: time = {t!r} s: times must increase "
                    f"(the row before is at {previous!r} s)"
                )
            if not (isinstance(a, float) and math.isfinite(a)) or abs(a) > (
                MAX_COMMAND_ACCELERATION
            ):
                raise ParameterError(
                    f"manoeuvre table row {i + 1}: acceleration = {a!r} m/s2: must be a "
                    f"finite number within +-{MAX_COMMAND_ACCELERATION:g} m/s2"
                )
            previous = t
        # velocity at each row, for velocity_at in O(log n) (the Operator asks every step)
        velocities, v = [0.0], 0.0
        for i in range(1, n):
            v += self.accelerations[i - 1] * (self.times[i] - self.times[i - 1])
            velocities.append(v)
        object.__setattr__(self, "_velocities", tuple(velocities))

    # -- text form: the Operator FMU's manoeuvre_table parameter ----------------
    @classmethod
    def from_text(cls, text: str) -> CommandTable:
        """Rows ``t,a`` separated by ``;`` (what :meth:`to_text` writes), checked.

        Raises
        ------
        ParameterError
            Naming the row that is not two numbers, or what the checks refuse.
        """
        if not isinstance(text, str):
            raise ParameterError(f"manoeuvre_table = {text!r}: must be text")
        if len(text) > 64 * MAX_TABLE_ROWS:
            raise ParameterError(
                f"manoeuvre_table: {len(text)} characters, more than a table of "
                f"{MAX_TABLE_ROWS} rows needs"
            )
        times, accelerations = [], []
        rows = [r for r in text.split(";") if r.strip()]
        if len(rows) > MAX_TABLE_ROWS:
            raise ParameterError(f"manoeuvre table: {len(rows)} rows, more than {MAX_TABLE_ROWS}")
        for i, row in enumerate(rows):
            fields = row.split(",")
            try:
                if len(fields) != 2:
                    raise ValueError
                t, a = parse_decimal(fields[0]), parse_decimal(fields[1])
            except ValueError:
                shown = row.strip() if len(row.strip()) <= 40 else row.strip()[:40] + "..."
                raise ParameterError(
                    f"manoeuvre table row {i + 1}: {shown!r}: expected 'time,acceleration'"
                ) from None
            times.append(t)
            accelerations.append(a)
        return cls(tuple(times), tuple(accelerations))

    def to_text(self) -> str:
        """Rows ``t,a`` separated by ``;``, each number as ``repr`` (exact round trip)."""
        return ";".join(f"{t!r},{a!r}" for t, a in zip(self.times, self.accelerations))

    # -- the command ------------------------------------------------------------
    def acceleration_at(self, time: float) -> float:
        """Commanded acceleration at ``time``, m/s^2 (right-continuous)."""
        row = bisect.bisect_right(self.times, time + time_slack(time)) - 1
        return 0.0 if row < 0 else self.accelerations[row]

    def steps(self) -> tuple[tuple[float, float], ...]:
        """The command as a sum of steps ((t_i, delta_a_i), ...), as for :class:`Manoeuvre`."""
        out, previous = [], 0.0
        for t, a in zip(self.times, self.accelerations):
            if a != previous:
                out.append((t, a - previous))
            previous = a
        return tuple(out)

    def velocity_at(self, time: float) -> float:
        """Velocity the command would give a rigid truck starting at rest, m/s."""
        row = bisect.bisect_right(self.times, time) - 1
        if row < 0:
            return 0.0
        return self._velocities[row] + self.accelerations[row] * (time - self.times[row])

    def is_finished(self, time: float) -> bool:
        """True once the last row has passed."""
        return time + time_slack(time) >= self.times[-1]

    def phases(self) -> tuple[tuple[float, float, float], ...]:
        """The stretches of non-zero command: ((start, end, acceleration), ...); a last
        non-zero row lasts to infinity."""
        ends = (*self.times[1:], math.inf)
        return tuple(
            (t, end, a) for t, end, a in zip(self.times, ends, self.accelerations) if a != 0.0
        )

    @property
    def duration(self) -> float:
        """Time of the last row, s."""
        return self.times[-1]


def go_stops(moves, stand: float, start: float = 0.0) -> CommandTable:
    """Go-stops one after the other, ``stand`` s at rest between them.

    ``moves``: :class:`Manoeuvre` objects or :class:`CommandTable` objects, each
    starting at its own t = 0; each is shifted to start ``stand`` after the
    previous one's last row.
    """
    rows: list[tuple[float, float]] = []
    offset = start
    for move in moves:
        table = move if isinstance(move, CommandTable) else move.table()
        for t, a in zip(table.times, table.accelerations):
            if rows and abs(rows[-1][0] - (offset + t)) <= TIME_RESOLUTION:
                rows[-1] = (rows[-1][0], a)
            else:
                rows.append((offset + t, a))
        offset += table.duration + stand
    return CommandTable(tuple(t for t, _ in rows), tuple(a for _, a in rows))


def ramped_move(
    acceleration: float,
    ramp: float,
    braking: float,
    braking_hold: float,
    cruise: float,
    stairs: int = 10,
) -> CommandTable:
    """A jerk-limited go-stop: each change of acceleration a ramp of ``ramp`` s.

    The ramps are staircases of ``stairs`` steps (the command is piecewise
    constant), step i of a ramp from 0 to a at a (i + 1/2) / N: the same
    velocity change a T_r / 2 as the ramp. The move ramps to a, holds it, ramps
    to 0, cruises ``cruise`` s, ramps to -a_b, holds it ``braking_hold`` s and
    ramps to 0; the acceleration's hold T_a makes it stop:

    .. math:: a (T_r + T_a) = a_b (T_r + T_b)

    Parameters
    ----------
    acceleration, braking : float
        a and a_b > 0, m/s^2 (a negative a reverses).
    ramp, braking_hold, cruise : float
        T_r > 0, T_b >= 0, cruise >= 0, s.
    stairs : int
        N >= 1, steps per ramp.

    >>> move = ramped_move(0.8, 0.5, 1.2, 1.0, 2.0)
    >>> abs(move.velocity_at(move.duration)) < 1e-12
    True
    """
    check_finite("acceleration", acceleration, "m/s2")
    check_finite("braking", braking, "m/s2")
    if acceleration == 0.0 or braking <= 0.0 or ramp <= 0.0 or stairs < 1:
        raise ParameterError(
            f"ramped_move: acceleration = {acceleration!r} m/s2 and braking = {braking!r} m/s2 "
            f"must be non-zero and > 0, ramp = {ramp!r} s > 0, stairs = {stairs!r} >= 1"
        )
    check_nonnegative("braking_hold", braking_hold, "s")
    check_nonnegative("cruise", cruise, "s")
    sign = 1.0 if acceleration > 0.0 else -1.0
    a, b = abs(acceleration), braking
    hold = b * (ramp + braking_hold) / a - ramp  # T_a from the equation above
    if hold < 0.0:
        raise ParameterError(
            f"ramped_move: braking {b!r} m/s2 for {braking_hold!r} s stops the truck before "
            f"the ramps to {a!r} m/s2 end: brake longer"
        )
    dt = ramp / stairs
    up = [(i + 0.5) / stairs for i in range(stairs)]
    rows: list[tuple[float, float]] = []
    start = 0.0
    for level, duration in ((a, hold), (-b, braking_hold)):
        # times from the phase's start (rounded to 1e-12 s), not a running sum
        rows += [(round(start + i * dt, 12), sign * level * f) for i, f in enumerate(up)]
        rows.append((round(start + ramp, 12), sign * level))
        down = start + ramp + duration
        if rows[-1][0] == round(down, 12):  # a hold of 0 s: the ramp down follows at once
            rows.pop()
        rows += [(round(down + i * dt, 12), sign * level * f) for i, f in enumerate(up[::-1])]
        rows.append((round(down + ramp, 12), 0.0))
        start = down + ramp + cruise
    return CommandTable(tuple(r[0] for r in rows), tuple(r[1] for r in rows))


#: The joystick's braking lasts a whole number of this, s (:func:`joystick_walk`).
BRAKE_GRID = 0.01


def joystick_walk(
    seed: int, moves: int, walk: float, stand: float, step: float = 0.1, jump: float = 0.25
) -> CommandTable:
    """A noisy joystick: ``moves`` random walks of the acceleration, each braked to rest.

    Each move holds a_k for ``step`` s, a_{k+1} = clip(a_k + u_k, -1, 1) m/s^2 with
    u_k uniform in [-jump, jump] (Python's :class:`random.Random` of ``seed``: the
    same numbers on every machine), for ``walk`` s from a_0 = 0; then the driver
    brakes for T_b = |v| / 0.8 s rounded up to :data:`BRAKE_GRID`, at -v / T_b
    (at most 0.8 m/s^2), which brings the velocity v the walk left to zero, and
    stands ``stand`` s. Every value lies within +-1 m/s^2.

    >>> table = joystick_walk(7, 2, 2.0, 3.0)
    >>> abs(table.velocity_at(table.duration)) < 1e-9, max(map(abs, table.accelerations)) <= 1
    (True, True)
    """
    draw = random.Random(seed)
    rows: list[tuple[float, float]] = []
    start, brake, count = 0.0, 0.8, round(walk / step)
    for _ in range(moves):
        a, v = 0.0, 0.0
        times = [round(start + i * step, 12) for i in range(count + 1)]
        for i in range(count):
            a = min(max(a + draw.uniform(-jump, jump), -1.0), 1.0)
            rows.append((times[i], a))
            v += a * (times[i + 1] - times[i])  # the table's own durations
        t = times[-1]
        if v != 0.0:
            # at most ``brake``, for a whole number of 10 ms: every row stays on the
            # grids of 0.5, 1 and 2 ms steps, so a run's command stops exactly
            duration = math.ceil(abs(v) / brake / BRAKE_GRID) * BRAKE_GRID
            rows.append((t, -v / duration))
            t = round(t + duration, 12)
        rows.append((t, 0.0))
        start = t + stand
    return CommandTable(tuple(r[0] for r in rows), tuple(r[1] for r in rows))


#: The seed's go-stop (module docstring): 0.5 m/s^2 for 2 s, braking 5.49-7.49 s.
SEED = Manoeuvre()
#: Harsher driving (issue 22's measurement): 1.0 m/s^2 for 1 s, braking at
#: 1.0 m/s^2 for 1 s from 5.49 s.
HARSH = Manoeuvre(
    acceleration=1.0, acceleration_duration=1.0, deceleration=1.0, braking_duration=1.0
)
#: Two seed go-stops with a 0.2 s stand between them (the second starts at 7.69 s).
DOUBLE = go_stops((SEED, SEED), stand=0.2)
#: A 60 s warehouse cycle: pull out of an aisle, drive to a rack, a short
#: repositioning, reverse back, and a last hop, with 7 s at rest between the
#: moves (accelerations 0.3 to 0.8 m/s^2, braking 0.4 to 1.0 m/s^2); the last
#: stop is at 53.4 s.
WAREHOUSE = go_stops(
    (
        Manoeuvre(0.6, 0.0, 2.0, 0.8, 4.0, 1.5),
        Manoeuvre(0.8, 0.0, 1.5, 1.0, 6.0, 1.2),
        Manoeuvre(0.3, 0.0, 1.0, 0.4, 1.5, 0.75),
        Manoeuvre(-0.5, 0.0, 2.0, -0.6, 5.0, 5.0 / 3.0),
        Manoeuvre(0.4, 0.0, 1.0, 0.5, 2.0, 0.8),
    ),
    stand=7.0,
    start=1.0,
)
#: A jerk-limited warehouse cycle: out at 0.8 m/s^2 and back, every change of
#: acceleration a 0.5 s ramp (:func:`ramped_move`), braking at 1.2 m/s^2 held 1 s,
#: 2 s cruising, 6 s at rest between the two moves; stops at 7.75 and 20.5 s.
JERK_LIMITED = go_stops(
    (ramped_move(0.8, 0.5, 1.2, 1.0, 2.0), ramped_move(-0.8, 0.5, 1.2, 1.0, 2.0)),
    stand=6.0,
    start=1.0,
)
#: Inching: three moves of 0.6 m/s^2 for 0.15 s braked at 0.6 m/s^2 for 0.15 s
#: (13.5 mm each), 1.5 s at rest between them; stops at 1.3, 3.1 and 4.9 s.
INCHING = go_stops((Manoeuvre(0.6, 0.0, 0.15, 0.6, 0.15, 0.15),) * 3, stand=1.5, start=1.0)
#: A noisy joystick (:func:`joystick_walk`, seed 2024): three 3 s random walks of
#: the acceleration within +-1 m/s^2 (0.1 s holds, jumps of up to 0.25 m/s^2),
#: each braked to rest at 0.8 m/s^2, 6 s at rest after each.
JOYSTICK = joystick_walk(2024, moves=3, walk=3.0, stand=6.0)
#: Manoeuvres by name (``--manoeuvre NAME``).
NAMED: dict[str, Manoeuvre | CommandTable] = {
    "seed": SEED,
    "harsh": HARSH,
    "double": DOUBLE,
    "warehouse": WAREHOUSE,
    "jerk_limited": JERK_LIMITED,
    "joystick": JOYSTICK,
    "inching": INCHING,
}
