"""Sensor full-scale checks: finite readings no IMU can report are flagged; NaN is not."""

from __future__ import annotations

import numpy as np
import pytest

from road_id.plausibility import (
    DEFAULT_RANGE,
    SensorRange,
    beyond_range,
    body_beyond_range,
    imu_beyond_range,
)


def test_spikes_beyond_full_scale_are_flagged_and_nan_is_not():
    force = np.tile([0.1, -0.2, 9.81], (6, 1))
    force[1, 2] = 1e30
    force[2, 2] = 1000.0  # about 102 g
    force[3, 0] = np.nan  # invalid, counted elsewhere
    force[4, 2] = -300.0  # 31 g: inside a 40 g sensor
    gyro = np.zeros((6, 3))
    gyro[5, 1] = 40.0  # rad/s, beyond 2000 deg/s
    assert imu_beyond_range(force, gyro).tolist() == [False, True, True, False, False, True]


def test_a_rough_road_stays_inside_the_range(micro_car):
    from road_id.model.iso8608 import class_gd_n0
    from road_id.model.simulation import DriveStream

    s = DriveStream(
        micro_car, 120 / 3.6, gd_n0_m3=class_gd_n0("H"), length_m=200.0, noise=0.05, seed=3
    )
    c = s.next_chunk(s.total_samples)
    assert not imu_beyond_range(c.specific_force, c.gyro).any()
    assert not body_beyond_range(c.body_acc).any()


def test_limits_per_column_and_validation():
    v = np.array([[1.0, 5.0], [3.0, 1.0]])
    assert beyond_range(v, [2.0, 10.0]).tolist() == [False, True]
    assert beyond_range(v[:, 0], 2.0).tolist() == [False, True]
    with pytest.raises(ValueError, match="accel_mps2"):
        SensorRange(accel_mps2=0.0)
    with pytest.raises(ValueError, match=r"\(n, 3\)"):
        body_beyond_range(np.zeros((4, 2)))
    assert DEFAULT_RANGE.accel_mps2 == pytest.approx(40 * 9.80665)
