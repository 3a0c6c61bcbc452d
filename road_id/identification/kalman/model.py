"""The car-plus-road model of the estimator: continuous car, anti-alias states, road grid.

The car is the 14-state model of :func:`road_id.model.vehicle.state_space`, discretised exactly
for a road linear between sub-steps (first-order hold, so the tyre damping sees the road rate).
Each measured channel has its anti-alias filter as states and its sensor noise where it enters
(at the filter's input). Each track is a grid of states in distance (spacing ``grid_dx_m``)
from the rear axle to just ahead of the front axle, moved on as the car drives, with new states
drawn from the road prior (an exact AR(1) in distance). See ``docs/identifiers/kalman.md``.
"""

from __future__ import annotations

import numpy as np
from scipy import linalg

from road_id.identification.kalman.antialias import antialias_analog
from road_id.identification.kalman.config import (
    AA_ORDER,
    IMU_BIAS_STD,
    IMU_BIAS_WALK,
    MAX_SUBSTEPS,
    R_FRACTION,
    KalmanConfig,
)
from road_id.identification.kalman.measurement import measured_rows
from road_id.model.road import N00_CYCLES_PER_M, fwn_variance
from road_id.model.vehicle import N_STATES, Vehicle, matrices, state_space


class Shift:
    """The road states' transition over one step: drop ``s`` states behind, append ``s`` ahead.

    ``apply(X)`` is ``F X`` for the (2M, 2M) F that maps the old road states (left, then right)
    to the new ones' predicted mean (a kept state is copied; a new one is ``rho^a`` times the old
    frontmost state of its track, ``a`` grid steps behind it); ``add_t(X, Y)`` adds ``F' X`` to Y.
    """

    def __init__(self, M: int, s: int, rho: float) -> None:
        self.M, self.s = M, s
        self.keep = max(0, M - s)
        self.offsets = np.arange(self.keep, M) - (M - 1 - s)  # a of the new states in the window
        self.scale = rho**self.offsets
        src = np.concatenate([np.arange(self.keep) + s, np.full(M - self.keep, M - 1)])
        self._src = np.concatenate([src, src + M])
        self._mult = np.concatenate([np.ones(self.keep), self.scale] * 2)

    def apply(self, X: np.ndarray) -> np.ndarray:
        """Return ``F X`` for road states X (2M rows, or a 2M vector)."""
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
        Y[M + s :] += X[M : M + keep]
        Y[M - 1] += self.scale @ X[keep:M]
        Y[2 * M - 1] += self.scale @ X[M + keep :]


class CarRoadModel:
    """The estimator's time-varying linear model at a fixed step ``dt_s`` (s).

    State ``[car (14) | anti-alias states | bias states | left track grid (M) | right track
    grid (M)]`` (bias states in the IMU layout only), the car, filter and bias states scaled by
    their typical size and the road's by the prior's std; the
    oldest grid state has grid index ``j0`` (front-axle distance ``j0 * h``). ``noise_std_in``
    is the sensor's white-noise std (3,) at the input step ``dt_in_s``; ``cutoff_hz`` the
    anti-alias cut-off (None: the input is not decimated). An input that is not decimated
    models the sensor's own low-pass instead, when ``config.sensor_lowpass_hz`` gives one
    (its noise then white after it).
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
        self.vehicle = vehicle
        self.dt = dt_s
        self.h = config.grid_dx_m
        self.wheelbase = vehicle.wheelbase_m
        self.use_roll = config.use_roll
        self.rows_all = np.array([0, 1, 2] if config.use_roll else [0, 2])
        self.imu_position = (
            None
            if config.imu_position_m is None
            else tuple(float(v) for v in config.imu_position_m)
        )
        sensor_filter = cutoff_hz is None and config.sensor_lowpass_hz is not None
        self._build_car(
            config.sensor_lowpass_hz if sensor_filter else cutoff_hz,
            np.asarray(noise_std_in, dtype=float),
            dt_in_s,
            config.gd_n0_m3,
            noise_after_filter=sensor_filter,
        )
        self._models: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._shifts: dict[int, Shift] = {}
        self._grids: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}
        self._news: dict[int, dict[str, np.ndarray]] = {}
        self._wheel_axle = np.array([0, 0, 1, 1])  # FL, FR, RL, RR: front or rear axle
        self.M = int(np.ceil(self.wheelbase / self.h - 1e-9)) + 3  # grid states per track
        self.n = self.nv + 2 * self.M
        self.var = fwn_variance(config.gd_n0_m3)
        self.road_scale = float(np.sqrt(self.var))  # road states in units of the prior std
        self.rho = float(np.exp(-2.0 * np.pi * N00_CYCLES_PER_M * self.h))
        self._static = np.linalg.solve(matrices(vehicle).K, matrices(vehicle).Kt)  # Z at rest
        self.j0 = 0
        self.distance = 0.0
        self._model_keys = (*self.__dict__, "_model_keys")  # the model's own (see at_step)

    def _build_car(
        self,
        cutoff_hz: float | None,
        noise_std_in: np.ndarray,
        dt_in_s: float,
        config_gd_n0_m3: float,
        noise_after_filter: bool = False,
    ) -> None:
        """Continuous car model with, per measured channel, its anti-alias filter and noise.

        State ``[car (14) | anti-alias states | bias states]`` (the bias states only in the IMU
        layout, one per used channel, entering where the sensor's signal does). Sets nv,
        A_car (nv, nv), Bq_car and Bqd_car (nv, 4), the measurement rows Hv (3, nv), the
        direct measurement noise variances R (3,) and Qn (nv, nv), the process noise per step
        of the filter and bias states (None when there is none). ``noise_after_filter``: the
        filter is the sensor's and its white noise is added after it (direct noise, R).
        """
        ss = state_space(self.vehicle)
        C_meas = measured_rows(ss.A, self.imu_position)  # measured = C_meas x
        used = self.rows_all
        n_bias = 0 if self.imu_position is None else used.size
        order = 0 if cutoff_hz is None else AA_ORDER
        self.nv = N_STATES + order * used.size + n_bias
        self.bias_states = np.arange(self.nv - n_bias, self.nv)
        walk = np.zeros(self.nv)  # random-walk intensity of each state (units^2 / s)
        if n_bias:
            walk[self.bias_states] = np.asarray(IMU_BIAS_WALK)[used] ** 2
        self.Qn = None
        if cutoff_hz is None:  # no decimation: the samples themselves, white noise on each
            self.A_car = np.zeros((self.nv, self.nv))
            self.A_car[:N_STATES, :N_STATES] = ss.A
            self.Bq_car, self.Bqd_car = self._padded(ss.Bq), self._padded(ss.Bqd)
            self._scale_car(config_gd_n0_m3)
            Hv = np.zeros((3, self.nv))
            Hv[:, :N_STATES] = C_meas
            if n_bias:
                Hv[used, self.bias_states] = 1.0
            self.Hv = Hv * self.scale[None, :]
            self.R = np.maximum(noise_std_in, 1e-12) ** 2
            self.meas_state = None
            self.meas_scale = np.ones(3)
            self._walk, self._Qc = walk if n_bias else None, None
            self._step_noise()
            return
        Af, Bf, Cf = antialias_analog(cutoff_hz)
        A = np.zeros((self.nv, self.nv))
        A[:N_STATES, :N_STATES] = ss.A
        self.Hv = np.zeros((3, self.nv))
        Bn = np.zeros((self.nv, 3))  # where each channel's sensor noise enters
        for i, ch in enumerate(used):
            sl = slice(N_STATES + order * i, N_STATES + order * (i + 1))
            A[sl, sl] = Af
            A[sl, :N_STATES] = np.outer(Bf, C_meas[ch])
            if n_bias:
                A[sl, self.bias_states[i]] = Bf
            self.Hv[ch, sl] = Cf
            Bn[sl, ch] = Bf
        self.A_car = A
        self.Bq_car, self.Bqd_car = self._padded(ss.Bq), self._padded(ss.Bqd)
        # Sensor noise: white samples of variance s^2 every dt_in act like continuous white noise
        # of PSD s^2 dt_in at the filter's input.
        self._scale_car(config_gd_n0_m3)
        Bn = Bn / self.scale[:, None]
        noise_psd = np.zeros(3) if noise_after_filter else noise_std_in**2 * dt_in_s
        Qc = Bn @ np.diag(noise_psd) @ Bn.T
        if n_bias:
            Qc = Qc + np.diag(walk / self.scale**2)
        self._walk, self._Qc = None, Qc
        self._step_noise()
        # Each measured channel is one (scaled) filter state: y / scale is measured directly.
        self.meas_state = np.full(3, -1)
        self.meas_scale = np.ones(3)
        for ch in used:
            i = int(np.flatnonzero(self.Hv[ch])[0])
            self.meas_state[ch], self.meas_scale[ch] = i, self.scale[i]
        self.Hv = np.zeros((3, self.nv))
        self.Hv[used, self.meas_state[used]] = 1.0
        out_var = np.diag(self.Hv @ self.Qn @ self.Hv.T)  # about the filtered noise's variance
        # A tiny direct noise keeps S well conditioned.
        self.R = np.maximum(R_FRACTION * out_var, 1e-24)
        if noise_after_filter:
            self.R = self.R + (np.maximum(noise_std_in, 1e-12) / self.meas_scale) ** 2

    def _step_noise(self) -> None:
        """Set Qn, the car and filter states' process noise over one step of ``dt`` (or None).

        Without the anti-alias states only the bias states (if any) have it, an exact random
        walk whose variance grows by its intensity times dt.
        """
        if self._Qc is None:
            self.Qn = None if self._walk is None else np.diag(self._walk * self.dt / self.scale**2)
            return
        n = self.nv
        van = np.zeros((2 * n, 2 * n))  # Van Loan: the noise's share over one step
        van[:n, :n] = -self.A_car
        van[:n, n:] = self._Qc
        van[n:, n:] = self.A_car.T
        E = linalg.expm(van * self.dt)
        self.Qn = E[n:, n:].T @ E[:n, n:]
        self.Qn = 0.5 * (self.Qn + self.Qn.T)

    def at_step(self, dt_s: float) -> CarRoadModel:
        """Return this model (not its subclass's state) at another step ``dt_s`` (s).

        What does not depend on the step (the continuous car, its scaling, the grid) is shared;
        the step's noise and discretisations are its own: the same numbers as a model built at
        ``dt_s``, for a fraction of the cost.
        """
        other = CarRoadModel.__new__(CarRoadModel)
        other.__dict__.update({k: self.__dict__[k] for k in self._model_keys})
        other.dt = dt_s
        other._models = {}
        other._step_noise()
        return other

    def _padded(self, B: np.ndarray) -> np.ndarray:
        """Pad the car's road-input matrix (14, 4) with zero rows for the other states."""
        return np.vstack([B, np.zeros((self.nv - N_STATES, B.shape[1]))])

    def _scale_car(self, gd_n0_m3: float) -> None:
        """Express the states in units of their typical size, for conditioning.

        The scales of the car and filter states are their stationary standard deviations with
        the car driven by the road prior at 20 m/s (each tyre an independent OU road in time);
        a bias state's is its initial spread. The states become ``x / scale``. Without it the
        states span eight orders of magnitude and the smoother's backward recursion loses
        itself in rounding.
        """
        u_ref = 20.0
        a = 2.0 * np.pi * N00_CYCLES_PER_M * u_ref
        b = np.sqrt(2.0 * a * fwn_variance(gd_n0_m3))
        n = self.nv - self.bias_states.size  # the bias states are no stationary process
        A_aug = np.zeros((n + 4, n + 4))
        A_aug[:n, :n] = self.A_car[:n, :n]
        A_aug[:n, n:] = self.Bq_car[:n] - a * self.Bqd_car[:n]
        A_aug[n:, n:] = -a * np.eye(4)
        B_w = np.vstack([self.Bqd_car[:n] * b, b * np.eye(4)])
        cov = linalg.solve_continuous_lyapunov(A_aug, -B_w @ B_w.T)
        scale = np.sqrt(np.clip(np.diag(cov)[:n], 0.0, None))
        scale = np.where(scale > 0, scale, 1.0)
        if self.bias_states.size:
            scale = np.concatenate([scale, np.asarray(IMU_BIAS_STD)[self.rows_all]])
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
            aug[:n, n : n + 4] = self.Bq_car
            aug[:n, n + 4 :] = self.Bqd_car
            aug[n : n + 4, n + 4 :] = np.eye(4)
            E = linalg.expm(aug * dt)
            Phi_sub, Gq, Gs = E[:n, :n], E[:n, n : n + 4], E[:n, n + 4 :]
            Gqm, Gsd = Gq - Gs / dt, Gs / dt  # coefficients of q_i and q_{i+1}
            powers = [np.eye(n)]
            for _ in range(n_sub):
                powers.append(Phi_sub @ powers[-1])
            B = np.zeros((n_sub + 1, n, 4))
            for i in range(n_sub):
                B[i] += powers[n_sub - 1 - i] @ Gqm
                B[i + 1] += powers[n_sub - 1 - i] @ Gsd
            # Flattened to (nv, 4 (n_sub + 1)) and per road prior std, for U = B @ W.
            flat = B.transpose(1, 0, 2).reshape(n, -1) * self.road_scale
            self._models[n_sub] = (powers[n_sub], flat)
        return self._models[n_sub]

    def _grid(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """np.ix_(idx, idx), cached (few distinct measurement sets)."""
        key = idx.tobytes()
        if key not in self._grids:
            self._grids[key] = np.ix_(idx, idx)
        return self._grids[key]

    def _shift(self, s: int) -> Shift:
        if s not in self._shifts:
            self._shifts[s] = Shift(self.M, s, self.rho)
        return self._shifts[s]

    # ---- geometry
    def _grid_start(self, distance_m: float) -> int:
        return int(np.floor((distance_m - self.wheelbase) / self.h + 1e-9))

    def _inputs(self, positions: np.ndarray, j0: int, width: int) -> np.ndarray:
        """Return W (4 len(positions), 2 width), the tyre inputs from grid states.

        Rows are tyre inputs FL, FR, RL, RR (per position) at front-axle positions, from grid
        states starting at index j0 (``width`` per track: the left block, then the right).
        """
        count = positions.size
        g = np.concatenate([positions, positions - self.wheelbase]) / self.h  # front, then rear
        j = np.floor(g + 1e-9)
        f = (g - j)[self._wheel_axle[:, None] * count + np.arange(count)].T  # (count, 4)
        i = j.astype(int) - j0
        if i.min() < 0 or i.max() > width - 2:
            raise AssertionError("road grid does not cover the tyres")  # a bug, not user input
        lo = i[self._wheel_axle[:, None] * count + np.arange(count)].T + np.array(
            [0, width, 0, width]
        )  # (count, 4)
        W = np.zeros((4 * count, 2 * width))
        rows = np.arange(4 * count)
        W[rows, lo.ravel()] = 1.0 - f.ravel()
        W[rows, lo.ravel() + 1] = f.ravel()
        return W

    def _ou_cov(self, offsets: np.ndarray) -> np.ndarray:
        """Return the covariance of new grid states ``offsets`` steps ahead of the frontmost one.

        It is conditioned on the frontmost state, in units of the prior variance.
        """
        a = offsets.astype(float)
        return self.rho ** np.abs(a[:, None] - a[None, :]) - self.rho ** (a[:, None] + a[None, :])

    def _new_states(self, s: int) -> dict[str, np.ndarray]:
        """Index and noise bookkeeping of a step that appends ``s`` states per track (cached)."""
        if s not in self._news:
            M, width = self.M, self.M + s
            a = np.arange(1, s + 1)
            chol = (
                np.linalg.cholesky(self._ou_cov(a) + 1e-15 * np.eye(s)) if s else np.zeros((0, 0))
            )
            kept = min(s, M)
            # Rows of the new states that stay in the window, and their noise columns.
            rows = np.concatenate([track * M + np.arange(M - kept, M) for track in (0, 1)])
            cols = np.concatenate([track * s + np.arange(s - kept, s) for track in (0, 1)])
            L = np.zeros((2 * s, 2 * s))
            L[:s, :s] = chol
            L[s:, s:] = chol
            self._news[s] = {
                "old": np.r_[0:M, width : width + M],
                "new": np.r_[M:width, width + M : 2 * width],
                "scale": self.rho**a,
                "L": L,
                "rows": rows,
                "cols": cols,
            }
        return self._news[s]

    def _transition(
        self, distance_m: float
    ) -> tuple[np.ndarray, np.ndarray, Shift, np.ndarray, np.ndarray]:
        """Return the step to ``distance_m``: (Phi, T, shift, GL, L), moving the grid.

        ``car+ = Phi car + T road + G w`` and ``road+ = F road + (w in the new states)``, with w
        the new grid states' deviations from their predicted mean, ``w = L e``, e ~ N(0, I);
        ``GL = G L``.
        """
        M = self.M
        s = max(0, self._grid_start(distance_m) - self.j0)
        width = M + s  # per track: the old states, then the s new ones
        travel = distance_m - self.distance
        n_sub = int(min(MAX_SUBSTEPS, max(1, np.ceil(travel / (0.5 * self.h) - 1e-9))))
        Phi, B = self._sub_model(n_sub)
        positions = self.distance + travel * np.arange(n_sub + 1) / n_sub
        U = B @ self._inputs(positions, self.j0, width)  # car <- road, in prior stds
        new = self._new_states(s)
        T = U[:, new["old"]]
        if s:
            T[:, M - 1] += U[:, M:width] @ new["scale"]  # the new states' mean follows
            T[:, 2 * M - 1] += U[:, width + M :] @ new["scale"]  # the frontmost old one
            GL = U[:, new["new"]] @ new["L"]
        else:
            GL = np.zeros((self.nv, 0))
        self.j0 += s
        self.distance = distance_m
        return Phi, T, self._shift(s), GL, new["L"]

    def _apply(self, Phi: np.ndarray, T: np.ndarray, shift: Shift, X: np.ndarray) -> np.ndarray:
        """Return A @ X for A = [[Phi, T], [0, F]] (X has n rows)."""
        nv = self.nv
        out = np.empty_like(X)
        out[:nv] = Phi @ X[:nv] + T @ X[nv:]
        out[nv:] = shift.apply(X[nv:])
        return out

    def _apply_t(self, Phi: np.ndarray, T: np.ndarray, shift: Shift, X: np.ndarray) -> np.ndarray:
        """Return A' @ X."""
        nv = self.nv
        out = np.empty_like(X)
        out[:nv] = Phi.T @ X[:nv]
        out[nv:] = T.T @ X[:nv]
        shift.add_t(X[nv:], out[nv:])
        return out
