"""Model-based road estimator: a Kalman filter on the 7-DOF car with the road as states, and a smoother.

Inputs are the body's ``[z5'', z6'', z7'']`` (bounce m/s^2, roll and pitch rad/s^2; body frame,
REP 103) and the forward speed u (m/s), sampled uniformly in time (1 kHz typical). The output is
the elevation (m) of the left and right front tracks with its uncertainty, on a uniform grid in
the front axle's distance from the first input sample (spacing ``grid_dx_m``).

Model (from the vehicle YAML and the measured speed; nothing is trained):

* Car: the 14-state model of :func:`road_id.model.vehicle.state_space`, discretised exactly for a road
  that is linear between sub-steps (first-order hold, so the tyre damping sees the road rate).
* Anti-alias filter: the input is low-passed by a Butterworth filter before it is decimated to
  ``rate_hz``. The same analog filter is part of the model (a few states per channel, driven by
  the car's accelerations), so the decimated samples are modelled exactly, phase lag and what
  little aliases included. The sensor's white noise is modelled where it enters, at the filter's
  input, so its colour after the filter is modelled too.
* Road prior: each track is the filtered-white-noise road, an OU process in distance
  ``dq/dx = -2 pi n00 q + white noise`` with stationary variance ``fwn_variance(gd_n0_m3)``.
  A track is held as states on a uniform grid in distance (spacing ``grid_dx_m``) spanning the
  rear axle to just ahead of the front axle; a tyre's input is the linear interpolation of the
  two grid states around it. As the car moves on, states behind the rear axle are dropped and new
  ones ahead of the front axle are appended from the prior (an exact AR(1) in distance). Within
  one step the tyres' paths are followed in sub-steps of at most half a grid spacing, so every
  grid state a tyre passes drives the car. The rear tyres read the states the front tyres passed
  one wheelbase earlier: the exact rear delay ``(a + b) / u`` at any speed, varying speed and
  standstill included (the grid moves only when the car does; at zero speed nothing new is
  estimated and nothing is published).
  The left and right tracks are independent in the prior: their partial coherence is ignored.
* Without roll (``use_roll=False``) only ``z5''`` and ``z7''`` are used. They do not tell the
  left track from the right, so ``left_m = right_m = avg_m``; ``sigma_left_m`` and
  ``sigma_right_m`` are then the filter's own, which include the unobserved half-difference.
  With roll, ``z6''`` is used too and the tracks are estimated separately.

Estimator: a time-varying Kalman filter at ``rate_hz`` (a channel with a missing sample skips
its update) and a fixed-lag smoother, the modified Bryson-Frazier form of the Rauch-Tung-Striebel
smoother (no inverse of the state covariance, which is ill-conditioned here). The car's states
are scaled by their typical size and the road's by the prior's std, or the backward recursion
drowns in rounding. Estimates are published in blocks (``block_m``) once ``lag_m`` more has been
driven; each published block is cross-faded from its own backward pass to the next block's, so
the profile has no steps where passes of different horizons meet (see ``_blend_held``). Blocks
are fixed by the data (distance and time), so :meth:`KalmanRoadEstimator.push` over chunks of
any size gives the same numbers as :meth:`KalmanRoadEstimator.estimate` on the whole record when
the priors are the same (given ``noise_std`` and fixed ``gd_n0_m3``; otherwise ``estimate``
estimates them from the whole record and a stream from its first ``init_window_s``).

The road level: with ``estimate_gd`` the prior's Gd(n0) is set so that the model's body
acceleration variance matches the measured one (:func:`estimate_gd_n0`), so one configuration
serves ISO classes A-H; the fixed ``gd_n0_m3`` (class C) is the fallback.

Input conventions: time stamps must increase; the sampling interval is the median step of the
first samples, and a larger step (dropped samples) is filled with missing samples (up to
``max_gap_s``). Non-finite accelerations are missing measurements (the outputs they affect are
flagged in ``RoadEstimate.missing``); a non-finite speed holds the last one. Output is never NaN.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass, fields, replace

import numpy as np
from scipy import linalg, signal

from road_id.errors import ConfigError, UserError
from road_id.model.road import N00_CYCLES_PER_M, coherence_tf_distance, fwn_psd, fwn_variance
from road_id.model.vehicle import BOUNCE, N_DOF, N_STATES, Vehicle, body_acceleration_frf, matrices, state_space

CHANNELS = ("z5_ddot_mps2", "z6_ddot_radps2", "z7_ddot_radps2")  # columns of body_acc
AA_ORDER = 4                 # order of the anti-alias Butterworth low-pass (even)
AA_CUTOFF_FRACTION = 0.3     # its cut-off as a fraction of the estimator's rate (60 Hz at 200 Hz)
_NOISE_BAND = (0.6, 0.95)    # band (fractions of the input Nyquist) where the noise floor is read
_NOISE_FLOOR_FRACTION = 2e-3  # smallest noise std assumed, as a fraction of the channel's RMS
_INIT_SAMPLES = 16           # samples buffered before the sampling interval is fixed
_MAX_SUBSTEPS = 64           # cap on the sub-steps of one step (a speed glitch must not stall it)
_R_FRACTION = 1e-4            # direct measurement noise, as a fraction of the filtered noise


@dataclass(frozen=True)
class KalmanConfig:
    """Settings of :class:`KalmanRoadEstimator` (SI units).

    rate_hz: the estimator's internal rate; the input is low-passed and decimated by the integer
        factor nearest to (input rate / rate_hz), none if the input is not faster.
    lag_s, lag_m: fixed-lag smoothing horizon. Estimates are smoothed in blocks; a block's pass
        starts once the car has driven ``lag_m`` beyond its end, or ``lag_s`` seconds have passed
        since (whichever comes first: ``lag_s`` bounds the latency when the car is slow or
        stops). The horizon is in distance because the long waves that dominate the 0.5-30 m
        band are pinned down only by the response over some of their lengths.
    block_m, block_s: a block closes after ``block_m`` of travel or ``block_s`` seconds. A block
        is published (cross-faded into the next pass) when the next block's pass is done, so the
        streaming latency is at most lag + 2 blocks (:meth:`KalmanRoadEstimator.latency_s`). The
        smoother costs about (lag + 2 block) / block backward steps per step for the estimate and
        (lag + block) / block for its variance.
    use_roll: measure ``z6''`` too (separates the left and right tracks).
    noise_std: white-noise std of the [z5'', z6'', z7''] input samples at the input rate
        (m/s^2, rad/s^2, rad/s^2); None estimates it from the high-frequency floor of the input
        (the whole record offline; the first ``init_window_s`` seconds when streaming).
    gd_n0_m3: road prior level Gd(n0) (m^3); the default is ISO class C's geometric mean.
    estimate_gd: estimate the prior level from the data instead (:func:`estimate_gd_n0`: the
        whole record offline, the first ``init_window_s`` seconds when streaming); ``gd_n0_m3``
        is then the fallback when that is impossible (the car hardly moves).
    grid_dx_m: spacing in distance of the road states, and of the published estimates.
    init_window_s: seconds buffered at the start of a stream to estimate the noise (when
        ``noise_std`` is None) and the road level (when ``estimate_gd``).
    max_gap_s: the largest time-stamp gap filled with missing samples; a larger one is an error.
    """

    rate_hz: float = 200.0
    lag_s: float = 10.0
    use_roll: bool = False
    noise_std: tuple[float, float, float] | None = None
    gd_n0_m3: float = 256e-6
    lag_m: float = 60.0
    block_m: float = 60.0
    block_s: float = 10.0
    grid_dx_m: float = 0.1
    estimate_gd: bool = True
    init_window_s: float = 10.0
    max_gap_s: float = 1.0

    def __post_init__(self) -> None:
        for name in ("rate_hz", "gd_n0_m3", "grid_dx_m", "block_m", "block_s", "init_window_s", "max_gap_s"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value) \
                    or value <= 0:
                raise ConfigError(f"KalmanConfig.{name} must be a finite number > 0, got {value!r}")
        for name in ("lag_s", "lag_m"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value) \
                    or value < 0:
                raise ConfigError(f"KalmanConfig.{name} must be a finite number >= 0, got {value!r}")
        for name in ("use_roll", "estimate_gd"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f"KalmanConfig.{name} must be true or false, got {getattr(self, name)!r}")
        if self.noise_std is not None:
            std = np.asarray(self.noise_std, dtype=float)
            if std.shape != (3,) or not np.all(np.isfinite(std)) or np.any(std < 0):
                raise ConfigError("KalmanConfig.noise_std must be None or three finite numbers >= 0 "
                                  f"for [z5'', z6'', z7''], got {self.noise_std!r}")


@dataclass(frozen=True)
class RoadEstimate:
    """Front-track elevation estimates (m), raw (not band-passed), one per road grid state.

    distance_m: front-axle distance from the first input sample (m), uniform in steps of
    ``grid_dx_m``; time_s: when the front axle passed that point (s, the input's clock).
    sigma_*: the smoother's standard deviation (m): that of the fixed-lag smoother with the
    configured horizon, an upper bound for the published (cross-faded) estimate. missing: True
    where a measurement was missing (non-finite input, a filled time gap, an unknown speed, or the
    first ~50 ms while the anti-alias filter settles) while the front axle passed.
    """

    time_s: np.ndarray
    distance_m: np.ndarray
    left_m: np.ndarray
    right_m: np.ndarray
    avg_m: np.ndarray
    sigma_left_m: np.ndarray
    sigma_right_m: np.ndarray
    sigma_avg_m: np.ndarray
    missing: np.ndarray

    def __len__(self) -> int:
        return int(self.time_s.size)

    @staticmethod
    def concatenate(parts: list[RoadEstimate | None]) -> RoadEstimate | None:
        """Join consecutive estimates; None when there are none."""
        kept = [p for p in parts if p is not None and len(p)]
        if not kept:
            return None
        return RoadEstimate(**{f.name: np.concatenate([getattr(p, f.name) for p in kept])
                               for f in fields(RoadEstimate)})


# --------------------------------------------------------------------------- noise estimate
def estimate_noise_std(body_acc: np.ndarray, rate_hz: float) -> np.ndarray:
    """White-noise std (3,) of each channel from its PSD floor in 0.6-0.95 of the Nyquist frequency.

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


def predicted_body_acc_variance(vehicle: Vehicle, speed_mps: float, gd_n0_m3: float,
                                cutoff_hz: float | None, max_hz: float) -> np.ndarray:
    """Variance (3,) of [z5'', z6'', z7''] on a filtered-white-noise road, low-passed as the estimator does.

    Both tracks have the prior's PSD and the coherence of :func:`road_id.model.road.coherence_tf_distance`
    (the paper's model of real roads); the rear tyres see the front tracks one wheelbase later.
    ``cutoff_hz``: the anti-alias Butterworth's cut-off (None: no filter); integrated to ``max_hz``.
    """
    f = np.geomspace(1e-3 * speed_mps, max_hz, 1500)
    H = body_acceleration_frf(vehicle, f)                      # (F, 3, 4)
    n = f / speed_mps
    S = fwn_psd(n, gd_n0_m3) / speed_mps                       # one-sided PSD in time, per track
    num, den = coherence_tf_distance()
    G = np.polyval(num, 2j * np.pi * n) / np.polyval(den, 2j * np.pi * n)
    e = np.exp(-2j * np.pi * f * vehicle.wheelbase_m / speed_mps)
    # Wheel inputs q = B [left, right] with B = [[1, 0], [0, 1], [e, 0], [0, e]].
    Hlr = np.stack([H[:, :, 0] + H[:, :, 2] * e[:, None], H[:, :, 1] + H[:, :, 3] * e[:, None]], axis=2)
    cross = np.stack([np.stack([np.ones_like(G), np.conj(G)], -1), np.stack([G, np.ones_like(G)], -1)], -2)
    Sacc = np.real(np.einsum("fcl,flm,fcm->fc", Hlr, cross, np.conj(Hlr))) * S[:, None]
    if cutoff_hz is not None:
        Sacc *= (1.0 / (1.0 + (f / cutoff_hz) ** (2 * AA_ORDER)))[:, None]
    return np.trapezoid(Sacc, f, axis=0)


def estimate_gd_n0(vehicle: Vehicle, speed_mps: np.ndarray, body_acc: np.ndarray, rate_hz: float,
                   noise_std: np.ndarray, channels: np.ndarray, cutoff_hz: float | None) -> float | None:
    """Road level Gd(n0) (m^3) by matching the body's measured acceleration variance to the model's.

    The measured channels are low-passed (``cutoff_hz``, the estimator's anti-alias filter) and
    their white noise (``noise_std`` at ``rate_hz``) is subtracted; the model's variance is that
    of :func:`predicted_body_acc_variance` at the median speed. Each channel gives a ratio; the
    estimate is their mean, clipped to ISO classes A-H. None when the car stood still for most
    of the record or the signal is below the noise.
    """
    u = np.asarray(speed_mps, dtype=float)
    moving = np.isfinite(u) & (u > 1.0)
    acc = np.asarray(body_acc, dtype=float)[:, channels]
    if moving.mean() < 0.5 or acc.shape[0] < 64:
        return None
    finite = np.isfinite(acc)
    means = np.array([acc[finite[:, j], j].mean() if finite[:, j].any() else 0.0 for j in range(acc.shape[1])])
    acc = np.where(finite, acc, means) - means  # missing samples count as the mean
    gain2 = np.ones(len(channels))
    if cutoff_hz is not None:
        sos = signal.butter(AA_ORDER, cutoff_hz, fs=rate_hz, output="sos")
        acc = signal.sosfilt(sos, acc, axis=0)
        gain2 *= np.sum(signal.sosfilt(sos, np.r_[1.0, np.zeros(int(rate_hz))]) ** 2)
        acc = acc[min(acc.shape[0] // 4, int(rate_hz / cutoff_hz * 10)):]  # skip the filter's start
    measured = np.var(acc, axis=0) - noise_std[channels] ** 2 * gain2
    reference = 256e-6
    model = predicted_body_acc_variance(vehicle, float(np.median(u[moving])), reference, cutoff_hz,
                                        rate_hz / 2.0)[channels]
    ratio = measured / model
    if not np.all(np.isfinite(ratio)) or np.mean(ratio) <= 0:
        return None
    return float(np.clip(reference * np.mean(ratio), 2e-6, 0.5))


# --------------------------------------------------------------------------- anti-alias filter
def antialias_analog(cutoff_hz: float, order: int = AA_ORDER) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Analog Butterworth low-pass of one channel as a state space (A, B, C), unit DC gain.

    A cascade of second-order sections, each with states ``(p, v)``:
    ``p' = w v``, ``v' = w (u - p) - 2 zeta w v`` (p follows the section's input u at DC, v is a
    scaled rate), so all states have the signal's own scale (well conditioned next to the car).
    """
    if order % 2:
        raise ValueError("anti-alias order must be even")
    w = 2.0 * np.pi * cutoff_hz
    n = order
    A = np.zeros((n, n))
    B = np.zeros(n)
    B[1] = w
    for i in range(n // 2):
        zeta = np.sin(np.pi * (2 * i + 1) / (2 * n))  # Butterworth pole damping ratios
        p, v = 2 * i, 2 * i + 1
        A[p, v] = w
        A[v, p] = -w
        A[v, v] = -2.0 * zeta * w
        if i > 0:
            A[v, 2 * i - 2] = w  # input of this section: p of the previous one
    C = np.zeros(n)
    C[n - 2] = 1.0
    return A, B, C


def _foh(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact first-order-hold discretisation: x+ = Phi x + G0 u + G1 (u+ - u) / dt for x' = A x + B u."""
    n, m = A.shape[0], B.shape[1]
    aug = np.zeros((n + 2 * m, n + 2 * m))
    aug[:n, :n] = A
    aug[:n, n:n + m] = B
    aug[n:n + m, n + m:] = np.eye(m)
    E = linalg.expm(aug * dt)
    return E[:n, :n], E[:n, n:n + m], E[:n, n + m:]


class _Decimator:
    """Streaming anti-alias low-pass + decimation by ``factor``, with a missing-sample mask.

    The low-pass is :func:`antialias_analog` discretised exactly at the input step for an input
    linear between samples. Output j is the filter output at input sample ``j * factor``. A
    non-finite input is replaced by the last finite one, and the outputs of the next ``settle``
    input samples (and of the first ones, while the filter starts from rest) are marked invalid.
    ``factor == 1``: no filter, each sample is its own output.
    """

    def __init__(self, factor: int, dt_in_s: float, cutoff_hz: float, channels: int) -> None:
        self.factor = factor
        self._channels = channels
        if factor > 1:
            A, B, C = antialias_analog(cutoff_hz)
            Phi, G0, G1 = _foh(A, B[:, None], dt_in_s)
            Bd1 = G1[:, 0] / dt_in_s
            # z+ = Phi z + (G0 - Bd1) u + Bd1 u+; with xi = z - Bd1 u: xi+ = Phi xi + (Phi Bd1 + G0 - Bd1) u,
            # output C z = C xi + C Bd1 u.
            b, a = signal.ss2tf(Phi, (Phi @ Bd1 + G0[:, 0] - Bd1)[:, None], C[None, :], np.array([[C @ Bd1]]))
            self.sos = signal.tf2sos(b[0], a)
            impulse = signal.sosfilt(self.sos, np.r_[1.0, np.zeros(int(2.0 / dt_in_s))])
            envelope = np.abs(impulse) / np.max(np.abs(impulse))
            self.settle = int(np.flatnonzero(envelope > 1e-3)[-1]) + 1  # samples to forget a disturbance
            self._zi = np.zeros((self.sos.shape[0], 2, channels))
        else:
            self.sos, self.settle, self._zi = None, 1, None
        self._since_bad = np.zeros(channels, dtype=int)  # input samples since the last bad one
        self._last = np.zeros(channels)
        self._n = 0

    def push(self, values: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Filter input rows (n, c); returns (output step numbers, values (m, c), valid (m, c))."""
        n_in = values.shape[0]
        idx = np.arange(n_in)
        bad = ~np.isfinite(values)
        held = values.copy()
        since = np.empty((n_in, self._channels), dtype=int)
        for j in range(self._channels):
            last_good = np.maximum.accumulate(np.where(~bad[:, j], idx, -1))
            held[:, j] = np.where(last_good >= 0, values[np.maximum(last_good, 0), j], self._last[j])
            last_bad = np.maximum.accumulate(np.where(bad[:, j], idx, -1))
            since[:, j] = np.where(last_bad >= 0, idx - last_bad, self._since_bad[j] + idx + 1)
        if self.sos is not None:
            filtered, self._zi = signal.sosfilt(self.sos, held, axis=0, zi=self._zi)
        else:
            filtered = held
        if n_in:
            self._last = held[-1].copy()
            self._since_bad = since[-1].copy()
        index = self._n + idx
        keep = index % self.factor == 0
        self._n += n_in
        return index[keep] // self.factor, filtered[keep], since[keep] >= self.settle


# --------------------------------------------------------------------------- the filter
def _inverse(S: np.ndarray) -> np.ndarray:
    """Inverse of a small symmetric positive-definite matrix (closed form up to 2 x 2)."""
    if S.shape == (2, 2):
        a, b, d = S[0, 0], S[0, 1], S[1, 1]
        return np.array([[d, -b], [-b, a]]) / (a * d - b * b)
    if S.shape == (1, 1):
        return 1.0 / S
    return np.linalg.inv(S)


class _Shift:
    """The road states' transition over one step: drop ``s`` states behind, append ``s`` ahead.

    ``apply(X)`` is ``F X`` for the (2M, 2M) F that maps the old road states (left, then right)
    to the new ones' predicted mean (a kept state is copied; a new one is ``rho^a`` times the old
    frontmost state of its track, ``a`` grid steps behind it); ``add_t(X, Y)`` adds ``F' X`` to Y.
    """

    def __init__(self, M: int, s: int, rho: float) -> None:
        self.M, self.s = M, s
        self.keep = max(0, M - s)
        self.offsets = np.arange(self.keep, M) - (M - 1 - s)  # a of the new states in the window
        self.scale = rho ** self.offsets
        src = np.concatenate([np.arange(self.keep) + s, np.full(M - self.keep, M - 1)])
        self._src = np.concatenate([src, src + M])
        self._mult = np.concatenate([np.ones(self.keep), self.scale] * 2)

    def apply(self, X: np.ndarray) -> np.ndarray:
        if self.s == 0:
            return X
        return X[self._src] * (self._mult[:, None] if X.ndim == 2 else self._mult)

    def add_t(self, X: np.ndarray, Y: np.ndarray) -> None:
        """Y += F' X, in place."""
        if self.s == 0:
            Y += X
            return
        M, s, keep = self.M, self.s, self.keep
        Y[s:M] += X[:keep]
        Y[M + s:] += X[M:M + keep]
        Y[M - 1] += self.scale @ X[keep:M]
        Y[2 * M - 1] += self.scale @ X[M + keep:]


@dataclass
class _Step:
    """What the backward pass needs of one filter step."""

    missing: bool
    distance_m: float           # front-axle distance at this step
    Phi: np.ndarray | None      # transition from the previous step: A = [[Phi, T], [0, F]]
    T: np.ndarray | None
    shift: _Shift | None
    rows: np.ndarray            # measurement rows used (indices into Hv)
    HS: np.ndarray | None       # S^-1 (m, m), the innovation's inverse covariance
    K: np.ndarray | None        # Kalman gain (n, m)
    innovation: np.ndarray | None
    out_cols: np.ndarray        # state columns published at this step: left states, then right
    out_distance: np.ndarray    # their front-axle distances (m)
    out_time: np.ndarray        # when the front axle passed them (s)
    out_pred: np.ndarray | None  # predicted values of those states
    out_gain: np.ndarray | None  # P_pred[:, out_cols]
    out_cov: np.ndarray | None   # P_pred[out_cols][:, out_cols]


class _RoadKalman:
    """Kalman filter + block fixed-lag smoother at a fixed step ``dt`` (see module docstring).

    State ``[car (14) | anti-alias states | left track grid (M) | right track grid (M)]``; the
    oldest grid state has grid index ``j0`` (front-axle distance ``j0 * h``).
    """

    def __init__(self, vehicle: Vehicle, config: KalmanConfig, dt_s: float, noise_std_in: np.ndarray,
                 dt_in_s: float, cutoff_hz: float | None) -> None:
        self.vehicle = vehicle
        self.dt = dt_s
        self.h = config.grid_dx_m
        self.wheelbase = vehicle.wheelbase_m
        self.use_roll = config.use_roll
        self.rows_all = np.array([0, 1, 2] if config.use_roll else [0, 2])
        self._build_car(cutoff_hz, np.asarray(noise_std_in, dtype=float), dt_in_s, config.gd_n0_m3)
        self._models: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._shifts: dict[int, _Shift] = {}
        self._grids: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}
        self._news: dict[int, dict[str, np.ndarray]] = {}
        self._wheel_axle = np.array([0, 0, 1, 1])  # FL, FR, RL, RR: front or rear axle
        self.M = int(np.ceil(self.wheelbase / self.h - 1e-9)) + 3  # grid states per track
        self.n = self.nv + 2 * self.M
        self.var = fwn_variance(config.gd_n0_m3)
        self.road_scale = float(np.sqrt(self.var))  # road states are held in units of the prior std
        self.rho = float(np.exp(-2.0 * np.pi * N00_CYCLES_PER_M * self.h))
        self.lag_m, self.lag_s = config.lag_m, config.lag_s
        self.block_m, self.block_s = config.block_m, config.block_s
        self._static = np.linalg.solve(matrices(vehicle).K, matrices(vehicle).Kt)  # Z at rest on q
        self.k = -1                 # number of the last filtered step
        self.j0 = 0
        self.distance = 0.0
        self.time = 0.0
        self.next_tap = 0           # grid index of the next state to publish
        self.x = np.zeros(self.n)
        self.P = np.zeros((self.n, self.n))
        self.store: deque[_Step] = deque()
        self.first_stored = 0       # step number of store[0]
        self.next_output = 0        # first step not yet in a smoothed block
        self.block_start: tuple[float, float] | None = None  # (time, distance) of the open block's start
        self.closed: deque[tuple[int, float, float]] = deque()  # (last step, time, distance) of closed blocks
        self.held: dict[str, np.ndarray] | None = None  # the last smoothed block, waiting to be blended
        self.held_start = 0         # its first step

    # ---- model
    def _build_car(self, cutoff_hz: float | None, noise_std_in: np.ndarray, dt_in_s: float,
                   config_gd_n0_m3: float) -> None:
        """Continuous car model with, per measured channel, its anti-alias filter and noise.

        Sets nv, A_car (nv, nv), Bq_car and Bqd_car (nv, 4), the measurement rows Hv (3, nv), the
        measurement noise variances R (3,) and Qn (nv, nv), the filter states' noise per step.
        """
        ss = state_space(self.vehicle)
        C_acc = ss.A[N_DOF + BOUNCE:, :]  # [z5'', z6'', z7''] = C_acc x (no direct road term)
        self.Qn = None
        if cutoff_hz is None:  # no decimation: the samples themselves, white noise on each
            self.nv = N_STATES
            self.A_car, self.Bq_car, self.Bqd_car = ss.A, ss.Bq, ss.Bqd
            self._scale_car(config_gd_n0_m3)
            self.Hv = C_acc * self.scale[None, :]
            self.R = np.maximum(noise_std_in, 1e-12) ** 2
            self.meas_state = None
            self.meas_scale = np.ones(3)
            return
        Af, Bf, Cf = antialias_analog(cutoff_hz)
        order = Af.shape[0]
        self.nv = N_STATES + order * self.rows_all.size
        A = np.zeros((self.nv, self.nv))
        A[:N_STATES, :N_STATES] = ss.A
        self.Hv = np.zeros((3, self.nv))
        Bn = np.zeros((self.nv, 3))  # where each channel's sensor noise enters
        for i, ch in enumerate(self.rows_all):
            sl = slice(N_STATES + order * i, N_STATES + order * (i + 1))
            A[sl, sl] = Af
            A[sl, :N_STATES] = np.outer(Bf, C_acc[ch])
            self.Hv[ch, sl] = Cf
            Bn[sl, ch] = Bf
        self.A_car = A
        self.Bq_car = np.vstack([ss.Bq, np.zeros((self.nv - N_STATES, 4))])
        self.Bqd_car = np.vstack([ss.Bqd, np.zeros((self.nv - N_STATES, 4))])
        # Sensor noise: white samples of variance s^2 every dt_in act like continuous white noise
        # of PSD s^2 dt_in at the filter's input.
        self._scale_car(config_gd_n0_m3)
        Bn = Bn / self.scale[:, None]
        Qc = Bn @ np.diag(noise_std_in**2 * dt_in_s) @ Bn.T
        n = self.nv
        van = np.zeros((2 * n, 2 * n))  # Van Loan: the noise's share over one step
        van[:n, :n] = -self.A_car
        van[:n, n:] = Qc
        van[n:, n:] = self.A_car.T
        E = linalg.expm(van * self.dt)
        self.Qn = E[n:, n:].T @ E[:n, n:]
        self.Qn = 0.5 * (self.Qn + self.Qn.T)
        # Each measured channel is one (scaled) filter state: y / scale is measured directly.
        self.meas_state = np.full(3, -1)
        self.meas_scale = np.ones(3)
        for ch in self.rows_all:
            i = int(np.flatnonzero(self.Hv[ch])[0])
            self.meas_state[ch], self.meas_scale[ch] = i, self.scale[i]
        self.Hv = np.zeros((3, self.nv))
        self.Hv[self.rows_all, self.meas_state[self.rows_all]] = 1.0
        out_var = np.diag(self.Hv @ self.Qn @ self.Hv.T)  # about the filtered noise's variance
        # A tiny direct noise keeps S well conditioned.
        self.R = np.maximum(_R_FRACTION * out_var, 1e-24)

    def _scale_car(self, gd_n0_m3: float) -> None:
        """Express the car (and filter) states in units of their typical size, for conditioning.

        The scales are the stationary standard deviations of the car driven by the road prior at
        20 m/s (each tyre an independent OU road in time); the states become ``x / scale``.
        Without it the states span eight orders of magnitude and the smoother's backward
        recursion loses itself in rounding.
        """
        u_ref = 20.0
        a = 2.0 * np.pi * N00_CYCLES_PER_M * u_ref
        b = np.sqrt(2.0 * a * fwn_variance(gd_n0_m3))
        n = self.nv
        A_aug = np.zeros((n + 4, n + 4))
        A_aug[:n, :n] = self.A_car
        A_aug[:n, n:] = self.Bq_car - a * self.Bqd_car
        A_aug[n:, n:] = -a * np.eye(4)
        B_w = np.vstack([self.Bqd_car * b, b * np.eye(4)])
        cov = linalg.solve_continuous_lyapunov(A_aug, -B_w @ B_w.T)
        scale = np.sqrt(np.clip(np.diag(cov)[:n], 0.0, None))
        scale = np.where(scale > 0, scale, 1.0)
        self.scale = scale
        self.A_car = self.A_car * scale[None, :] / scale[:, None]
        self.Bq_car = self.Bq_car / scale[:, None]
        self.Bqd_car = self.Bqd_car / scale[:, None]

    def _sub_model(self, n_sub: int) -> tuple[np.ndarray, np.ndarray]:
        """(Phi over the step, B) for ``n_sub`` equal sub-steps.

        With road heights q_i (4,) at the sub-step ends (first-order hold between them, so the
        tyre damping sees their rate), ``x+ = Phi x + sum_i B_i q_i``; returned flattened as
        (nv, 4 (n_sub + 1)) and per road prior std (the road states' unit).
        """
        if n_sub not in self._models:
            dt = self.dt / n_sub
            n = self.nv
            aug = np.zeros((n + 8, n + 8))
            aug[:n, :n] = self.A_car
            aug[:n, n:n + 4] = self.Bq_car
            aug[:n, n + 4:] = self.Bqd_car
            aug[n:n + 4, n + 4:] = np.eye(4)
            E = linalg.expm(aug * dt)
            Phi_sub, Gq, Gs = E[:n, :n], E[:n, n:n + 4], E[:n, n + 4:]
            Gqm, Gsd = Gq - Gs / dt, Gs / dt  # coefficients of q_i and q_{i+1}
            powers = [np.eye(n)]
            for _ in range(n_sub):
                powers.append(Phi_sub @ powers[-1])
            B = np.zeros((n_sub + 1, n, 4))
            for i in range(n_sub):
                B[i] += powers[n_sub - 1 - i] @ Gqm
                B[i + 1] += powers[n_sub - 1 - i] @ Gsd
            # Flattened to (nv, 4 (n_sub + 1)) and per road prior std, for U = B @ W.
            self._models[n_sub] = (powers[n_sub], B.transpose(1, 0, 2).reshape(n, -1) * self.road_scale)
        return self._models[n_sub]

    def _grid(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """np.ix_(idx, idx), cached (few distinct measurement sets)."""
        key = idx.tobytes()
        if key not in self._grids:
            self._grids[key] = np.ix_(idx, idx)
        return self._grids[key]

    def _shift(self, s: int) -> _Shift:
        if s not in self._shifts:
            self._shifts[s] = _Shift(self.M, s, self.rho)
        return self._shifts[s]

    # ---- geometry
    def _grid_start(self, distance_m: float) -> int:
        return int(np.floor((distance_m - self.wheelbase) / self.h + 1e-9))

    def _inputs(self, positions: np.ndarray, j0: int, width: int) -> np.ndarray:
        """W (4 len(positions), 2 width): tyre inputs FL, FR, RL, RR (rows, per position) at
        front-axle positions, from grid states starting at index j0 (``width`` per track: the
        left block, then the right)."""
        count = positions.size
        g = np.concatenate([positions, positions - self.wheelbase]) / self.h  # front, then rear
        j = np.floor(g + 1e-9)
        f = (g - j)[self._wheel_axle[:, None] * count + np.arange(count)].T   # (count, 4)
        i = j.astype(int) - j0
        if i.min() < 0 or i.max() > width - 2:
            raise AssertionError("road grid does not cover the tyres")  # a bug, not user input
        lo = (i[self._wheel_axle[:, None] * count + np.arange(count)].T
              + np.array([0, width, 0, width]))                         # (count, 4)
        W = np.zeros((4 * count, 2 * width))
        rows = np.arange(4 * count)
        W[rows, lo.ravel()] = 1.0 - f.ravel()
        W[rows, lo.ravel() + 1] = f.ravel()
        return W

    def _ou_cov(self, offsets: np.ndarray) -> np.ndarray:
        """Covariance of new grid states ``offsets`` steps ahead of the frontmost one, given it
        (in units of the prior variance)."""
        a = offsets.astype(float)
        return self.rho ** np.abs(a[:, None] - a[None, :]) - self.rho ** (a[:, None] + a[None, :])

    def _initialise(self, distance_m: float) -> None:
        self.j0 = self._grid_start(distance_m)
        self.distance = distance_m
        self.next_tap = int(np.ceil(distance_m / self.h - 1e-9))
        idx = np.arange(self.M)
        road = self.rho ** np.abs(idx[:, None] - idx[None, :])  # correlation: units of the prior std
        Pr = np.zeros((2 * self.M, 2 * self.M))
        Pr[:self.M, :self.M] = road
        Pr[self.M:, self.M:] = road
        W = self._inputs(np.array([distance_m]), self.j0, self.M)
        S = np.zeros((self.nv, 2 * self.M))
        S[:N_DOF] = self._static @ W * self.road_scale / self.scale[:N_DOF, None]  # at rest on the road
        P = np.zeros((self.n, self.n))
        P[self.nv:, self.nv:] = Pr
        P[:self.nv, self.nv:] = S @ Pr
        P[self.nv:, :self.nv] = (S @ Pr).T
        P[:self.nv, :self.nv] = S @ Pr @ S.T
        P[:N_STATES, :N_STATES] += np.diag(np.array([1e-6] * N_DOF + [1e-2] * N_DOF) / self.scale[:N_STATES] ** 2)
        if self.Qn is not None:
            P[:self.nv, :self.nv] += self.Qn
        self.x = np.zeros(self.n)
        self.P = P

    def _new_states(self, s: int) -> dict[str, np.ndarray]:
        """Index and noise bookkeeping for a step that appends ``s`` grid states per track (cached)."""
        if s not in self._news:
            M, width = self.M, self.M + s
            a = np.arange(1, s + 1)
            chol = np.linalg.cholesky(self._ou_cov(a) + 1e-15 * np.eye(s)) if s else np.zeros((0, 0))
            kept = min(s, M)
            # Rows of the new states that stay in the window, and their noise columns.
            rows = np.concatenate([track * M + np.arange(M - kept, M) for track in (0, 1)])
            cols = np.concatenate([track * s + np.arange(s - kept, s) for track in (0, 1)])
            L = np.zeros((2 * s, 2 * s))
            L[:s, :s] = chol
            L[s:, s:] = chol
            self._news[s] = {"old": np.r_[0:M, width:width + M], "new": np.r_[M:width, width + M:2 * width],
                             "scale": self.rho ** a, "L": L, "rows": rows, "cols": cols}
        return self._news[s]

    def _transition(self, distance_m: float) -> tuple[np.ndarray, np.ndarray, _Shift, np.ndarray, np.ndarray]:
        """The step to ``distance_m``: (Phi, T, shift, GL, L), moving the grid.

        ``car+ = Phi car + T road + G w`` and ``road+ = F road + (w in the new states)``, with w
        the new grid states' deviations from their predicted mean, ``w = L e``, e ~ N(0, I);
        ``GL = G L``.
        """
        M = self.M
        s = max(0, self._grid_start(distance_m) - self.j0)
        width = M + s  # per track: the old states, then the s new ones
        travel = distance_m - self.distance
        n_sub = int(min(_MAX_SUBSTEPS, max(1, np.ceil(travel / (0.5 * self.h) - 1e-9))))
        Phi, B = self._sub_model(n_sub)
        positions = self.distance + travel * np.arange(n_sub + 1) / n_sub
        U = B @ self._inputs(positions, self.j0, width)             # car <- road, in prior stds
        new = self._new_states(s)
        T = U[:, new["old"]]
        if s:
            T[:, M - 1] += U[:, M:width] @ new["scale"]             # the new states' mean follows
            T[:, 2 * M - 1] += U[:, width + M:] @ new["scale"]      # the frontmost old one
            GL = U[:, new["new"]] @ new["L"]
        else:
            GL = np.zeros((self.nv, 0))
        self.j0 += s
        self.distance = distance_m
        return Phi, T, self._shift(s), GL, new["L"]

    def _apply(self, Phi: np.ndarray, T: np.ndarray, shift: _Shift, X: np.ndarray) -> np.ndarray:
        """A @ X for A = [[Phi, T], [0, F]] (X has n rows)."""
        nv = self.nv
        out = np.empty_like(X)
        out[:nv] = Phi @ X[:nv] + T @ X[nv:]
        out[nv:] = shift.apply(X[nv:])
        return out

    def _apply_t(self, Phi: np.ndarray, T: np.ndarray, shift: _Shift, X: np.ndarray) -> np.ndarray:
        """A' @ X."""
        nv = self.nv
        out = np.empty_like(X)
        out[:nv] = Phi.T @ X[:nv]
        out[nv:] = T.T @ X[:nv]
        shift.add_t(X[nv:], out[nv:])
        return out

    def step(self, time_s: float, distance_m: float, y: np.ndarray, valid: np.ndarray) -> RoadEstimate | None:
        """Predict to the next step (front axle at ``distance_m``), update with y (3,) where valid;
        returns the estimates that became final, if any."""
        Phi = T = shift = None
        if self.k < 0:
            self._initialise(distance_m)
            x_pred, P_pred = self.x, self.P
            t_prev, d_prev = time_s, distance_m
        else:
            t_prev, d_prev = self.time, self.distance
            Phi, T, shift, GL, L = self._transition(distance_m)
            x_pred = self._apply(Phi, T, shift, self.x)
            P_pred = self._apply(Phi, T, shift, self._apply(Phi, T, shift, self.P).T)
            if shift.s:  # the new road states' noise, in the car (G w) and where they land
                new = self._new_states(shift.s)
                EL = np.zeros((self.n, L.shape[1]))
                EL[:self.nv] = GL
                EL[self.nv + new["rows"]] = L[new["cols"]]
                P_pred += EL @ EL.T
            if self.Qn is not None:
                P_pred[:self.nv, :self.nv] += self.Qn
        self.k += 1
        self.time = time_s
        # Grid states the front axle reached during this step are published from this step.
        last_tap = int(np.floor(distance_m / self.h + 1e-9))
        taps = np.arange(max(self.next_tap, self.j0), last_tap + 1)  # (j0: only after a teleport)
        self.next_tap = max(self.next_tap, last_tap + 1)
        local = taps - self.j0
        cols = self.nv + np.concatenate([local, local + self.M])
        travel = distance_m - d_prev
        frac = np.clip((taps * self.h - d_prev) / travel, 0.0, 1.0) if travel > 0 else np.ones(taps.size)
        rows = self.rows_all[valid[self.rows_all]]
        st = _Step(missing=rows.size < self.rows_all.size, distance_m=distance_m, Phi=Phi, T=T, shift=shift, rows=rows,
                   HS=None, K=None, innovation=None, out_cols=cols, out_distance=taps * self.h,
                   out_time=t_prev + frac * (time_s - t_prev), out_pred=x_pred[cols],
                   out_gain=P_pred[:, cols], out_cov=P_pred[cols][:, cols])
        if rows.size:
            if self.meas_state is not None:  # H selects filter states
                idx = self.meas_state[rows]
                PHt = P_pred[:, idx]
                S = PHt[idx] + np.diag(self.R[rows])
                nu = y[rows] / self.meas_scale[rows] - x_pred[idx]
            else:
                Hr = self.Hv[rows]
                PHt = P_pred[:, :self.nv] @ Hr.T
                S = Hr @ PHt[:self.nv] + np.diag(self.R[rows])
                nu = y[rows] - Hr @ x_pred[:self.nv]
            S_inv = _inverse(S)
            K = PHt @ S_inv
            self.x = x_pred + K @ nu
            KPHt = K @ PHt.T
            self.P = P_pred - KPHt - KPHt.T + K @ (S @ K.T)  # Joseph form
            self.P = 0.5 * (self.P + self.P.T)
            st.HS, st.K, st.innovation = S_inv, K, nu
        else:
            self.x, self.P = x_pred, P_pred
        self.store.append(st)
        # Blocks: close one after block_m / block_s, publish the oldest closed one after its lag.
        if self.block_start is None:
            self.block_start = (time_s, distance_m)
        elif time_s - self.block_start[0] >= self.block_s or distance_m - self.block_start[1] >= self.block_m:
            self.closed.append((self.k, time_s, distance_m))
            self.block_start = None
        if self.closed:
            end, t_end, d_end = self.closed[0]
            if time_s - t_end >= self.lag_s or distance_m - d_end >= self.lag_m:
                self.closed.popleft()
                return self._publish(end)
        return None

    # ---- smoother
    def _backward(self, start: int, cov_start: int, stop: int) -> dict[str, np.ndarray]:
        """Backward pass (modified Bryson-Frazier) from the last filtered step down to ``start``.

        With x_s = x_pred + P_pred lam and P_s = P_pred - P_pred Lam P_pred:
        lam_k = H' S^-1 nu + (I - K H)' A_k' lam_{k+1}, likewise Lam with H' S^-1 H. Returns the
        smoothed outputs of steps start .. stop - 1 (m); their variances only from ``cov_start``
        on (the covariance recursion is the costly part), NaN before.
        """
        nv = self.nv
        lam = np.zeros(self.n)
        Lam = np.zeros((self.n, self.n))
        rows: list[tuple[_Step, np.ndarray, np.ndarray | None]] = []
        for k in range(self.k, start - 1, -1):
            st = self.store[k - self.first_stored]
            with_cov = k >= cov_start
            if st.K is not None:
                S_inv, K = st.HS, st.K
                KtLam = K.T @ Lam if with_cov else None          # (m, n)
                # lam and Lam are fresh arrays of this pass: update them in place.
                if self.meas_state is not None:
                    idx = self.meas_state[st.rows]
                    lam[idx] += S_inv @ st.innovation - K.T @ lam
                    if with_cov:
                        Lam[idx] -= KtLam
                        Lam[:, idx] -= KtLam.T
                        Lam[self._grid(idx)] += KtLam @ K + S_inv
                else:
                    Hr = self.Hv[st.rows]
                    lam[:nv] += Hr.T @ (S_inv @ st.innovation - K.T @ lam)
                    if with_cov:
                        HtKtLam = Hr.T @ KtLam                  # (nv, n)
                        Lam[:nv] -= HtKtLam
                        Lam[:, :nv] -= HtKtLam.T
                        Lam[:nv, :nv] += Hr.T @ (KtLam @ K + S_inv) @ Hr
            if k < stop and st.out_cols.size:
                g = st.out_gain
                rows.append((st, st.out_pred + g.T @ lam, st.out_cov - g.T @ Lam @ g if with_cov else None))
            if k > start:
                lam = self._apply_t(st.Phi, st.T, st.shift, lam)
                if k - 1 >= cov_start:
                    Lam = self._apply_t(st.Phi, st.T, st.shift, self._apply_t(st.Phi, st.T, st.shift, Lam).T)
                    Lam = 0.5 * (Lam + Lam.T)  # keep it symmetric: the antisymmetric rounding grows
        rows.reverse()
        rs = self.road_scale
        out: dict[str, list[np.ndarray]] = {k: [] for k in ("distance", "time", "left", "right", "var_left",
                                                            "var_right", "var_avg", "missing")}
        for st, mean, cov in rows:
            c = st.out_distance.size
            out["distance"].append(st.out_distance)
            out["time"].append(st.out_time)
            out["left"].append(rs * mean[:c])
            out["right"].append(rs * mean[c:])
            if cov is None:
                nan = np.full(c, np.nan)
                out["var_left"].append(nan), out["var_right"].append(nan), out["var_avg"].append(nan)
            else:
                d = rs**2 * np.clip(np.diag(cov), 0.0, None)
                out["var_left"].append(d[:c])
                out["var_right"].append(d[c:])
                out["var_avg"].append(np.clip(0.25 * (d[:c] + d[c:] + 2.0 * rs**2 * np.diag(cov[:c, c:])), 0.0, None))
            out["missing"].append(np.full(c, st.missing))
        empty = {"missing": np.zeros(0, dtype=bool)}
        return {k: (np.concatenate(v) if v else empty.get(k, np.zeros(0))) for k, v in out.items()}

    def _forget(self, stop: int) -> None:
        while self.store and self.first_stored < stop:
            self.store.popleft()
            self.first_stored += 1

    def _estimate(self, part: dict[str, np.ndarray]) -> RoadEstimate | None:
        if not part["distance"].size:
            return None
        left, right = part["left"], part["right"]
        avg = 0.5 * (left + right)
        if not self.use_roll:
            left, right = avg.copy(), avg.copy()
        return RoadEstimate(time_s=part["time"], distance_m=part["distance"], left_m=left, right_m=right,
                            avg_m=avg, sigma_left_m=np.sqrt(part["var_left"]),
                            sigma_right_m=np.sqrt(part["var_right"]), sigma_avg_m=np.sqrt(part["var_avg"]),
                            missing=part["missing"])

    def _blend_held(self, new: dict[str, np.ndarray]) -> RoadEstimate | None:
        """Publish the held block, cross-faded from its own pass to the later one ``new``.

        Consecutive blocks come from passes with different horizons; their very long waves (which
        the car hardly senses) differ, and a plain switch would leave a step at every block
        boundary. The cross-fade goes linearly from the held pass at the block's start (where the
        previous block ended on that same pass) to the new pass at its end (where the next block
        starts on it), so the published profile is continuous. The sigmas are the held pass's:
        an upper bound for the blend, which uses at least as much data.
        """
        held, self.held = self.held, None
        if held is None:
            return None
        c = held["distance"].size
        assert new["distance"].size >= c and np.allclose(new["distance"][:c], held["distance"])
        w = (np.arange(c) + 1.0) / (c + 1.0)
        for key in ("left", "right"):
            held[key] = (1.0 - w) * held[key] + w * new[key][:c]
        return self._estimate(held)

    def _publish(self, end: int) -> RoadEstimate | None:
        """The closed block ending at step ``end`` has its lag: publish the held block before it."""
        block_start = self.next_output
        start = self.held_start if self.held is not None else block_start
        part = self._backward(start, block_start, end + 1)
        c_held = 0 if self.held is None else self.held["distance"].size
        published = self._blend_held(part)
        self.held = {k: v[c_held:] for k, v in part.items()}
        self.held_start = block_start
        self.next_output = end + 1
        self._forget(block_start)
        return published

    def finish(self) -> RoadEstimate | None:
        """End of the record: smooth and publish everything still held."""
        parts = []
        while self.closed:
            parts.append(self._publish(self.closed.popleft()[0]))
        if self.next_output <= self.k or self.held is not None:
            start = self.held_start if self.held is not None else self.next_output
            part = self._backward(start, self.next_output, self.k + 1)
            c_held = 0 if self.held is None else self.held["distance"].size
            parts.append(self._blend_held(part))
            parts.append(self._estimate({k: v[c_held:] for k, v in part.items()}))
            self.next_output = self.k + 1
            self._forget(self.k + 1)
        self.block_start = None
        return RoadEstimate.concatenate(parts)


# --------------------------------------------------------------------------- public estimator
class KalmanRoadEstimator:
    """Road elevation under the front axle from body accelerations and speed (see module docstring).

    Offline: :meth:`estimate` on a whole record. Streaming: :meth:`push` chunks (any size) as they
    come, :meth:`finish` at the end of the record, :meth:`reset` before a new one.
    """

    def __init__(self, vehicle: Vehicle, config: KalmanConfig = KalmanConfig()) -> None:
        if not isinstance(config, KalmanConfig):
            raise ConfigError(f"config must be a KalmanConfig, got {type(config).__name__}")
        self.vehicle = vehicle
        self.config = config
        self.last_noise_std: np.ndarray | None = None  # what the last estimate() used
        self.last_gd_n0_m3: float | None = None
        self.reset()

    # ---- streaming
    def reset(self) -> None:
        """Forget everything: the next push starts a new record (distance 0 at its first sample)."""
        self._filter: _RoadKalman | None = None
        self._decimator: _Decimator | None = None
        self._noise_std: np.ndarray | None = (None if self.config.noise_std is None
                                              else np.asarray(self.config.noise_std, dtype=float))
        self._pending: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []  # before initialisation
        self._dt_in: float | None = None
        self._last_time: float | None = None
        self._last_speed = 0.0
        self._distance = 0.0
        self._n_in = 0                      # input samples consumed (after gap filling)
        self._queue: deque[tuple[int, float, float, bool]] = deque()  # (step, time, distance, speed ok)
        self.n_missing_samples = 0          # non-finite or filled input samples so far
        self.gd_n0_m3: float | None = None  # the road prior level in use, once known

    @property
    def noise_std(self) -> np.ndarray | None:
        """The input-rate noise std in use (given or estimated), None before it is known."""
        return None if self._noise_std is None else self._noise_std.copy()

    def latency_s(self, speed_mps: float) -> float:
        """Longest wait (s) from the front axle passing a point to its estimate being published by
        :meth:`push`, at a steady ``speed_mps``: a block plus its lag, plus the held block's
        cross-fade (the stream's first ``init_window_s`` come on top once, at its start)."""
        c = self.config
        u = max(float(speed_mps), 1e-9)
        return min(c.lag_m / u, c.lag_s) + 2.0 * min(c.block_m / u, c.block_s)

    @property
    def internal_rate_hz(self) -> float | None:
        """The estimator's actual rate (input rate / decimation factor), None before initialisation."""
        return None if self._filter is None else 1.0 / self._filter.dt

    def push(self, time_s: np.ndarray, speed_mps: np.ndarray | float, body_acc: np.ndarray) -> RoadEstimate | None:
        """Feed input samples; returns the newly final (lag-delayed) estimates, or None."""
        t, u, acc = self._validate(time_s, speed_mps, body_acc)
        if not t.size:
            return None
        if self._filter is None:
            if self._pending:  # a jump between chunks (a jump within one is checked at the start)
                t_prev = np.concatenate([p[0] for p in self._pending])
                dt = float(np.median(np.diff(t_prev))) if t_prev.size > 1 else 0.0
                if t[0] - t_prev[-1] > self.config.max_gap_s + dt:
                    raise UserError(f"time_s jumps by {t[0] - t_prev[-1]:.3f} s (more than max_gap_s = "
                                    f"{self.config.max_gap_s} s): start a new record with reset()")
            self._pending.append((t, u, acc))
            self._last_time = float(t[-1])
            t_all = np.concatenate([p[0] for p in self._pending])
            need = _INIT_SAMPLES
            if (self._noise_std is None or self.config.estimate_gd) and t_all.size >= 2:
                need = max(need, int(self.config.init_window_s / np.median(np.diff(t_all))))
            if t_all.size < need:
                return None
            return self._start_pending()
        return self._feed(t, u, acc)

    def finish(self) -> RoadEstimate | None:
        """End of the record: smooth and return everything not yet returned."""
        first = None
        if self._filter is None:
            if not self._pending:
                return None
            if sum(p[0].size for p in self._pending) < 2:
                raise UserError("too few samples to estimate the road (need at least 2)")
            first = self._start_pending()
        return RoadEstimate.concatenate([first, self._filter.finish()])

    # ---- offline
    def estimate(self, time_s: np.ndarray, speed_mps: np.ndarray | float, body_acc: np.ndarray) -> RoadEstimate:
        """Whole-record estimate (fixed-lag smoother; the end is smoothed with the data there is).

        Uses a fresh internal state, so it does not disturb a stream in progress. With
        ``noise_std=None`` the noise, and with ``estimate_gd`` the road level, are estimated from
        the whole record (``self.noise_std`` and ``self.gd_n0_m3`` then report them).
        """
        t, u, acc = self._validate(time_s, speed_mps, body_acc, fresh=True)
        if t.size < 2:
            raise UserError("too few samples to estimate the road (need at least 2)")
        config = self.config
        std, gd = self._priors(t, u, acc, None if config.noise_std is None else np.asarray(config.noise_std))
        config = replace(config, noise_std=tuple(float(v) for v in std), gd_n0_m3=gd, estimate_gd=False)
        self.last_noise_std, self.last_gd_n0_m3 = std, gd
        worker = KalmanRoadEstimator(self.vehicle, config)
        result = RoadEstimate.concatenate([worker.push(t, u, acc), worker.finish()])
        if result is None:
            raise UserError("the vehicle did not move: no road to estimate")
        return result

    # ---- internals
    def _validate(self, time_s, speed_mps, body_acc, fresh: bool = False):
        t = np.atleast_1d(np.asarray(time_s, dtype=float))
        if t.ndim != 1:
            raise UserError(f"time_s must be 1-D, got shape {t.shape}")
        acc = np.asarray(body_acc, dtype=float)
        if acc.ndim == 1 and acc.size == 3 and t.size == 1:
            acc = acc[None, :]
        if acc.ndim != 2 or acc.shape != (t.size, 3):
            raise UserError(f"body_acc must have shape ({t.size}, 3) for [z5'', z6'', z7''], got {acc.shape}")
        if np.ndim(speed_mps) == 0:
            u = np.full(t.shape, float(speed_mps))
        else:
            u = np.asarray(speed_mps, dtype=float)
        if u.shape != t.shape:
            raise UserError(f"speed_mps must have shape ({t.size},), got {u.shape}")
        if not np.all(np.isfinite(t)):
            raise UserError("time_s has non-finite values")
        if t.size > 1 and np.any(np.diff(t) <= 0):
            raise UserError("time_s must be strictly increasing")
        last = None if fresh else self._last_time
        if last is not None and t.size and t[0] <= last:
            raise UserError(f"time_s goes back: {t[0]} s after {last} s")
        ok = np.isfinite(u)
        if np.any(u[ok] < 0):
            raise UserError(f"speed_mps must be >= 0 (reversing is not modelled), got {u[ok].min()}")
        return t, u, acc

    def _priors(self, t: np.ndarray, u: np.ndarray, acc: np.ndarray,
                noise_std: np.ndarray | None) -> tuple[np.ndarray, float]:
        """The noise std (3,) and the road level to use: given, or estimated from these samples."""
        dt = float(np.median(np.diff(t)))
        used = np.array([0, 1, 2] if self.config.use_roll else [0, 2])
        if noise_std is None:
            noise_std = estimate_noise_std(acc, 1.0 / dt)
            for j in used:
                if not np.isfinite(noise_std[j]):
                    raise UserError(f"cannot estimate the noise of {CHANNELS[j]}: too few finite samples "
                                    "(give KalmanConfig.noise_std)")
        noise_std = np.where(np.isfinite(noise_std), noise_std, 0.0)
        gd = self.config.gd_n0_m3
        if self.config.estimate_gd:
            factor = max(1, int(round(1.0 / (dt * self.config.rate_hz))))
            cutoff = AA_CUTOFF_FRACTION / (dt * factor) if factor > 1 else None
            gd = estimate_gd_n0(self.vehicle, u, acc, 1.0 / dt, noise_std, used, cutoff) or gd
        return noise_std, gd

    def _start_pending(self) -> RoadEstimate | None:
        t = np.concatenate([p[0] for p in self._pending])
        u = np.concatenate([p[1] for p in self._pending])
        acc = np.concatenate([p[2] for p in self._pending])
        self._pending = []
        dt = float(np.median(np.diff(t)))
        self._dt_in = dt
        factor = max(1, int(round(1.0 / (dt * self.config.rate_hz))))
        cutoff = AA_CUTOFF_FRACTION / (dt * factor) if factor > 1 else None
        self._decimator = _Decimator(factor, dt, cutoff or 1.0, 3)
        self._noise_std, self.gd_n0_m3 = self._priors(t, u, acc, self._noise_std)
        config = replace(self.config, gd_n0_m3=self.gd_n0_m3)
        self._filter = _RoadKalman(self.vehicle, config, dt * factor, self._noise_std, dt, cutoff)
        self._last_time = None
        return self._feed(t, u, acc)

    def _fill_gaps(self, t: np.ndarray, u: np.ndarray, acc: np.ndarray):
        """Insert missing samples where the time step is a multiple of the sampling interval."""
        dt = self._dt_in
        prev = self._last_time
        full_t = t if prev is None else np.concatenate([[prev], t])
        steps = np.diff(full_t)
        if steps.size and np.max(steps) > self.config.max_gap_s + dt:
            raise UserError(f"time_s jumps by {np.max(steps):.3f} s (more than max_gap_s = "
                            f"{self.config.max_gap_s} s): start a new record with reset()")
        count = np.maximum(1, np.rint(steps / dt).astype(int))
        if not steps.size or np.all(count == 1):
            return t, u, acc
        out_t, out_u, out_acc = [], [], []
        shift = 0 if prev is None else 1
        if prev is None:
            out_t.append(t[:1]), out_u.append(u[:1]), out_acc.append(acc[:1])
        for i, c in enumerate(count):
            j = i + 1 - shift  # index into t of the sample this interval ends at
            if c > 1:
                fill = full_t[i] + dt * np.arange(1, c)
                fill = fill[fill < t[j] - 0.5 * dt]
                out_t.append(fill)
                out_u.append(np.full(fill.size, np.nan))
                out_acc.append(np.full((fill.size, 3), np.nan))
            out_t.append(t[j:j + 1]), out_u.append(u[j:j + 1]), out_acc.append(acc[j:j + 1])
        return np.concatenate(out_t), np.concatenate(out_u), np.concatenate(out_acc)

    def _feed(self, t: np.ndarray, u: np.ndarray, acc: np.ndarray) -> RoadEstimate | None:
        t, u, acc = self._fill_gaps(t, u, acc)
        speed_ok = np.isfinite(u)
        u = u.copy()
        for i in np.flatnonzero(~speed_ok):  # hold the last valid speed across a missing one
            u[i] = u[i - 1] if i > 0 else self._last_speed
        acc = acc.copy()
        if not self.config.use_roll:
            acc[:, 1] = 0.0  # unused channel: its NaNs must not count as missing data
        self.n_missing_samples += int(np.count_nonzero(~np.isfinite(acc).all(axis=1) | ~speed_ok))
        # Front-axle distance by the trapezoidal rule (as the simulator integrates it).
        prev_t = self._last_time if self._last_time is not None else t[0]
        prev_u = self._last_speed if self._last_time is not None else u[0]
        tt = np.concatenate([[prev_t], t])
        uu = np.concatenate([[prev_u], u])
        # Summed in one running sequence across chunks, so any chunking gives the same bits.
        dist = np.cumsum(np.concatenate([[self._distance], 0.5 * (uu[1:] + uu[:-1]) * np.diff(tt)]))[1:]
        factor = self._decimator.factor
        index = self._n_in + np.arange(t.size)
        for i in np.flatnonzero(index % factor == 0):  # a step with an unknown speed skips its update
            self._queue.append((int(index[i] // factor), float(t[i]), float(dist[i]), bool(speed_ok[i])))
        self._n_in += t.size
        self._distance = float(dist[-1])
        self._last_time = float(t[-1])
        self._last_speed = float(u[-1])
        steps, values, valid = self._decimator.push(acc)
        parts = []
        for step, y, ok in zip(steps, values, valid):
            number, time_s, distance, speed_good = self._queue.popleft()
            assert number == step
            parts.append(self._filter.step(time_s, distance, y, ok if speed_good else np.zeros(3, bool)))
        return RoadEstimate.concatenate(parts)
