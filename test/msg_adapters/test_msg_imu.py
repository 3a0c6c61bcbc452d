"""msg_adapters.imu: REP 145 conventions and round trips through CDR."""

from __future__ import annotations

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import Imu

from msg_adapters import (
    NO_ESTIMATE,
    ImuSample,
    diagonal_covariance,
    imu_batch_from_msgs,
    imu_from_msg,
    imu_to_msg,
    make_imu_msg,
)

G = 9.80665  # standard gravity, m/s^2 (ISO 80000-3), typed independently of the module's constant


def cdr(msg):
    return deserialize_message(serialize_message(msg), type(msg))


def test_level_imu_at_rest_reads_plus_g_and_has_no_orientation():
    sample = ImuSample(
        stamp_ns=5_000_000,
        frame_id="imu_link",
        specific_force_mps2=[0.0, 0.0, G],
        angular_velocity_radps=[0.0, 0.0, 0.0],
    )
    msg = cdr(imu_to_msg(sample))
    assert msg.header.frame_id == "imu_link"
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (0, 5_000_000)
    assert (msg.linear_acceleration.x, msg.linear_acceleration.y, msg.linear_acceleration.z) == (
        0.0,
        0.0,
        G,
    )
    assert msg.orientation_covariance[0] == -1.0
    assert (msg.orientation.x, msg.orientation.y, msg.orientation.z, msg.orientation.w) == (
        0.0,
        0.0,
        0.0,
        1.0,
    )
    # unknown covariance is all zeros (Imu.msg), not the -1 "disregard this measurement" marker
    assert np.all(msg.linear_acceleration_covariance == 0) and np.all(
        msg.angular_velocity_covariance == 0
    )


def test_round_trip_with_diagonal_covariances():
    acc_var, gyro_var = np.array([1e-3, 2e-3, 3e-3]), np.array([4e-6, 5e-6, 6e-6])
    sample = ImuSample(
        stamp_ns=1_234_567_890_123,
        frame_id="imu_link",
        specific_force_mps2=[0.12, -0.34, 9.9],
        angular_velocity_radps=[0.01, -0.02, 0.03],
        linear_acceleration_covariance=diagonal_covariance(acc_var),
        angular_velocity_covariance=diagonal_covariance(gyro_var),
    )
    msg = cdr(imu_to_msg(sample))
    np.testing.assert_array_equal(
        np.asarray(msg.linear_acceleration_covariance).reshape(3, 3), np.diag(acc_var)
    )
    np.testing.assert_array_equal(
        np.asarray(msg.angular_velocity_covariance).reshape(3, 3), np.diag(gyro_var)
    )
    back = imu_from_msg(msg)
    assert back.stamp_ns == sample.stamp_ns and back.frame_id == "imu_link"
    np.testing.assert_array_equal(back.specific_force_mps2, [0.12, -0.34, 9.9])
    np.testing.assert_array_equal(back.angular_velocity_radps, [0.01, -0.02, 0.03])
    np.testing.assert_array_equal(
        back.linear_acceleration_covariance, sample.linear_acceleration_covariance
    )
    np.testing.assert_array_equal(
        back.angular_velocity_covariance, sample.angular_velocity_covariance
    )
    assert back.has_valid_data


def test_diagonal_covariance_scalar_and_negative():
    np.testing.assert_array_equal(diagonal_covariance(2.0), [2, 0, 0, 0, 2, 0, 0, 0, 2])
    with pytest.raises(ValueError, match=">= 0"):
        diagonal_covariance([1.0, -1.0, 1.0])


def test_encode_refuses_nan_and_bad_shapes():
    with pytest.raises(ValueError, match="specific_force_mps2"):
        make_imu_msg(0, [0.0, np.nan, G], [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="angular_velocity_radps"):
        imu_to_msg(ImuSample(0, "imu_link", [0.0, 0.0, G], [np.inf, 0.0, 0.0]))
    with pytest.raises(ValueError, match="expected 3 values"):
        ImuSample(0, "imu_link", [0.0, G], [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="expected 9 values"):
        make_imu_msg(0, [0, 0, G], [0, 0, 0], linear_acceleration_covariance=[1.0, 2.0, 3.0])


def test_batch_keeps_order_and_flags_invalid_samples():
    good = [make_imu_msg(1000 * i, [0.1 * i, 0.0, G], [0.0, 0.01 * i, 0.0]) for i in range(5)]
    # A faulty driver.
    nan = make_imu_msg(7000, [np.nan, 0.0, G], [0.0, 0.0, 0.0], check_finite=False)
    marked = make_imu_msg(
        8000,
        [0.0, 0.0, G],
        [0.0, 0.0, 0.0],
        linear_acceleration_covariance=[NO_ESTIMATE] + [0.0] * 8,
    )
    msgs = [cdr(m) for m in (good[3], good[0], nan, good[4], marked)]  # out of order on purpose
    batch = imu_batch_from_msgs(iter(msgs))
    np.testing.assert_array_equal(batch["stamp_ns"], [3000, 0, 7000, 4000, 8000])
    assert batch["stamp_ns"].dtype == np.int64
    assert batch["specific_force"].shape == (5, 3) and batch["gyro"].shape == (5, 3)
    np.testing.assert_array_equal(batch["specific_force"][[0, 1, 3], 0], [0.1 * 3, 0.0, 0.1 * 4])
    np.testing.assert_array_equal(batch["specific_force"][:, 2], [G] * 5)
    np.testing.assert_array_equal(batch["gyro"][[0, 3], 1], [0.03, 0.04])
    np.testing.assert_array_equal(batch["valid"], [True, True, False, True, False])
    assert not imu_from_msg(nan).has_valid_data and not imu_from_msg(marked).has_valid_data


def test_empty_batch():
    batch = imu_batch_from_msgs([])
    assert batch["stamp_ns"].shape == (0,) and batch["specific_force"].shape == (0, 3)


def test_sample_is_immutable():
    sample = ImuSample(0, "imu_link", [0, 0, G], [0, 0, 0])
    with pytest.raises(ValueError):
        sample.specific_force_mps2[0] = 1.0  # read-only array
    assert isinstance(imu_to_msg(sample), Imu)
