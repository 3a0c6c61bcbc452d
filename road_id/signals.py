"""Measured signals the identifiers work from, whatever their source (simulation, CSV, IMU, bag).

:class:`Measurements` holds, per sample, the time (s), the speed (m/s) and the body accelerations
``[z5'', z6'', z7'']`` (m/s^2, rad/s^2; REP 103 body axes). From an IMU (REP 145) the vertical
acceleration is the specific force minus g and the angular accelerations are the derivative of
the gyro rates (a Savitzky-Golay derivative over ``SG_WINDOW_S``, which also low-passes the noise).
Non-finite samples are kept but marked invalid, so gaps are reported and never turn into NaN output.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal

from road_id.errors import UserError
from road_id.model.simulation import GRAVITY_MPS2, Drive

SG_WINDOW_S = 0.021
SG_ORDER = 2


@dataclass
class ImuChannels:
    """An IMU's own signals on the :class:`Measurements` time grid, rotated into the body frame.

    Kept beside the centroid accelerations so that a model-based identifier can use what the
    sensor measured (gyro rates, the specific force at the mounting point) instead of derived
    quantities. Body axes per REP 103 (x forward, y left, z up); the mounting rotation has
    already been applied, the lever arm has not.
    """

    specific_force_mps2: np.ndarray   # (n, 3) at the IMU point, body axes; +g on z when level at rest
    gyro_radps: np.ndarray            # (n, 3) body angular rate; NaN columns where not measured
    position_m: np.ndarray            # (3,) IMU point relative to the body centroid, body axes (m)


@dataclass
class Measurements:
    """Time-sampled inputs of an identifier. ``body_acc[:, 1]`` is NaN when roll is not measured.

    ``body_acc`` holds the body-centroid accelerations ``[z5'', z6'', z7'']``; ``imu`` the sensor's
    own channels on the same samples when the source was an IMU, else None.
    """

    time_s: np.ndarray
    speed_mps: np.ndarray
    body_acc: np.ndarray
    has_roll: bool
    valid: np.ndarray
    imu: ImuChannels | None = None

    def __post_init__(self) -> None:
        n = self.time_s.size
        if self.speed_mps.shape != (n,) or self.body_acc.shape != (n, 3) or self.valid.shape != (n,):
            raise ValueError("time, speed, body_acc and valid must have matching lengths")
        if self.imu is not None and (self.imu.specific_force_mps2.shape != (n, 3)
                                     or self.imu.gyro_radps.shape != (n, 3)
                                     or self.imu.position_m.shape != (3,)):
            raise ValueError("IMU channels must be (n, 3) on the measurement samples, position (3,)")

    def __len__(self) -> int:
        return self.time_s.size

    @property
    def rate_hz(self) -> float:
        return float(1.0 / np.median(np.diff(self.time_s)))


def _validity(time_s: np.ndarray, speed: np.ndarray, acc: np.ndarray, use_roll: bool) -> np.ndarray:
    cols = [0, 1, 2] if use_roll else [0, 2]
    return np.isfinite(time_s) & np.isfinite(speed) & np.all(np.isfinite(acc[:, cols]), axis=1)


def from_body(time_s: np.ndarray, speed_mps: np.ndarray, accel_z: np.ndarray, pitch_acc: np.ndarray,
              roll_acc: np.ndarray | None = None) -> Measurements:
    """From body-centroid accelerations (z5'' without gravity, z7'' and optionally z6'')."""
    t = np.asarray(time_s, dtype=float)
    roll = np.full(t.shape, np.nan) if roll_acc is None else np.asarray(roll_acc, dtype=float)
    acc = np.column_stack([accel_z, roll, pitch_acc]).astype(float)
    speed = np.broadcast_to(np.asarray(speed_mps, dtype=float), t.shape).copy()
    return _checked(Measurements(t, speed, acc, roll_acc is not None, _validity(t, speed, acc, roll_acc is not None)))


def rate_derivative(time_s: np.ndarray, rate: np.ndarray) -> np.ndarray:
    """Angular acceleration from a gyro rate: Savitzky-Golay derivative (zero phase, NaN-tolerant)."""
    dt = float(np.median(np.diff(time_s)))
    window = max(5, int(round(SG_WINDOW_S / dt)) | 1)
    rate = np.asarray(rate, dtype=float)
    ok = np.isfinite(rate)
    filled = np.interp(np.arange(rate.size), np.flatnonzero(ok), rate[ok]) if ok.any() else np.zeros_like(rate)
    if rate.size < window:
        return np.gradient(filled, dt)
    return signal.savgol_filter(filled, window, SG_ORDER, deriv=1, delta=dt)


def from_imu(time_s: np.ndarray, speed_mps: np.ndarray, specific_force_z: np.ndarray, gyro_y: np.ndarray,
             gyro_x: np.ndarray | None = None, gravity_mps2: float = GRAVITY_MPS2) -> Measurements:
    """From an IMU at the centroid: specific force z (with +g) and gyro rates about x (roll) and y (pitch)."""
    t = np.asarray(time_s, dtype=float)
    fz = np.asarray(specific_force_z, dtype=float)
    finite = fz[np.isfinite(fz)]
    if finite.size and abs(np.median(finite) - gravity_mps2) > 2.0:
        raise UserError(f"IMU vertical specific force has median {np.median(finite):.2f} m/s^2; expected about "
                        f"+{gravity_mps2:.2f} (REP 145: a level IMU at rest reads +g). Is the IMU mounted z-up?")
    accel_z = fz - gravity_mps2
    pitch = rate_derivative(t, gyro_y)
    roll = None if gyro_x is None else rate_derivative(t, gyro_x)
    m = from_body(t, speed_mps, accel_z, pitch, roll)
    # A derivative smears a bad rate sample over its window: mark the original bad samples invalid.
    m.valid &= np.isfinite(np.asarray(gyro_y, dtype=float))
    if gyro_x is not None:
        m.valid &= np.isfinite(np.asarray(gyro_x, dtype=float))
    return m


def from_drive(drive: Drive, *, source: str = "body", use_roll: bool = True) -> Measurements:
    """Measurements of a simulated drive: 'body' accelerations, or the 'imu' specific force and gyro."""
    if source == "body":
        return from_body(drive.time_s, drive.speed_mps, drive.body_acc[:, 0], drive.body_acc[:, 2],
                         drive.body_acc[:, 1] if use_roll else None)
    if source == "imu":
        return from_imu(drive.time_s, drive.speed_mps, drive.specific_force[:, 2], drive.gyro[:, 1],
                        drive.gyro[:, 0] if use_roll else None)
    raise ValueError(f"unknown source {source!r}; use 'body' or 'imu'")


def _checked(m: Measurements) -> Measurements:
    if m.time_s.size < 2:
        raise UserError("need at least two samples")
    dt = np.diff(m.time_s[np.isfinite(m.time_s)])
    if np.any(dt <= 0):
        raise UserError(f"time must increase strictly; it does not at {int(np.sum(dt <= 0))} sample(s)")
    if np.any(m.speed_mps[np.isfinite(m.speed_mps)] < 0):
        raise UserError("speed must be >= 0 m/s")
    return m


class StreamingImuConverter:
    """IMU samples in, body accelerations out, with the same Savitzky-Golay derivative as :func:`from_imu`.

    Each output sample lags the input by half the derivative window; its value equals the
    whole-record conversion away from the record's ends.
    """

    def __init__(self, rate_hz: float, gravity_mps2: float = GRAVITY_MPS2) -> None:
        self.window = max(5, int(round(SG_WINDOW_S * rate_hz)) | 1)
        self.half = self.window // 2
        self.gravity = gravity_mps2
        dt = 1.0 / rate_hz
        # savgol_coeffs(..., use='conv') convolves: reverse to correlate with the window in time order.
        self._coeffs = signal.savgol_coeffs(self.window, SG_ORDER, deriv=1, delta=dt, use="dot")
        self._buf = np.empty((0, 5))  # time, fz, gx, gy, speed

    def reset(self) -> None:
        self._buf = np.empty((0, 5))

    def push(self, time_s: np.ndarray, speed_mps: np.ndarray, fz: np.ndarray, gyro_x: np.ndarray,
             gyro_y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Returns (time_s, speed_mps, body_acc (n, 3)) for the samples now complete."""
        new = np.column_stack([time_s, speed_mps, fz, gyro_x, gyro_y]).astype(float)
        buf = np.vstack([self._buf, new])
        n_out = buf.shape[0] - self.window + 1
        if n_out <= 0:
            self._buf = buf
            return np.empty(0), np.empty(0), np.empty((0, 3))
        windows = np.lib.stride_tricks.sliding_window_view(buf[:, 3:5], self.window, axis=0)  # (n_out, 2, W)
        rates = windows @ self._coeffs
        centre = buf[self.half:self.half + n_out]
        body = np.column_stack([centre[:, 2] - self.gravity, rates[:, 0], rates[:, 1]])
        self._buf = buf[n_out:]
        return centre[:, 0], centre[:, 1], body
