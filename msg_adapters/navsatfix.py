"""GNSS position: ``sensor_msgs/NavSatFix`` <-> numpy arrays of fixes.

Convention on road_id's ``fix`` topic (REP 145 style, ``frame_id`` the antenna's frame,
default ``gps``): latitude and longitude in WGS 84 degrees, altitude in m above the WGS 84
ellipsoid (NaN when unknown), ``position_covariance`` in m^2 in the ENU tangent plane
(diagonal: east, north, up). A fix without a position (``status.status == STATUS_NO_FIX``) or
with non-finite latitude/longitude is dropped when reading a batch.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from sensor_msgs.msg import NavSatFix, NavSatStatus

from msg_adapters._checks import scalar, text
from msg_adapters.time import header_stamp_ns, make_header

DEFAULT_GPS_FRAME = "gps"

__all__ = ["DEFAULT_GPS_FRAME", "FixBatch", "fix_to_msg", "fixes_from_msgs"]


@dataclass(frozen=True)
class FixBatch:
    """Fixes as arrays.

    Stamps (int ns), latitude, longitude (deg), altitude (m), horizontal 1-sigma (m, NaN when
    the covariance is unknown).
    """

    stamp_ns: np.ndarray
    lat_deg: np.ndarray
    lon_deg: np.ndarray
    alt_m: np.ndarray
    horizontal_sigma_m: np.ndarray

    def __len__(self) -> int:
        return int(self.stamp_ns.size)


def fix_to_msg(
    stamp_ns: int,
    lat_deg: float,
    lon_deg: float,
    *,
    alt_m: float = float("nan"),
    horizontal_sigma_m: float | None = None,
    frame_id: str = DEFAULT_GPS_FRAME,
    covariance_known: bool = False,
) -> NavSatFix:
    """Return a ``sensor_msgs/NavSatFix`` (status FIX, GPS service) for one position.

    ``horizontal_sigma_m`` (m, 1-sigma per horizontal axis) fills a diagonal covariance, up
    twice as uncertain: ``COVARIANCE_TYPE_DIAGONAL_KNOWN`` when ``covariance_known`` (a
    simulator knows its noise), else ``COVARIANCE_TYPE_APPROXIMATED``; None leaves it unknown.
    """
    lat = scalar(lat_deg, "lat_deg")
    lon = scalar(lon_deg, "lon_deg")
    if abs(lat) > 90 or abs(lon) > 180:
        raise ValueError(f"latitude {lat} / longitude {lon} out of range")
    msg = NavSatFix()
    msg.header = make_header(stamp_ns, text(frame_id, "frame_id"))
    msg.status = NavSatStatus(status=NavSatStatus.STATUS_FIX, service=NavSatStatus.SERVICE_GPS)
    msg.latitude, msg.longitude = lat, lon
    msg.altitude = float(alt_m)
    if horizontal_sigma_m is None:
        msg.position_covariance_type = NavSatFix.COVARIANCE_TYPE_UNKNOWN
    else:
        var = scalar(horizontal_sigma_m, "horizontal_sigma_m") ** 2
        msg.position_covariance = [var, 0.0, 0.0, 0.0, var, 0.0, 0.0, 0.0, 4.0 * var]
        msg.position_covariance_type = (
            NavSatFix.COVARIANCE_TYPE_DIAGONAL_KNOWN
            if covariance_known
            else NavSatFix.COVARIANCE_TYPE_APPROXIMATED
        )
    return msg


def fixes_from_msgs(msgs: Iterable[NavSatFix]) -> FixBatch:
    """Return the valid fixes of ``msgs`` as arrays, in stamp order (see module docstring)."""
    rows = []
    for m in msgs:
        if m.status.status == NavSatStatus.STATUS_NO_FIX:
            continue
        if not (np.isfinite(m.latitude) and np.isfinite(m.longitude)):
            continue
        cov = m.position_covariance
        sigma = (
            float(np.sqrt(0.5 * (cov[0] + cov[4])))
            if m.position_covariance_type != NavSatFix.COVARIANCE_TYPE_UNKNOWN
            else float("nan")
        )
        rows.append((header_stamp_ns(m.header), m.latitude, m.longitude, m.altitude, sigma))
    rows.sort(key=lambda r: r[0])
    if not rows:
        empty = np.empty(0)
        return FixBatch(np.empty(0, dtype=np.int64), empty, empty, empty, empty)
    stamp, lat, lon, alt, sig = zip(*rows)
    return FixBatch(
        np.asarray(stamp, dtype=np.int64),
        np.asarray(lat, float),
        np.asarray(lon, float),
        np.asarray(alt, float),
        np.asarray(sig, float),
    )
