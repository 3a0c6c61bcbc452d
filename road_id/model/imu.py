"""The simulated IMU: what a sensor at a body-fixed point, turned by its mounting, reads; and when.

Readings (REP 145, sensor frame): specific force (m/s^2, +g on z when level at rest) and angular
rate (rad/s). Timing: a nominal rate (any, non-integer too), Gaussian jitter of the sample times
and independently dropped samples, as a real IMU on USB or CAN delivers them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal

from road_id.model.vehicle import N_DOF, PITCH, ROLL, ImuPose, Vehicle

GRAVITY_MPS2 = 9.80665
FINE_RATE_HZ = (
    4000.0  # irregular stamps are read off a simulation at least this fine (linear interpolation)
)
LOWPASS_ORDER = 4  # order of an IMU's own anti-alias low-pass (analog Butterworth)


@dataclass(frozen=True)
class ImuModel:
    """Accelerometer + gyro with white noise and a constant bias.

    At ``position_m`` (body frame, from the centroid), mounted with ``orientation_rpy_rad`` (sensor
    frame relative to the body, REP 103).

    Noise standard deviations are absolute (m/s^2 per axis, rad/s per axis, sensor axes); see
    :func:`road_id.model.simulation.noise_from_fraction` for the ``--noise`` convention.

    ``lowpass_hz``: the cut-off of the IMU's own anti-alias low-pass (a real MEMS part filters
    before it outputs at its rate), an analog Butterworth of order ``LOWPASS_ORDER`` applied to
    every channel before sampling (:func:`imu_lowpass`); its white noise is added after it, at
    the output rate. None: each sample is the signal at its instant (no filter: what lies above
    the Nyquist frequency aliases in).
    """

    position_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    accel_noise_mps2: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gyro_noise_radps: tuple[float, float, float] = (0.0, 0.0, 0.0)
    accel_bias_mps2: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gyro_bias_radps: tuple[float, float, float] = (0.0, 0.0, 0.0)
    orientation_rpy_rad: tuple[float, float, float] = (0.0, 0.0, 0.0)
    lowpass_hz: float | None = None

    def __post_init__(self) -> None:
        if self.lowpass_hz is not None and not (
            np.isfinite(self.lowpass_hz) and self.lowpass_hz > 0
        ):
            raise ValueError(f"lowpass_hz must be None or > 0 Hz, got {self.lowpass_hz!r}")

    @property
    def pose(self) -> ImuPose:
        """Lever arm and mounting rotation of the IMU."""
        return ImuPose(self.position_m, self.orientation_rpy_rad)

    @classmethod
    def of(cls, vehicle: Vehicle) -> ImuModel:
        """Return the vehicle's IMU (pose and low-pass), noise-free and without bias."""
        return cls(
            position_m=vehicle.imu_position_m,
            orientation_rpy_rad=vehicle.imu_orientation_rpy_rad,
            lowpass_hz=vehicle.imu_lowpass_hz,
        )


def imu_signals(
    states: np.ndarray,
    body_acc: np.ndarray,
    position_m: tuple[float, float, float],
    longitudinal_acc_mps2: np.ndarray | float = 0.0,
    orientation_rpy_rad: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> tuple[np.ndarray, np.ndarray]:
    """Noise-free specific force (n, 3) and gyro rates (n, 3) at a body-fixed point, sensor frame.

    Small-angle rigid-body kinematics of the sprung mass:
    ``a = a_c + alpha x r + omega x (omega x r)`` with ``alpha = (z6'', z7'', 0)`` and
    ``omega = (z6', z7', 0)``, so the vertical acceleration at ``(x, y, z)`` is
    ``z5'' + y z6'' - x z7''`` plus the (small) centripetal term; gravity is rotated into the
    tilted body frame (roll phi, pitch theta), so a level IMU at rest reads ``[0, 0, +g]``.
    Body-frame vectors are then turned into the sensor frame: ``v_sensor = R^T v_body``.
    """
    r = np.asarray(position_m, dtype=float)
    phi, theta = states[:, ROLL], states[:, PITCH]
    omega = np.column_stack(
        [states[:, N_DOF + ROLL], states[:, N_DOF + PITCH], np.zeros(len(states))]
    )
    alpha = np.column_stack([body_acc[:, 1], body_acc[:, 2], np.zeros(len(states))])
    acc = (
        np.cross(alpha, r)
        + omega * (omega @ r)[:, None]
        - r[None, :] * np.sum(omega**2, axis=1)[:, None]
    )
    acc[:, 0] += np.asarray(longitudinal_acc_mps2)
    acc[:, 2] += body_acc[:, 0]
    force = acc + GRAVITY_MPS2 * np.column_stack(
        [-np.sin(theta), np.sin(phi) * np.cos(theta), np.cos(phi) * np.cos(theta)]
    )
    rot = ImuPose(tuple(r), orientation_rpy_rad).rotation  # v_body = rot @ v_sensor
    return force @ rot, omega @ rot


def imu_lowpass(values: np.ndarray, rate_hz: float, cutoff_hz: float) -> np.ndarray:
    """Low-pass uniform samples (n, k) at ``rate_hz`` as an IMU's anti-alias filter, from rest.

    The analog Butterworth of order ``LOWPASS_ORDER`` and cut-off ``cutoff_hz``, discretised
    exactly for an input linear between samples (first-order hold); it starts settled on the
    first sample (the car starts at rest), so gravity passes without a transient.
    """
    b, a = signal.butter(LOWPASS_ORDER, 2.0 * np.pi * cutoff_hz, analog=True)
    bd, ad, _ = signal.cont2discrete((b, a), 1.0 / rate_hz, method="foh")
    sos = signal.tf2sos(np.ravel(bd), ad)
    x = np.asarray(values, dtype=float)
    zi = signal.sosfilt_zi(sos)[:, :, None] * x[0][None, None, :]
    return signal.sosfilt(sos, x, axis=0, zi=zi)[0]


def imu_readings(
    imu: ImuModel,
    states: np.ndarray,
    body_acc: np.ndarray,
    longitudinal_acc_mps2: np.ndarray,
    lowpassed: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Noise-free specific force and gyro rates (n, 3) each of ``imu`` at these samples.

    ``lowpassed``: its low-passed ``[force, gyro]`` (n, 6) read off the fine simulation
    (:func:`lowpassed_imu_signals`), taken as they are; None: the signals at the samples.
    """
    if lowpassed is not None:
        return lowpassed[:, :3], lowpassed[:, 3:]
    return imu_signals(
        states, body_acc, imu.position_m, longitudinal_acc_mps2, imu.orientation_rpy_rad
    )


def lowpassed_imu_signals(
    imu: ImuModel,
    states: np.ndarray,
    body_acc: np.ndarray,
    longitudinal_acc_mps2: np.ndarray,
    rate_hz: float,
) -> np.ndarray | None:
    """Return an IMU's low-passed ``[force (3), gyro (3)]`` (n, 6) off uniform samples.

    None when it has no low-pass (its readings are then the signals at its sample times).
    """
    if imu.lowpass_hz is None:
        return None
    fine = np.hstack(imu_readings(imu, states, body_acc, longitudinal_acc_mps2))
    return imu_lowpass(fine, rate_hz, imu.lowpass_hz)


@dataclass(frozen=True)
class StreamTiming:
    """When a real IMU delivers samples.

    Nominal ``rate_hz``, Gaussian stamp jitter (std, s), and a fraction of samples dropped at
    random (the first and last are kept).
    """

    rate_hz: float
    jitter_s: float = 0.0
    drop_fraction: float = 0.0

    def __post_init__(self) -> None:
        if not self.rate_hz > 0:
            raise ValueError(f"rate must be > 0 Hz, got {self.rate_hz}")
        if not 0 <= self.jitter_s < 0.25 / self.rate_hz:
            raise ValueError(
                f"jitter must be in [0, a quarter period = {0.25 / self.rate_hz:g} s), "
                f"got {self.jitter_s}"
            )
        if not 0 <= self.drop_fraction < 0.5:
            raise ValueError(f"drop fraction must be in [0, 0.5), got {self.drop_fraction}")

    @property
    def irregular(self) -> bool:
        """True when the stamps are jittered or samples are dropped."""
        return self.jitter_s > 0 or self.drop_fraction > 0

    def stamps(self, duration_s: float, rng: np.random.Generator) -> np.ndarray:
        """Sample times (s) over ``[0, duration_s]``: jittered (<= 0.45 period), some dropped."""
        n = int(round(duration_s * self.rate_hz)) + 1
        t = np.arange(n) / self.rate_hz
        if self.jitter_s > 0:
            t = t + np.clip(
                rng.standard_normal(n) * self.jitter_s, -0.45 / self.rate_hz, 0.45 / self.rate_hz
            )
            t[0], t[-1] = 0.0, min(t[-1], duration_s)
        keep = rng.random(n) >= self.drop_fraction
        keep[[0, -1]] = True
        return t[keep]

    def fine_rate_hz(self) -> float:
        """Uniform simulation rate the stamps are read from: a multiple of the nominal rate."""
        return self.rate_hz * max(1, int(np.ceil(FINE_RATE_HZ / self.rate_hz)))


def sample_at(time_fine: np.ndarray, values: np.ndarray, stamps: np.ndarray) -> np.ndarray:
    """Linear interpolation of (n, k) values on a fine uniform grid at the given stamps."""
    values = np.asarray(values, dtype=float)
    if values.ndim == 1:
        return np.interp(stamps, time_fine, values)
    return np.column_stack(
        [np.interp(stamps, time_fine, values[:, j]) for j in range(values.shape[1])]
    )
