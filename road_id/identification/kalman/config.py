"""Settings and output type of the model-based road estimator, and its fixed constants."""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np

from road_id.errors import ConfigError

CHANNELS = ("z5_ddot_mps2", "z6_ddot_radps2", "z7_ddot_radps2")  # columns of body_acc
AA_ORDER = 4  # order of the anti-alias Butterworth low-pass (even)
AA_CUTOFF_FRACTION = 0.3  # its cut-off as a fraction of the estimator's rate (60 Hz at 200 Hz)
# Inputs not decimated (up to about 1.5 rate_hz) are distance-stepped behind an anti-alias
# filter of their own at this fraction of the input rate, if at least this fast
FILTERED_CUTOFF_FRACTION = 0.2
FILTERED_MIN_RATE_HZ = 150.0
FILTERED_EMPHASIS = 1.0 / 12.0  # ... read through this pre-emphasis (grid_feed.GridCrossings)
INIT_SAMPLES = 16  # samples buffered before the sampling interval is fixed
MAX_SUBSTEPS = 64  # cap on the sub-steps of one step (a speed glitch must not stall it)
R_FRACTION = 1e-4  # direct measurement noise, as a fraction of the filtered noise
# IMU layout: each used channel has a bias state, a random walk from an initial spread (std of
# [f_z, p, q]: a MEMS offset plus local gravity; about 1 deg/s) at a slow drift (per sqrt(s)).
IMU_BIAS_STD = (0.3, 0.02, 0.02)
IMU_BIAS_WALK = (1e-3, 1e-4, 1e-4)
BRIDGE_MIN_SAMPLES = 4  # missing input samples always bridged before the anti-alias filter
BRIDGE_MAX_S = 0.005  # ... or up to this long a run, if that is more samples
BRIDGE_STAT_S = 2.0  # first seconds of a record from which a fill's error is read
MAX_LEVER_ARM_M = 5.0  # largest |component| of imu_position_m (a point on the car)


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
    use_roll: measure roll too (``z6''`` or the roll rate; separates the left and right tracks).
    noise_std: white-noise std of the three input channels' samples at the input rate (their
        units); None estimates it from the high-frequency floor of the input's first
        ``init_window_s`` seconds (offline as streaming, so both give the same numbers).
    gd_n0_m3: road prior level Gd(n0) (m^3); the default is ISO class C's geometric mean.
    estimate_gd: estimate the prior level from the data instead (:func:`estimate_gd_n0` on the
        first ``init_window_s`` seconds, offline as streaming); ``gd_n0_m3`` is then the
        fallback when that is impossible (the car hardly moves).
    grid_dx_m: spacing in distance of the road states, and of the published estimates.
    init_window_s: the first seconds of a record the noise (when ``noise_std`` is None) and
        the road level (when ``estimate_gd``) are read from; a stream buffers them.
    max_gap_s: the largest time-stamp gap filled with missing samples; a larger one is an error.
    imu_position_m: None: the input is the body layout ``[z5'', z6'', z7'']``. A lever arm
        (x, y, z) (m, body axes, from the centroid): the input is the IMU layout
        ``[f_z, p, q]`` (specific force along body z at that point, m/s^2 with +g; gyro roll
        and pitch rates, rad/s), used as measured (see :mod:`.measurement`).
    sensor_lowpass_hz: the cut-off (Hz) of the sensor's own anti-alias low-pass, a Butterworth
        of order ``AA_ORDER`` (what :class:`road_id.model.imu.ImuModel` simulates), with the
        sensor's white noise after it. Modelled as states when the estimator does not decimate
        (inputs up to about 300 Hz, where it matters); at decimated rates it is taken to lie
        far above the estimator's own filter and is not modelled. None: each sample is the
        signal at its instant (a sensor that does not low-pass before it outputs).
    steady_state: step the filter in distance with steady-state gains per speed bin
        (:mod:`.distance_smoother`) whenever the input is decimated, or is not but is at least
        ``FILTERED_MIN_RATE_HZ`` fast without a sensor low-pass to model (then behind an
        anti-alias filter of its own); False: the time-stepped filter at ``rate_hz`` with its
        full covariance (also used for slower inputs and slow records).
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
    imu_position_m: tuple[float, float, float] | None = None
    sensor_lowpass_hz: float | None = None
    steady_state: bool = True

    def __post_init__(self) -> None:
        for name in (
            "rate_hz",
            "gd_n0_m3",
            "grid_dx_m",
            "block_m",
            "block_s",
            "init_window_s",
            "max_gap_s",
        ):
            if not _is_number(getattr(self, name)) or getattr(self, name) <= 0:
                raise ConfigError(
                    f"KalmanConfig.{name} must be a finite number > 0, got {getattr(self, name)!r}"
                )
        for name in ("lag_s", "lag_m"):
            if not _is_number(getattr(self, name)) or getattr(self, name) < 0:
                raise ConfigError(
                    f"KalmanConfig.{name} must be a finite number >= 0, "
                    f"got {getattr(self, name)!r}"
                )
        for name in ("use_roll", "estimate_gd", "steady_state"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(
                    f"KalmanConfig.{name} must be true or false, got {getattr(self, name)!r}"
                )
        if self.noise_std is not None:
            std = np.asarray(self.noise_std, dtype=float)
            if std.shape != (3,) or not np.all(np.isfinite(std)) or np.any(std < 0):
                raise ConfigError(
                    "KalmanConfig.noise_std must be None or three finite numbers "
                    f">= 0 (one per input channel), got {self.noise_std!r}"
                )
        if self.sensor_lowpass_hz is not None and not (
            _is_number(self.sensor_lowpass_hz) and self.sensor_lowpass_hz > 0
        ):
            raise ConfigError(
                "KalmanConfig.sensor_lowpass_hz must be None or a finite number > 0, "
                f"got {self.sensor_lowpass_hz!r}"
            )
        if self.imu_position_m is not None:
            arm = np.asarray(self.imu_position_m, dtype=float)
            if (
                arm.shape != (3,)
                or not np.all(np.isfinite(arm))
                or np.any(np.abs(arm) > MAX_LEVER_ARM_M)
            ):
                raise ConfigError(
                    "KalmanConfig.imu_position_m must be None or three finite "
                    f"numbers within +-{MAX_LEVER_ARM_M} m (x, y, z from the "
                    f"body centroid), got {self.imu_position_m!r}"
                )


def _is_number(value: object) -> bool:
    """Tell whether ``value`` is a finite int or float (not a bool)."""
    return (
        not isinstance(value, bool)
        and isinstance(value, (int, float))
        and bool(np.isfinite(value))
    )


@dataclass(frozen=True)
class RoadEstimate:
    """Front-track elevation estimates (m), raw (not band-passed), one per road grid state.

    distance_m: front-axle distance from the first input sample (m), uniform in steps of
    ``grid_dx_m``; time_s: when the front axle passed that point (s, the input's clock).
    sigma_*: the smoother's standard deviation (m): that of the fixed-lag smoother with the
    configured horizon, an upper bound for the published (cross-faded) estimate. missing: True
    where a measurement was skipped while the front axle passed: non-finite input or a filled
    time gap longer than a few samples (shorter runs are bridged), the anti-alias filter's
    memory after one, an unknown speed, or the first ~50 ms while that filter settles.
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

    def average_only(self) -> RoadEstimate:
        """Return the same estimate with the tracks not told apart.

        Left and right repeat the average and its sigma.
        """
        return replace(
            self,
            left_m=self.avg_m.copy(),
            right_m=self.avg_m.copy(),
            sigma_left_m=self.sigma_avg_m.copy(),
            sigma_right_m=self.sigma_avg_m.copy(),
        )

    @staticmethod
    def concatenate(parts: list[RoadEstimate | None]) -> RoadEstimate | None:
        """Join consecutive estimates; None when there are none."""
        kept = [p for p in parts if p is not None and len(p)]
        if not kept:
            return None
        return RoadEstimate(
            **{
                f.name: np.concatenate([getattr(p, f.name) for p in kept])
                for f in fields(RoadEstimate)
            }
        )
