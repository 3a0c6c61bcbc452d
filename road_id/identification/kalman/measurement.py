"""What the estimator measures: the body layout or an IMU's own channels at its lever arm.

Two input layouts, both (n, 3), body axes per REP 103 (x forward, y left, z up):

* body layout (``imu_position_m=None``): the centroid's ``[z5'', z6'', z7'']`` (m/s^2,
  rad/s^2, rad/s^2);
* IMU layout (``imu_position_m=(x, y, z)``, m from the centroid): ``[f_z, p, q]``, the specific
  force along body z at the IMU point (m/s^2, +g when level at rest; REP 145) and the gyro's
  roll and pitch rates (rad/s), as measured. The rates are states of the model (z6', z7'); the
  vertical channel is, to first order in the body angles,
  ``f_z - g = z5'' + y z6'' - x z7''`` (the tangential terms of the lever arm; roll z6 > 0
  lifts the left side, pitch z7 > 0 lowers the nose). The quadratic terms are removed before
  the estimator by :func:`vertical_specific_force` (see ``docs/identifiers/kalman.md`` for
  their size and for what is neglected).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from road_id.identification.kalman.config import KalmanConfig
from road_id.model.vehicle import BOUNCE, N_DOF, N_STATES, PITCH, ROLL
from road_id.signals import Measurements

BODY_CHANNELS = ("z5_ddot_mps2", "z6_ddot_radps2", "z7_ddot_radps2")
IMU_CHANNELS = ("specific_force_z_mps2", "gyro_x_radps", "gyro_y_radps")


def channel_names(imu_position_m: tuple[float, float, float] | None) -> tuple[str, str, str]:
    """Names of the three input columns of a layout."""
    return BODY_CHANNELS if imu_position_m is None else IMU_CHANNELS


def measured_rows(A: np.ndarray, imu_position_m: tuple[float, float, float] | None) -> np.ndarray:
    """Rows C (3, 14) with ``measured = C x`` for the car's continuous state x (unscaled).

    ``A`` is the car's state matrix (:func:`road_id.model.vehicle.state_space`); its body rows
    give the accelerations (the road enters the body rows only through the suspension, so
    there is no direct road term). In the IMU layout the rows are the vertical acceleration at
    the lever arm and the roll and pitch rates (gravity is taken off the vertical channel by
    the estimator).
    """
    C_acc = A[N_DOF + BOUNCE :, :]
    if imu_position_m is None:
        return C_acc.copy()
    x, y, _ = imu_position_m
    C = np.zeros((3, N_STATES))
    C[0] = C_acc[0] + y * C_acc[1] - x * C_acc[2]
    C[1, N_DOF + ROLL] = 1.0
    C[2, N_DOF + PITCH] = 1.0
    return C


def measured_frf(
    H_acc: np.ndarray, freq_hz: np.ndarray, imu_position_m: tuple[float, float, float] | None
) -> np.ndarray:
    """FRF (F, 3, k) of the measured channels from that of ``[z5'', z6'', z7'']`` (F, 3, k)."""
    if imu_position_m is None:
        return H_acc
    x, y, _ = imu_position_m
    jw = (2j * np.pi * np.asarray(freq_hz, dtype=float))[:, None]
    return np.stack(
        [H_acc[:, 0] + y * H_acc[:, 1] - x * H_acc[:, 2], H_acc[:, 1] / jw, H_acc[:, 2] / jw],
        axis=1,
    )


def vertical_specific_force(
    specific_force_mps2: np.ndarray, gyro_radps: np.ndarray, position_m: np.ndarray
) -> np.ndarray:
    """Return the IMU's f_z (n,) less the quadratic (centripetal) terms of its lever arm.

    For a body rotating at ``w = (p, q, r)`` about the centroid, the point ``(x, y, z)`` has
    the extra vertical acceleration ``(w x (w x r))_z = r (p x + q y) - z (p^2 + q^2)``; it is
    taken off the measured force with the measured rates (a rate that is not measured, NaN,
    counts as zero). The linear (tangential) terms stay in the measurement model.
    """
    f = np.asarray(specific_force_mps2, dtype=float)
    w = np.where(np.isfinite(gyro_radps), np.asarray(gyro_radps, dtype=float), 0.0)
    x, y, z = (float(v) for v in position_m)
    p, q, r = w[:, 0], w[:, 1], w[:, 2]
    return f[:, 2] - (r * (p * x + q * y) - z * (p**2 + q**2))


def imu_input(
    specific_force_mps2: np.ndarray, gyro_radps: np.ndarray, position_m: np.ndarray
) -> np.ndarray:
    """Return the estimator's IMU-layout input (n, 3) ``[f_z, p, q]``.

    It is built from an IMU's body-frame channels.

    ``specific_force_mps2`` and ``gyro_radps`` are (n, 3) at the IMU point, already rotated
    into the body axes; ``position_m`` the lever arm (3,) from the centroid (m). The vertical
    channel has the quadratic lever-arm terms taken off (:func:`vertical_specific_force`).
    """
    gyro = np.asarray(gyro_radps, dtype=float)
    return np.column_stack(
        [vertical_specific_force(specific_force_mps2, gyro, position_m), gyro[:, 0], gyro[:, 1]]
    )


def estimator_input(
    m: Measurements, use_roll: bool, config: KalmanConfig = KalmanConfig()
) -> tuple[np.ndarray, KalmanConfig, bool]:
    """Return what the estimator is given for a record: (channels (n, 3), config, average only).

    With the IMU's own channels (``m.imu``) the IMU layout at its lever arm, measuring the roll
    rate whenever the IMU has one (off the centre line the vertical channel holds roll too),
    and then, unless ``use_roll``, publishing the average only (``average only`` True: apply
    :meth:`RoadEstimate.average_only`). Otherwise the body layout (and no sensor low-pass:
    ``config.sensor_lowpass_hz`` is the IMU's). Invalid samples are NaN.
    """
    if m.imu is not None:
        channels = imu_input(m.imu.specific_force_mps2, m.imu.gyro_radps, m.imu.position_m)
        measure_roll = use_roll or bool(np.mean(np.isfinite(channels[:, 1])) > 0.5)
        arm = tuple(float(v) for v in m.imu.position_m)
        config = replace(config, use_roll=measure_roll, imu_position_m=arm)
    else:  # body accelerations: not the IMU's own samples, so not behind its low-pass
        channels = m.body_acc.copy()
        measure_roll = use_roll
        config = replace(config, use_roll=use_roll, imu_position_m=None, sensor_lowpass_hz=None)
    channels[~m.valid] = np.nan
    return channels, config, measure_roll and not use_roll
