"""The road profile as ``sensor_msgs/PointCloud2`` (topics ``road/profile`` and ``road/truth``).

Layout (unorganised cloud, little-endian, every point finite so ``is_dense = True``):

======  ======  ========  =====  ==========================================================
field   offset  datatype  count  meaning
======  ======  ========  =====  ==========================================================
x       0       FLOAT32   1      distance along the path, m (odom x; the front axle's path)
y       4       FLOAT32   1      lateral offset of the wheel track: +L/2 left, -L/2 right, m
z       8       FLOAT32   1      road elevation, m
sigma   12      FLOAT32   1      1-sigma uncertainty of z, m; >= 0; 0 = exact or not provided
======  ======  ========  =====  ==========================================================

``point_step = 16``, ``height = 1``, ``width = 2 N``, ``row_step = 16 * width``,
``frame_id = "odom"``. Point order: **all N left-track points (y = +L/2) in distance
order, then all N right-track points (y = -L/2) at the same distances**, so
``points[:N]`` is the left track and ``points[N:]`` the right one. Foxglove and
RViz draw the cloud as two elevation lines in ``odom``.

Precision: float32 keeps elevation to < 1e-8 m, but distance only to 2**-24 of its
magnitude (0.12 mm at 2 km, 7.8 mm at 100 km): fine for display and for IRI at
0.25 m spacing; consumers that need exact sample positions should keep their own
float64 distance grid.

Non-finite values and negative sigmas are refused on encode (ValueError): the
nodes must never publish NaN. An empty profile is refused too.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from sensor_msgs.msg import PointCloud2, PointField

from msg_adapters._checks import scalar
from msg_adapters.time import make_header, to_ns

DEFAULT_PROFILE_FRAME = "odom"
FIELD_NAMES = ("x", "y", "z", "sigma")
POINT_STEP = 16
PROFILE_DTYPE = np.dtype(
    {
        "names": list(FIELD_NAMES),
        "formats": ["<f4"] * 4,
        "offsets": [0, 4, 8, 12],
        "itemsize": POINT_STEP,
    }
)

__all__ = [
    "DEFAULT_PROFILE_FRAME",
    "FIELD_NAMES",
    "POINT_STEP",
    "PROFILE_DTYPE",
    "ProfileSegment",
    "profile_fields",
    "profile_to_cloud",
    "segment_to_cloud",
    "cloud_to_profile",
]

_DATATYPE_NAMES = {
    PointField.INT8: "INT8",
    PointField.UINT8: "UINT8",
    PointField.INT16: "INT16",
    PointField.UINT16: "UINT16",
    PointField.INT32: "INT32",
    PointField.UINT32: "UINT32",
    PointField.FLOAT32: "FLOAT32",
    PointField.FLOAT64: "FLOAT64",
}


@dataclass(frozen=True, eq=False)  # eq=False: numpy fields make == ambiguous
class ProfileSegment:
    """A stretch of identified (or true) road under the left and right wheel tracks.

    Attributes:
        distance_m: (N,) float64 distance along the path, m (shared by both tracks).
        left_m, right_m: (N,) float64 elevations of the left/right track, m.
        sigma_left, sigma_right: (N,) float64 1-sigma uncertainties, m (0 = exact/not provided).
        half_track_m: half the track width L/2, m (the |y| of every point).
        stamp_ns: header stamp, int ns.
        frame_id: header frame, ``odom``.
    """

    distance_m: np.ndarray
    left_m: np.ndarray
    right_m: np.ndarray
    sigma_left: np.ndarray
    sigma_right: np.ndarray
    half_track_m: float
    stamp_ns: int
    frame_id: str = DEFAULT_PROFILE_FRAME

    def __len__(self) -> int:
        return int(self.distance_m.shape[0])


def profile_fields() -> list[PointField]:
    """Return the layout's four ``PointField`` descriptors (x, y, z, sigma; FLOAT32, count 1)."""
    return [
        PointField(name=name, offset=4 * i, datatype=PointField.FLOAT32, count=1)
        for i, name in enumerate(FIELD_NAMES)
    ]


def _track(value: Any, n: int, name: str) -> np.ndarray:
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: not a numeric array ({exc})") from None
    if array.ndim != 1 or array.shape[0] != n:
        raise ValueError(f"{name}: expected shape ({n},), got {array.shape}")
    bad = np.flatnonzero(~np.isfinite(array.astype(np.float32)))  # also catches float32 overflow
    if bad.size:
        raise ValueError(
            f"{name}: {bad.size} non-finite value(s) (as float32), first at index {bad[0]}: "
            f"{array[bad[0]]!r}; refusing to publish NaN/Inf"
        )
    return array


def profile_to_cloud(
    stamp_ns: int,
    distance_m: Any,
    left_m: Any,
    right_m: Any,
    half_track_m: float,
    sigma_left: Any = None,
    sigma_right: Any = None,
    frame_id: str = DEFAULT_PROFILE_FRAME,
) -> PointCloud2:
    """Encode a two-track profile as ``PointCloud2`` (layout in the module docstring).

    Args:
        stamp_ns: header stamp, int ns (the time the stretch was identified, or of its last
            sample).
        distance_m: (N,) distance along the path, m, N >= 1.
        left_m, right_m: (N,) elevations of the left/right wheel track, m.
        half_track_m: L/2, m, > 0: y = +half_track_m for left points, -half_track_m for right
            points.
        sigma_left, sigma_right: (N,) 1-sigma of the elevations, m, >= 0; None -> zeros.
        frame_id: header frame (default ``odom``).

    Raises:
        ValueError: shapes differ, N = 0, a value is NaN/Inf (or overflows float32),
            a sigma is negative, or half_track_m <= 0.
    """
    shape = np.shape(distance_m)
    if len(shape) != 1 or shape[0] == 0:
        raise ValueError(f"distance_m: expected a non-empty 1-D array, got shape {shape}")
    n = shape[0]
    distance = _track(distance_m, n, "distance_m")
    left = _track(left_m, n, "left_m")
    right = _track(right_m, n, "right_m")
    sig_l = np.zeros(n) if sigma_left is None else _track(sigma_left, n, "sigma_left")
    sig_r = np.zeros(n) if sigma_right is None else _track(sigma_right, n, "sigma_right")
    for name, sig in (("sigma_left", sig_l), ("sigma_right", sig_r)):
        if np.any(sig < 0):
            raise ValueError(f"{name}: must be >= 0 (m), got minimum {sig.min()!r}")
    half = scalar(half_track_m, "half_track_m")
    if half <= 0:
        raise ValueError(f"half_track_m: must be > 0 (m), got {half!r}")

    points = np.empty(2 * n, dtype=PROFILE_DTYPE)
    points["x"][:n] = distance
    points["x"][n:] = distance
    points["y"][:n] = half
    points["y"][n:] = -half
    points["z"][:n] = left
    points["z"][n:] = right
    points["sigma"][:n] = sig_l
    points["sigma"][n:] = sig_r

    msg = PointCloud2(header=make_header(stamp_ns, frame_id))
    msg.height = 1
    msg.width = 2 * n
    msg.fields = profile_fields()
    msg.is_bigendian = False
    msg.point_step = POINT_STEP
    msg.row_step = POINT_STEP * msg.width
    msg.data = points.tobytes()
    msg.is_dense = True
    return msg


def segment_to_cloud(segment: ProfileSegment) -> PointCloud2:
    """:func:`profile_to_cloud` applied to a :class:`ProfileSegment`."""
    return profile_to_cloud(
        segment.stamp_ns,
        segment.distance_m,
        segment.left_m,
        segment.right_m,
        segment.half_track_m,
        segment.sigma_left,
        segment.sigma_right,
        segment.frame_id,
    )


def _point_dtype(msg: PointCloud2) -> np.dtype:
    by_name: dict[str, PointField] = {}
    for f in msg.fields:
        if f.name in by_name:
            raise ValueError(f"PointCloud2: field {f.name!r} appears twice")
        by_name[f.name] = f
    missing = [name for name in FIELD_NAMES if name not in by_name]
    if missing:
        raise ValueError(
            f"PointCloud2: missing field(s) {missing}; a road profile needs {list(FIELD_NAMES)} "
            f"(has {list(by_name)})"
        )
    endian = ">" if msg.is_bigendian else "<"
    offsets = []
    for name in FIELD_NAMES:
        f = by_name[name]
        if f.datatype != PointField.FLOAT32 or f.count != 1:
            kind = _DATATYPE_NAMES.get(f.datatype, f"unknown datatype {f.datatype}")
            raise ValueError(
                f"PointCloud2: field {name!r} must be FLOAT32 with count 1, "
                f"got {kind} count {f.count}"
            )
        if f.offset + 4 > msg.point_step:
            raise ValueError(
                f"PointCloud2: field {name!r} at offset {f.offset} does not fit "
                f"point_step {msg.point_step}"
            )
        offsets.append(int(f.offset))
    return np.dtype(
        {
            "names": list(FIELD_NAMES),
            "formats": [endian + "f4"] * 4,
            "offsets": offsets,
            "itemsize": int(msg.point_step),
        }
    )


def cloud_to_profile(msg: PointCloud2) -> ProfileSegment:
    """Decode a profile ``PointCloud2`` into a :class:`ProfileSegment` (float64 arrays).

    Accepts any field order/offsets, extra fields, padded rows and big-endian data, as
    long as x, y, z, sigma are FLOAT32 count 1. Points with y > 0 form the left track
    and y < 0 the right one, each in message order; both tracks must have the same x
    sequence and every |y| must be the same half-track. z and sigma are returned verbatim.

    Raises:
        ValueError: naming the problem, for a missing/duplicate/wrongly typed field, a
            data length that disagrees with height*row_step, row_step < point_step*width,
            no points, a point with y = 0 or non-finite y, unequal track lengths,
            mismatched x, or unequal |y|.
    """
    dtype = _point_dtype(msg)
    height, width, point_step, row_step = (
        int(msg.height),
        int(msg.width),
        int(msg.point_step),
        int(msg.row_step),
    )
    if row_step < point_step * width:
        raise ValueError(
            f"PointCloud2: row_step {row_step} < point_step {point_step} * width {width}"
        )
    raw = np.frombuffer(msg.data, dtype=np.uint8)
    if raw.size != row_step * height:
        raise ValueError(
            f"PointCloud2: data holds {raw.size} bytes, "
            f"expected row_step {row_step} * height {height}"
        )
    if width * height == 0:
        raise ValueError("PointCloud2: the cloud has no points")
    rows = raw.reshape(height, row_step)[:, : point_step * width]
    points = np.ascontiguousarray(rows).view(dtype).reshape(-1)
    x, y = points["x"].astype(np.float64), points["y"].astype(np.float64)
    z, sigma = points["z"].astype(np.float64), points["sigma"].astype(np.float64)

    if not np.all(np.isfinite(y)) or np.any(y == 0):
        raise ValueError(
            "PointCloud2: every point needs a finite, non-zero y "
            "(+L/2 left track, -L/2 right track)"
        )
    is_left = y > 0
    n = int(is_left.sum())
    if 2 * n != y.size:
        raise ValueError(
            f"PointCloud2: {n} left-track points (y > 0) "
            f"but {y.size - n} right-track points (y < 0)"
        )
    if not np.array_equal(x[is_left], x[~is_left]):
        raise ValueError(
            "PointCloud2: left and right tracks have different x (distance) sequences"
        )
    half = float(y[is_left][0])
    if not (np.all(y[is_left] == half) and np.all(y[~is_left] == -half)):
        raise ValueError(f"PointCloud2: track offsets |y| differ (expected all +-{half} m)")

    arrays = [x[is_left], z[is_left], z[~is_left], sigma[is_left], sigma[~is_left]]
    for a in arrays:
        a.setflags(write=False)
    return ProfileSegment(
        distance_m=arrays[0],
        left_m=arrays[1],
        right_m=arrays[2],
        sigma_left=arrays[3],
        sigma_right=arrays[4],
        half_track_m=half,
        stamp_ns=to_ns(msg.header.stamp),
        frame_id=msg.header.frame_id,
    )
