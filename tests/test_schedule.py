"""Operating-point scheduling from Table A2 (issue 7, item 2).

Reference: the seed's Table A2 itself. The model omega^2 = k(h) / (m(h) + L)
is fitted per fork height; its residual at every row is reported, the seed
default is reproduced exactly, and the plant FMU follows the schedule when
asked to (mast_parameter_source = 2).
"""

import pytest

from cosim.fmu import CosimError, FmuComponent
from mastsway.parameters import SEED_DEFAULT_CONDITION, TABLE_A2, ParameterError
from mastsway.schedule import operating_point, residuals


def test_seed_default_is_reproduced_exactly():
    f, zeta = operating_point(SEED_DEFAULT_CONDITION.fork_height, SEED_DEFAULT_CONDITION.load)
    assert f == pytest.approx(0.5812, rel=1e-12)
    assert zeta == pytest.approx(0.0239, rel=1e-12)


def test_residual_at_every_row():
    table = residuals()
    for name, df, dz in table:
        print(f"{name:<20} f_n {100 * df:+6.2f}%  zeta {100 * dz:+6.2f}%")
    assert all(abs(dz) < 1e-12 for _, _, dz in table)  # zeta interpolates the table
    worst = max(table, key=lambda r: abs(r[1]))
    # The issue asks for 2%; Table A2's 360 in rows are not monotonic in the load
    # (0.616, 0.626, 0.5812 Hz), which no k/(m + L) law follows. Stated, not hidden:
    assert worst[0] == "h360in_load750lb" and abs(worst[1]) < 0.037
    over = sorted(name for name, df, _ in table if abs(df) > 0.02)
    assert over == ["h360in_load0lb", "h360in_load750lb"]


def test_between_the_rows_the_schedule_is_smooth_and_physical():
    fs = [operating_point(h, 340.0)[0] for h in (4.6, 5.5, 6.5, 7.5, 8.5, 9.1)]
    assert all(f > 0.5 for f in fs)
    # more load, lower frequency at every height
    for p in TABLE_A2:
        assert operating_point(p.fork_height, 0.0)[0] > operating_point(p.fork_height,
                                                                      1360.0)[0]


@pytest.mark.parametrize("h,load,name", [(4.0, 0.0, "fork_height"), (9.5, 0.0, "fork_height"),
                                         (6.0, -1.0, "payload_mass"),
                                         (6.0, 2000.0, "payload_mass"),
                                         (float("nan"), 0.0, "fork_height")])
def test_outside_the_table_is_refused(h, load, name):
    with pytest.raises(ParameterError, match=rf"^{name} = "):
        operating_point(h, load)


def test_plant_fmu_follows_the_schedule(fmu_paths):
    point = TABLE_A2[4]  # 300 in, 750 lb
    expected = operating_point(point.fork_height, point.load)
    with FmuComponent.load(fmu_paths["LumpedPlant"], "p") as plant:
        plant.initialize(0.0, None, {"mast_parameter_source": 2, "drive_mode": 1,
                                     "fork_height": point.fork_height,
                                     "payload_mass": point.load})
        assert plant.get("sway_frequency") == pytest.approx(expected[0], rel=1e-12)
        assert plant.get("sway_damping_ratio") == pytest.approx(expected[1], rel=1e-12)
    with FmuComponent.load(fmu_paths["LumpedPlant"], "p") as plant, \
            pytest.raises(CosimError, match="fork_height = 3.0 m"):
        plant.initialize(0.0, None, {"mast_parameter_source": 2, "fork_height": 3.0})
