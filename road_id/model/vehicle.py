"""The 7-DOF full-car model.

Parameters from YAML, matrices, state space, modes, frequency response.

Generalised coordinates ``Z = [z1 z2 z3 z4 z5 z6 z7]``: unsprung vertical displacement of the
front-left, front-right, rear-left and rear-right wheels (m), body bounce at the centroid (m),
roll (rad) and pitch (rad). Road inputs ``Q = [q_fl q_fr q_rl q_rr]`` (m) under the same tyres.
Equations of motion: ``M Z'' + C Z' + K Z = Kt Q + Ct Q'``.

Signs follow REP 103: z up; roll z6 > 0 is a rotation about +x (forward) and lifts the left side;
pitch z7 > 0 is a rotation about +y (left) and lowers the nose. The body height above corner i is
``zb_i = z5 + s_i (L/2) z6 + p_i z7`` with ``s = [+1, -1, +1, -1]`` and ``p = [-a, -a, +b, +b]``;
K and C follow from that geometry (Lagrange), which reproduces the paper's printed matrices with
their bracket typos corrected (docs/method.md sections 2 and 3).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import yaml

from road_id.errors import ConfigError
from road_id.resources import default_vehicle_file

CORNERS = ("front_left", "front_right", "rear_left", "rear_right")
CORNER_FIELDS = (
    "unsprung_mass_kg",
    "tyre_stiffness_n_per_m",
    "tyre_damping_ns_per_m",
    "spring_stiffness_n_per_m",
    "damper_ns_per_m",
)
# Fields that may be zero (a tyre with no damping is physical); all others must be > 0.
_MAY_BE_ZERO = {"tyre_damping_ns_per_m"}

N_DOF = 7
N_STATES = 2 * N_DOF
BOUNCE, ROLL, PITCH = 4, 5, 6


@dataclass(frozen=True)
class Corner:
    """One wheel station: unsprung mass, tyre and suspension (SI units)."""

    unsprung_mass_kg: float
    tyre_stiffness_n_per_m: float
    tyre_damping_ns_per_m: float
    spring_stiffness_n_per_m: float
    damper_ns_per_m: float


# The IMU may sit anywhere on the body; a lever arm beyond this is surely a unit or sign mistake.
MAX_IMU_LEVER_ARM_M = 5.0


def rotation_from_rpy(rpy_rad: tuple[float, float, float]) -> np.ndarray:
    """``R = Rz(yaw) Ry(pitch) Rx(roll)`` (REP 103 fixed axes): ``v_body = R @ v_sensor``.

    For an IMU mounted with orientation ``rpy`` relative to the body (its axes are the body axes
    turned by roll about x, then pitch about y, then yaw about z).
    """
    r, p, y = (float(v) for v in rpy_rad)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


@dataclass(frozen=True)
class ImuPose:
    """Where the IMU is and how it is turned.

    Lever arm from the body centroid (m, body axes) and the mounting rotation of the sensor frame
    relative to the body (roll, pitch, yaw in rad).
    """

    position_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    orientation_rpy_rad: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        check_imu_pose(self.position_m, self.orientation_rpy_rad)

    @property
    def rotation(self) -> np.ndarray:
        """``v_body = rotation @ v_sensor`` (3, 3)."""
        return rotation_from_rpy(self.orientation_rpy_rad)

    @property
    def is_identity(self) -> bool:
        """True when the IMU sits at the centroid with its axes along the body's."""
        return not any(self.position_m) and not any(self.orientation_rpy_rad)


def check_imu_pose(position_m: object, orientation_rpy_rad: object, where: str = "imu") -> None:
    """Raise a ConfigError unless both are three finite numbers and the lever arm is plausible."""
    for name, value in (("position_m", position_m), ("orientation_rpy_rad", orientation_rpy_rad)):
        if (
            not isinstance(value, (list, tuple, np.ndarray))
            or len(value) != 3
            or not all(
                isinstance(v, (int, float, np.floating))
                and not isinstance(v, bool)
                and np.isfinite(v)
                for v in value
            )
        ):
            raise ConfigError(
                f"field '{where}.{name}' must be three finite numbers, got {value!r}"
            )
    arm = float(np.linalg.norm(np.asarray(position_m, dtype=float)))
    if arm > MAX_IMU_LEVER_ARM_M:
        raise ConfigError(
            f"field '{where}.position_m' puts the IMU {arm:.2f} m from the body "
            f"centroid (more than {MAX_IMU_LEVER_ARM_M:g} m); it is in metres, body "
            "frame (x forward, y left, z up)"
        )


@dataclass(frozen=True)
class Vehicle:
    """Full-car parameters. Corners are ordered FL, FR, RL, RR.

    ``imu_lowpass_hz``: the cut-off of the IMU's own anti-alias low-pass (a 4th-order
    Butterworth; YAML ``imu.lowpass_hz``), None when it samples without one.
    """

    name: str
    mass_kg: float
    roll_inertia_kgm2: float
    pitch_inertia_kgm2: float
    a_m: float
    b_m: float
    track_m: float
    corners: tuple[Corner, Corner, Corner, Corner]
    imu_position_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    imu_orientation_rpy_rad: tuple[float, float, float] = (0.0, 0.0, 0.0)
    imu_lowpass_hz: float | None = None

    @property
    def wheelbase_m(self) -> float:
        """Distance (m) between the front and rear axles."""
        return self.a_m + self.b_m

    @property
    def imu_pose(self) -> ImuPose:
        """Lever arm and mounting rotation of the vehicle's IMU."""
        return ImuPose(self.imu_position_m, self.imu_orientation_rpy_rad)

    def digest(self, include_imu: bool = True) -> str:
        """Return a short hash of every physical parameter, tying a trained model to its vehicle.

        ``include_imu=False`` leaves out the IMU pose (for models of body accelerations, which do
        not depend on where the IMU is).
        """
        data = asdict(self)
        data.pop("name")
        if self.imu_lowpass_hz is None:
            data.pop("imu_lowpass_hz")  # digests from before the field existed stay valid
        if not include_imu:
            data.pop("imu_lowpass_hz", None)
            data.pop("imu_position_m")
            data.pop("imu_orientation_rpy_rad")
        elif not any(self.imu_orientation_rpy_rad):
            data.pop("imu_orientation_rpy_rad")  # digests from before the field existed stay valid
        return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()[:16]


# --------------------------------------------------------------------------- loading
def _number(
    tree: dict, key: str, where: str, *, positive: bool = True, allow_zero: bool = False
) -> float:
    path = f"{where}.{key}" if where else key
    if not isinstance(tree, dict) or key not in tree:
        raise ConfigError(f"missing field '{path}'")
    value = tree[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"field '{path}' must be a number, got {value!r}")
    value = float(value)
    if not np.isfinite(value):
        raise ConfigError(f"field '{path}' must be finite, got {value!r}")
    if positive and (value < 0 or (value == 0 and not allow_zero)):
        need = ">= 0" if allow_zero else "> 0"
        raise ConfigError(f"field '{path}' must be {need}, got {value!r}")
    return value


def _section(tree: dict, key: str) -> dict:
    if key not in tree:
        raise ConfigError(f"missing section '{key}'")
    if not isinstance(tree[key], dict):
        raise ConfigError(f"section '{key}' must be a mapping")
    return tree[key]


def vehicle_from_dict(tree: dict) -> Vehicle:
    """Build and validate a :class:`Vehicle` from the YAML structure.

    See config/vehicles/micro_car.yaml.
    """
    if not isinstance(tree, dict):
        raise ConfigError("a vehicle file must be a mapping with sections body, geometry, corners")
    body, geometry, corners = (
        _section(tree, "body"),
        _section(tree, "geometry"),
        _section(tree, "corners"),
    )
    corner_objs = []
    for name in CORNERS:
        if name not in corners or not isinstance(corners[name], dict):
            raise ConfigError(f"missing section 'corners.{name}'")
        corner_objs.append(
            Corner(
                **{
                    f: _number(corners[name], f, f"corners.{name}", allow_zero=f in _MAY_BE_ZERO)
                    for f in CORNER_FIELDS
                }
            )
        )
    imu = tree.get("imu", {}) or {}
    if not isinstance(imu, dict):
        raise ConfigError(
            "section 'imu' must be a mapping with position_m and orientation_rpy_rad"
        )
    position = imu.get("position_m", [0.0, 0.0, 0.0])
    orientation = imu.get("orientation_rpy_rad", [0.0, 0.0, 0.0])
    check_imu_pose(position, orientation)
    lowpass = None if imu.get("lowpass_hz") is None else _number(imu, "lowpass_hz", "imu")
    return Vehicle(
        name=str(tree.get("name", "vehicle")),
        mass_kg=_number(body, "mass_kg", "body"),
        roll_inertia_kgm2=_number(body, "roll_inertia_kgm2", "body"),
        pitch_inertia_kgm2=_number(body, "pitch_inertia_kgm2", "body"),
        a_m=_number(geometry, "front_axle_to_centroid_m", "geometry"),
        b_m=_number(geometry, "rear_axle_to_centroid_m", "geometry"),
        track_m=_number(geometry, "track_width_m", "geometry"),
        corners=tuple(corner_objs),  # type: ignore[arg-type]
        imu_position_m=tuple(float(v) for v in position),  # type: ignore[arg-type]
        imu_orientation_rpy_rad=tuple(float(v) for v in orientation),  # type: ignore[arg-type]
        imu_lowpass_hz=lowpass,
    )


def load_vehicle(path: str | Path | None = None) -> Vehicle:
    """Load a vehicle YAML; ``None`` loads the paper's micro car (the default)."""
    file = Path(path) if path is not None else default_vehicle_file()
    try:
        text = file.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"cannot read vehicle file {file}: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"vehicle file {file} is not UTF-8 text: {exc}") from None
    try:
        tree = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"vehicle file {file} is not valid YAML: {exc}") from None
    try:
        return vehicle_from_dict(tree)
    except ConfigError as exc:
        raise ConfigError(f"{file}: {exc}") from None


# --------------------------------------------------------------------------- matrices
@dataclass(frozen=True)
class Matrices:
    """``M Z'' + C Z' + K Z = Kt Q + Ct Q'``: M, C, K are 7x7, Kt and Ct 7x4 (SI units)."""

    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    Kt: np.ndarray
    Ct: np.ndarray


def corner_geometry(vehicle: Vehicle) -> np.ndarray:
    """``G`` (4x3): body height above corner i is ``G[i] @ [z5, z6, z7]``."""
    half = vehicle.track_m / 2.0
    s = np.array([1.0, -1.0, 1.0, -1.0])
    p = np.array([-vehicle.a_m, -vehicle.a_m, vehicle.b_m, vehicle.b_m])
    return np.column_stack([np.ones(4), s * half, p])


def matrices(vehicle: Vehicle) -> Matrices:
    """Mass, damping and stiffness matrices derived from the corner geometry."""
    G = corner_geometry(vehicle)
    # Suspension deflection d_i = zb_i - z_i = E[i] @ Z.
    E = np.zeros((4, N_DOF))
    E[:, :4] = -np.eye(4)
    E[:, 4:] = G
    ks = np.array([c.spring_stiffness_n_per_m for c in vehicle.corners])
    cs = np.array([c.damper_ns_per_m for c in vehicle.corners])
    kt = np.array([c.tyre_stiffness_n_per_m for c in vehicle.corners])
    ct = np.array([c.tyre_damping_ns_per_m for c in vehicle.corners])
    wheel = np.zeros((N_DOF, 4))
    wheel[:4, :4] = np.eye(4)
    K = E.T @ np.diag(ks) @ E + wheel @ np.diag(kt) @ wheel.T
    C = E.T @ np.diag(cs) @ E + wheel @ np.diag(ct) @ wheel.T
    M = np.diag(
        [
            *(c.unsprung_mass_kg for c in vehicle.corners),
            vehicle.mass_kg,
            vehicle.roll_inertia_kgm2,
            vehicle.pitch_inertia_kgm2,
        ]
    )
    return Matrices(M=M, C=C, K=K, Kt=wheel @ np.diag(kt), Ct=wheel @ np.diag(ct))


@dataclass(frozen=True)
class StateSpace:
    """``x' = A x + Bq q + Bqd q'`` with ``x = [Z, Z']`` (14 states) and road inputs q (4,)."""

    A: np.ndarray
    Bq: np.ndarray
    Bqd: np.ndarray


def state_space(vehicle: Vehicle) -> StateSpace:
    """Return the continuous 14-state model ``x' = A x + Bq q + Bqd q'`` of the vehicle."""
    m = matrices(vehicle)
    Minv = np.linalg.inv(m.M)
    A = np.zeros((N_STATES, N_STATES))
    A[:N_DOF, N_DOF:] = np.eye(N_DOF)
    A[N_DOF:, :N_DOF] = -Minv @ m.K
    A[N_DOF:, N_DOF:] = -Minv @ m.C
    Bq = np.zeros((N_STATES, 4))
    Bq[N_DOF:] = Minv @ m.Kt
    Bqd = np.zeros((N_STATES, 4))
    Bqd[N_DOF:] = Minv @ m.Ct
    return StateSpace(A=A, Bq=Bq, Bqd=Bqd)


def static_deflection(vehicle: Vehicle, q: np.ndarray) -> np.ndarray:
    """Equilibrium coordinates Z (7,) for constant road heights q (4,): ``K Z = Kt q``."""
    m = matrices(vehicle)
    return np.linalg.solve(m.K, m.Kt @ np.asarray(q, dtype=float))


# --------------------------------------------------------------------------- modes
@dataclass(frozen=True)
class Mode:
    """A mode: label, undamped and damped frequency (Hz), modal damping ratio and shape."""

    label: str
    undamped_hz: float
    damped_hz: float
    damping_ratio: float
    shape: np.ndarray  # undamped mode shape (7,), normalised to unit max |component|


_LABELS = ("wheel FL", "wheel FR", "wheel RL", "wheel RR", "bounce", "roll", "pitch")


def _label(shape: np.ndarray) -> str:
    """Name a mode by its dominant coordinate after mass weighting; axle modes get hop/tramp."""
    dominant = int(np.argmax(np.abs(shape)))
    if dominant >= 4:
        return _LABELS[dominant]
    axle = "front" if dominant < 2 else "rear"
    pair = shape[[0, 1]] if dominant < 2 else shape[[2, 3]]
    return f"{axle} wheel {'hop' if pair[0] * pair[1] > 0 else 'tramp'}"


def modes(vehicle: Vehicle) -> list[Mode]:
    """Return the undamped modes (frequency, shape, label) with the modal damping ratio of each.

    Sorted by frequency.

    The damping ratio is ``phi' C phi / (2 omega phi' M phi)`` of the undamped shape and
    ``damped_hz = undamped_hz sqrt(1 - zeta^2)`` (0 when overdamped): the classical modal
    approximation. The stiff dampers of the micro car couple the modes, so the eigenvalues of
    ``StateSpace.A`` are the exact damped poles when those are needed.
    """
    m = matrices(vehicle)
    # Symmetric generalised eigenproblem K phi = w^2 M phi.
    from scipy.linalg import eigh

    w2, phi = eigh(m.K, m.M)
    out = []
    for k in range(N_DOF):
        shape = phi[:, k]
        omega = float(np.sqrt(w2[k]))
        zeta = float(shape @ m.C @ shape / (2 * omega * (shape @ m.M @ shape)))
        weighted = shape * np.sqrt(np.diag(m.M))
        out.append(
            Mode(
                label=_label(weighted),
                undamped_hz=omega / (2 * np.pi),
                damped_hz=omega * np.sqrt(1 - zeta**2) / (2 * np.pi) if zeta < 1 else 0.0,
                damping_ratio=zeta,
                shape=shape / np.max(np.abs(shape)),
            )
        )
    return out


# --------------------------------------------------------------------------- frequency response
def body_acceleration_frf(vehicle: Vehicle, freq_hz: np.ndarray) -> np.ndarray:
    """Return the complex FRF (F, 3, 4) from the four road displacements to [z5'', z6'', z7''].

    In m/s^2 or rad/s^2 per m.
    """
    m = matrices(vehicle)
    w = 2 * np.pi * np.asarray(freq_hz, dtype=float)
    out = np.empty((w.size, 3, 4), dtype=complex)
    for i, wi in enumerate(w):
        dyn = -(wi**2) * m.M + 1j * wi * m.C + m.K
        Z = np.linalg.solve(dyn, m.Kt + 1j * wi * m.Ct)
        out[i] = -(wi**2) * Z[BOUNCE:]
    return out
