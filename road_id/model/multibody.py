"""An independent multibody "virtual experiment" of the car on a four-poster rig, in MuJoCo.

The paper (section 6) checks its identifier on data from an ADAMS model; this module plays that
part. It builds a MuJoCo model from the :class:`~road_id.model.vehicle.Vehicle`'s physical
parameters only (never the 7-DOF matrices) and drives it over a road:

* the sprung body is one rigid body on a free joint (full nonlinear 6-DOF rigid-body dynamics,
  gravity on) with the vehicle's mass and roll/pitch inertias about its centroid; yaw inertia
  ``I_x + I_y`` (a flat body; the file gives none). Its x, y and yaw are held by soft horizontal
  springs (spatial tendons to anchors 1 km away, about 1 Hz, critically damped) attached on the
  centroid's lateral axis, so bounce, roll and pitch stay free and nonlinear;
* each unsprung mass hangs on a slide joint along the body's z axis; the suspension spring and
  damper are that joint's stiffness and damping, unloaded at the model's reference pose, so the
  static sag comes out of the simulation itself;
* each tyre is a spring-damper between the wheel centre and a road post (a mocap body) directly
  under it: a spatial tendon driven by a force element ``F = k (r0 - L) - c (L' - q')`` that
  pushes the wheel up. The posts are moved kinematically to the road height ``q(t)`` under each
  tyre (front tyres at the front axle's distance, rear ones a wheelbase behind): the car stays in
  place and the road moves under it. The road rate enters through the actuator's control, since a
  mocap body has no velocity of its own. With ``tyre_model='lift_off'`` the force is clamped at
  zero, so a tyre can only push and leaves the road when it would have to pull.

Integration: RK4 (default) or implicitfast at a fine step that divides the sample period; the
road is held at the midpoint of each step (second order). Before the drive, the car is put at its
static equilibrium on the road heights at t = 0 (Newton iteration on MuJoCo's own forces).

Outputs (REP 103 body frame: x forward, y left, z up), as a :class:`MultibodyDrive` (a
:class:`~road_id.model.simulation.Drive`, so every identifier runs on it unchanged):

* ``states``: the 7-DOF model's generalised coordinates measured in MuJoCo, relative to the static
  equilibrium on a flat road at height 0: wheel-centre heights (4), centroid height, roll and pitch
  (ZYX Euler angles: roll > 0 lifts the left side, pitch > 0 lowers the nose), then their rates;
* ``body_acc``: centroid vertical acceleration (world z, gravity removed) and the roll and pitch
  angular accelerations about the IMU's axes (what differentiating a gyro gives);
* ``body_rate``: roll and pitch rates about the IMU's axes (the gyro's x and y, noise-free);
* ``specific_force`` and ``gyro``: MuJoCo's accelerometer and gyro sensors at the vehicle's IMU
  position. The IMU is mounted level at the car's rest attitude on a flat road (the micro car
  sits about 0.7 deg nose-down on its softer front springs), so at rest it reads ``[0, 0, +g]``
  (REP 145) as the linear simulator's does;
* ``tyre_force_n`` (extra field): the vertical tyre forces (N), positive pushing; a tyre is on the
  road where its force is > 0 (a 'point' tyre with force < 0 is pulling, which no tyre can).

Geometry the 7-DOF model does not need is set in the MJCF builder
(:mod:`road_id.model.multibody_mjcf`): the tyre free radius and the centroid's height above the
wheel centres (``centroid_above_wheels_m``, 0.25 m unloaded, about 0.12 m at rest for the micro
car). The latter is the one real physical difference at small amplitude:
when the body rolls or pitches about its centroid, the wheels (on slides fixed to the body) and
their road contacts swing sideways under it, so gravity adds a destabilising moment
``m g h theta`` that the 7-DOF model lacks. It softens the micro car's roll stiffness by about
4 % and its pitch stiffness by about 1 %; with ``h = 0`` at rest the two models agree to a few
tenths of a percent. The unsprung masses are point-like (negligible rotational inertia), as in
the 7-DOF model. Constant speed only; the road under each tyre is taken at its nominal position.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import mujoco
import numpy as np

from road_id.model.multibody_mjcf import (
    CENTROID_ABOVE_WHEELS_M,
    CORNER_TAGS,
    DEFAULT_MAX_TIMESTEP_S,
    build_mjcf,
)
from road_id.model.road import TrackProfile, wheel_inputs
from road_id.model.simulation import Drive, noise_from_fraction
from road_id.model.vehicle import N_DOF, ImuPose, Vehicle


def _euler_zyx(quat: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return (roll, pitch, yaw) of unit quaternions (..., 4) as (w, x, y, z).

    The convention is ``R = Rz(yaw) Ry(pitch) Rx(roll)``.
    """
    w, x, y, z = np.moveaxis(np.asarray(quat, dtype=float), -1, 0)
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


class MultibodyCar:
    """The MuJoCo car on its four-poster rig: road input, static equilibrium and measurements.

    ``coordinates()`` gives the absolute generalised coordinates (14,) of the current state:
    wheel-centre heights (m, world z), centroid height (m), roll, pitch (rad), then their rates
    (Euler-angle rates from the body-axis angular velocity).
    """

    def __init__(
        self,
        vehicle: Vehicle,
        *,
        tyre_model: str = "point",
        timestep_s: float = DEFAULT_MAX_TIMESTEP_S,
        integrator: str = "RK4",
        centroid_above_wheels_m: float = CENTROID_ABOVE_WHEELS_M,
    ) -> None:
        self.vehicle = vehicle
        self.tyre_model = tyre_model
        self.mjcf = build_mjcf(
            vehicle,
            tyre_model=tyre_model,
            timestep_s=timestep_s,
            integrator=integrator,
            centroid_above_wheels_m=centroid_above_wheels_m,
        )
        self.model = mujoco.MjModel.from_xml_string(self.mjcf)
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._wheel_sites = np.array(
            [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"wheel_{t}") for t in CORNER_TAGS]
        )
        self._tyre_damping = np.array([c.tyre_damping_ns_per_m for c in vehicle.corners])
        self._sensor = {
            name: slice(m.sensor_adr[i], m.sensor_adr[i] + m.sensor_dim[i])
            for i in range(m.nsensor)
            for name in [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_SENSOR, i)]
        }
        self._wheel_z = [self._sensor[f"wheel_pos_{t}"].start + 2 for t in CORNER_TAGS]
        self._wheel_vz = [self._sensor[f"wheel_vel_{t}"].start + 2 for t in CORNER_TAGS]
        self._accel = self._sensor["imu_accel"]
        self._gyro = self._sensor["imu_gyro"]
        self._imu_site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "imu")
        self._imu_rot = np.eye(3)  # IMU axes in body axes (columns)
        self.set_road(np.zeros(4), np.zeros(4))
        mujoco.mj_forward(m, self.data)

    # ------------------------------------------------------------------ road
    def set_road(self, q: np.ndarray, q_rate: np.ndarray) -> None:
        """Move the posts to road heights ``q`` (4,) m with rates ``q_rate`` (4,) m/s.

        Each post is under its wheel centre.

        The posts' x, y follow the wheel centres as last computed, so a tyre force stays vertical.
        """
        d = self.data
        d.mocap_pos[:, :2] = d.site_xpos[self._wheel_sites, :2]
        d.mocap_pos[:, 2] = q
        d.ctrl[:] = self._tyre_damping * q_rate

    # ------------------------------------------------------------------ equilibrium
    def static_equilibrium(
        self, q: np.ndarray, *, tol_mps2: float = 1e-10, max_iter: int = 50
    ) -> float:
        """Put the car at rest in static equilibrium on constant road heights ``q`` (4,) m.

        Newton iteration on the accelerations MuJoCo computes at zero velocity, with a
        finite-difference Jacobian. Returns the final max |qacc| (m/s^2 or rad/s^2).
        """
        m, d = self.model, self.data
        q = np.asarray(q, dtype=float)
        d.qvel[:] = 0.0
        d.act[:] = 0.0
        # Solve with bilateral tyres: a lift-off tyre's clamp is not smooth, and at rest on a road
        # every tyre carries load, so the equilibrium is the same (checked below).
        limited = m.actuator_forcelimited.copy()
        m.actuator_forcelimited[:] = 0
        # Start from the car lifted by the mean road height: then Newton only meets the small
        # geometric nonlinearity.
        d.qpos[2] += float(np.mean(q)) - float(np.mean(d.mocap_pos[:, 2]))

        def accel(qpos: np.ndarray) -> np.ndarray:
            d.qpos[:] = qpos
            mujoco.mj_kinematics(m, d)
            self.set_road(q, np.zeros(4))
            mujoco.mj_forward(m, d)
            return d.qacc.copy()

        qpos = d.qpos.copy()
        eps = 1e-7
        residual = accel(qpos)
        for _ in range(max_iter):
            if np.max(np.abs(residual)) < tol_mps2:
                break
            J = np.empty((m.nv, m.nv))
            for j in range(m.nv):
                dv = np.zeros(m.nv)
                dv[j] = eps
                plus, minus = qpos.copy(), qpos.copy()
                mujoco.mj_integratePos(m, plus, dv, 1.0)
                mujoco.mj_integratePos(m, minus, dv, -1.0)
                J[:, j] = (accel(plus) - accel(minus)) / (2 * eps)
            step = np.linalg.solve(J, -residual)
            # Backtrack while the step makes the residual worse.
            for scale in (1.0, 0.5, 0.25, 0.125, 0.0625):
                trial = qpos.copy()
                mujoco.mj_integratePos(m, trial, step, scale)
                trial_residual = accel(trial)
                if np.max(np.abs(trial_residual)) < np.max(np.abs(residual)):
                    break
            qpos, residual = trial, trial_residual
        accel(qpos)
        m.actuator_forcelimited[:] = limited
        mujoco.mj_forward(m, d)
        d.time = 0.0
        worst = float(np.max(np.abs(residual)))
        if not worst < 1e-6 or np.any(d.actuator_force <= 0.0):
            raise ValueError(
                f"no static equilibrium with every tyre on the road at road heights {q} m "
                f"(residual {worst:.3g}); start the drive elsewhere (start_m)"
            )
        return worst

    def level_imu(self) -> None:
        """Mount the IMU level at the current attitude.

        That is, as installed on the car at rest on a flat road.

        Rotates the IMU site so that its axes are the world axes now (yaw kept); the body-axis
        angular accelerations of :meth:`body_acceleration` are given in the same axes.
        """
        m, d = self.model, self.data
        roll, pitch = (float(v) for v in _euler_zyx(d.qpos[3:7])[:2])
        tilt = np.empty(4)  # Ry(pitch) Rx(roll): the body's attitude without yaw
        mujoco.mju_mulQuat(
            tilt,
            np.array([math.cos(pitch / 2), 0.0, math.sin(pitch / 2), 0.0]),
            np.array([math.cos(roll / 2), math.sin(roll / 2), 0.0, 0.0]),
        )
        quat = np.empty(4)
        mujoco.mju_negQuat(quat, tilt)
        m.site_quat[self._imu_site] = quat
        m.site_sameframe[self._imu_site] = (
            0  # the compiler marked it as coinciding with the body frame
        )
        mat = np.empty(9)
        mujoco.mju_quat2Mat(mat, quat)
        self._imu_rot = mat.reshape(3, 3)
        mujoco.mj_forward(m, d)

    # ------------------------------------------------------------------ measurements
    def coordinates(self) -> np.ndarray:
        """Absolute generalised coordinates and rates (14,) of the last state (see the class)."""
        d = self.data
        return self._coordinates(d.qpos[None], d.qvel[None], d.sensordata[None])[0]

    def _coordinates(
        self, qpos: np.ndarray, qvel: np.ndarray, sensordata: np.ndarray
    ) -> np.ndarray:
        """Apply :meth:`coordinates` to recorded rows.

        The rows are qpos (n, nq), qvel (n, nv) and sensordata (n, nsensordata).
        """
        roll, pitch, _ = _euler_zyx(qpos[:, 3:7])
        p, qr, r = (
            qvel[:, 3],
            qvel[:, 4],
            qvel[:, 5],
        )  # body-axis angular velocity of the free joint
        roll_rate = p + (qr * np.sin(roll) + r * np.cos(roll)) * np.tan(pitch)
        pitch_rate = qr * np.cos(roll) - r * np.sin(roll)
        return np.column_stack(
            [
                sensordata[:, self._wheel_z],
                qpos[:, 2],
                roll,
                pitch,
                sensordata[:, self._wheel_vz],
                qvel[:, 2],
                roll_rate,
                pitch_rate,
            ]
        )

    def body_acceleration(self) -> np.ndarray:
        """Body accelerations [z5'', z6'', z7''] of the last state.

        The centroid's vertical acceleration (world z, gravity removed, m/s^2), then the roll and
        pitch angular accelerations about the IMU axes (rad/s^2).
        """
        return self._body_acceleration(self.data.qacc[None])[0]

    def _body_acceleration(self, qacc: np.ndarray) -> np.ndarray:
        alpha = qacc[:, 3:6] @ self._imu_rot  # rows: R^T alpha (IMU axes from body axes)
        return np.column_stack([qacc[:, 2], alpha[:, 0], alpha[:, 1]])

    def imu(self) -> tuple[np.ndarray, np.ndarray]:
        """Specific force (m/s^2, with g) and angular rate (rad/s) from the sensors, body frame."""
        s = self.data.sensordata
        return s[self._accel].copy(), s[self._gyro].copy()

    def tyre_forces(self) -> np.ndarray:
        """Vertical tyre forces (4,) N, positive pushing the wheel up.

        Negative is a 'point' tyre pulling.
        """
        return self.data.actuator_force.copy()


# --------------------------------------------------------------------------- drives
@dataclass
class MultibodyDrive(Drive):
    """A :class:`Drive` from the MuJoCo model, with the tyre forces and run figures."""

    tyre_force_n: np.ndarray = field(default_factory=lambda: np.empty((0, 4)))  # (n, 4), + pushes
    tyre_model: str = "point"
    timestep_s: float = DEFAULT_MAX_TIMESTEP_S
    wall_time_s: float = float("nan")

    @property
    def in_contact(self) -> np.ndarray:
        """(n, 4) True where the tyre pushes on the road."""
        return self.tyre_force_n > 0.0

    @property
    def lift_off_fraction(self) -> np.ndarray:
        """Fraction of samples (4,) each tyre spends off the road (or pulling: a 'point' tyre)."""
        return np.mean(~self.in_contact, axis=0)

    @property
    def lift_off_events(self) -> np.ndarray:
        """Number of times (4,) each tyre leaves the road (contact, then none the next sample)."""
        c = self.in_contact
        return np.sum(c[:-1] & ~c[1:], axis=0)

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall-clock second of the run."""
        return float((self.time_s[-1] - self.time_s[0]) / self.wall_time_s)


def _substeps(rate_hz: float, timestep_s: float | None) -> tuple[int, float]:
    period = 1.0 / rate_hz
    if timestep_s is None:
        n = max(1, math.ceil(period / DEFAULT_MAX_TIMESTEP_S - 1e-9))
        return n, period / n
    if not timestep_s > 0:
        raise ValueError(f"timestep_s must be > 0 s, got {timestep_s}")
    n = round(period / timestep_s)
    if n < 1 or abs(n * timestep_s - period) > 1e-9 * period:
        raise ValueError(
            f"timestep_s {timestep_s} s must divide the sample period 1/rate_hz = {period} s"
        )
    return n, period / n


def simulate_multibody_drive(
    vehicle: Vehicle,
    road: TrackProfile,
    speed_mps: float,
    *,
    duration_s: float,
    rate_hz: float = 1000.0,
    noise: float = 0.0,
    seed: int | None = 0,
    start_m: float | None = None,
    timestep_s: float | None = None,
    tyre_model: str = "point",
    integrator: str = "RK4",
    centroid_above_wheels_m: float = CENTROID_ABOVE_WHEELS_M,
    progress: Callable[[int], None] | None = None,
) -> MultibodyDrive:
    """Drive the MuJoCo car over ``road`` at constant ``speed_mps`` for ``duration_s``.

    Sampled at ``rate_hz``, with the conventions of
    :func:`road_id.model.simulation.simulate_drive`: ``start_m`` is the road coordinate of the
    front axle at t = 0 (default one wheelbase in), ``noise`` is white noise as a fraction of each
    measured channel's RMS, ``progress(n)`` gets the number of samples done.
    ``timestep_s`` (default: the largest step <= 0.5 ms dividing the sample period) must divide
    ``1 / rate_hz``; ``integrator`` is 'RK4' (default; converged at 0.5 ms) or 'implicitfast'
    (needs about 0.1 ms for the same accuracy). ``tyre_model`` 'point' is a bilateral linear tyre
    like the 7-DOF model's, 'lift_off' one that can only push. ``centroid_above_wheels_m`` is the
    unloaded height of the body centroid above the wheel centres (see the module notes).
    The car starts at rest in static equilibrium on the road at t = 0.

    Raises ValueError for a bad argument, a road that does not cover the drive, or road heights
    at t = 0 on which the car cannot rest with every tyre loaded.
    """
    speed = np.asarray(speed_mps, dtype=float)
    if speed.ndim != 0:
        raise ValueError(
            "the multibody drive runs at constant speed: speed_mps must be one number"
        )
    speed = float(speed)
    if not math.isfinite(speed) or speed < 0:
        raise ValueError(f"speed must be finite and >= 0 m/s, got {speed_mps}")
    if not duration_s > 0 or not math.isfinite(duration_s):
        raise ValueError(f"duration must be > 0 s, got {duration_s}")
    if not rate_hz > 0 or not math.isfinite(rate_hz):
        raise ValueError(f"rate must be > 0 Hz, got {rate_hz}")
    if not (noise >= 0 and math.isfinite(noise)):
        raise ValueError(f"noise must be a fraction >= 0, got {noise}")
    n_sub, h = _substeps(rate_hz, timestep_s)
    n = int(round(duration_s * rate_hz)) + 1
    dt = 1.0 / rate_hz
    time_s = np.arange(n) * dt
    distance = speed * time_s
    offset = road.x0_m + vehicle.wheelbase_m if start_m is None else float(start_m)
    wheelbase = vehicle.wheelbase_m
    q = wheel_inputs(road, offset + distance, wheelbase)
    # Road at every integration-step boundary: the step sees its midpoint and its mean rate.
    fine_t = np.arange((n - 1) * n_sub + 1) * h
    q_fine = wheel_inputs(road, offset + speed * fine_t, wheelbase)
    q_mid = 0.5 * (q_fine[1:] + q_fine[:-1])
    rate_fine = np.diff(q_fine, axis=0) / h
    if rate_fine.shape[0]:
        # At a sample the road rate is the mean of the steps either side (one-sided at the ends).
        before = np.vstack([rate_fine[:1], rate_fine])[::n_sub]
        after = np.vstack([rate_fine, rate_fine[-1:]])[::n_sub]
        q_rate = 0.5 * (before + after)
    else:
        q_rate = np.zeros((1, 4))

    started = time.perf_counter()
    car = MultibodyCar(
        vehicle,
        tyre_model=tyre_model,
        timestep_s=h,
        integrator=integrator,
        centroid_above_wheels_m=centroid_above_wheels_m,
    )
    car.static_equilibrium(np.zeros(4))
    car.level_imu()
    reference = car.coordinates()
    reference[N_DOF:] = 0.0
    car.static_equilibrium(q[0])
    m, d = car.model, car.data

    qpos = np.empty((n, m.nq))
    qvel = np.empty((n, m.nv))
    qacc = np.empty((n, m.nv))
    sensordata = np.empty((n, m.nsensordata))
    tyre = np.empty((n, m.nu))

    def record(k: int) -> None:
        car.set_road(q[k], q_rate[k])
        mujoco.mj_forward(m, d)
        qpos[k], qvel[k], qacc[k], sensordata[k], tyre[k] = (
            d.qpos,
            d.qvel,
            d.qacc,
            d.sensordata,
            d.actuator_force,
        )

    record(0)
    report_every = max(1, int(rate_hz))
    for k in range(1, n):
        base = (k - 1) * n_sub
        for j in range(base, base + n_sub):
            car.set_road(q_mid[j], rate_fine[j])
            mujoco.mj_step(m, d)
        record(k)
        if progress is not None and (k % report_every == 0 or k == n - 1):
            progress(k + 1)
    wall = time.perf_counter() - started
    if not (np.all(np.isfinite(qpos)) and np.all(np.isfinite(qacc))):
        raise RuntimeError(
            "the multibody simulation diverged (non-finite state); use a smaller timestep_s"
        )
    states = car._coordinates(qpos, qvel, sensordata) - reference
    body_acc = car._body_acceleration(qacc)
    force = sensordata[:, car._accel]
    gyro = sensordata[:, car._gyro]

    body_rate = gyro[:, :2].copy()
    rng = np.random.default_rng(None if seed is None else seed + 7_919)
    measured = {}
    for name, clean in (
        ("body_acc", body_acc),
        ("body_rate", body_rate),
        ("force", force),
        ("gyro", gyro),
    ):
        std = noise_from_fraction(noise, clean) if noise > 0 else np.zeros(clean.shape[1])
        measured[name] = clean + rng.standard_normal(clean.shape) * std
    return MultibodyDrive(
        time_s=time_s,
        distance_m=distance,
        speed_mps=np.full(n, speed),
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
        tyre_force_n=tyre,
        imu_pose=ImuPose(vehicle.imu_position_m),
        tyre_model=tyre_model,
        timestep_s=h,
        wall_time_s=wall,
    )
