"""A sway controller never moves the truck on its own: after every stop the truck stands
where the driver's command puts it (cosim.metrics, "truck at rest").

References:
- the driver's command integrated twice (``cosim.metrics.command_position``, the command
  held over each step as the Operator plays it): where a rigid truck driven by it alone
  stands; the tractor's recorded position is compared with it, and its recorded
  velocity with 0, at the end of each scored stand (stands of at least 2 s);
- tolerances :data:`cosim.metrics.REST_SPEED` (1 mm/s) and
  :data:`cosim.metrics.REST_POSITION` (10 mm): well above what a settled sway leaves
  (g/m_t times a residual deflection of a few micrometres) and the grid's rounding of
  the command's switches (h sum |delta a|, 1 ms), well below the creep a force limit
  that keeps its clipped impulse leaves (the scheduled dashpot without its impulse
  return, ``return_frequency = 0``: 123 mm off after the jerk-limited cycle and 180 mm
  after harsh, 215 mm/s after the joystick profile, measured with ``cosim run
  --manoeuvre ... --set controller.return_frequency=0``; test below);
- a creeping truck, constructed: a rigid truck driven by the seed's command plus a
  bias of 2 mm/s^2 over its first second (2 mm/s left after the stop): the metric
  marks it not at rest, and the same truck without the bias at rest.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.api import simulate
from cosim.metrics import (
    REST_POSITION,
    REST_SPEED,
    SwayReference,
    command_position,
    compute_metrics,
)
from cosim.scenarios import command_stops
from cosim.variants import variant_names
from mastsway.manoeuvre import NAMED

#: The schedule's corners (Table A2's range) and the seed's default point (None).
CORNERS = [("180in", "0lb"), ("180in", "3000lb"), ("360in", "0lb"), ("360in", "3000lb")]
#: The profiles the benchmark had not seen (mastsway.manoeuvre).
NEW = ("jerk_limited", "joystick", "inching")


def run_at_rest(variant: str, manoeuvre: str, point, build_dir):
    """The run's metrics, its last stand 6 s long, as the new profiles' stands: 3 s after
    the harsh stop the plain dashpot's sway (zeta 0.36) still swings the tractor at
    (g/m_t) y, 1.2-1.9 mm/s at 360 in, which is sway being damped, not creep."""
    stop = math.ceil(command_stops(NAMED[manoeuvre])[-1] + 6.0)
    height, payload = point if point else (None, None)
    sim = simulate(variant, manoeuvre=manoeuvre, fork_height=height, payload=payload,
                   stop=stop, build=build_dir)
    return sim.run.metrics


def check_at_rest(metrics, what: str):
    scored = [s for s in metrics.stops if s["measured"]]
    assert scored, what
    for s in scored:
        where = f"{what}, stop at {s['release_time']:.2f} s"
        assert abs(s["rest_speed"]) <= REST_SPEED, (where, s["rest_speed"])
        assert abs(s["rest_position_error"]) <= REST_POSITION, (where, s["rest_position_error"])
        assert s["at_rest"], where
    assert metrics.at_rest, what


@pytest.mark.parametrize("variant", variant_names())
def test_every_variant_stands_after_inching(build_dir, variant):
    # the short moves where a clipped force left the scheduled dashpot rolling
    check_at_rest(run_at_rest(variant, "inching", None, build_dir), variant)


#: What is left, strict expected failures: the findings the tests hold until a fix lands.
#:
#: The dashpot gives back what its force limit withheld (its impulse return,
#: ``mastsway.dashpot.ImpulseReturn``): every dashpot on the exact velocities stands.
#: observer_dashpot, the same dashpot on the observer's estimates, counts its law's
#: impulse from the estimated deflection (``impulse_reference_source = 1``: the velocity
#: estimates' difference does not integrate to it, and it crept 1-1.3 mm/s, up to 57 mm
#: after the warehouse cycle). What it leaves is the estimate's own offset at rest (the
#: accelerometer's bias still being learnt, 20-100 um of deflection): 0.1-0.7 mm/s, and
#: a position error that grows over a run, 3-12 mm; over the joystick profile's 30 s
#: it passes 10 mm (10.8 mm at the default point; 10.1 and 12.1 mm at 360 in, measured
#: over the corners of the long test). (observer_lqg crept 1 mm/s, 12 mm after harsh:
#: its shaper, read a step late, held the first command a step longer; fixed with the
#: shaper's input_timing = 1.)
LEFT = {("observer_dashpot", "joystick")}
#: At the schedule's corners (the long tier, not strict: the corners differ).
LEFT_LONG = LEFT


def cases(variants, manoeuvres, left=LEFT, strict=True):
    return [pytest.param(v, m, marks=pytest.mark.xfail(
                strict=strict, reason="a net impulse of the controller leaves a creep (LEFT)"))
            if (v, m) in left else (v, m) for v in variants for m in manoeuvres]


@pytest.mark.parametrize(("variant", "manoeuvre"),
                         cases(["dashpot_scheduled", "observer_dashpot"], sorted(NAMED)))
def test_the_limited_dashpots_stand_after_every_manoeuvre(build_dir, variant, manoeuvre):
    check_at_rest(run_at_rest(variant, manoeuvre, None, build_dir), f"{variant}, {manoeuvre}")


@pytest.mark.long
@pytest.mark.parametrize("point", [None, *CORNERS],
                         ids=lambda p: "default" if p is None else "-".join(p))
@pytest.mark.parametrize(("variant", "manoeuvre"),
                         cases(variant_names(), sorted(NAMED), LEFT_LONG, strict=False))
def test_every_variant_stands_after_every_manoeuvre_at_every_corner(build_dir, variant,
                                                                    manoeuvre, point):
    check_at_rest(run_at_rest(variant, manoeuvre, point, build_dir),
                  f"{variant}, {manoeuvre}, {point or 'default'}")


@pytest.mark.parametrize("manoeuvre", ["harsh", "joystick"])
def test_without_its_impulse_return_the_limited_dashpot_leaves_the_truck_off(build_dir,
                                                                             manoeuvre):
    # the finding the return fixes, so that the test above is seen to be able to fail:
    # at the default point the clipped impulse leaves the truck 180 mm off after harsh
    # and rolling at 215 mm/s after the joystick profile
    stop = math.ceil(command_stops(NAMED[manoeuvre])[-1] + 6.0)
    off = simulate("dashpot_scheduled", manoeuvre=manoeuvre, stop=stop, build=build_dir,
                   set={"controller.return_frequency": 0.0}).run.metrics
    assert off.at_rest is False
    speed, position = (0.0, 0.180) if manoeuvre == "harsh" else (0.215, None)
    assert abs(off.rest_speed) == pytest.approx(speed, abs=2e-3)
    if position is not None:
        assert abs(off.rest_position_error) == pytest.approx(position, abs=2e-3)


def rigid_truck(bias: float):
    """A rigid truck (no sway) driven by the seed's command plus ``bias`` m/s^2 over
    the first second: time, command, velocity, position."""
    t = np.arange(0, 12001) * 1e-3
    seed = NAMED["seed"]
    a = np.array([seed.acceleration_at(x) for x in t])
    pushed = a + np.where(t < 1.0, bias, 0.0)
    v = np.concatenate(([0.0], np.cumsum(pushed[:-1] * 1e-3)))
    x = command_position(t, pushed)
    return t, a, v, x


REFERENCE = SwayReference(7.49, 9.0, 0.05, 0.5 / 81.0, 0.5, 3000.0, 9.0)


@pytest.mark.parametrize("bias", [0.0, 2e-3])
def test_the_metric_marks_a_creeping_truck_not_at_rest(bias):
    t, a, v, x = rigid_truck(bias)
    zero = np.zeros_like(t)
    m = compute_metrics(t, zero, zero, REFERENCE, driver_command=a, tractor_velocity=v,
                        tractor_position=x)
    (stop,) = m.stops
    assert stop["rest_speed"] == pytest.approx(bias * 1.0, abs=1e-12)
    # 2 mm/s for the 4.51 s from 7.49 s to 12 s, plus what it gathered before: 2e-3 (12 - 0.5)
    assert stop["rest_position_error"] == pytest.approx(bias * (12.0 - 0.5), abs=1e-9)
    assert m.at_rest is (bias == 0.0) and stop["at_rest"] is (bias == 0.0)
    assert m.rest_speed == pytest.approx(abs(bias), abs=1e-12)
    # without the tractor's record there is no verdict, and the old figures are the same
    plain = compute_metrics(t, zero, zero, REFERENCE, driver_command=a)
    assert plain.at_rest is None and "at_rest" not in plain.stops[0]
    assert plain.as_dict().items() <= {**m.as_dict(), "rest_speed": None,
                                       "rest_position_error": None, "at_rest": None}.items()


def test_an_open_loop_truck_with_a_biased_command_is_not_at_rest(build_dir):
    # the plant fed a command that leaves 2 mm/s: the driver's command (what the metric
    # integrates) is the table without the bias, the plant gets the bias too
    m = run_at_rest("open_loop", "seed", None, build_dir)
    assert m.at_rest
    biased = simulate("open_loop", manoeuvre="seed", stop=11.0, build=build_dir,
                      set={"plant.initial_tractor_velocity": 2e-3})
    bm = biased.run.metrics
    assert not bm.at_rest
    assert bm.stops[0]["rest_speed"] == pytest.approx(2e-3, rel=1e-6)
