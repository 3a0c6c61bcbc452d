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

Optional fields, after ``sigma`` in this order when present (``point_step`` grows by 8 each):

=======  ========  ===========================================================================
field    datatype  meaning
=======  ========  ===========================================================================
lat_deg  FLOAT64   WGS 84 latitude of the path at distance x, deg (with ``lon_deg``)
lon_deg  FLOAT64   WGS 84 longitude, deg
route_m  FLOAT64   distance along the route (m from its first vertex), when a route is known
=======  ========  ===========================================================================

Coordinates are those of the path point at distance x, the same for both tracks (the +-L/2
offset is below the GPS error and needs a heading). They are float64: float32 keeps a latitude
only to about 0.5 m. A message carries them for every point or leaves the fields out: a
``PointCloud2`` field is per point, consumers (``sensor_msgs_py.point_cloud2.read_points``,
Foxglove's colour-by-field, PCL) read every field of every point, and ``is_dense = True``
promises that all of them are valid, so there is no NaN or placeholder for "no fix here". The
publisher splits a stretch where GPS coverage begins or ends (road_id.nodes).

Non-finite values and negative sigmas are refused on encode (ValueError): the
nodes must never publish NaN. An empty profile is refused too.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Optional

import numpy as np
from sensor_msgs.msg import PointCloud2, PointField

from msg_adapters._checks import scalar
from msg_adapters.time import make_header, to_ns

DEFAULT_PROFILE_FRAME = "odom"
FIELD_NAMES = ("x", "y", "z", "sigma")
POINT_STEP = 16  # without the optional fields
#: Optional FLOAT64 fields, in layout order (module docstring).
GEO_FIELD_NAMES = ("lat_deg", "lon_deg", "route_m")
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
    "GEO_FIELD_NAMES",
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
        lat_deg, lon_deg: (N,) float64 WGS 84 latitude/longitude of each distance, deg, or
            None (both or neither).
        route_m: (N,) float64 distance along the route, m, or None.
    """

    distance_m: np.ndarray
    left_m: np.ndarray
    right_m: np.ndarray
    sigma_left: np.ndarray
    sigma_right: np.ndarray
    half_track_m: float
    stamp_ns: int
    frame_id: str = DEFAULT_PROFILE_FRAME
    lat_deg: Optional[np.ndarray] = None
    lon_deg: Optional[np.ndarray] = None
    route_m: Optional[np.ndarray] = None

    def __len__(self) -> int:
        return int(self.distance_m.shape[0])


def profile_fields(geo: tuple[str, ...] = ()) -> list[PointField]:
    """Return the layout's ``PointField`` descriptors: x, y, z, sigma (FLOAT32), then ``geo``.

    ``geo`` names optional fields of :data:`GEO_FIELD_NAMES` (FLOAT64, in that order).
    """
    fields = [
        PointField(name=name, offset=4 * i, datatype=PointField.FLOAT32, count=1)
        for i, name in enumerate(FIELD_NAMES)
    ]
    present = [name for name in GEO_FIELD_NAMES if name in geo]
    fields += [
        PointField(name=name, offset=POINT_STEP + 8 * i, datatype=PointField.FLOAT64, count=1)
        for i, name in enumerate(present)
    ]
    return fields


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


def _geo_columns(n: int, lat_deg: Any, lon_deg: Any, route_m: Any) -> dict[str, np.ndarray]:
    """Return the optional float64 columns given, checked (finite, in range, lat with lon)."""
    if (lat_deg is None) != (lon_deg is None):
        raise ValueError("lat_deg and lon_deg come together or not at all")
    out: dict[str, np.ndarray] = {}
    for name, value in (("lat_deg", lat_deg), ("lon_deg", lon_deg), ("route_m", route_m)):
        if value is None:
            continue
        try:
            array = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{name}: not a numeric array ({exc})") from None
        if array.shape != (n,):
            raise ValueError(f"{name}: expected shape ({n},), got {array.shape}")
        _check_geo(name, array)
        out[name] = array
    return out


def _check_geo(name: str, array: np.ndarray) -> None:
    bad = np.flatnonzero(~np.isfinite(array))
    if bad.size:
        raise ValueError(
            f"{name}: {bad.size} non-finite value(s), first at index {bad[0]}: "
            f"{array[bad[0]]!r}; leave the field out where there is no position"
        )
    limit = {"lat_deg": 90.0, "lon_deg": 180.0}.get(name)
    if limit is not None and np.any(np.abs(array) > limit):
        raise ValueError(
            f"{name}: must be within +-{limit:g} deg, got {array[np.argmax(np.abs(array))]!r}"
        )


def profile_to_cloud(
    stamp_ns: int,
    distance_m: Any,
    left_m: Any,
    right_m: Any,
    half_track_m: float,
    sigma_left: Any = None,
    sigma_right: Any = None,
    frame_id: str = DEFAULT_PROFILE_FRAME,
    lat_deg: Any = None,
    lon_deg: Any = None,
    route_m: Any = None,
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
        lat_deg, lon_deg: (N,) WGS 84 latitude/longitude of each distance, deg, or None
            (both or neither): the optional FLOAT64 fields.
        route_m: (N,) distance along the route, m, or None.

    Raises:
        ValueError: shapes differ, N = 0, a value is NaN/Inf (or overflows float32),
            a sigma is negative, half_track_m <= 0, only one of lat_deg/lon_deg, or a
            coordinate out of range.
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
    geo = _geo_columns(n, lat_deg, lon_deg, route_m)
    fields = profile_fields(tuple(geo))
    dtype = _dtype(fields, POINT_STEP + 8 * len(geo), "<")

    points = np.zeros(2 * n, dtype=dtype)
    points["x"][:n] = distance
    points["x"][n:] = distance
    points["y"][:n] = half
    points["y"][n:] = -half
    points["z"][:n] = left
    points["z"][n:] = right
    points["sigma"][:n] = sig_l
    points["sigma"][n:] = sig_r
    for name, column in geo.items():
        points[name][:n] = column
        points[name][n:] = column

    msg = PointCloud2(header=make_header(stamp_ns, frame_id))
    msg.height = 1
    msg.width = 2 * n
    msg.fields = fields
    msg.is_bigendian = False
    msg.point_step = dtype.itemsize
    msg.row_step = msg.point_step * msg.width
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
        segment.lat_deg,
        segment.lon_deg,
        segment.route_m,
    )


def _dtype(fields: list[PointField], point_step: int, endian: str) -> np.dtype:
    kinds = {PointField.FLOAT32: "f4", PointField.FLOAT64: "f8"}
    return np.dtype(
        {
            "names": [f.name for f in fields],
            "formats": [endian + kinds[f.datatype] for f in fields],
            "offsets": [int(f.offset) for f in fields],
            "itemsize": int(point_step),
        }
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
    if ("lat_deg" in by_name) != ("lon_deg" in by_name):
        raise ValueError("PointCloud2: fields lat_deg and lon_deg come together or not at all")
    wanted = [(name, PointField.FLOAT32, 4) for name in FIELD_NAMES] + [
        (name, PointField.FLOAT64, 8) for name in GEO_FIELD_NAMES if name in by_name
    ]
    for name, datatype, size in wanted:
        f = by_name[name]
        if f.datatype != datatype or f.count != 1:
            kind = _DATATYPE_NAMES.get(f.datatype, f"unknown datatype {f.datatype}")
            raise ValueError(
                f"PointCloud2: field {name!r} must be {_DATATYPE_NAMES[datatype]} with count 1, "
                f"got {kind} count {f.count}"
            )
        if f.offset + size > msg.point_step:
            raise ValueError(
                f"PointCloud2: field {name!r} at offset {f.offset} does not fit "
                f"point_step {msg.point_step}"
            )
    fields = [by_name[name] for name, _, _ in wanted]
    return _dtype(fields, int(msg.point_step), ">" if msg.is_bigendian else "<")


def cloud_to_profile(msg: PointCloud2) -> ProfileSegment:
    """Decode a profile ``PointCloud2`` into a :class:`ProfileSegment` (float64 arrays).

    Accepts any field order/offsets, extra fields, padded rows and big-endian data, as
    long as x, y, z, sigma are FLOAT32 count 1. Points with y > 0 form the left track
    and y < 0 the right one, each in message order; both tracks must have the same x
    sequence and every |y| must be the same half-track. z and sigma are returned verbatim.
    The optional lat_deg/lon_deg/route_m fields (FLOAT64 count 1), when present, must be
    finite and the same on both tracks; absent ones are None.

    Raises:
        ValueError: naming the problem, for a missing/duplicate/wrongly typed field, a
            data length that disagrees with height*row_step, row_step < point_step*width,
            no points, a point with y = 0 or non-finite y, unequal track lengths,
            mismatched x, unequal |y|, or an optional field that is non-finite, out of range,
            or differs between the tracks.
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

    geo: dict[str, np.ndarray] = {}
    for name in GEO_FIELD_NAMES:
        if name not in dtype.names:
            continue
        column = points[name].astype(np.float64)
        if not np.array_equal(column[is_left], column[~is_left], equal_nan=True):
            raise ValueError(f"PointCloud2: field {name!r} differs between the tracks")
        try:
            _check_geo(name, column[is_left])
        except ValueError as exc:
            raise ValueError(f"PointCloud2: {exc}") from None
        geo[name] = column[is_left]
    arrays = [x[is_left], z[is_left], z[~is_left], sigma[is_left], sigma[~is_left]]
    for a in (*arrays, *geo.values()):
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
        **geo,
    )
