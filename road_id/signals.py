"""Measured signals the identifiers work from, whatever their source (simulation, CSV, IMU, bag).

:class:`Measurements` holds, on a uniform time grid, the time (s), the speed (m/s) and the
body-centroid accelerations ``[z5'', z6'', z7'']`` (m/s^2, rad/s^2; REP 103 body axes). Every
input goes through the one resampler of :mod:`road_id.resampling` (any rate from 50 Hz, jittered
stamps, dropped samples), so the grid rate is an integer multiple of 200 Hz near the input rate.

From an IMU (REP 145) the sensor's specific force and gyro rates are first turned into the body
frame by the mounting rotation, then resampled; the angular accelerations are the derivative of
the gyro rates (a Savitzky-Golay derivative over ``SG_WINDOW_S``, which also low-passes the
noise) and the vertical acceleration is moved from the IMU point to the centroid by rigid-body
kinematics. The sensor's own (rotated, resampled) channels stay beside them in
:class:`ImuChannels` for identifiers that use the gyro rates directly. Samples that cannot be
trusted are kept but marked invalid, so gaps are reported and never turn into NaN output.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import signal

from road_id.errors import UserError
from road_id.gap_report import GapReport
from road_id.model.simulation import GRAVITY_MPS2, Drive
from road_id.model.vehicle import ImuPose
from road_id.plausibility import DEFAULT_RANGE, beyond_range, imu_beyond_range
from road_id.resampling import resample

SG_WINDOW_S = 0.021
SG_ORDER = 2
_NEGLIGIBLE = 1e-9  # a rotation weight below this does not need the sensor axis


@dataclass
class ImuChannels:
    """An IMU's own signals on the :class:`Measurements` time grid, rotated into the body frame.

    Kept beside the centroid accelerations so that a model-based identifier can use what the
    sensor measured (gyro rates, the specific force at the mounting point) instead of derived
    quantities. Body axes per REP 103 (x forward, y left, z up); the mounting rotation has
    already been applied, the lever arm has not.
    """

    specific_force_mps2: (
        np.ndarray
    )  # (n, 3) at the IMU point, body axes; +g on z when level at rest
    gyro_radps: np.ndarray  # (n, 3) body angular rate; NaN columns where not measured
    position_m: np.ndarray  # (3,) IMU point relative to the body centroid, body axes (m)


@dataclass
class Measurements:
    """Time-sampled inputs of an identifier. ``body_acc[:, 1]`` is NaN when roll is not measured.

    ``body_acc`` holds the body-centroid accelerations ``[z5'', z6'', z7'']``; ``imu`` the sensor's
    own channels on the same samples when the source was an IMU, else None. ``gaps`` says what
    the resampler bridged or masked; ``input_rate_hz`` is the nominal rate of the raw stream.
    """

    time_s: np.ndarray
    speed_mps: np.ndarray
    body_acc: np.ndarray
    has_roll: bool
    valid: np.ndarray
    imu: ImuChannels | None = None
    gaps: GapReport = field(default_factory=GapReport)
    input_rate_hz: float | None = None

    def __post_init__(self) -> None:
        n = self.time_s.size
        if (
            self.speed_mps.shape != (n,)
            or self.body_acc.shape != (n, 3)
            or self.valid.shape != (n,)
        ):
            raise ValueError("time, speed, body_acc and valid must have matching lengths")
        if self.imu is not None and (
            self.imu.specific_force_mps2.shape != (n, 3)
            or self.imu.gyro_radps.shape != (n, 3)
            or self.imu.position_m.shape != (3,)
        ):
            raise ValueError(
                "IMU channels must be (n, 3) on the measurement samples, position (3,)"
            )

    def __len__(self) -> int:
        return self.time_s.size

    @property
    def rate_hz(self) -> float:
        """Sample rate of the grid (Hz), from the median step."""
        return float(1.0 / np.median(np.diff(self.time_s)))


def _speed(speed_mps: np.ndarray | float, t: np.ndarray) -> np.ndarray:
    u = np.broadcast_to(np.asarray(speed_mps, dtype=float), t.shape).copy()
    if np.any(u[np.isfinite(u)] < 0):
        raise UserError("speed must be >= 0 m/s")
    return u


def from_body(
    time_s: np.ndarray,
    speed_mps: np.ndarray | float,
    accel_z: np.ndarray,
    pitch_acc: np.ndarray,
    roll_acc: np.ndarray | None = None,
    *,
    input_rate_hz: float | None = None,
) -> Measurements:
    """From body-centroid accelerations (z5'' without g, z7'', optionally z6''), any timing."""
    t = np.asarray(time_s, dtype=float)
    u = _speed(speed_mps, t)
    cols = [accel_z, pitch_acc] + ([] if roll_acc is None else [roll_acc])
    x = np.column_stack(cols).astype(float)
    # A value beyond any sensor's full scale is a fault, not road: masked like a NaN sample.
    limits = [DEFAULT_RANGE.accel_mps2] + [DEFAULT_RANGE.angular_accel_radps2] * (len(cols) - 1)
    x[beyond_range(x, np.array(limits))] = np.nan
    r = resample(
        t,
        x,
        held=u[:, None],
        valid=np.isfinite(u),
        input_rate_hz=input_rate_hz,
        what="body accelerations",
    )
    roll = r.values[:, 2] if roll_acc is not None else np.full(r.time_s.size, np.nan)
    acc = np.column_stack([r.values[:, 0], roll, r.values[:, 1]])
    return Measurements(
        r.time_s,
        r.held[:, 0],
        acc,
        roll_acc is not None,
        r.valid,
        gaps=r.gaps,
        input_rate_hz=r.input_rate_hz,
    )


def _sg_window(rate_hz: float) -> int:
    return max(5, int(round(SG_WINDOW_S * rate_hz)) | 1)


def rate_derivative(time_s: np.ndarray, rate: np.ndarray) -> np.ndarray:
    """Angular acceleration from a gyro rate on a uniform grid (Savitzky-Golay, zero phase)."""
    dt = float(np.median(np.diff(time_s)))
    window = _sg_window(1.0 / dt)
    rate = np.asarray(rate, dtype=float)
    ok = np.isfinite(rate)
    filled = (
        np.interp(np.arange(rate.size), np.flatnonzero(ok), rate[ok])
        if ok.any()
        else np.zeros_like(rate)
    )
    if rate.size < window:
        return np.gradient(filled, dt)
    return signal.savgol_filter(filled, window, SG_ORDER, deriv=1, delta=dt)


def _dilate_invalid(valid: np.ndarray, half: int) -> np.ndarray:
    """Mark invalid every sample within ``half`` samples of a bad one (the derivative window)."""
    bad = np.concatenate([[0], np.cumsum(~valid)])
    i = np.arange(valid.size)
    return (bad[np.minimum(i + half + 1, valid.size)] - bad[np.maximum(i - half, 0)]) == 0


# --------------------------------------------------------------------------- IMU
@dataclass(frozen=True)
class _ImuLayout:
    """Which body-frame channels a sensor's measured axes give, through the mounting rotation."""

    rotation: np.ndarray  # body_from_sensor (3, 3)
    force_body: np.ndarray  # (3,) bool: body force axis computable
    gyro_body: np.ndarray  # (3,) bool
    sensor_force: np.ndarray  # (3,) bool: measured sensor axes
    sensor_gyro: np.ndarray

    @classmethod
    def of(
        cls, pose: ImuPose, force_measured: np.ndarray, gyro_measured: np.ndarray
    ) -> "_ImuLayout":
        rot = pose.rotation
        needs = np.abs(rot) > _NEGLIGIBLE
        force_body = np.array([np.all(force_measured[needs[i]]) for i in range(3)])
        gyro_body = np.array([np.all(gyro_measured[needs[i]]) for i in range(3)])
        return cls(
            rot, force_body, gyro_body, np.asarray(force_measured), np.asarray(gyro_measured)
        )

    def to_body(
        self, sensor: np.ndarray, measured: np.ndarray, available: np.ndarray
    ) -> np.ndarray:
        """Rotate (n, 3) sensor samples (unmeasured axes ignored) to body axes; NaN if unknown."""
        body = np.where(measured[None, :], sensor, 0.0) @ self.rotation.T
        body[:, ~available] = np.nan
        return body


_FORCE_COLUMNS = ("imu_accel_x_mps2", "imu_accel_y_mps2", "imu_accel_z_mps2")
_GYRO_COLUMNS = ("gyro_x_radps", "gyro_y_radps", "gyro_z_radps")


def _imu_layout(pose: ImuPose, force: np.ndarray, gyro: np.ndarray, use_roll: bool) -> _ImuLayout:
    """Check that the measured axes give what the conversion needs; name the missing ones."""
    layout = _ImuLayout.of(pose, ~np.all(np.isnan(force), axis=0), ~np.all(np.isnan(gyro), axis=0))
    rot = pose.rotation

    def missing(axis: int, measured: np.ndarray, names: tuple[str, ...]) -> str:
        return ", ".join(
            n for j, n in enumerate(names) if abs(rot[axis, j]) > _NEGLIGIBLE and not measured[j]
        )

    if not layout.force_body[2]:
        raise UserError(
            "the IMU's body-vertical specific force needs "
            f"{missing(2, layout.sensor_force, _FORCE_COLUMNS)}"
            " (imu.orientation_rpy_rad turns the sensor)"
        )
    if not layout.gyro_body[1]:
        raise UserError(f"the pitch rate needs {missing(1, layout.sensor_gyro, _GYRO_COLUMNS)}")
    if (use_roll or abs(pose.position_m[1]) > 1e-3) and not layout.gyro_body[0]:
        why = (
            "roll"
            if use_roll
            else f"moving the IMU's acceleration {pose.position_m[1]:+.3f} m (y) to the centroid"
        )
        raise UserError(
            f"{why} needs the roll rate: {missing(0, layout.sensor_gyro, _GYRO_COLUMNS)}"
        )
    return layout


def _check_gravity(force_z_body: np.ndarray, gravity_mps2: float) -> None:
    finite = force_z_body[np.isfinite(force_z_body)]
    if finite.size and abs(np.median(finite) - gravity_mps2) > 2.0:
        raise UserError(
            f"IMU vertical specific force (body frame) has median {np.median(finite):.2f} m/s^2; "
            f"expected about +{gravity_mps2:.2f} (REP 145: a level IMU at rest reads +g). "
            "Is the IMU "
            "mounted z-up, or is imu.orientation_rpy_rad wrong?"
        )


def centroid_vertical_acc(
    force_z: np.ndarray,
    gyro: np.ndarray,
    alpha: np.ndarray,
    position_m: np.ndarray,
    gravity_mps2: float = GRAVITY_MPS2,
) -> np.ndarray:
    """z5'' (m/s^2) from the body-vertical specific force at the IMU point (rigid body).

    ``a_point = a_c + alpha x r + omega x (omega x r)``; its z component, with
    ``alpha = (z6'', z7'', 0)`` and small angles,
    gives ``z5'' = a_point_z - y z6'' + x z7'' - [(omega . r) omega_z - |omega|^2 r_z]``. ``gyro``
    (n, 3) with NaN where not measured (taken as 0 there).
    """
    x, y, z = (float(v) for v in position_m)
    w = np.where(np.isfinite(gyro), gyro, 0.0)
    centripetal = (w @ np.array([x, y, z])) * w[:, 2] - np.sum(w * w, axis=1) * z
    roll_dd = np.where(np.isfinite(alpha[:, 0]), alpha[:, 0], 0.0)
    return force_z - gravity_mps2 - y * roll_dd + x * alpha[:, 1] - centripetal


def _imu_measurements(
    t: np.ndarray,
    u: np.ndarray,
    force_b: np.ndarray,
    gyro_b: np.ndarray,
    valid: np.ndarray,
    layout: _ImuLayout,
    pose: ImuPose,
    use_roll: bool,
    gravity_mps2: float,
    gaps: GapReport,
    input_rate_hz: float,
) -> Measurements:
    """Centroid accelerations from resampled body-frame IMU channels on a uniform grid."""
    half = _sg_window(1.0 / float(np.median(np.diff(t)))) // 2 if t.size > 1 else 0
    pitch = rate_derivative(t, gyro_b[:, 1])
    roll = rate_derivative(t, gyro_b[:, 0]) if layout.gyro_body[0] else np.full(t.size, np.nan)
    alpha = np.column_stack([roll, pitch])
    az = centroid_vertical_acc(
        force_b[:, 2], gyro_b, alpha, np.asarray(pose.position_m), gravity_mps2
    )
    acc = np.column_stack([az, roll if use_roll else np.full(t.size, np.nan), pitch])
    imu = ImuChannels(force_b, gyro_b, np.asarray(pose.position_m, dtype=float))
    return Measurements(
        t,
        u,
        acc,
        use_roll,
        _dilate_invalid(valid, half),
        imu=imu,
        gaps=gaps,
        input_rate_hz=input_rate_hz,
    )


def from_imu(
    time_s: np.ndarray,
    speed_mps: np.ndarray | float,
    specific_force_mps2: np.ndarray,
    gyro_radps: np.ndarray,
    *,
    pose: ImuPose = ImuPose(),
    use_roll: bool | None = None,
    gravity_mps2: float = GRAVITY_MPS2,
    input_rate_hz: float | None = None,
) -> Measurements:
    """From an IMU anywhere on the body: specific force with +g and gyro rates, sensor frame.

    A column that is all NaN is an axis not measured (the IMU CSV layout's x/y accelerometer and z
    gyro are optional); it is an error only when the mounting rotation or the lever arm needs it.
    ``use_roll=None`` uses roll when the roll rate is available.
    """
    t = np.asarray(time_s, dtype=float)
    u = _speed(speed_mps, t)
    force = np.asarray(specific_force_mps2, dtype=float).reshape(t.size, 3)
    gyro = np.asarray(gyro_radps, dtype=float).reshape(t.size, 3)
    # A reading beyond the IMU's full scale is a fault, not road: masked like a NaN sample.
    faulty = imu_beyond_range(force, gyro)
    if faulty.any():
        force, gyro = force.copy(), gyro.copy()
        force[faulty] = np.nan
        gyro[faulty] = np.nan
    layout = _imu_layout(pose, force, gyro, bool(use_roll))
    roll = layout.gyro_body[0] if use_roll is None else bool(use_roll)
    force_b = layout.to_body(force, layout.sensor_force, layout.force_body)
    gyro_b = layout.to_body(gyro, layout.sensor_gyro, layout.gyro_body)
    _check_gravity(force_b[:, 2], gravity_mps2)
    ok = (
        np.isfinite(u)
        & np.all(np.isfinite(force[:, layout.sensor_force]), axis=1)
        & np.all(np.isfinite(gyro[:, layout.sensor_gyro]), axis=1)
    )
    chans = np.column_stack([np.nan_to_num(force_b), np.nan_to_num(gyro_b)])
    r = resample(t, chans, held=u[:, None], valid=ok, input_rate_hz=input_rate_hz, what="IMU")
    force_g = np.where(layout.force_body[None, :], r.values[:, :3], np.nan)
    gyro_g = np.where(layout.gyro_body[None, :], r.values[:, 3:], np.nan)
    return _imu_measurements(
        r.time_s,
        r.held[:, 0],
        force_g,
        gyro_g,
        r.valid,
        layout,
        pose,
        roll,
        gravity_mps2,
        r.gaps,
        r.input_rate_hz,
    )


def from_drive(drive: Drive, *, source: str = "body", use_roll: bool = True) -> Measurements:
    """Measurements of a simulated drive: 'body' accelerations, or its 'imu' force and gyro."""
    if source == "body":
        return from_body(
            drive.time_s,
            drive.speed_mps,
            drive.body_acc[:, 0],
            drive.body_acc[:, 2],
            drive.body_acc[:, 1] if use_roll else None,
            input_rate_hz=drive.rate_hz,
        )
    if source == "imu":
        return from_imu(
            drive.time_s,
            drive.speed_mps,
            drive.specific_force,
            drive.gyro,
            pose=drive.imu_pose,
            use_roll=use_roll,
            input_rate_hz=drive.rate_hz,
        )
    raise ValueError(f"unknown source {source!r}; use 'body' or 'imu'")
