"""Steady-state gains of the distance-stepped smoother, cached per speed.

Stepped in distance (one step per road grid cell of ``h``), the car-plus-road model of
:class:`~road_id.identification.kalman.model.CarRoadModel` has the same transition at every step
at a constant speed: one grid shift, the car's dynamics over ``dt = h / u``. Its Kalman filter
then converges to a steady state, the solution of the discrete algebraic Riccati equation
(DARE), and so do the smoother's gains. :class:`SpeedTable` solves it exactly at *nodes*, speeds
``NODE_RATIO`` apart (a geometric ladder), and interpolates every matrix linearly in ``dt``
between two nodes into *bins* ``1 / BIN_SPLIT`` of a node interval wide (a model ``dt`` within
0.04 % of the step's own). See ``docs/identifiers/kalman.md`` (Throughput).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import linalg

from road_id.identification.kalman.config import KalmanConfig
from road_id.identification.kalman.model import CarRoadModel
from road_id.model.vehicle import Vehicle

NODE_RATIO = 1.01  # speed ratio between consecutive exact transitions
BIN_RATIO = 1.0005  # speed ratio between bins (a step's model dt is within 0.025 % of its own)
MIN_NODE_SPEED_MPS = 2.0  # slower steps (and faster than MAX_...) get an exact model each
MAX_REST_S = 0.05  # a slower step stands still in pieces this long, then moves at the minimum
MAX_NODE_SPEED_MPS = 80.0
NEWTON_RANGE = 1.02  # a steady state is refined from a solved one within this speed ratio
NEWTON_TOL = 1e-8  # relative change at which a refinement stops (the next is at rounding:
# Newton converges quadratically, measured 6e-6 -> 1.5e-9 -> 1e-11 from a neighbour)
NEWTON_MAX = 6
NEWTON_MAX_GUESS = 16  # ... from the time-varying filter's covariance (further away)
RECENT_BINS = 16  # transitions of bins without a steady state kept (a varying speed)
SCHEDULE_BINS = 4  # bins per scheduled bin (0.2 % of speed): the steady states of a varying speed
TABLE_CHUNK = 32  # horizons of the covariance table formed per matrix product
STEIN_DOUBLINGS = 40  # a closed loop that needs more (spectral radius within 1e-11 of 1) fails
_LOG_BIN = math.log(BIN_RATIO)
_FAR = 1000  # grid index of the step a node is built at (any whole number of cells)


@dataclass
class StepModel:
    """One step of ``h`` at one speed: the transition and, where solved, the steady state.

    Units are the estimator's scaled states. ``A`` (n, n) and ``Q`` (n, n): transition and
    process noise of the step (``Q`` only where it is needed whole: a steady state, an exact
    model; it is zero but in ``Q_car`` and ``Q_new``, all the time-varying filter uses).
    Steady state (None for an exact one-off model): ``P`` the a priori covariance, ``K`` (n, m)
    and ``S_inv`` (m, m) the gain and inverse innovation covariance, ``G`` = ``(A (I - K H))'``
    (the backward pass's step between two steps of this bin), ``gain`` = ``P[:, cols]`` for the
    published road states ``cols`` (left, right) and ``table`` (J + 1, 2, 2) the smoothed
    covariance of those states given j = 0..J measured steps from there on.
    """

    dt_s: float
    A: np.ndarray
    Q: np.ndarray
    P: np.ndarray | None = None
    K: np.ndarray | None = None
    S_inv: np.ndarray | None = None
    G: np.ndarray | None = None
    gain: np.ndarray | None = None
    table: np.ndarray | None = None
    blocks: object | None = None  # the backward pass's block matrices (:mod:`.blocks`)
    forward: object | None = None  # ... and the filter's
    steps: int = 0  # steady steps taken on it (its blocks are built once it is used enough)
    Q_car: np.ndarray | None = None  # Q[:nv], the car's rows of Q (:mod:`.covariance`)
    Q_new: tuple | None = None  # Q of the two new road states (left, right), flat (4,)


class SpeedTable:
    """Step models at the speeds a drive visits, and their steady states (built on demand).

    ``base`` is the estimator's own :class:`CarRoadModel` (its scaling, grid and measurement
    rows); the other arguments are those it was built with. ``horizon_steps`` is the longest
    smoothing horizon (steps) a covariance is needed for.

    A step's transition is exact at *nodes* ``NODE_RATIO`` apart in speed and interpolated
    linearly in ``dt`` between them (the transition is smooth in ``dt``: the interpolation is
    within about 1e-6 of exact), at the centre of its *bin* (``BIN_RATIO`` wide). The steady
    state of a bin (:meth:`solve`) is the DARE's solution for that very transition, found by
    Newton's method (Hewer's iteration: one Stein equation a step, :func:`_stein`) from the
    solution of a bin nearby or the time-varying filter's covariance, by
    ``scipy.linalg.solve_discrete_are`` where that does not converge: the smoother's gains
    must be those of the filter's own transition, or the slow modes of the backward pass
    amplify the mismatch. Node transitions come from ``base`` at the node's step
    (:meth:`CarRoadModel.at_step`).
    """

    def __init__(
        self,
        vehicle: Vehicle,
        config: KalmanConfig,
        base: CarRoadModel,
        noise_std_in: np.ndarray,
        dt_in_s: float,
        cutoff_hz: float | None,
        horizon_steps: int,
    ) -> None:
        self._base = base
        self.h = config.grid_dx_m
        self.n, self.nv, self.M = base.n, base.nv, base.M
        self.idx = base.meas_state[base.rows_all]
        self.R = base.R[base.rows_all]
        front = _FAR - base._grid_start(_FAR * self.h)  # the front tyre's grid column
        self.cols = self.nv + np.array([front, front + self.M])
        self.horizon = int(horizon_steps)
        self._nodes: dict[int, StepModel] = {}
        self._solved: dict[int, StepModel] = {}
        self._recent: dict[int, StepModel] = {}
        self._slope: dict[float, tuple[np.ndarray, np.ndarray]] = {}  # per node (its dt): _slopes
        self.n_dare = 0  # steady states solved from scratch (for the benchmarks)
        self.n_newton = 0  # ... and refined from a neighbour

    # ---- public
    def bin_of(self, dt_s: float) -> int | None:
        """Return the bin of a step lasting ``dt_s`` (s), None outside the nodes' speeds."""
        u = self.h / dt_s
        if not MIN_NODE_SPEED_MPS <= u <= MAX_NODE_SPEED_MPS:
            return None
        return int(round(math.log(u / MIN_NODE_SPEED_MPS) / _LOG_BIN))

    @staticmethod
    def scheduled(b: int) -> int:
        """Return the scheduled bin (a multiple of ``SCHEDULE_BINS``) nearest to bin ``b``."""
        return SCHEDULE_BINS * int(round(b / SCHEDULE_BINS))

    def model(self, b: int) -> StepModel:
        """Return bin ``b``'s model (with its steady state once :meth:`solve` d).

        A bin without a steady state has no whole ``Q`` (its ``Q_car`` and ``Q_new``).
        """
        if b in self._solved:
            return self._solved[b]
        if b not in self._recent:
            if len(self._recent) >= RECENT_BINS:
                self._recent.pop(next(iter(self._recent)))
            dt, lo, hi, w = self._between(b)
            dA, dQ = self._slopes(lo, hi)
            A = lo.A.copy()  # the road rows (a shift) are the same at every speed
            A[: self.nv] += w * dA
            Q_car = lo.Q_car + w * dQ
            Q_new = tuple((1.0 - w) * a + w * b for a, b in zip(lo.Q_new, hi.Q_new))
            self._recent[b] = StepModel(dt, A, None, Q_car=Q_car, Q_new=Q_new)
        return self._recent[b]

    def solve(self, b: int, guess: np.ndarray | None = None) -> StepModel:
        """Return bin ``b``'s model with its steady state, solved once.

        ``guess``: a covariance near it (the time-varying filter's), Newton's start when no
        bin nearby is solved (instead of the DARE from scratch: 5-10 ms against 30-40).
        """
        if b in self._solved:
            return self._solved[b]
        model = self.model(b)
        if model.Q is None:
            _, lo, hi, w = self._between(b)
            model.Q = (1.0 - w) * lo.Q + w * hi.Q
        near = sorted(
            (c for c in self._solved if BIN_RATIO ** abs(c - b) <= NEWTON_RANGE),
            key=lambda c: abs(c - b),
        )
        P, iterations = guess, NEWTON_MAX_GUESS
        if near:
            P, iterations = self._solved[near[0]].P, NEWTON_MAX
            if len(near) > 1:  # linear in the bin from the two nearest: a closer start
                c1, c2 = near[0], near[1]
                P = P + (P - self._solved[c2].P) * ((b - c1) / (c1 - c2))
        if P is not None:
            for _ in range(iterations):
                P_new = self._newton(model.A, model.Q, P)
                if P_new is None:  # its gain does not stabilise: solve from scratch
                    P = None
                    break
                change = np.max(np.abs(P_new - P)) / np.max(np.abs(P_new))
                P = P_new
                if change < NEWTON_TOL:
                    break
            else:
                P = None  # no convergence: solve from scratch
            self.n_newton += P is not None
        if P is None:
            m = self.idx.size
            H = np.zeros((m, self.n))
            H[np.arange(m), self.idx] = 1.0
            P = linalg.solve_discrete_are(model.A.T, H.T, model.Q, np.diag(self.R))
            self.n_dare += 1
        P = 0.5 * (P + P.T)
        S_inv = np.linalg.inv(P[np.ix_(self.idx, self.idx)] + np.diag(self.R))
        K = P[:, self.idx] @ S_inv
        G = self._backward_step(model.A, K)
        gain = P[:, self.cols]
        table = self._table(P, G, S_inv, gain)
        self._solved[b] = StepModel(
            model.dt_s, model.A, model.Q, P, K, S_inv, G, gain, table, **self._noise(model.Q)
        )
        self._recent.pop(b, None)
        return self._solved[b]

    def exact(self, dt_s: float) -> StepModel:
        """Return the exact transition for a step of ``dt_s`` (s), with no steady state.

        A step slower than the slowest node is a stand-still (the road held under the tyres,
        in pieces of at most ``MAX_REST_S``) followed by the move at that node's speed.
        """
        move = min(dt_s, self.h / MIN_NODE_SPEED_MPS)
        A, Q = self._transition(move)
        rest = dt_s - move
        if rest > 1e-9:
            pieces = int(np.ceil(rest / MAX_REST_S))
            A_s, Q_s = self._transition(rest / pieces, cells=0)
            A_r, Q_r = np.eye(self.n), np.zeros((self.n, self.n))
            for _ in range(pieces):
                A_r, Q_r = A_s @ A_r, A_s @ Q_r @ A_s.T + Q_s
            A, Q = A @ A_r, A @ Q_r @ A.T + Q
        return StepModel(dt_s=dt_s, A=A, Q=Q, **self._noise(Q))

    # ---- internals
    def _node(self, i: int) -> StepModel:
        """Return the exact model at node ``i`` (speed MIN * NODE_RATIO^i), built once."""
        if i not in self._nodes:
            dt = self.h / (MIN_NODE_SPEED_MPS * NODE_RATIO**i)
            A, Q = self._transition(dt)
            self._nodes[i] = StepModel(dt, A, Q, **self._noise(Q))
        return self._nodes[i]

    def _between(self, b: int) -> tuple[float, StepModel, StepModel, float]:
        """Return bin ``b``'s dt (s), the nodes around it and the weight of the faster one."""
        dt = self.h / (MIN_NODE_SPEED_MPS * BIN_RATIO**b)
        p = math.log(BIN_RATIO**b) / math.log(NODE_RATIO)
        i = math.floor(p + 1e-12)
        lo, hi = self._node(i), self._node(i + 1)
        return dt, lo, hi, (dt - lo.dt_s) / (hi.dt_s - lo.dt_s)

    def _slopes(self, lo: StepModel, hi: StepModel) -> tuple[np.ndarray, np.ndarray]:
        """Return the car rows' ``hi.A - lo.A`` and ``hi.Q_car - lo.Q_car`` (cached per node)."""
        if lo.dt_s not in self._slope:
            self._slope[lo.dt_s] = (hi.A[: self.nv] - lo.A[: self.nv], hi.Q_car - lo.Q_car)
        return self._slope[lo.dt_s]

    def _noise(self, Q: np.ndarray) -> dict[str, np.ndarray]:
        """Return ``Q_car`` and ``Q_new`` of a whole ``Q`` (checked: it is zero elsewhere)."""
        nv, M = self.nv, self.M
        new = np.array([nv + M - 1, nv + 2 * M - 1])
        road = np.delete(Q[nv:], new - nv, axis=0)
        if np.any(road):  # a bug, not user input
            raise AssertionError("process noise on road states that are not new")
        return {"Q_car": Q[:nv].copy(), "Q_new": tuple(Q[np.ix_(new, new)].ravel().tolist())}

    def _transition(self, dt_s: float, cells: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """Dense (A, Q) of a move by ``cells`` (1 or 0) lasting ``dt_s``, from the model."""
        m = self._base.at_step(dt_s)
        m.j0 = m._grid_start(_FAR * self.h)
        m.distance = _FAR * self.h
        Phi, T, shift, GL, L = m._transition((_FAR + cells) * self.h)
        if shift.s != cells:
            raise AssertionError("a distance step must shift the road grid by one cell")
        n, nv = self.n, self.nv
        A = np.zeros((n, n))
        A[:nv, :nv] = Phi
        A[:nv, nv:] = T
        A[nv:, nv:] = shift.apply(np.eye(2 * self.M))
        new = m._new_states(cells)
        EL = np.zeros((n, L.shape[1]))
        EL[:nv] = GL
        EL[nv + new["rows"]] = L[new["cols"]]
        Q = EL @ EL.T
        if m.Qn is not None:
            Q[:nv, :nv] += m.Qn
        return A, Q

    def _newton(self, A: np.ndarray, Q: np.ndarray, P: np.ndarray) -> np.ndarray | None:
        """One Newton (Hewer) step of the filter DARE: the covariance of P's gain's filter.

        None if that gain's closed loop is not stable (the step would not converge).
        """
        K = P[:, self.idx] @ np.linalg.inv(P[np.ix_(self.idx, self.idx)] + np.diag(self.R))
        AK = A @ K
        F = A.copy()
        F[:, self.idx] -= AK
        return _stein(F, Q + (AK * self.R) @ AK.T)

    def _backward_step(self, A: np.ndarray, K: np.ndarray) -> np.ndarray:
        """Return ``(A (I - K H))'`` for H selecting the measured states."""
        B = A.copy()
        B[:, self.idx] -= A @ K
        return B.T.copy()

    def _table(self, P: np.ndarray, G: np.ndarray, S_inv: np.ndarray, gain: np.ndarray):
        """Smoothed covariances (J + 1, 2, 2) of the published states, horizons 0..J steps.

        With ``B = A (I - K H)`` and ``W = H' S^-1 H``, j measured steps give the backward
        information ``Lam_j = sum_{i < j} B'^i W B^i``, so the reduction of the prior
        covariance ``g' Lam_j g`` (g = P[:, cols]) accumulates along ``v_i = B^i g``; the
        ``v_i`` are formed ``TABLE_CHUNK`` at a time (``B^C`` applied to the previous chunk).
        """
        B = G.T
        C, J = TABLE_CHUNK, self.horizon
        first = [gain]
        for _ in range(C - 1):
            first.append(B @ first[-1])
        V = np.hstack(first)  # (n, 2 C): v_0 .. v_(C-1)
        BC = np.linalg.matrix_power(B, C)
        chunks = []
        for _ in range(-(-J // C)):
            chunks.append(V[self.idx])
            V = BC @ V
        w = np.stack(chunks).reshape(-1, self.idx.size, C, 2).transpose(0, 2, 1, 3)
        w = w.reshape(-1, self.idx.size, 2)[:J]  # (J, m, 2): v_i[idx]
        reduction = np.matmul(w.transpose(0, 2, 1), np.matmul(S_inv, w))  # w' S^-1 w
        out = np.empty((J + 1, 2, 2))
        out[0] = P[np.ix_(self.cols, self.cols)]
        out[1:] = out[0] - np.cumsum(reduction, axis=0)
        return out


def _stein(F: np.ndarray, C: np.ndarray) -> np.ndarray | None:
    """Solve the Stein equation ``X = F X F' + C`` for a stable F by doubling (Smith's method).

    ``X = sum_k F^k C F'^k``, summed in doublings ``X <- X + F^(2^j) X F'^(2^j)`` until
    ``F^(2^j)`` is below 1e-10 (the tail then below 1e-17 of X): 14-18 doublings for the
    closed loops here (spectral radius 0.9984-0.99984), 2-4 times faster than
    ``scipy.linalg.solve_discrete_lyapunov`` (a Schur form) and with a smaller residual
    (1e-16-5e-15 against 6e-15-4e-14, relative). None when F is not stable (or too slow for
    ``STEIN_DOUBLINGS``).
    """
    X, Fk = C, F
    for _ in range(STEIN_DOUBLINGS):
        X = X + Fk @ X @ Fk.T
        Fk = Fk @ Fk
        size = np.max(np.abs(Fk))
        if size < 1e-10:
            return X
        if not size < 1e10:  # growing: not stable
            return None
    return None
