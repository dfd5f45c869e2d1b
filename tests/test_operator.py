"""The operator FMU gives the seed's manoeuvre, as a component with parameters.

Reference: the seed's script: u = 1 for the first 2 s (samples 1..200 at
10 ms), u = -1 from 5.49 s to 7.49 s (samples 550..750), scaled to 0.5 m/s^2.
"""

import numpy as np
import pytest

from cosim.master import ComponentSpec, System, cosimulate
from mastsway.manoeuvre import Manoeuvre
from mastsway.parameters import ParameterError, TruckParameters


def expected_seed_command(t):
    return np.where(t < 2.0 - 1e-9, 0.5, np.where((t >= 5.49 - 1e-9) & (t < 7.49 - 1e-9), -0.5, 0.0))


def test_manoeuvre_defaults_are_the_seeds():
    m = Manoeuvre()
    assert (m.acceleration, m.acceleration_end, m.braking_start, m.braking_end) == \
        (0.5, 2.0, 5.49, 7.49)
    t = np.arange(0, 1001) * 0.01
    assert np.array_equal([m.acceleration_at(x) for x in t], expected_seed_command(t))
    # The truck ends at rest: the braking impulse cancels the acceleration impulse.
    assert m.velocity_at(10.0) == pytest.approx(0.0, abs=1e-12)
    assert m.velocity_at(3.0) == pytest.approx(1.0)


def test_switching_times_resolve_rounding_of_the_grid():
    m = Manoeuvre()
    # 549 * 0.01 is 5.49 up to rounding; it must count as braking.
    assert m.acceleration_at(549 * 0.01) == -0.5
    assert m.acceleration_at(5.49 - 1e-6) == 0.0


@pytest.mark.parametrize("kwargs,name", [
    ({"acceleration_duration": -1.0}, "acceleration_duration"),
    ({"braking_start": 1.0}, "braking_start"),
    ({"deceleration": float("nan")}, "deceleration"),
])
def test_manoeuvre_rejects_bad_values(kwargs, name):
    with pytest.raises(ParameterError, match=rf"^{name} = "):
        Manoeuvre(**kwargs)


@pytest.mark.parametrize("step", [1e-3, 1e-2])
def test_operator_fmu_outputs_the_command(build_dir, step):
    system = System((ComponentSpec("op", build_dir / "Operator.fmu"),))
    r = cosimulate(system, step_size=step, stop_time=10.0)
    assert np.array_equal(r["op.drive_acceleration"], expected_seed_command(r.time))
    assert np.allclose(r["op.drive_force"], TruckParameters().total_mass * r["op.drive_acceleration"],
                       rtol=1e-15)
    m = Manoeuvre()
    assert np.allclose(r["op.reference_velocity"], [m.velocity_at(t) for t in r.time], atol=1e-12)


def test_operator_parameters_change_the_profile(build_dir):
    params = {"acceleration": 1.0, "acceleration_start": 1.0, "acceleration_duration": 0.5,
              "deceleration": 0.25, "braking_start": 4.0, "braking_duration": 2.0,
              "vehicle_mass": 1000.0}
    system = System((ComponentSpec("op", build_dir / "Operator.fmu", params),))
    r = cosimulate(system, step_size=0.05, stop_time=8.0)
    a = dict(zip(np.round(r.time, 6), r["op.drive_acceleration"]))
    assert (a[0.95], a[1.0], a[1.45], a[1.5], a[4.0], a[5.95], a[6.0]) == \
        (0.0, 1.0, 1.0, 0.0, -0.25, -0.25, 0.0)
    assert r["op.drive_force"][np.argmax(r.time >= 1.0)] == 1000.0
