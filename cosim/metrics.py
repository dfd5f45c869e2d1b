r"""Figures of merit of one run: how much the mast sways, the same for every variant.

Every figure is measured against what does not depend on the controller:
the plant's sway mode (a :class:`SwayReference`) and the driver's command,
recorded in the run. Each *stop* of that command (the end of a stretch of
non-zero command that leaves the truck at rest; :func:`stops`) is a
*release*, with its braking deflection a / w_n^2 (a the largest |command| of
the move it ends) and its stand (until the next move or the end of the run);
residual and settling are measured per stop and reported as the worst over
the stops whose stand lasts at least :data:`RESIDUAL_DELAY`. So one band and
one instant serve every controller at a point, and a controller cannot look
better by lowering its own peak or by ending the command later. (Without a
recorded command, the reference's own release time and braking deflection
are used: a free decay, or a caller that knows them.)

Release and delay (one definition for every variant)
----------------------------------------------------
release
    The end of the driver's command: the instant the operator's command
    makes its last change of a move and the truck is to stand. It is read
    from the command that reaches the plant, followed back through every
    component that only passes it on or reshapes it (a ``TractionDrive``'s
    command input, an ``InputShaper``'s command input) to the driver's
    command, so a command played by the Operator or built outside it counts
    alike, and a shaper's release is the operator's, as is ``observer_lqg``'s
    (whose feedforward is a ZV shaper).
settling, residual
    Measured from that release, for every variant: whatever a controller does
    after the driver's release, a shaper finishing its command included, is
    inside its settling time. The operator waits the settling time, nothing
    on top.
delay (``command_end_delay``)
    How much later the command the plant received (a shaper's output) makes
    its last change than the driver's command, s: an informational column
    that says how much of the settling a shaper's own delay takes; it is
    never added to the settling.

Definitions (SI units; README's "Metrics" table repeats them)
-------------------------------------------------------------
residual amplitude
    The free-vibration amplitude of the sway mode about the static
    deflection y_s, at t_r = release + 2 s:

    .. math:: A_r = \sqrt{x^2 + \left(\frac{\dot x + \sigma x}{\omega_d}\right)^2},
              \quad x = y(t_r) - y_s,

    sigma = zeta w, w_d = w sqrt(1 - zeta^2), w and zeta of the plant's sway
    mode in its drive mode. For a damped free vibration
    x = A e^{-sigma t} cos(w_d t + phi) this is A e^{-sigma t_r} whatever
    phi (the sigma x term makes it exact with damping; without damping it is
    sqrt(y^2 + (y'/w_d)^2)). y_s = -a(t_r) / w_n^2 for the acceleration
    command a the plant received at t_r (a shaper's may still run; zero once
    the truck stands). Reported in m, in %
    of the braking deflection and (by the benchmark) in % of the open loop at
    the same point.
braking deflection
    a / w_n^2: the deflection the braking deceleration a holds the mast at,
    with w_n the clamped (braked-truck) sway frequency; a is the larger of the
    operator's acceleration and deceleration.
settling time
    From release until |y| stays inside the band 5% of the braking
    deflection for the rest of the stand (``inf`` if it is outside at the
    end); the same band for every controller at a point. (A run without a
    command, such as a free decay, has no braking deflection; its band is 5%
    of its own peak.)
peak deflection
    max |y| over the run. No controller here lowers it much below the
    quasi-static braking deflection, which the acceleration itself demands.
max deflection after release
    max |y| from release on: the figure this project called "residual" before;
    it is mostly the braking deflection still present at release, not sway.
peak corrective acceleration
    max |F_c| / m_t, F_c the force a controller adds through the drive and
    m_t the mass it accelerates (the plant's tractor mass).
peak controller force, peak stroke
    max |F| of the controller (dashpot drive force or proof-mass generator),
    max |stroke| of the proof mass.
command end delay
    The delay above: how much later the shaped command makes its last change
    than the driver's command, s (inside the settling, never added to it).
peak command change
    max |a_shaped - a_command|: the largest change a shaper makes, m/s^2.
truck at rest (``rest_speed``, ``rest_position_error``, ``at_rest``)
    A sway controller must never move the truck on its own. At the end of each
    stop's stand (its scoring window) the tractor's own velocity v_t and its
    position error against the driver's command integrated twice,

    .. math:: e_x = x_t - \left(x_t(0) + v_t(0)\, t + \int_0^t\!\int_0^s a(u)\,du\,ds\right)

    (the command held over each step, as played), are reported; the stop is at
    rest when |v_t| <= :data:`REST_SPEED` and |e_x| <= :data:`REST_POSITION`.
    The run's verdict is over the stops whose stand lasts at least
    :data:`RESIDUAL_DELAY` (the scored ones), and its figures the worst there.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

#: Time after release at which the residual amplitude is measured, s.
RESIDUAL_DELAY = 2.0
#: Settling band as a fraction of the braking deflection.
SETTLING_BAND = 0.05
#: Largest |tractor velocity| at the end of a stand of a truck at rest, m/s.
REST_SPEED = 1e-3
#: Largest |tractor position - the command's| there, m.
REST_POSITION = 0.01


@dataclass(frozen=True)
class SwayReference:
    """The operating point's properties that every metric is measured against.

    Attributes
    ----------
    release_time : float
        End of the operator's last command, s.
    sway_frequency : float
        w, undamped angular frequency of the plant's sway mode in its drive
        mode, rad/s.
    sway_damping_ratio : float
        zeta of that mode.
    braking_deflection : float
        a / w_n^2, m (module docstring).
    braking_acceleration : float
        a, m/s^2.
    control_mass : float
        m_t, kg: the mass a force through the drive accelerates.
    """

    release_time: float
    sway_frequency: float
    sway_damping_ratio: float
    braking_deflection: float
    braking_acceleration: float
    control_mass: float
    #: w_n, rad/s: the clamped (braked-truck) sway frequency, for a / w_n^2 per stop
    clamped_frequency: float | None = None

    @property
    def evaluation_time(self) -> float:
        """t_r = release + 2 s, where the residual amplitude is measured."""
        return self.release_time + RESIDUAL_DELAY

    @property
    def band(self) -> float:
        """Half-width of the settling band, m (0 for a run without a command)."""
        return SETTLING_BAND * self.braking_deflection


@dataclass(frozen=True)
class Metrics:
    """Figures of merit of one run (module docstring); ``None`` where not applicable.

    Attributes
    ----------
    residual_amplitude : float or None
        m, at release + 2 s; None if the run stops before.
    residual_percent_of_braking : float or None
        100 residual_amplitude / braking_deflection, %.
    settling_time : float or None
        s after release; inf if not settled by the end; None if the run stops
        before release.
    peak_deflection : float
        m.
    max_deflection_after_release : float or None
        m.
    peak_corrective_acceleration, peak_controller_force, peak_stroke : float or None
        m/s^2, N, m.
    command_end_delay, peak_command_change : float or None
        s, m/s^2 (shapers).
    braking_deflection, release_time : float
        Of the worst stop (m, s).
    stop_count, measured_stops : int
        Stops of the command, and those with a stand of at least
        :data:`RESIDUAL_DELAY` (the ones the worst is taken over).
    stops : tuple of dict
        Per stop: release_time, stand_end, braking_acceleration,
        braking_deflection, residual_amplitude, residual_percent_of_braking,
        settling_time, max_deflection_after_release, measured, stopped and,
        with the tractor's record, rest_speed (m/s), rest_position_error (m)
        and at_rest (not in :meth:`as_dict`, whose values are scalars).
    rest_speed, rest_position_error : float or None
        The largest |v_t| and |e_x| at the ends of the scored stands, m/s and m
        (module docstring, "truck at rest"); None without the tractor's record.
    at_rest : bool or None
        Whether every scored stop ends with the truck at rest.
    """

    residual_amplitude: float | None
    residual_percent_of_braking: float | None
    settling_time: float | None
    peak_deflection: float
    max_deflection_after_release: float | None
    peak_corrective_acceleration: float | None
    peak_controller_force: float | None
    peak_stroke: float | None
    command_end_delay: float | None
    peak_command_change: float | None
    braking_deflection: float
    release_time: float
    stop_count: int = 1
    measured_stops: int = 1
    stops: tuple = ()
    rest_speed: float | None = None
    rest_position_error: float | None = None
    at_rest: bool | None = None

    def as_dict(self) -> dict:
        """The scalar figures (a benchmark row, ``--json``'s top level)."""
        out = asdict(self)
        out.pop("stops")
        return out


def free_vibration_amplitude(
    deflection: float, deflection_rate: float, frequency: float, damping_ratio: float
) -> float:
    """A = sqrt(x^2 + ((x' + sigma x) / w_d)^2) (module docstring), m.

    Parameters
    ----------
    deflection, deflection_rate : float
        x (m) and x' (m/s) about the static deflection.
    frequency : float
        w > 0, rad/s.
    damping_ratio : float
        0 <= zeta < 1.

    Examples
    --------
    >>> import math
    >>> w, z, A = 4.0, 0.05, 0.01
    >>> s, wd = z * w, w * math.sqrt(1 - z * z)
    >>> t, phi = 1.3, 0.7
    >>> x = A * math.exp(-s * t) * math.cos(wd * t + phi)
    >>> v = -A * math.exp(-s * t) * (s * math.cos(wd * t + phi) + wd * math.sin(wd * t + phi))
    >>> round(free_vibration_amplitude(x, v, w, z) / (A * math.exp(-s * t)), 12)
    1.0
    """
    sigma = damping_ratio * frequency
    wd = frequency * math.sqrt(1.0 - damping_ratio * damping_ratio)
    return math.hypot(deflection, (deflection_rate + sigma * deflection) / wd)


def settling_time(
    time: np.ndarray, deflection: np.ndarray, start: float, band: float
) -> float | None:
    """Time from ``start`` until |y| stays within ``band`` to the end, s.

    0 if it never leaves the band after ``start``; inf if it is outside at
    the last sample; None if the record ends before ``start``.
    """
    after = time >= start - 1e-9
    if not np.any(after):
        return None
    outside = np.nonzero(after & (np.abs(deflection) > band))[0]
    if outside.size == 0:
        return 0.0
    if outside[-1] == time.size - 1:
        return math.inf
    return max(float(time[outside[-1] + 1] - start), 0.0)


def _last_change(time: np.ndarray, signal: np.ndarray) -> float:
    scale = max(1.0, float(np.max(np.abs(signal))))
    (changes,) = np.nonzero(np.abs(np.diff(signal)) > 1e-12 * scale)
    return float(time[changes[-1] + 1]) if changes.size else float(time[0])


def _peak(signal) -> float | None:
    return None if signal is None else float(np.max(np.abs(signal)))


@dataclass(frozen=True)
class Stop:
    """A release of the drive command that leaves the truck at rest.

    ``release``: the end of the move's last non-zero command, s; ``stand_end``:
    where the next move starts (or the run ends), s; ``acceleration``: the
    largest |command| of the move, m/s^2; ``stopped``: the command's velocity
    is zero there (False for a command that does not stop: then the last
    release counts, as "the end of the command").
    """

    release: float
    stand_end: float
    acceleration: float
    stopped: bool = True


def rest_tolerance(step: float, command_changes: float) -> float:
    """How far from zero the sampled command's velocity may end a move and still stop it, m/s.

    ``h sum |delta a|`` (plus 1e-9 m/s for rounding): a command whose switches
    fall between communication points is played from the first point at or
    after each switch (:mod:`mastsway.manoeuvre`), so each change delta a acts
    up to one step h late and moves the velocity the sampled command gives by
    up to |delta a| h. The warehouse manoeuvre's 4th braking lasts 5/3 s:
    off a 1 ms grid it leaves about 2e-4 m/s, inside h sum |delta a| =
    1e-3 (0.5 + 0.5 + 0.6 + 0.6) = 2.2e-3 m/s; a truck left cruising (1.2 m/s
    after 2 s at 0.6 m/s^2) is far outside it.

    Parameters
    ----------
    step : float
        h, the largest communication step of the move, s.
    command_changes : float
        sum |delta a| over the move's changes of command (into and out of
        every phase), m/s^2.

    >>> round(rest_tolerance(1e-3, 2.2), 12)
    0.002200001
    """
    return step * command_changes + 1e-9


def stops(time, command) -> list[Stop]:
    """The stops of a piecewise-constant command sampled at ``time`` (held over each step).

    A release is the first sample of a zero stretch after a non-zero one
    (|a| <= 1e-12 max|a| counts as zero); it is a stop where the velocity the
    command gives a rigid truck since the previous stop (or the start), the
    sum of a_k (t_{k+1} - t_k), is zero within :func:`rest_tolerance` of the
    move (its largest step, the sum of its changes |a_{k+1} - a_k|): a stop is
    found whatever the step, a switch on the grid or not. A command without a
    stop gives its last release (not stopped); one that never changes, none.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(0, 10.01, 0.01)
    >>> a = np.where(t < 2, 0.5, 0.0) - np.where((t >= 5) & (t < 7), 0.5, 0.0)
    >>> [(round(s.release, 2), round(s.stand_end, 2), s.acceleration) for s in stops(t, a)]
    [(7.0, 10.0, 0.5)]
    """
    time = np.asarray(time, dtype=float)
    a = np.asarray(command, dtype=float)
    if a.size == 0 or time.shape != a.shape:
        raise ValueError("time and command must be non-empty arrays of one length")
    peak = float(np.max(np.abs(a)))
    if peak == 0.0:
        return []
    moving = np.abs(a) > 1e-12 * peak
    steps = np.diff(time)
    velocity = np.concatenate(([0.0], np.cumsum(a[:-1] * steps)))
    changes = np.concatenate(([abs(a[0])], np.abs(np.diff(a))))  # a_0 - 0: the first change
    (releases,) = np.nonzero(moving[:-1] & ~moving[1:])
    releases = releases + 1
    (starts,) = np.nonzero(~moving[:-1] & moving[1:])
    starts = starts + 1
    if moving[0]:
        starts = np.concatenate(([0], starts))
    out, move_start, rest = [], 0, 0  # rest: the sample of the last stop (the truck at rest)
    for index in releases:
        r = int(index)
        later = starts[starts > r]
        stand_end = int(later[0]) if later.size else time.size - 1
        h = float(np.max(steps[rest:r])) if r > rest else 0.0
        tolerance = rest_tolerance(h, float(np.sum(changes[rest + 1 if rest else 0 : r + 1])))
        if abs(velocity[r] - velocity[rest]) <= tolerance:
            out.append(
                Stop(
                    float(time[r]),
                    float(time[stand_end]),
                    float(np.max(np.abs(a[move_start:r]))),
                )
            )
            move_start, rest = stand_end, r
    if not out and releases.size:  # no stop: the end of the last command
        last = int(releases[-1])
        out.append(Stop(float(time[last]), float(time[-1]), peak, stopped=False))
    return out


def command_position(time, command, position0: float = 0.0, velocity0: float = 0.0):
    """Where the command alone puts the truck, m: x_0 + v_0 t plus the command
    integrated twice, each a_k held from t_k to t_{k+1} (exact for that hold).

    >>> import numpy as np
    >>> [float(x) for x in command_position(np.array([0.0, 1.0, 2.0]), np.array([1.0, 0.0, 0.0]))]
    [0.0, 0.5, 1.5]
    """
    time = np.asarray(time, dtype=float)
    a = np.asarray(command, dtype=float)
    h = np.diff(time)
    velocity = np.concatenate(([velocity0], velocity0 + np.cumsum(a[:-1] * h)))
    steps = velocity[:-1] * h + 0.5 * a[:-1] * h * h
    return np.concatenate(([position0], position0 + np.cumsum(steps)))


def _rest_figures(time, truck, stop: Stop) -> dict:
    """The tractor's velocity and position error at the end of ``stop``'s stand."""
    if truck is None:
        return {}
    velocity, error = truck
    end = int(np.searchsorted(time, stop.stand_end - 1e-9))
    end = min(end, time.size - 1)
    speed, offset = float(velocity[end]), float(error[end])
    return {
        "rest_speed": speed,
        "rest_position_error": offset,
        "at_rest": abs(speed) <= REST_SPEED and abs(offset) <= REST_POSITION,
    }


def _stop_figures(time, y, v, applied, reference: SwayReference, stop: Stop, w_n2: float):
    """Residual, settling and the largest deflection of one stop (module docstring)."""
    deflection = stop.acceleration / w_n2 if w_n2 > 0 else 0.0
    band = SETTLING_BAND * deflection
    t_r = stop.release + RESIDUAL_DELAY
    measured = t_r <= stop.stand_end + 1e-9
    residual = None
    if measured:
        y_r, v_r = float(np.interp(t_r, time, y)), float(np.interp(t_r, time, v))
        a_r = 0.0 if applied is None else float(np.interp(t_r, time, applied))
        residual = free_vibration_amplitude(
            y_r + a_r / w_n2, v_r, reference.sway_frequency, reference.sway_damping_ratio
        )
    inside = (time >= stop.release - 1e-9) & (time <= stop.stand_end + 1e-9)
    settle = settling_time(time[inside], y[inside], stop.release, band)
    return {
        "release_time": stop.release,
        "stand_end": stop.stand_end,
        "braking_acceleration": stop.acceleration,
        "braking_deflection": deflection,
        "residual_amplitude": residual,
        "residual_percent_of_braking": None
        if residual is None or deflection == 0.0
        else 100.0 * residual / deflection,
        "settling_time": settle,
        "max_deflection_after_release": float(np.max(np.abs(y[inside]))),
        "measured": measured,
        "stopped": stop.stopped,
    }


def _truck(time, tractor_velocity, tractor_position, command):
    """(v_t, e_x) arrays, or None without the tractor's record or a command."""
    if tractor_velocity is None or tractor_position is None or command is None:
        return None
    v_t = np.asarray(tractor_velocity, dtype=float)
    x_t = np.asarray(tractor_position, dtype=float)
    if v_t.shape != time.shape or x_t.shape != time.shape:
        raise ValueError("tractor_velocity and tractor_position must have the length of time")
    expected = command_position(time, command, float(x_t[0]), float(v_t[0]))
    return v_t, x_t - expected


def compute_metrics(
    time,
    deflection,
    deflection_rate,
    reference: SwayReference,
    corrective_force=None,
    corrective_acceleration=None,
    controller_force=None,
    stroke=None,
    command=None,
    shaped_command=None,
    plant_command=None,
    driver_command=None,
    tractor_velocity=None,
    tractor_position=None,
) -> Metrics:
    """Compute :class:`Metrics` for one run.

    Parameters
    ----------
    time, deflection, deflection_rate : array
        s, m, m/s, same length.
    reference : SwayReference
        The operating point.
    corrective_force : array, optional
        N, the force a controller adds through the drive.
    corrective_acceleration : array, optional
        m/s^2, the controllers' share of what a drive delivered (a
        ``TractionDrive``'s output); with it, the peak corrective acceleration
        is its peak, not a force divided by the tractor mass.
    controller_force, stroke : array, optional
        N and m.
    command, shaped_command : array, optional
        m/s^2: the operator's acceleration command and what the plant gets
        from a shaper (the command end delay and the peak command change).
    plant_command : array, optional
        m/s^2: the tractor acceleration the plant was commanded, as recorded (a
        shaper's output; before a drive's correction): the static deflection at
        release + 2 s. Given, and without ``driver_command``, its stops are the
        releases; with neither, the reference's release time and braking
        deflection are used.
    driver_command : array, optional
        m/s^2: the driver's command (before any shaper: module docstring,
        "release"). Its stops (:func:`stops`) are the releases, stands and
        braking deflections.
    tractor_velocity, tractor_position : array, optional
        m/s and m, the plant's tractor: whether each stop leaves the truck at
        rest where the driver's command puts it (module docstring, "truck at
        rest").

    Raises
    ------
    ValueError
        For arrays of different lengths, empty ones, or non-finite values.
    """
    time = np.asarray(time, dtype=float)
    y = np.asarray(deflection, dtype=float)
    v = np.asarray(deflection_rate, dtype=float)
    if time.size == 0 or y.shape != time.shape or v.shape != time.shape:
        raise ValueError(
            "time, deflection and deflection_rate must be non-empty arrays of one length"
        )
    if not (np.all(np.isfinite(y)) and np.all(np.isfinite(v))):
        raise ValueError("deflection contains NaN or infinity")
    delay = change = None
    corrective = _peak(corrective_force)
    corrective_acc = _peak(corrective_acceleration)
    if command is not None and shaped_command is not None:
        command, shaped_command = np.asarray(command), np.asarray(shaped_command)
        delay = _last_change(time, shaped_command) - _last_change(time, command)
        change = float(np.max(np.abs(shaped_command - command)))
    common: dict = dict(
        peak_deflection=float(np.max(np.abs(y))),
        peak_corrective_acceleration=corrective_acc
        if corrective_acc is not None
        else None
        if corrective is None
        else corrective / reference.control_mass,
        peak_controller_force=_peak(controller_force),
        peak_stroke=_peak(stroke),
        command_end_delay=delay,
        peak_command_change=change,
    )
    releasing = plant_command if driver_command is None else driver_command
    found = [] if releasing is None else stops(time, releasing)
    if found:
        w_n2 = (
            reference.clamped_frequency**2
            if reference.clamped_frequency
            else reference.braking_acceleration / reference.braking_deflection
        )
        applied = np.asarray(releasing if plant_command is None else plant_command, float)
        truck = _truck(time, tractor_velocity, tractor_position, releasing)
        per = [
            {
                **_stop_figures(time, y, v, applied, reference, s, w_n2),
                **_rest_figures(time, truck, s),
            }
            for s in found
        ]
        chosen = [p for p in per if p["measured"]] or per
        worst = max(
            chosen,
            key=lambda p: (
                -1.0
                if p["residual_amplitude"] is None
                else p["residual_percent_of_braking"] or p["residual_amplitude"]
            ),
        )
        settle = [p["settling_time"] for p in chosen if p["settling_time"] is not None]
        return Metrics(
            residual_amplitude=worst["residual_amplitude"],
            residual_percent_of_braking=worst["residual_percent_of_braking"],
            settling_time=max(settle) if settle else None,
            max_deflection_after_release=max(p["max_deflection_after_release"] for p in chosen),
            braking_deflection=worst["braking_deflection"],
            release_time=worst["release_time"],
            stop_count=len(per),
            measured_stops=sum(p["measured"] for p in per),
            stops=tuple(per),
            rest_speed=None if truck is None else max(abs(p["rest_speed"]) for p in chosen),
            rest_position_error=None
            if truck is None
            else max(abs(p["rest_position_error"]) for p in chosen),
            at_rest=None if truck is None else all(p["at_rest"] for p in chosen),
            **common,
        )
    applied = shaped_command if shaped_command is not None else command
    t_r = reference.evaluation_time
    residual = None
    if time[-1] >= t_r - 1e-9:
        y_r, v_r = float(np.interp(t_r, time, y)), float(np.interp(t_r, time, v))
        a_r = 0.0 if applied is None else float(np.interp(t_r, time, applied))
        static = (
            -a_r * reference.braking_deflection / reference.braking_acceleration
            if reference.braking_acceleration
            else 0.0
        )
        residual = free_vibration_amplitude(
            y_r - static, v_r, reference.sway_frequency, reference.sway_damping_ratio
        )
    after = time >= reference.release_time - 1e-9
    # A run without a command (a free decay) has no braking deflection: its band
    # is then 5% of its own peak, and no percentage is given.
    has_command = reference.braking_deflection > 0.0
    band = reference.band if has_command else SETTLING_BAND * float(np.max(np.abs(y)))
    return Metrics(
        residual_amplitude=residual,
        residual_percent_of_braking=None
        if residual is None or not has_command
        else 100.0 * residual / reference.braking_deflection,
        settling_time=settling_time(time, y, reference.release_time, band),
        max_deflection_after_release=float(np.max(np.abs(y[after]))) if np.any(after) else None,
        braking_deflection=reference.braking_deflection,
        release_time=reference.release_time,
        stop_count=0 if releasing is not None else 1,
        measured_stops=0 if releasing is not None else 1,
        **common,
    )
