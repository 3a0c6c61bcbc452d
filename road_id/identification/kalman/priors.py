"""Priors of the model-based road estimator, read from the data: sensor noise and road level."""

from __future__ import annotations

import numpy as np
from scipy import signal

from road_id.identification.kalman.config import AA_ORDER
from road_id.identification.kalman.measurement import measured_frf
from road_id.model.road import coherence_tf_distance, fwn_psd
from road_id.model.vehicle import Vehicle, body_acceleration_frf

_NOISE_BAND = (0.6, 0.95)  # band (fractions of the input Nyquist) where the noise floor is read
_NOISE_FLOOR_FRACTION = 2e-3  # smallest noise std assumed, as a fraction of the channel's RMS


def estimate_noise_std(body_acc: np.ndarray, rate_hz: float) -> np.ndarray:
    """White-noise std (3,) of each channel, from its PSD floor in 0.6-0.95 of the Nyquist rate.

    Valid when the signal has little power there: true of the car's body response at input rates
    of about 500 Hz and more (at 1 kHz the 5 % noise floor is read within a few per cent). At
    lower rates it overestimates the noise (the estimator then trusts the data less). Never below
    0.2 % of the channel's RMS, so a noise-free record does not make the filter brittle; inf for
    a channel with fewer than 64 finite samples.
    """
    acc = np.asarray(body_acc, dtype=float)
    out = np.zeros(acc.shape[1])
    for j in range(acc.shape[1]):
        x = acc[:, j]
        x = x[np.isfinite(x)]
        if x.size < 64:
            out[j] = np.inf
            continue
        x = x - x.mean()
        f, p = signal.welch(x, fs=rate_hz, nperseg=min(256, x.size))
        nyquist = rate_hz / 2.0
        band = (f >= _NOISE_BAND[0] * nyquist) & (f <= _NOISE_BAND[1] * nyquist)
        floor = float(np.median(p[band])) if band.any() else float(np.mean(p))
        out[j] = max(np.sqrt(floor * nyquist), _NOISE_FLOOR_FRACTION * np.sqrt(np.mean(x**2)))
    return out


def predicted_psd(
    vehicle: Vehicle,
    speed_mps: float,
    gd_n0_m3: float,
    freq_hz: np.ndarray,
    imu_position_m: tuple[float, float, float] | None = None,
) -> np.ndarray:
    """One-sided PSD (F, 3) of the measured channels on a filtered-white-noise road (no noise).

    The channels are [z5'', z6'', z7''], or with ``imu_position_m`` the IMU layout of
    :mod:`.measurement` (vertical acceleration at the lever arm, roll and pitch rates). Both
    tracks have the prior's PSD and the coherence of
    :func:`road_id.model.road.coherence_tf_distance` (the paper's model of real roads); the rear
    tyres see the front tracks one wheelbase later.
    """
    f = np.asarray(freq_hz, dtype=float)
    H = measured_frf(body_acceleration_frf(vehicle, f), f, imu_position_m)  # (F, 3, 4)
    n = f / speed_mps
    S = fwn_psd(n, gd_n0_m3) / speed_mps  # one-sided PSD in time, per track
    num, den = coherence_tf_distance()
    G = np.polyval(num, 2j * np.pi * n) / np.polyval(den, 2j * np.pi * n)
    e = np.exp(-2j * np.pi * f * vehicle.wheelbase_m / speed_mps)
    # Wheel inputs q = B [left, right] with B = [[1, 0], [0, 1], [e, 0], [0, e]].
    Hlr = np.stack(
        [H[:, :, 0] + H[:, :, 2] * e[:, None], H[:, :, 1] + H[:, :, 3] * e[:, None]], axis=2
    )
    cross = np.stack(
        [np.stack([np.ones_like(G), np.conj(G)], -1), np.stack([G, np.ones_like(G)], -1)], -2
    )
    return np.real(np.einsum("fcl,flm,fcm->fc", Hlr, cross, np.conj(Hlr))) * S[:, None]


def predicted_body_acc_variance(
    vehicle: Vehicle,
    speed_mps: float,
    gd_n0_m3: float,
    cutoff_hz: float | None,
    max_hz: float,
    imu_position_m: tuple[float, float, float] | None = None,
) -> np.ndarray:
    """Variance (3,) of the measured channels (:func:`predicted_psd`), low-passed as used.

    ``cutoff_hz``: the anti-alias Butterworth's cut-off (None: no filter); integrated to
    ``max_hz``.
    """
    f = np.geomspace(1e-3 * speed_mps, max_hz, 1500)
    Sacc = predicted_psd(vehicle, speed_mps, gd_n0_m3, f, imu_position_m)
    if cutoff_hz is not None:
        Sacc *= (1.0 / (1.0 + (f / cutoff_hz) ** (2 * AA_ORDER)))[:, None]
    return np.trapezoid(Sacc, f, axis=0)


def estimate_gd_n0(
    vehicle: Vehicle,
    speed_mps: np.ndarray,
    body_acc: np.ndarray,
    rate_hz: float,
    noise_std: np.ndarray,
    channels: np.ndarray,
    cutoff_hz: float | None,
    imu_position_m: tuple[float, float, float] | None = None,
    sensor_lowpass_hz: float | None = None,
) -> float | None:
    """Road level Gd(n0) (m^3): the body's measured acceleration variance matched to the model's.

    ``body_acc`` holds the input channels of the layout ``imu_position_m`` (see
    :mod:`.measurement`; the IMU's vertical channel without g).

    The measured channels are low-passed (``cutoff_hz``, the estimator's anti-alias filter) and
    their white noise (``noise_std`` at ``rate_hz``) is subtracted; the model's variance is that
    of :func:`predicted_body_acc_variance` at the median speed, behind the same filter (without
    one, behind the sensor's own low-pass ``sensor_lowpass_hz`` when there is one: the data
    went through it already). Each channel gives a ratio; the
    estimate is their mean, clipped to ISO classes A-H. None when the car stood still for most
    of the record or the signal is below the noise.
    """
    u = np.asarray(speed_mps, dtype=float)
    moving = np.isfinite(u) & (u > 1.0)
    acc = np.asarray(body_acc, dtype=float)[:, channels]
    if moving.mean() < 0.5 or acc.shape[0] < 64:
        return None
    finite = np.isfinite(acc)
    means = np.array(
        [acc[finite[:, j], j].mean() if finite[:, j].any() else 0.0 for j in range(acc.shape[1])]
    )
    acc = np.where(finite, acc, means) - means  # missing samples count as the mean
    gain2 = np.ones(len(channels))
    if cutoff_hz is not None:
        sos = signal.butter(AA_ORDER, cutoff_hz, fs=rate_hz, output="sos")
        acc = signal.sosfilt(sos, acc, axis=0)
        gain2 *= np.sum(signal.sosfilt(sos, np.r_[1.0, np.zeros(int(rate_hz))]) ** 2)
        skip = min(acc.shape[0] // 4, int(rate_hz / cutoff_hz * 10))  # the filter's start
        acc = acc[skip:]
    measured = np.var(acc, axis=0) - noise_std[channels] ** 2 * gain2
    reference = 256e-6
    model_cutoff = cutoff_hz if cutoff_hz is not None else sensor_lowpass_hz
    model = predicted_body_acc_variance(
        vehicle,
        float(np.median(u[moving])),
        reference,
        model_cutoff,
        rate_hz / 2.0,
        imu_position_m,
    )[channels]
    ratio = measured / model
    if not np.all(np.isfinite(ratio)) or np.mean(ratio) <= 0:
        return None
    return float(np.clip(reference * np.mean(ratio), 2e-6, 0.5))
