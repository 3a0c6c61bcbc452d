"""The distance-stepped Kalman filter and block fixed-lag smoother with steady-state gains.

The same model, blocks, lag and cross-fade as :class:`~.smoother.RoadKalman`, but one step per
road grid cell (step k when the front axle reaches ``k h``; :mod:`.grid_feed`), so at a
constant speed every step has the same transition and the filter runs on the steady-state gain
of its speed bin (:mod:`.steady`): no covariance is propagated. Where the steady state does not
hold the filter is the exact time-varying one (full covariance, exact update): from the start
of the record, on a step with a missing or bridged measurement, at a speed outside the
nodes, or where the speed changes faster than ``drift.MAX_SCHEDULED_ACCEL_MPS2``; it returns to
the steady gain once its own gain is within ``RETURN_TOL`` of it. A speed that drifts slower than
that runs on the steady states of scheduled bins (0.2 % of speed apart), jumping from one to
the next. See ``docs/identifiers/kalman.md`` (Throughput).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from road_id.identification.kalman.blocks import ForwardBlocks, SteadyBlocks
from road_id.identification.kalman.config import AA_CUTOFF_FRACTION, KalmanConfig, RoadEstimate
from road_id.identification.kalman.covariance import GridCovariance
from road_id.identification.kalman.drift import ACCEL_STEPS, calm_speed
from road_id.identification.kalman.lowrank import LowRankDeviation
from road_id.identification.kalman.smoother import RoadKalman
from road_id.identification.kalman.steady import (
    SCHEDULE_BINS,
    SpeedTable,
    StepModel,
)
from road_id.model.vehicle import Vehicle

RETURN_TOL = 0.03  # covariance difference (as a correlation) at which the filter turns steady
DWELL_STEPS = 20  # steps in one speed bin before its steady state is solved
SETTLE_STEPS = 500  # ... when the filter is on a scheduled bin (a speed that drifts slowly)
STAY_BINS = 2  # a step whose smoothed speed is within this many bins keeps the filter's bin
JUMP_BINS = 10  # ... if its own speed is within this many (0.05 % each): jitter of the speed
SMOOTH = 16.0  # steps of the smoothed step duration (an exponential average)
SLOW_QUANTILE = 0.1  # the record's slow speed: this quantile of its moving samples' speeds
MOVING_MPS = 0.5  # a sample at least this fast is moving
MIN_SLOW_SPEED_MPS = 10.0  # a record slower than this is time-stepped (the exact filter)
UNDERSAMPLED = 0.6  # a step whose cell rate is below cutoff / this is not measured
BLOCKS_AFTER = 256  # steady steps on a bin before its vectorised blocks are built


@dataclass(slots=True)
class _DStep:
    """What the backward pass needs of one distance step."""

    model: StepModel  # transition into this step (its steady state, if any)
    steady: bool  # the update used the model's steady-state gain
    idx: np.ndarray  # measured states used (empty: no update)
    K: np.ndarray | None  # gain (n, m) (the model's when steady)
    c: np.ndarray | None  # S^-1 nu (m,)
    full: bool  # every channel measured, at the model's noise
    missing: bool
    time_s: float
    distance_m: float
    pred: np.ndarray  # predicted published states (2,)
    gain: np.ndarray  # P_pred[:, cols]
    cov: np.ndarray | None  # P_pred[cols][:, cols] (None when steady)


class DistanceKalman(RoadKalman):
    """Distance-stepped filter + block fixed-lag smoother (the model of :class:`RoadKalman`).

    ``dt_s`` is only the nominal step the base model is scaled and initialised with; each step's
    own duration is the time the axle took over the cell.
    """

    def __init__(
        self,
        vehicle: Vehicle,
        config: KalmanConfig,
        dt_s: float,
        noise_std_in: np.ndarray,
        dt_in_s: float,
        cutoff_hz: float | None,
    ) -> None:
        super().__init__(vehicle, config, dt_s, noise_std_in, dt_in_s, cutoff_hz)
        if self.meas_state is None:
            raise ValueError("the distance-stepped smoother needs the anti-alias states")
        horizon = int(np.ceil((config.lag_m + config.block_m) / self.h)) + 2
        self.table = SpeedTable(vehicle, config, self, noise_std_in, dt_in_s, cutoff_hz, horizon)
        self.cols = self.table.cols
        self.idx_all = self.meas_state[self.rows_all]
        self.cov = GridCovariance(self.nv, self.M, self.rho, self.idx_all, self.R[self.rows_all])
        self._cov_at = (self.cols[:, None] * self.n + self.cols[None, :]).ravel()  # cols x cols
        self.n_steady = 0  # steps on a steady-state gain (for the benchmarks)
        self.min_rate_hz = cutoff_hz / UNDERSAMPLED  # slowest cell rate measured (1/s)
        # "tv": the filter holds its full covariance self.P; "lr": a low-rank deviation from
        # the steady state (self._lr); "ss": on the steady state of its bin (self._last).
        self._mode = "tv"
        self._lr: LowRankDeviation | None = None
        self._last: StepModel | None = None
        self._bin: int | None = None  # the speed's bin (it stays while the speed is near it)
        self._dwell = 0  # steps in the same speed bin
        self._on: int | None = None  # bin of the steady state the filter is on ("ss", "lr")
        self._scheduled = False  # ... a scheduled bin (the speed varies), not the speed's own
        self._dt_avg: float | None = None  # smoothed step duration (s)
        self._speeds: deque = deque(maxlen=ACCEL_STEPS)  # (time, smoothed speed) of steps

    def steps(
        self,
        times: np.ndarray,
        values: np.ndarray,
        valid: np.ndarray,
        extra: np.ndarray | None,
    ) -> RoadEstimate | None:
        """Run :meth:`step_at` over a batch of steps; steady runs go a block at a time."""
        parts = []
        i, count = 0, times.size
        rows = self.rows_all
        complete = valid[:, rows].all(axis=1).tolist()  # every channel measured
        if extra is not None:  # ... and none bridged
            complete = (np.array(complete) & ~(extra[:, rows] > 0).any(axis=1)).tolist()
        scaled = values[:, rows] / self.meas_scale[rows]
        while i < count:
            run = self._steady_run(times[i:], valid[i:], None if extra is None else extra[i:])
            if run:  # (its state updates are made: step_at must not repeat them)
                parts.extend(self._steady_steps(times[i : i + run], values[i : i + run]))
                i += run
                continue
            e = None if extra is None else extra[i]
            y = scaled[i] if complete[i] else None
            parts.append(self.step_at(float(times[i]), values[i], valid[i], e, y))
            i += 1
        return RoadEstimate.concatenate(parts)

    def _steady_run(self, times: np.ndarray, valid: np.ndarray, extra) -> int:
        """Return how many of the next steps keep the steady state the filter is on."""
        if self._mode != "ss" or self.k < 0:
            return 0
        dt = np.diff(np.r_[self.time, times])
        ok = valid[:, self.rows_all].all(axis=1) & (dt * self.min_rate_hz <= 1)
        if extra is not None:
            ok &= ~(extra[:, self.rows_all] > 0).any(axis=1)
        avg, bin_, dwell = self._dt_avg, self._bin, self._dwell
        speeds = self._speeds.copy()
        on = (self._on, self._scheduled)
        count = 0
        for i in range(dt.size):  # the same scalar recursion as step_at's
            avg_i = avg + (float(dt[i]) - avg) / SMOOTH
            b = self.table.bin_of(dt[i])
            near = self._near_bin(bin_, b, self.table.bin_of(avg_i))
            bin_i, dwell_i = (bin_, dwell + 1) if near else (b, 0)
            calm = calm_speed(speeds, float(times[i]), self.h / avg_i)
            if not ok[i] or self._target(b, near, bin_i, dwell_i, calm) != on:
                break
            avg, bin_, dwell = avg_i, bin_i, dwell_i
            speeds.append((float(times[i]), self.h / avg_i))
            count += 1
        self._dt_avg, self._bin, self._dwell, self._speeds = avg, bin_, dwell, speeds
        return count

    @staticmethod
    def _near_bin(bin_: int | None, b: int | None, b_avg: int | None) -> bool:
        """Whether a step of bin ``b`` (its smoothed speed's bin ``b_avg``) keeps ``bin_``."""
        if b is None or b_avg is None or bin_ is None:
            return False
        return abs(b_avg - bin_) <= STAY_BINS and abs(b - bin_) <= JUMP_BINS

    def _target(
        self, b: int | None, near: bool, bin_: int | None, dwell: int, calm: bool
    ) -> tuple[int | None, bool]:
        """Return the steady state a fully measured step of bin ``b`` runs on: (bin, scheduled).

        ``near``, ``bin_`` and ``dwell``: the speed's bin tracking after this step. The
        speed's own bin once it has stayed there ``DWELL_STEPS`` (``SETTLE_STEPS`` from a
        scheduled bin; or while the filter is on it); while the speed varies, the scheduled
        bin nearest to it (kept while within half a scheduled bin and ``STAY_BINS``) if the
        speed is ``calm`` (:func:`.drift.calm_speed`). (None, False): the exact time-varying
        filter.
        """
        if b is None:
            return None, False
        settle = SETTLE_STEPS if self._scheduled else DWELL_STEPS
        if near and (dwell >= settle or (self._on == bin_ and not self._scheduled)):
            return bin_, False
        if not calm:
            return None, False
        if self._scheduled and abs(b - self._on) <= SCHEDULE_BINS // 2 + STAY_BINS:
            return self._on, True
        return self.table.scheduled(b), True

    def _steady_steps(self, times: np.ndarray, values: np.ndarray) -> list:
        """Take steps on the steady state of the current bin (``_steady_run`` said so)."""
        model = self._last
        model.steps += times.size
        if model.forward is None and model.steps >= BLOCKS_AFTER:
            model.forward = ForwardBlocks(
                model.A, model.K, model.G, np.r_[self.idx_all, self.cols]
            )
        m = self.idx_all.size
        y = values[:, self.rows_all] / self.meas_scale[self.rows_all]
        if model.forward is not None:
            read, last = model.forward.run(model.A @ self.x, y)
            nu = y - read[:, :m]
            self.x = last + model.K @ nu[-1]
        else:  # a bin visited briefly (a varying speed): step by step
            read = np.empty((times.size, m + self.cols.size))
            rows = np.r_[self.idx_all, self.cols]
            x = self.x
            for t in range(times.size):
                x_pred = model.A @ x
                read[t] = x_pred[rows]
                x = x_pred + model.K @ (y[t] - read[t, :m])
            self.x = x
            nu = y - read[:, :m]
        c = nu @ model.S_inv.T
        out = []
        for t in range(times.size):
            self.k += 1
            self.time = float(times[t])
            distance = self.k * self.h
            self.store.append(
                _DStep(
                    model,
                    True,
                    self.idx_all,
                    model.K,
                    c[t],
                    True,
                    False,
                    self.time,
                    distance,
                    read[t, m:],
                    model.gain,
                    None,
                )
            )
            out.append(self._close_blocks(self.time, distance))
        self.n_steady += times.size
        return out

    def step_at(
        self,
        time_s: float,
        y: np.ndarray,
        valid: np.ndarray,
        extra_var: np.ndarray | None,
        y_full: np.ndarray | None = None,
    ) -> RoadEstimate | None:
        """Step to the next grid cell (front axle at ``(k + 1) h``), reached at ``time_s``.

        ``y`` (3,) the filtered channels there, ``valid`` (3,) which are measured, ``extra_var``
        their variance from bridged samples (input units); ``y_full``, when every channel is
        measured and none bridged: ``y`` of the used channels in the scaled states' units.
        Returns the estimates that became final, if any.
        """
        k = self.k + 1
        distance = k * self.h
        if k and (time_s - self.time) * self.min_rate_hz > 1.0:
            valid = np.zeros(3, dtype=bool)  # too slow for the anti-alias band: not measured
            y_full = None
        if y_full is not None:
            rows, full = self.rows_all, True
        else:
            rows = self.rows_all[valid[self.rows_all]]
            bridged = extra_var is not None and bool(np.any(extra_var[rows] > 0))
            full = rows.size == self.rows_all.size and not bridged
        P_pred = None
        if k == 0:
            self._initialise(0.0)
            self.P = 0.5 * (self.P + self.P.T)  # exactly symmetric, as the updates keep it
            model = StepModel(dt_s=0.0, A=np.eye(self.n), Q=np.zeros((self.n, self.n)))
            x_pred, P_pred = self.x, self.P
        else:
            dt = time_s - self.time
            b = self.table.bin_of(dt)
            self._dt_avg = (
                dt if self._dt_avg is None else self._dt_avg + (dt - self._dt_avg) / SMOOTH
            )
            near = self._near_bin(self._bin, b, self.table.bin_of(self._dt_avg))
            if near:
                self._dwell += 1
            else:
                self._bin, self._dwell = b, 0
            calm = calm_speed(self._speeds, time_s, self.h / self._dt_avg)
            self._speeds.append((time_s, self.h / self._dt_avg))
            target, scheduled = self._target(b, near, self._bin, self._dwell, calm)
            switch = self._mode != "tv" and full and target is not None
            if switch:  # stay steady: on the speed's bin, or a scheduled one
                model = self.table.solve(target)
                self._on, self._scheduled = target, scheduled
            elif near and self._mode != "tv" and not self._scheduled:  # a gap: the bin's A
                model = self.table.solve(self._bin)
            else:
                model = self.table.exact(dt) if b is None else self.table.model(b)
            x_pred = model.A @ self.x
            if self._mode == "lr" and (model is not self._lr.model or not full):
                if switch:
                    self._lr.rebase(model)
                else:
                    self.P, self._mode = _symmetric(self._lr.filtered()), "tv"  # the full one
                    self._on, self._scheduled = None, False
            elif self._mode == "ss" and (model is not self._last or not full) and not switch:
                prev = self._last  # leave the steady state: its filtered covariance
                self.P, self._mode = _symmetric(prev.P - prev.K @ prev.P[self.idx_all]), "tv"
                self._on, self._scheduled = None, False
            if self._mode == "tv":
                P_pred = self.cov.propagate(model, self.P)
                if full and target is not None and k % 8 == 0 and not (scheduled and near):
                    steady = self.table.solve(target, P_pred)
                    if steady is not model:  # its transition, for the backward pass
                        model, x_pred = steady, steady.A @ self.x
                        P_pred = self.cov.propagate(model, self.P)
                    self._lr = LowRankDeviation.of(
                        P_pred, model, self.idx_all, self.cols, self.table.R
                    )
                    if self._lr is not None:
                        self._mode, P_pred = "lr", None
                        self._on, self._scheduled = target, scheduled
        self.k, self.time = k, time_s
        idx = self.idx_all if y_full is not None else self.meas_state[rows]
        cols = self.cols
        st = _DStep(
            model,
            self._mode == "ss",
            idx,
            None,
            None,
            full,
            rows.size < self.rows_all.size,
            time_s,
            distance,
            x_pred[cols],
            model.gain if P_pred is None else P_pred[:, cols],
            None if P_pred is None else P_pred.take(self._cov_at).reshape(2, 2),  # steady: table
        )
        if not rows.size:
            self.x = x_pred
            if self._mode == "tv":
                self.P = P_pred
        else:
            if y_full is None:
                y_full = y[rows] / self.meas_scale[rows]
            nu = y_full - x_pred[idx]
            if self._mode == "tv":
                K, st.c = self._update_full(P_pred, rows, idx, nu, extra_var)
            elif self._mode == "lr":
                K, st.c, st.gain, st.cov = self._lr.update(nu)
                if k % 8 == 0 and self._lr.size() <= RETURN_TOL:
                    self._mode, self._lr = "ss", None  # steady from the next step on
            else:
                K, st.c = model.K, model.S_inv @ nu
                self.n_steady += 1
                model.steps += 1
            st.K = K
            self.x = x_pred + K @ nu
        if self._mode == "ss":
            self._last = model
        self.store.append(st)
        return self._close_blocks(time_s, distance)

    def _update_full(self, P_pred, rows, idx, nu, extra_var):
        """Update the full covariance (``P_pred`` in place); return the gain and ``S^-1 nu``."""
        R = None
        if rows.size < self.rows_all.size or extra_var is not None:
            R = self.R[rows]
            if extra_var is not None:
                R = R + extra_var[rows] / self.meas_scale[rows] ** 2
        K, S_inv = self.cov.update(P_pred, idx, R)
        self.P = P_pred
        return K, S_inv @ nu

    def _close_blocks(self, time_s: float, distance_m: float) -> RoadEstimate | None:
        """Close a block after block_m / block_s; publish the oldest closed one after its lag."""
        if self.block_start is None:
            self.block_start = (time_s, distance_m)
        elif (
            time_s - self.block_start[0] >= self.block_s
            or distance_m - self.block_start[1] >= self.block_m
        ):
            self.closed.append((self.k, time_s, distance_m))
            self.block_start = None
        if self.closed:
            end, t_end, d_end = self.closed[0]
            if time_s - t_end >= self.lag_s or distance_m - d_end >= self.lag_m:
                self.closed.popleft()
                return self._publish(end)
        return None

    def _backward(self, start: int, cov_start: int, stop: int) -> dict[str, np.ndarray]:
        """Backward pass (modified Bryson-Frazier) from the last step down to ``start``.

        Returns the smoothed outputs of steps start .. stop - 1 as :meth:`RoadKalman._backward`
        does. The covariance of a step comes from its speed bin's table for the number of fully
        measured steps from it to the next gap or the pass's end (capped at the table's length):
        exact on a steady stretch, an upper bound before a gap (later data is ignored). On a
        time-varying step, the bin's steady reduction is taken off the step's own prior
        covariance (the later gains taken as steady).
        """
        J = self.table.horizon
        count = stop - start
        steps = list(self.store)[start - self.first_stored : self.k + 1 - self.first_stored]
        N = len(steps)
        outs = np.empty((N, 2))  # g' lam of each step: the published correction
        lam = np.zeros(self.n)
        i = N - 1
        nxt = None
        while i >= 0:
            st = steps[i]
            model = st.model
            if (
                st.steady
                and nxt is not None
                and nxt.model is model
                and (model.blocks is not None or model.steps >= BLOCKS_AFTER)
            ):
                j = i  # a steady run j..i of one bin: blocks of steps at a time
                while j > 0 and steps[j - 1].steady and steps[j - 1].model is model:
                    j -= 1
                if model.blocks is None:
                    model.blocks = SteadyBlocks(model.G, self.idx_all, model.gain)
                c = np.array([steps[t].c for t in range(j, i + 1)])
                outs[j : i + 1], lam = model.blocks.run(c, lam)  # lam: step j's
                i, nxt = j - 1, steps[j]
                continue
            if nxt is not None:
                lam = np.dot(lam, nxt.model.A)  # A' lam (a vector-matrix product is faster)
            if st.K is not None:
                lam[st.idx] += st.c - np.dot(lam, st.K)
            if i < count:  # (the lag's steps are not published from this pass)
                np.dot(lam, st.gain, out=outs[i])
            i, nxt = i - 1, st
        cov = np.full((count, 2, 2), np.nan)
        run = 0
        for i in range(N - 1, -1, -1):
            st = steps[i]
            run = run + 1 if st.full else 0
            if i < count and i + start >= cov_start:
                table = st.model.table
                if table is None:
                    cov[i] = st.cov
                elif st.steady:
                    cov[i] = table[min(run, J)]
                else:
                    cov[i] = st.cov - (table[0] - table[min(run, J)])
        steps = steps[:count]
        mean = np.array([st.pred for st in steps]).reshape(count, 2) + outs[:count]
        rs = self.road_scale
        d = rs**2 * np.clip(np.diagonal(cov, axis1=1, axis2=2), 0.0, None)
        var_avg = np.clip(0.25 * (d[:, 0] + d[:, 1] + 2.0 * rs**2 * cov[:, 0, 1]), 0.0, None)
        return {
            "distance": np.array([s.distance_m for s in steps]),
            "time": np.array([s.time_s for s in steps]),
            "left": rs * mean[:, 0],
            "right": rs * mean[:, 1],
            "var_left": d[:, 0],
            "var_right": d[:, 1],
            "var_avg": var_avg,
            "missing": np.array([s.missing for s in steps], dtype=bool),
        }


def steady_cutoff(speed_mps: np.ndarray, h: float) -> float | None:
    """Anti-alias cut-off (Hz) a record's slow speed allows the distance-stepped filter.

    ``AA_CUTOFF_FRACTION`` of the cell rate ``u / h`` at the record's ``SLOW_QUANTILE`` speed
    (of its moving samples); None when that speed is below ``MIN_SLOW_SPEED_MPS`` (or the car
    hardly moves): the record is then time-stepped. A cut-off near the cell rate would leave
    the filter sampling the anti-alias output below its bandwidth (at 15 km/h with a 60 Hz
    cut-off the error grows from 0.048 to 0.85).
    """
    u = np.asarray(speed_mps, dtype=float)
    moving = u[np.isfinite(u) & (u >= MOVING_MPS)]
    if moving.size < 0.5 * u.size or moving.size == 0:
        return None
    slow = float(np.quantile(moving, SLOW_QUANTILE))
    if slow < MIN_SLOW_SPEED_MPS:
        return None
    return AA_CUTOFF_FRACTION * slow / h


def _symmetric(P: np.ndarray) -> np.ndarray:
    """Return ``(P + P') / 2``."""
    return 0.5 * (P + P.T)
