"""The tyre load the linear car would need to follow an estimated profile.

A feature for the learned stage of ``grnn-smoother``: where the linear 7-DOF car, driven over
the smoother's estimated profile, would need its tyres to pull (a load near or below zero), a
real tyre leaves the road and the linear model's estimate there is wrong in a systematic way
(it follows the tyre, not the road that fell away beneath it).

The load is computed per track from that track's profile alone (both wheels of an axle driven
by it, the rear axle ``wheelbase`` behind), as a finite impulse response over the last
:data:`MEMORY_S` of road at the point's own speed: the car's exact first-order-hold model
(:func:`road_id.model.simulation.discretise`) stepped one grid cell at a time from rest,
applied to the profile relative to its height at the point (a constant level moves car and
road together, so only the recent shape matters). A bounded memory makes the feature the
same whether the profile comes whole (offline) or as a stream that keeps
:data:`~road_id.identification.smoother_features.HISTORY_M` behind each point.

The ratio is the tyre's vertical load over its static load: 1 at rest on a flat road, 0 where
the tyre would just lift off, negative where it would have to pull.
"""

from __future__ import annotations

import numpy as np

from road_id.model.simulation import discretise
from road_id.model.vehicle import N_DOF, Vehicle

GRAVITY_MPS2 = 9.80665
MEMORY_S = 1.0  # of road behind a point that the load response remembers
MEMORY_MAX_M = 40.0  # the memory's cap in distance (a stream keeps more history than this)
SPEED_BIN_MPS = 0.25  # the response is computed at the point's speed rounded to this
CACHE_SIZE = 256  # speed bins whose taps are kept
CHUNK = 1024  # points per batch (memory: CHUNK x taps x 2)
MIN_SPEED_MPS = 1.0  # below this the car is taken to stand: load ratio 1

FRONT, REAR = 0, 2  # wheel coordinates of the left front and left rear wheel


class TyreLoad:
    """Tyre load ratios of the front and rear wheel of one track of ``vehicle``."""

    def __init__(self, vehicle: Vehicle) -> None:
        self.vehicle = vehicle
        self.wheelbase_m = float(vehicle.wheelbase_m)
        c = vehicle.corners
        self.kt = np.array([c[FRONT].tyre_stiffness_n_per_m, c[REAR].tyre_stiffness_n_per_m])
        self.ct = np.array([c[FRONT].tyre_damping_ns_per_m, c[REAR].tyre_damping_ns_per_m])
        unsprung = np.array([c[FRONT].unsprung_mass_kg, c[REAR].unsprung_mass_kg])
        share = np.array([vehicle.b_m, vehicle.a_m]) / vehicle.wheelbase_m / 2.0
        self.static_n = (vehicle.mass_kg * share + unsprung) * GRAVITY_MPS2
        # A plain dict (not functools.lru_cache): the identifier is pickled to dask workers.
        self._cache: dict[tuple[int, float], np.ndarray] = {}

    def _taps(self, speed_bin: int, dx_m: float) -> np.ndarray:
        """Taps (K+1, 4, 2): [zu_f, zu_r, zu_f', zu_r'] from [front, rear] road at lag k."""
        key = (speed_bin, dx_m)
        if key not in self._cache:
            if len(self._cache) >= CACHE_SIZE:
                self._cache.clear()
            self._cache[key] = self._compute_taps(speed_bin, dx_m)
        return self._cache[key]

    def _compute_taps(self, speed_bin: int, dx_m: float) -> np.ndarray:
        u = speed_bin * SPEED_BIN_MPS
        dt = dx_m / u
        k_max = max(1, int(min(MEMORY_S * u, MEMORY_MAX_M) / dx_m))
        d = discretise(self.vehicle, dt)
        rows = [FRONT, REAR, N_DOF + FRONT, N_DOF + REAR]
        # An axle's two wheels see the same track: sum the left and right inputs.
        inputs = np.array([[1, 1, 0, 0], [0, 0, 1, 1]], dtype=float).T  # (4, 2)
        g0 = (d.Gq - d.Gs / dt) @ inputs  # multiplies q[n-j], j >= 1
        g1 = (d.Gs / dt) @ inputs  # multiplies q[n-j+1]
        taps = np.zeros((k_max + 1, 4, 2))
        power = np.eye(d.Phi.shape[0])  # Phi^(j-1)
        for j in range(1, k_max + 1):
            taps[j - 1] += (power @ g1)[rows]
            taps[j] += (power @ g0)[rows]
            power = d.Phi @ power
        return taps

    def ratios(
        self, elevation_m: np.ndarray, speed_mps: np.ndarray, distance_m: np.ndarray
    ) -> np.ndarray:
        """Load ratios (n, 2) [front, rear] while the front wheel is at each point of one run.

        ``elevation_m`` is one track's profile on a uniform grid (one run, no holes), at the
        points ``distance_m`` (m) driven at ``speed_mps``. The rear wheel is then a wheelbase
        behind; its road is interpolated from the profile (held at the run's first height
        before it).
        """
        n = elevation_m.size
        out = np.ones((n, 2))
        if n < 2:
            return out
        dx = float(distance_m[1] - distance_m[0])
        q_front = elevation_m
        q_rear = np.interp(distance_m - self.wheelbase_m, distance_m, elevation_m)
        slope = np.gradient(elevation_m, dx)
        slope_rear = np.interp(distance_m - self.wheelbase_m, distance_m, slope)
        road = (q_front, q_rear, slope, slope_rear)
        bins = np.round(np.asarray(speed_mps) / SPEED_BIN_MPS).astype(int)
        for b in np.unique(bins):
            if b * SPEED_BIN_MPS < MIN_SPEED_MPS:
                continue
            taps = self._taps(int(b), round(dx, 9))
            for at in np.array_split(np.flatnonzero(bins == b), max(1, n // CHUNK)):
                out[at] = self._at(at, taps, int(b) * SPEED_BIN_MPS, road)
        return out

    def _at(
        self,
        at: np.ndarray,
        taps: np.ndarray,
        u: float,
        road: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    ) -> np.ndarray:
        """Load ratios (m, 2) at the grid points ``at`` driven at ``u`` (m/s)."""
        q_front, q_rear, slope, slope_rear = road
        lags = np.clip(at[:, None] - np.arange(taps.shape[0])[None, :], 0, None)  # (m, k)
        level = q_front[at]
        # sum_k T_k (q[n-k] - level) as two matrix products (m, k) @ (k, 4), less the level
        states = q_front[lags] @ taps[:, :, 0] + q_rear[lags] @ taps[:, :, 1]
        states -= level[:, None] * taps.sum(axis=(0, 2))[None, :]
        here = np.column_stack([q_front[at], q_rear[at]]) - level[:, None]
        rate = u * np.column_stack([slope[at], slope_rear[at]])
        force = self.kt * (here - states[:, :2]) + self.ct * (rate - states[:, 2:])
        return 1.0 + force / self.static_n
