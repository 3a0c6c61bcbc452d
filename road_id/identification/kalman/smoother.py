"""Kalman filter and block fixed-lag smoother on :class:`CarRoadModel`, in distance blocks.

The backward pass is the modified Bryson-Frazier form of the Rauch-Tung-Striebel smoother (no
inverse of the state covariance, which is ill-conditioned here). Estimates are smoothed in
blocks once ``lag_m`` (or ``lag_s``) more has been driven, and each published block is
cross-faded from its own backward pass to the next block's (:meth:`RoadKalman._blend_held`).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from road_id.identification.kalman.config import KalmanConfig, RoadEstimate
from road_id.identification.kalman.model import CarRoadModel, Shift
from road_id.model.vehicle import N_DOF, N_STATES, Vehicle


def _inverse(S: np.ndarray) -> np.ndarray:
    """Inverse of a small symmetric positive-definite matrix (closed form up to 2 x 2)."""
    if S.shape == (2, 2):
        a, b, d = S[0, 0], S[0, 1], S[1, 1]
        return np.array([[d, -b], [-b, a]]) / (a * d - b * b)
    if S.shape == (1, 1):
        return 1.0 / S
    return np.linalg.inv(S)


@dataclass
class _Step:
    """What the backward pass needs of one filter step."""

    missing: bool
    distance_m: float  # front-axle distance at this step
    Phi: np.ndarray | None  # transition from the previous step: A = [[Phi, T], [0, F]]
    T: np.ndarray | None
    shift: Shift | None
    rows: np.ndarray  # measurement rows used (indices into Hv)
    HS: np.ndarray | None  # S^-1 (m, m), the innovation's inverse covariance
    K: np.ndarray | None  # Kalman gain (n, m)
    innovation: np.ndarray | None
    out_cols: np.ndarray  # state columns published at this step: left states, then right
    out_distance: np.ndarray  # their front-axle distances (m)
    out_time: np.ndarray  # when the front axle passed them (s)
    out_pred: np.ndarray | None  # predicted values of those states
    out_gain: np.ndarray | None  # P_pred[:, out_cols]
    out_cov: np.ndarray | None  # P_pred[out_cols][:, out_cols]


class RoadKalman(CarRoadModel):
    """Kalman filter + block fixed-lag smoother at a fixed step ``dt_s`` (s).

    The model (and the meaning of the arguments) is :class:`CarRoadModel`'s; this class holds the
    filter's state, the steps the backward pass needs, and the blocks waiting for their lag.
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
        self.lag_m, self.lag_s = config.lag_m, config.lag_s
        self.block_m, self.block_s = config.block_m, config.block_s
        self.k = -1  # number of the last filtered step
        self.time = 0.0
        self.next_tap = 0  # grid index of the next state to publish
        self.x = np.zeros(self.n)
        self.P = np.zeros((self.n, self.n))
        self.store: deque[_Step] = deque()
        self.first_stored = 0  # step number of store[0]
        self.next_output = 0  # first step not yet in a smoothed block
        # (time, distance) of the open block's start; (last step, time, distance) of closed ones.
        self.block_start: tuple[float, float] | None = None
        self.closed: deque[tuple[int, float, float]] = deque()
        self.held: dict[str, np.ndarray] | None = None  # last smoothed block, to be blended
        self.held_start = 0  # its first step

    def _initialise(self, distance_m: float) -> None:
        self.j0 = self._grid_start(distance_m)
        self.distance = distance_m
        self.next_tap = int(np.ceil(distance_m / self.h - 1e-9))
        idx = np.arange(self.M)
        road = self.rho ** np.abs(idx[:, None] - idx[None, :])  # in units of the prior variance
        Pr = np.zeros((2 * self.M, 2 * self.M))
        Pr[: self.M, : self.M] = road
        Pr[self.M :, self.M :] = road
        W = self._inputs(np.array([distance_m]), self.j0, self.M)
        S = np.zeros((self.nv, 2 * self.M))
        # The car starts at rest on the road.
        S[:N_DOF] = self._static @ W * self.road_scale / self.scale[:N_DOF, None]
        P = np.zeros((self.n, self.n))
        P[self.nv :, self.nv :] = Pr
        P[: self.nv, self.nv :] = S @ Pr
        P[self.nv :, : self.nv] = (S @ Pr).T
        P[: self.nv, : self.nv] = S @ Pr @ S.T
        spread = np.array([1e-6] * N_DOF + [1e-2] * N_DOF)
        P[:N_STATES, :N_STATES] += np.diag(spread / self.scale[:N_STATES] ** 2)
        if self.Qn is not None:
            P[: self.nv, : self.nv] += self.Qn
        b = self.bias_states
        P[b, b] += 1.0  # the sensor's offsets: their initial spread is their scale
        self.x = np.zeros(self.n)
        self.P = P

    def step(
        self,
        time_s: float,
        distance_m: float,
        y: np.ndarray,
        valid: np.ndarray,
        extra_var: np.ndarray | None = None,
    ) -> RoadEstimate | None:
        """Predict to the next step (front axle at ``distance_m``), update with y (3,) where valid.

        Returns the estimates that became final, if any. ``extra_var`` (3,): variance (input
        units) the measurements carry on top of the model's noise (from bridged samples).
        """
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
                EL[: self.nv] = GL
                EL[self.nv + new["rows"]] = L[new["cols"]]
                P_pred += EL @ EL.T
            if self.Qn is not None:
                P_pred[: self.nv, : self.nv] += self.Qn
        self.k += 1
        self.time = time_s
        # Grid states the front axle reached during this step are published from this step.
        last_tap = int(np.floor(distance_m / self.h + 1e-9))
        taps = np.arange(max(self.next_tap, self.j0), last_tap + 1)  # (j0: only after a teleport)
        self.next_tap = max(self.next_tap, last_tap + 1)
        local = taps - self.j0
        cols = self.nv + np.concatenate([local, local + self.M])
        travel = distance_m - d_prev
        frac = (
            np.clip((taps * self.h - d_prev) / travel, 0.0, 1.0)
            if travel > 0
            else np.ones(taps.size)
        )
        rows = self.rows_all[valid[self.rows_all]]
        st = _Step(
            missing=rows.size < self.rows_all.size,
            distance_m=distance_m,
            Phi=Phi,
            T=T,
            shift=shift,
            rows=rows,
            HS=None,
            K=None,
            innovation=None,
            out_cols=cols,
            out_distance=taps * self.h,
            out_time=t_prev + frac * (time_s - t_prev),
            out_pred=x_pred[cols],
            out_gain=P_pred[:, cols],
            out_cov=P_pred[cols][:, cols],
        )
        if rows.size:
            R = self.R[rows]
            if extra_var is not None:
                R = R + extra_var[rows] / self.meas_scale[rows] ** 2
            if self.meas_state is not None:  # H selects filter states
                idx = self.meas_state[rows]
                PHt = P_pred[:, idx]
                S = PHt[idx] + np.diag(R)
                nu = y[rows] / self.meas_scale[rows] - x_pred[idx]
            else:
                Hr = self.Hv[rows]
                PHt = P_pred[:, : self.nv] @ Hr.T
                S = Hr @ PHt[: self.nv] + np.diag(R)
                nu = y[rows] - Hr @ x_pred[: self.nv]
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
                KtLam = K.T @ Lam if with_cov else None  # (m, n)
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
                        HtKtLam = Hr.T @ KtLam  # (nv, n)
                        Lam[:nv] -= HtKtLam
                        Lam[:, :nv] -= HtKtLam.T
                        Lam[:nv, :nv] += Hr.T @ (KtLam @ K + S_inv) @ Hr
            if k < stop and st.out_cols.size:
                g = st.out_gain
                rows.append(
                    (st, st.out_pred + g.T @ lam, st.out_cov - g.T @ Lam @ g if with_cov else None)
                )
            if k > start:
                lam = self._apply_t(st.Phi, st.T, st.shift, lam)
                if k - 1 >= cov_start:
                    Lam = self._apply_t(
                        st.Phi, st.T, st.shift, self._apply_t(st.Phi, st.T, st.shift, Lam).T
                    )
                    Lam = 0.5 * (Lam + Lam.T)  # keep it symmetric: antisymmetric rounding grows
        rows.reverse()
        rs = self.road_scale
        keys = ("distance", "time", "left", "right", "var_left", "var_right", "var_avg", "missing")
        out: dict[str, list[np.ndarray]] = {k: [] for k in keys}
        for st, mean, cov in rows:
            c = st.out_distance.size
            out["distance"].append(st.out_distance)
            out["time"].append(st.out_time)
            out["left"].append(rs * mean[:c])
            out["right"].append(rs * mean[c:])
            if cov is None:
                nan = np.full(c, np.nan)
                for key in ("var_left", "var_right", "var_avg"):
                    out[key].append(nan)
            else:
                d = rs**2 * np.clip(np.diag(cov), 0.0, None)
                out["var_left"].append(d[:c])
                out["var_right"].append(d[c:])
                cross = 2.0 * rs**2 * np.diag(cov[:c, c:])
                out["var_avg"].append(np.clip(0.25 * (d[:c] + d[c:] + cross), 0.0, None))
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
        return RoadEstimate(
            time_s=part["time"],
            distance_m=part["distance"],
            left_m=left,
            right_m=right,
            avg_m=avg,
            sigma_left_m=np.sqrt(part["var_left"]),
            sigma_right_m=np.sqrt(part["var_right"]),
            sigma_avg_m=np.sqrt(part["var_avg"]),
            missing=part["missing"],
        )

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
        """Publish the held block once the closed block ending at step ``end`` has its lag.

        The held block is the one before that closed block.
        """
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
