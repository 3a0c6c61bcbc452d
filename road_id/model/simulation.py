"""Exact simulation of the 7-DOF car over a road: batch and streaming, with an IMU model.

Discretisation is exact for a piecewise-linear road input (first-order hold on q, so the
tyre-damping term sees the consistent road rate ``(q[k+1] - q[k]) / dt``): the 14-state system is
discretised by one matrix exponential of an augmented matrix, then advanced in its modal
(eigen) coordinates, where every mode is a first-order recursion run by ``scipy.signal.lfilter``.
Chunks of any size continue exactly where the previous one ended, so the batch path and the
streaming ``step``/``advance`` path give the same numbers.

Outputs (body frame, REP 103: x forward, y left, z up):

* ``body_acc``: ``[z5'', z6'', z7'']`` body-centroid vertical acceleration (m/s^2, gravity
  removed), roll and pitch angular accelerations (rad/s^2);
* ``body_rate``: ``[z6', z7']`` roll and pitch rates (rad/s);
* IMU (REP 145, :mod:`road_id.model.imu`): specific force (m/s^2) at the mounting point, including
  +g on z when level, and gyro rates (rad/s), in the sensor frame of its mounting rotation, with
  optional white noise and constant bias; at any rate, with jittered and dropped samples.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy import linalg, signal

from road_id.model import imu as sensor
from road_id.model.imu import GRAVITY_MPS2, ImuModel, StreamTiming, imu_signals, sample_at
from road_id.model.road import TrackProfile, wheel_inputs
from road_id.model.vehicle import (
    BOUNCE,
    N_DOF,
    N_STATES,
    PITCH,
    ROLL,
    ImuPose,
    Vehicle,
    state_space,
    static_deflection,
)

MIN_SIM_RATE_HZ = 1000.0  # slower outputs are read off a simulation at least this fine

__all__ = [
    "GRAVITY_MPS2",
    "ImuModel",
    "StreamTiming",
    "imu_signals",
    "Drive",
    "DriveStream",
    "Simulator",
    "simulate_drive",
    "noise_from_fraction",
    "speed_profile",
    "discretise",
]


@dataclass(frozen=True)
class DiscreteModel:
    """``x[k+1] = Phi x[k] + Gq q[k] + Gs (q[k+1] - q[k]) / dt``.

    Exact for a road input q linear between samples.
    """

    dt_s: float
    Phi: np.ndarray
    Gq: np.ndarray
    Gs: np.ndarray
    C_body_acc: np.ndarray  # (3, 14): [z5'', z6'', z7''] = C_body_acc @ x (no direct road term)


def discretise(vehicle: Vehicle, dt_s: float) -> DiscreteModel:
    """Exact first-order-hold discretisation at step ``dt_s`` (s)."""
    if not dt_s > 0:
        raise ValueError(f"time step must be > 0 s, got {dt_s}")
    ss = state_space(vehicle)
    n, m = N_STATES, 4
    aug = np.zeros((n + 2 * m, n + 2 * m))
    aug[:n, :n] = ss.A
    aug[:n, n : n + m] = ss.Bq
    aug[:n, n + m :] = ss.Bqd
    aug[n : n + m, n + m :] = np.eye(m)  # q' = s, s' = 0 over one step
    E = linalg.expm(aug * dt_s)
    return DiscreteModel(
        dt_s=dt_s,
        Phi=E[:n, :n],
        Gq=E[:n, n : n + m],
        Gs=E[:n, n + m :],
        C_body_acc=ss.A[N_DOF + BOUNCE :, :],
    )


@dataclass
class Simulator:
    """Streaming exact simulator. Holds the state after the last road sample it was given.

    Start it with the road heights at the first sample (static equilibrium on them), then feed
    the following samples with :meth:`advance` (any chunk size) or :meth:`step`.
    """

    vehicle: Vehicle
    dt_s: float
    q0: np.ndarray = field(default_factory=lambda: np.zeros(4))

    def __post_init__(self) -> None:
        self.model = discretise(self.vehicle, self.dt_s)
        lam, V = np.linalg.eig(self.model.Phi)
        self._lam, self._V, self._Vinv = lam, V, np.linalg.inv(V)
        self._Fq = self._Vinv @ self.model.Gq
        self._Fs = self._Vinv @ self.model.Gs / self.dt_s
        # Batch path: one mode per conjugate pair (weight 2 on its real part) plus the real modes,
        # with the forcing and the reconstruction done as real matrix products.
        keep = np.flatnonzero(lam.imag >= 0)
        weight = np.where(lam[keep].imag > 0, 2.0, 1.0)
        self._keep = keep
        forcing = np.hstack([self._Fq[keep], self._Fs[keep]])  # (K, 8) complex
        self._W = np.vstack([forcing.real, forcing.imag])  # (2K, 8)
        Vk = V[:, keep] * weight
        self._R = np.hstack([Vk.real, -Vk.imag])  # (14, 2K)
        self._q_last = np.asarray(self.q0, dtype=float).copy()
        x0 = np.concatenate([static_deflection(self.vehicle, self._q_last), np.zeros(N_DOF)])
        self._xi = self._Vinv @ x0

    @property
    def state(self) -> np.ndarray:
        """Current state ``x = [Z, Z']`` (14,)."""
        return np.real(self._V @ self._xi)

    def advance(self, q: np.ndarray) -> np.ndarray:
        """Advance over road samples ``q`` (n, 4); returns the states (n, 14) at those samples."""
        q = np.asarray(q, dtype=float).reshape(-1, 4)
        if q.shape[0] == 0:
            return np.empty((0, N_STATES))
        prev = np.vstack([self._q_last, q[:-1]])
        inputs = np.hstack([prev, q - prev]).T  # (8, n)
        modal = self._W @ inputs  # (2K, n): real and imaginary parts of each kept mode's forcing
        k = self._keep.size
        xi = np.empty((2 * k, q.shape[0]))
        for row, j in enumerate(self._keep):
            lam = self._lam[j]
            y, _ = signal.lfilter(
                [1.0], [1.0, -lam], modal[row] + 1j * modal[k + row], zi=[lam * self._xi[j]]
            )
            xi[row], xi[k + row] = y.real, y.imag
        last = xi[:k, -1] + 1j * xi[k:, -1]
        self._xi[self._keep] = last
        pair = self._lam.imag < 0  # conjugate partners follow their kept mode
        for j in np.flatnonzero(pair):
            self._xi[j] = np.conj(self._xi[np.argmin(np.abs(self._lam - np.conj(self._lam[j])))])
        self._q_last = q[-1].copy()
        return (self._R @ xi).T

    def step(self, q_next: np.ndarray) -> np.ndarray:
        """One step to the next road sample (4,); returns the new state (14,)."""
        q_next = np.asarray(q_next, dtype=float)
        self._xi = (
            self._lam * self._xi + self._Fq @ self._q_last + self._Fs @ (q_next - self._q_last)
        )
        self._q_last = q_next.copy()
        return self.state

    def body_acceleration(self, states: np.ndarray) -> np.ndarray:
        """[z5'', z6'', z7''] (n, 3) for states (n, 14)."""
        return np.atleast_2d(states) @ self.model.C_body_acc.T


# --------------------------------------------------------------------------- drives
@dataclass
class Drive:
    """A simulated drive, sampled at ``rate_hz``.

    Distance is the front axle's, 0 at the first sample.
    """

    time_s: np.ndarray
    distance_m: np.ndarray
    speed_mps: np.ndarray
    q: np.ndarray  # (n, 4) road heights under FL, FR, RL, RR (m)
    states: np.ndarray  # (n, 14)
    body_acc: np.ndarray  # (n, 3) [z5'', z6'', z7''] measured (noise added if any)
    body_rate: np.ndarray  # (n, 2) [z6', z7'] measured
    specific_force: np.ndarray  # (n, 3) IMU accelerometer (m/s^2, with g)
    gyro: np.ndarray  # (n, 3) IMU gyro (rad/s)
    body_acc_true: np.ndarray  # (n, 3) noise-free
    rate_hz: float  # nominal rate (the stamps are irregular with jitter or drops)
    road: TrackProfile | None = None
    road_offset_m: float = 0.0  # road-profile coordinate of distance 0
    imu_pose: ImuPose = ImuPose()  # where the simulated IMU sat and how it was turned

    def __len__(self) -> int:
        return self.time_s.size


SpeedSpec = float | np.ndarray | Callable[[np.ndarray], np.ndarray]


def speed_profile(speed: SpeedSpec, time_s: np.ndarray) -> np.ndarray:
    """Return the speed (m/s) at each time.

    ``speed`` is a constant, an array of per-sample speeds, or a function of time.
    """
    if callable(speed):
        u = np.asarray(speed(time_s), dtype=float)
    else:
        u = np.broadcast_to(np.asarray(speed, dtype=float), time_s.shape).astype(float)
    if u.shape != time_s.shape:
        raise ValueError(f"speed profile has shape {u.shape}, expected {time_s.shape}")
    if not np.all(np.isfinite(u)) or np.any(u < 0):
        raise ValueError("speed must be finite and >= 0 m/s")
    return u


def noise_from_fraction(fraction: float, clean: np.ndarray) -> np.ndarray:
    """Return the per-channel white-noise std.

    ``fraction`` times each channel's RMS about its mean (so +g is excluded).
    """
    clean = np.atleast_2d(clean)
    return fraction * np.sqrt(np.mean((clean - clean.mean(axis=0)) ** 2, axis=0))


def simulate_drive(
    vehicle: Vehicle,
    road: TrackProfile,
    speed: SpeedSpec,
    *,
    duration_s: float,
    rate_hz: float = 1000.0,
    noise: float = 0.0,
    seed: int | None = 0,
    start_m: float | None = None,
    imu: ImuModel | None = None,
    jitter_s: float = 0.0,
    drop_fraction: float = 0.0,
    progress: Callable[[int], None] | None = None,
    chunk: int = 200_000,
) -> Drive:
    """Drive over ``road`` for ``duration_s`` at ``rate_hz`` (any rate, also non-integer).

    ``start_m`` is the road coordinate of the front axle at t = 0 (default: one wheelbase in, so
    the rear wheels start on the road). ``noise`` is white noise as a fraction of each measured
    channel's RMS (body accelerations, rates, specific force about its mean, gyro); ``imu`` sets
    the mounting pose, absolute noise and bias instead (its noise adds to the fraction's; default:
    the vehicle's ``imu`` pose). ``jitter_s`` (std of the sample times) and ``drop_fraction`` make
    the stream irregular: every channel is then read at the irregular stamps off a simulation at
    least ``FINE_RATE_HZ`` fine. ``progress(n)`` is called with the samples done after each chunk.
    """
    if not duration_s > 0:
        raise ValueError(f"duration must be > 0 s, got {duration_s}")
    timing = StreamTiming(rate_hz, jitter_s, drop_fraction)
    # Below 1 kHz the road input (first-order hold) would be too coarse: simulate finer, sample.
    every = 1 if rate_hz >= MIN_SIM_RATE_HZ else int(np.ceil(MIN_SIM_RATE_HZ / rate_hz))
    sim_rate = timing.fine_rate_hz() if timing.irregular else rate_hz * every
    n = int(round(duration_s * sim_rate)) + 1
    dt = 1.0 / sim_rate
    time = np.arange(n) * dt
    u = speed_profile(speed, time)
    distance = np.concatenate([[0.0], np.cumsum(0.5 * (u[1:] + u[:-1]) * dt)])
    offset = road.x0_m + vehicle.wheelbase_m if start_m is None else float(start_m)
    q = wheel_inputs(road, offset + distance, vehicle.wheelbase_m)
    sim = Simulator(vehicle, dt, q[0])
    states = np.empty((n, N_STATES))
    states[0] = sim.state
    for start in range(1, n, chunk):
        stop = min(n, start + chunk)
        states[start:stop] = sim.advance(q[start:stop])
        if progress is not None:
            progress(int(round(stop * rate_hz / sim_rate)))
    body_acc = sim.body_acceleration(states)
    long_acc = np.gradient(u, dt) if n > 1 else np.zeros(n)
    rng = np.random.default_rng(None if seed is None else seed + 7_919)
    imu = imu or ImuModel.of(vehicle)
    filtered = sensor.lowpassed_imu_signals(imu, states, body_acc, long_acc, sim_rate)
    if timing.irregular:
        stamp_rng = np.random.default_rng(None if seed is None else seed + 104_729)
        stamps = timing.stamps(time[-1], stamp_rng)
        states, body_acc, long_acc, filtered = (
            None if v is None else sample_at(time, v, stamps)
            for v in (states, body_acc, long_acc, filtered)
        )
        distance, u = sample_at(time, distance, stamps), sample_at(time, u, stamps)
        q = wheel_inputs(road, offset + distance, vehicle.wheelbase_m)
        time = stamps
    elif every > 1:
        states, body_acc, long_acc, distance, u, q, time = (
            v[::every] for v in (states, body_acc, long_acc, distance, u, q, time)
        )
        filtered = None if filtered is None else filtered[::every]
    force, gyro = sensor.imu_readings(imu, states, body_acc, long_acc, filtered)
    body_rate = states[:, [N_DOF + ROLL, N_DOF + PITCH]]
    measured = {}
    for name, clean, extra, bias in (
        ("body_acc", body_acc, None, None),
        ("body_rate", body_rate, None, None),
        ("force", force, imu.accel_noise_mps2, imu.accel_bias_mps2),
        ("gyro", gyro, imu.gyro_noise_radps, imu.gyro_bias_radps),
    ):
        std = noise_from_fraction(noise, clean) if noise > 0 else np.zeros(clean.shape[1])
        if extra is not None:
            std = np.sqrt(std**2 + np.asarray(extra) ** 2)
        value = clean + rng.standard_normal(clean.shape) * std
        measured[name] = value + (np.asarray(bias) if bias is not None else 0.0)
    return Drive(
        time_s=time,
        distance_m=distance,
        speed_mps=u,
        q=q,
        states=states,
        body_acc=measured["body_acc"],
        body_rate=measured["body_rate"],
        specific_force=measured["force"],
        gyro=measured["gyro"],
        body_acc_true=body_acc,
        rate_hz=rate_hz,
        road=road,
        road_offset_m=offset,
        imu_pose=imu.pose,
    )


# --------------------------------------------------------------------------- streaming drives
@dataclass
class DriveChunk:
    """Consecutive samples of a streaming drive (same fields as :class:`Drive`, without states)."""

    time_s: np.ndarray
    distance_m: np.ndarray
    speed_mps: np.ndarray
    q: np.ndarray
    body_acc: np.ndarray
    body_rate: np.ndarray
    specific_force: np.ndarray
    gyro: np.ndarray

    def __len__(self) -> int:
        return self.time_s.size


class DriveStream:
    """An endless (or bounded) drive at constant speed, simulated chunk by chunk.

    For a live publisher. The road is generated ahead as needed (filtered white noise), or given as
    a profile; noise levels are ``noise`` times each channel's RMS, measured once on a noise-free
    pre-run of the first ``calibration_s`` seconds of the same drive (the batch convention of
    :func:`simulate_drive`).
    """

    def __init__(
        self,
        vehicle: Vehicle,
        speed_mps: float,
        *,
        rate_hz: float = 1000.0,
        noise: float = 0.0,
        seed: int = 0,
        gd_n0_m3: float | None = 256e-6,
        road: TrackProfile | None = None,
        length_m: float | None = None,
        calibration_s: float = 20.0,
        block_m: float = 500.0,
    ) -> None:
        if not speed_mps > 0:
            raise ValueError(f"speed must be > 0 m/s, got {speed_mps}")
        if road is None and not (gd_n0_m3 and gd_n0_m3 > 0):
            raise ValueError("give a road profile or a Gd(n0) > 0")
        self.vehicle, self.speed_mps, self.rate_hz = vehicle, float(speed_mps), float(rate_hz)
        self.length_m = length_m
        self._dt = 1.0 / rate_hz
        self._seed = seed
        self._block_m = block_m
        self._gd = gd_n0_m3
        self._fixed_road = road
        self._rng = np.random.default_rng(seed + 7_919)
        self._imu = ImuModel.of(vehicle)
        if self._imu.lowpass_hz is not None:  # streamed samples are the signals at their times
            raise ValueError(
                "DriveStream does not simulate an IMU's own low-pass (imu.lowpass_hz)"
            )
        self._noise_std = None
        if noise > 0:
            self._noise_std = self._calibrate(noise, calibration_s)
        self._restart()

    def _restart(self) -> None:
        from road_id.model.road import FilteredNoiseRoad

        wb = self.vehicle.wheelbase_m
        if self._fixed_road is not None:
            self._road = self._fixed_road
            self._offset = self._road.x0_m + wb
        else:
            self._gen = FilteredNoiseRoad(self._gd, seed=self._seed)
            n = int(np.ceil((wb + 2 * self._block_m) / self._gen.dx_m)) + 1
            left, right = self._gen.generate(n)
            self._road = TrackProfile(
                x0_m=-wb - 1.0, dx_m=self._gen.dx_m, left_m=left, right_m=right
            )
            self._offset = 0.0
        self._k = 0
        q0 = wheel_inputs(self._road, np.array([self._offset]), wb)[0]
        self._sim = Simulator(self.vehicle, self._dt, q0)
        self._last_state = self._sim.state
        self._last_speed = self.speed_mps

    def _calibrate(self, noise: float, seconds: float) -> dict[str, np.ndarray]:
        self._noise_std = None
        self._restart()
        n = int(seconds * self.rate_hz)
        if self.length_m:
            n = min(n, int(self.length_m / self.speed_mps * self.rate_hz))
        chunk = self.next_chunk(max(n, 10))
        return {
            name: noise_from_fraction(noise, getattr(chunk, name))
            for name in ("body_acc", "body_rate", "specific_force", "gyro")
        }

    @property
    def noise_std(self) -> dict[str, np.ndarray]:
        """White-noise std per channel of each output.

        Outputs ``body_acc``, ``body_rate``, ``specific_force``, ``gyro``, in that output's units;
        zeros when noise-free. Copies: the stream's levels stay.
        """
        widths = {"body_acc": 3, "body_rate": 2, "specific_force": 3, "gyro": 3}
        if self._noise_std is None:
            return {name: np.zeros(n) for name, n in widths.items()}
        return {name: np.array(self._noise_std[name], dtype=float) for name in widths}

    @property
    def total_samples(self) -> int | None:
        """Samples of a bounded drive (as :func:`simulate_drive` counts them); None if endless."""
        if self.length_m is None:
            return None
        return int(round(self.length_m / self.speed_mps * self.rate_hz)) + 1

    @property
    def finished(self) -> bool:
        """True when a bounded drive has delivered all its samples."""
        return self.length_m is not None and self._k >= self.total_samples

    def _extend_road(self, from_m: float, to_m: float) -> None:
        """Generate road up to ``to_m``.

        Road behind ``from_m`` minus a wheelbase is forgotten (bounded memory).
        """
        if self._fixed_road is not None:
            return
        road = self._road
        pieces_l, pieces_r = [road.left_m], [road.right_m]
        end = road.end_m
        while end < to_m:
            n = int(self._block_m / road.dx_m)
            left, right = self._gen.generate(n)
            pieces_l.append(left)
            pieces_r.append(right)
            end += n * road.dx_m
        left, right = np.concatenate(pieces_l), np.concatenate(pieces_r)
        drop = max(
            0, int(np.floor((from_m - self.vehicle.wheelbase_m - 1.0 - road.x0_m) / road.dx_m))
        )
        self._road = TrackProfile(
            x0_m=road.x0_m + drop * road.dx_m,
            dx_m=road.dx_m,
            left_m=left[drop:],
            right_m=right[drop:],
        )

    def next_chunk(self, n: int) -> DriveChunk:
        """Simulate the next ``n`` samples (fewer at the end of a bounded drive)."""
        if self.length_m is not None:
            remaining = self.total_samples - self._k
            n = max(0, min(n, remaining))
        k = self._k + np.arange(n)
        time = k * self._dt
        distance = time * self.speed_mps
        if n:
            self._extend_road(self._offset + distance[0], self._offset + distance[-1] + 1.0)
        q = wheel_inputs(self._road, self._offset + distance, self.vehicle.wheelbase_m)
        if self._k == 0 and n:
            states = np.vstack([self._sim.state, self._sim.advance(q[1:])])
        else:
            states = self._sim.advance(q)
        self._k += n
        body_acc = self._sim.body_acceleration(states)
        force, gyro = imu_signals(
            states,
            body_acc,
            self._imu.position_m,
            orientation_rpy_rad=self._imu.orientation_rpy_rad,
        )
        rate = states[:, [N_DOF + ROLL, N_DOF + PITCH]]
        values = {"body_acc": body_acc, "body_rate": rate, "specific_force": force, "gyro": gyro}
        if self._noise_std is not None:
            for name, v in values.items():
                values[name] = v + self._rng.standard_normal(v.shape) * self._noise_std[name]
        return DriveChunk(
            time_s=time, distance_m=distance, speed_mps=np.full(n, self.speed_mps), q=q, **values
        )
