"""Online calibration: the offline fit re-run on spectra gathered over a sliding stretch of road.

:class:`OnlineCalibrator` takes body accelerations in chunks (any size), cuts them into the
offline fit's segments (same taper, bins and steadiness rules), keeps each segment's periodogram
with the distance at which it ended, and every ``refit_every_m`` of new road refits the car by
:func:`road_id.calibration.fit.fit_spectra` (warm-started from the previous fit). Segments older
than ``window_m`` are dropped, and older ones count less with the forgetting factor
``forgetting_per_km`` (weight ``f ** age_km``; the covariance is then the sandwich
``F^-1 F2 F^-1``). A standstill longer than ``reset_standstill_s`` forgets everything: the load
may have changed (passengers, luggage) before the next drive.

Channels as offline (:mod:`road_id.calibration.spectra`): the body accelerations, or with
``imu_position_m`` set the IMU's own vertical specific force and gyro rates (``push(imu=...)``).
A refit may take a few hundred milliseconds: with ``executor`` (a
:class:`concurrent.futures.Executor`) it runs there on a snapshot of the window while ``push``
goes on cutting segments; its result is taken by the next ``push`` after it finishes, and
dropped if the tracker was reset meanwhile.

The estimate is *converged* when the last refit succeeded on at least ``min_distance_m`` of road,
every scale's 95 % interval is narrower than +-``converged_half_width`` (log scale) and no
combination is unseparated. Pure numpy; no ROS.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from concurrent.futures import Executor, Future
from dataclasses import dataclass

import numpy as np

from road_id.calibration.errors import CalibrationError, NotConverged
from road_id.calibration.fit import Calibration, fit_spectra
from road_id.calibration.parameters import DEFAULT_GROUPS, parameters_for
from road_id.calibration.spectra import (
    MIN_SPEED_MPS,
    SEGMENT_S,
    ChannelLayout,
    SegmentTransform,
    segment_starts,
)
from road_id.model.vehicle import Vehicle
from road_id.signals import ImuChannels


@dataclass(frozen=True)
class OnlineStatus:
    """What the tracker knows now (for diagnostics): state, road used, the latest fit if any."""

    state: str  # 'collecting', 'converging', 'converged', 'not converged' (fit failed), 'failed'
    distance_m: float  # road in the current window (m)
    calibration: Calibration | None
    message: str = ""

    @property
    def converged(self) -> bool:
        """Whether the latest fit converged."""
        return self.state == "converged"

    def diagnostic_values(self) -> dict[str, float | str]:
        """Key/values for a ``/diagnostics`` status: state, road used, each scale and interval."""
        out: dict[str, float | str] = {
            "state": self.state,
            "window_m": round(self.distance_m, 1),
            "message": self.message,
        }
        cal = self.calibration
        if cal is not None:
            for e in cal.estimates:
                name = e.parameter.name
                out[f"{name}_scale"] = round(e.scale, 4)
                out[f"{name}_low_95"] = round(e.low, 4)
                out[f"{name}_high_95"] = round(e.high, 4)
            out["road_gd_n0_m3"] = float(f"{cal.gd_n0_m3:.4g}")
            out["not_separable"] = len(cal.unidentified)
        return out


class OnlineCalibrator:
    """Sliding-window calibration of ``book`` from streamed body accelerations at ``rate_hz``."""

    def __init__(
        self,
        book: Vehicle,
        rate_hz: float,
        *,
        use_roll: bool = False,
        groups: tuple[str, ...] = DEFAULT_GROUPS,
        window_m: float = 4000.0,
        forgetting_per_km: float = 1.0,
        refit_every_m: float = 250.0,
        min_distance_m: float = 1000.0,
        converged_half_width: float = 0.10,
        reset_standstill_s: float = 60.0,
        segment_s: float = SEGMENT_S,
        imu_position_m: tuple[float, float, float] | None = None,
        executor: Executor | None = None,
    ) -> None:
        if not 0 < forgetting_per_km <= 1:
            raise ValueError(f"forgetting factor must be in (0, 1], got {forgetting_per_km}")
        self.book = book
        self.params = parameters_for(groups)
        if imu_position_m is None:
            self.layout = ChannelLayout("body", bool(use_roll))
        else:
            pos = tuple(float(v) for v in imu_position_m)
            self.layout = ChannelLayout("imu", bool(use_roll), pos)  # type: ignore[arg-type]
        self.executor = executor
        self.transform = SegmentTransform(rate_hz, segment_s)
        self.window_m, self.forgetting = float(window_m), float(forgetting_per_km)
        self.refit_every_m, self.min_distance_m = float(refit_every_m), float(min_distance_m)
        self.converged_half_width = float(converged_half_width)
        self.reset_standstill_s = float(reset_standstill_s)
        self._columns = [0, 1, 2] if use_roll else [0, 2]
        self.reset()

    def reset(self) -> None:
        """Forget every segment and fit (a new drive, a new load)."""
        self._buf = np.empty((0, 2 + len(self._columns)))  # time, speed, channels
        self._buf_ok = np.empty(0, dtype=bool)
        # (distance at its end, speed nodes, periodogram) of each segment in the window
        self._segments: deque[tuple[float, np.ndarray, np.ndarray]] = deque()
        self._distance_m = 0.0
        self._last_fit_m = -np.inf
        self._last_moving_t: float | None = None
        self._theta: np.ndarray | None = None
        self._status = OnlineStatus("collecting", 0.0, None, "no road yet")
        self._running: Future | None = None  # a refit in the executor
        self.n_resets = getattr(self, "n_resets", -1) + 1

    def drop_partial(self) -> None:
        """Forget the samples not yet in a segment (the input broke: a gap, a time jump)."""
        self._buf = self._buf[:0]
        self._buf_ok = self._buf_ok[:0]

    @property
    def status(self) -> OnlineStatus:
        """What the tracker knows now."""
        return self._status

    @property
    def window_distance_m(self) -> float:
        """Road covered by the segments in the window (m), taper-weighted."""
        w = self.transform.node_weights
        return float(sum(u @ w for _, u, _ in self._segments) * self.transform.segment_s)

    # ------------------------------------------------------------------ input
    def push(
        self,
        time_s: np.ndarray,
        speed_mps: np.ndarray,
        body_acc: np.ndarray,
        valid: np.ndarray | None = None,
        imu: ImuChannels | None = None,
    ) -> OnlineStatus:
        """Add samples ([z5'', z6'', z7''] in m/s^2, rad/s^2); refits when enough road is new.

        With the IMU layout (``imu_position_m`` given) the channels come from ``imu`` (required):
        the vertical specific force (m/s^2) and the gyro rates (rad/s), body axes.
        """
        self._collect()
        t = np.asarray(time_s, dtype=float)
        u = np.asarray(speed_mps, dtype=float)
        if self.layout.source == "imu":
            if imu is None:
                raise ValueError("this tracker fits the IMU's channels: pass imu=")
            gyro = np.asarray(imu.gyro_radps, dtype=float)
            cols = [np.asarray(imu.specific_force_mps2, dtype=float)[:, 2]]
            x = np.column_stack(cols + [gyro[:, 0]] * self.layout.has_roll + [gyro[:, 1]])
        else:
            x = np.asarray(body_acc, dtype=float)[:, self._columns]
        ok = np.isfinite(t) & np.isfinite(u) & np.all(np.isfinite(x), axis=1)
        if valid is not None:
            ok &= np.asarray(valid, dtype=bool)
        if t.size == 0:
            return self._status
        self._watch_standstill(t, np.where(np.isfinite(u), u, 0.0))
        self._buf = np.vstack([self._buf, np.column_stack([t, u, x])])
        self._buf_ok = np.concatenate([self._buf_ok, ok])
        self._cut_segments()
        new = self._distance_m - self._last_fit_m
        if self.window_distance_m >= self.min_distance_m and new >= self.refit_every_m:
            if self.executor is None:
                self.refit()
            elif self._running is None:
                self._last_fit_m = self._distance_m
                self._running = self.executor.submit(self._fit_job(), self.n_resets)
        return self._status

    def _collect(self) -> None:
        """Take the result of a finished background refit (not one from before a reset)."""
        job = self._running
        if job is None or not job.done():
            return
        self._running = None
        status, theta, generation = job.result()
        if generation == self.n_resets:
            self._status, self._theta = status, theta

    def wait(self) -> OnlineStatus:
        """Wait for a background refit to finish and take its result (tests, end of a drive)."""
        if self._running is not None:
            self._running.result()
            self._collect()
        return self._status

    def _watch_standstill(self, t: np.ndarray, u: np.ndarray) -> None:
        """Reset after a standstill of ``reset_standstill_s`` or more (gaps count as standing)."""
        moving = np.flatnonzero(u >= MIN_SPEED_MPS)
        last = self._last_moving_t
        until = t[moving[0]] if moving.size else t[-1]
        if last is not None and until - last >= self.reset_standstill_s:
            if self._segments or self._status.calibration is not None:
                self.reset()
                self._status = OnlineStatus(
                    "collecting",
                    0.0,
                    None,
                    f"reset after a {until - last:.0f} s standstill (the load may have changed)",
                )
        if moving.size:
            self._last_moving_t = float(t[moving[-1]])

    def _cut_segments(self) -> None:
        n = self.transform.n
        buf, ok = self._buf, self._buf_ok
        if buf.shape[0] < n:
            return
        starts = segment_starts(buf[:, 0], buf[:, 1], ok, n)
        for s in starts:
            nodes = self.transform.speed_nodes(buf[s : s + n, 1])
            self._distance_m += (
                float(nodes @ self.transform.node_weights) * self.transform.segment_s
            )
            self._segments.append(
                (self._distance_m, nodes, self.transform.periodogram(buf[s : s + n, 2:]))
            )
        # Keep what a later segment may still start in.
        keep_from = max(starts[-1] + n if starts else 0, buf.shape[0] - n + 1)
        self._buf, self._buf_ok = buf[keep_from:], ok[keep_from:]
        while self._segments and self._distance_m - self._segments[0][0] > self.window_m:
            self._segments.popleft()

    # ------------------------------------------------------------------ fit
    def refit(self) -> OnlineStatus:
        """Refit now on the segments in the window (also called by push every refit_every_m)."""
        self._last_fit_m = self._distance_m
        self._status, self._theta, _ = self._fit_job()(self.n_resets)
        return self._status

    def _fit_job(self) -> Callable[[int], tuple[OnlineStatus, np.ndarray | None, int]]:
        """Return the refit of the window as it is now: a callable of the reset generation.

        The callable returns (status, warm start for the next fit, generation); it reads only
        what was copied here, so it may run in another thread while ``push`` goes on.
        """
        ends = np.array([d for d, _, _ in self._segments])
        age_km = (self._distance_m - ends) / 1000.0
        weights = None if self.forgetting == 1.0 else self.forgetting**age_km
        data = self.transform.data(
            self.layout,
            [u for _, u, _ in self._segments],
            [p for _, _, p in self._segments],
            weights,
        )
        distance = self.window_distance_m
        book, params, theta0 = self.book, self.params, self._theta
        limit = self.converged_half_width

        def job(generation: int) -> tuple[OnlineStatus, np.ndarray | None, int]:
            try:
                cal = fit_spectra(book, data, params, theta0)
            except CalibrationError as exc:
                return OnlineStatus("failed", distance, None, str(exc)), theta0, generation
            except NotConverged as exc:
                return OnlineStatus("not converged", distance, None, str(exc)), None, generation
            widths = [np.log(e.high / e.low) / 2 for e in cal.estimates]
            converged = max(widths) <= limit and not cal.unidentified
            status = OnlineStatus(
                "converged" if converged else "converging",
                distance,
                cal,
                f"fitted on {distance:.0f} m; widest 95 % half-width {100 * max(widths):.1f} %",
            )
            return status, cal.theta, generation

        return job
