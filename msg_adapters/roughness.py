"""Per-segment roughness on ``road/roughness`` as ``diagnostic_msgs/DiagnosticArray``.

Why DiagnosticArray: it is a standard message whose every entry is self-describing
(named keys with units, strings for the track and the class), so ``ros2 topic echo``
reads as a table and Foxglove's Diagnostics panel shows the latest segment per track
with its level colour. A numeric array (``std_msgs/Float32MultiArray``) would plot
more directly but loses the key names, the track and the class letter.

One message per completed segment, stamped when the segment completed, holding one
``DiagnosticStatus`` per track:

* ``name = "road_id/roughness/<track>"`` (track ``left | right | single | hri``),
  ``hardware_id`` = the publishing node (default ``road_id``), so the panel keeps one
  row per track;
* ``level``: the caller's judgement (default OK; e.g. WARN when NaN stretches were excluded);
* ``message``: ``"<start>-<end> m: IRI <x> m/km, class <C>"`` plus an optional note;
* ``values``: ``start_m``, ``end_m`` (distance along the path, m), ``track``,
  ``iri_m_per_km`` (IRI, m/km = mm/m), ``gd_n0_m3`` (ISO 8608 Gd(n0) at n0 = 0.1 cycle/m, m^3),
  ``iso_class`` (``A``-``H``), and where a GPS fix places the segment's ends on the Earth:
  ``start_lat_deg``, ``start_lon_deg``, ``end_lat_deg``, ``end_lon_deg`` (WGS 84 degrees of
  the start and the end, each end only when fixes cover it) and, when the publisher knows the
  route driven, ``start_route_m``, ``end_route_m`` (distance of each end along the route, m). A
  quantity not computed (None) is left out, never sent as NaN.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Optional

from diagnostic_msgs.msg import DiagnosticArray

from msg_adapters._checks import scalar, text
from msg_adapters.diagnostics import StatusSpec, diagnostic_array, diagnostic_statuses, level_byte
from msg_adapters.time import to_ns

ROUGHNESS_PREFIX = "road_id/roughness/"
TRACKS = ("left", "right", "single", "hri")
ISO_CLASSES = ("A", "B", "C", "D", "E", "F", "G", "H")
#: Optional keys placing a segment's ends on the Earth (WGS 84 degrees).
POSITION_KEYS = ("start_lat_deg", "start_lon_deg", "end_lat_deg", "end_lon_deg")
#: Optional keys placing a segment's ends along a known route (m).
ROUTE_KEYS = ("start_route_m", "end_route_m")

__all__ = [
    "ROUGHNESS_PREFIX",
    "TRACKS",
    "ISO_CLASSES",
    "POSITION_KEYS",
    "ROUTE_KEYS",
    "RoughnessSegment",
    "roughness_to_msg",
    "roughness_from_msg",
]


@dataclass(frozen=True)
class RoughnessSegment:
    """Roughness of one track over one segment.

    Attributes:
        start_m, end_m: segment bounds, distance along the path, m (start < end).
        track: ``'left' | 'right' | 'single' | 'hri'`` (hri: the half-car index on the track
            average).
        iri_m_per_km: IRI, m/km (>= 0), or None if not computed.
        gd_n0_m3: fitted ISO 8608 Gd(n0), m^3 (> 0), or None.
        iso_class: ``'A'``-``'H'``, or None.
        level: ``'OK' | 'WARN' | 'ERROR' | 'STALE'``.
        note: free text appended to the status message (e.g. ``"12.5 m NaN excluded"``).
        start_lat_deg, start_lon_deg: WGS 84 latitude/longitude of the start, deg, or None
            (both or neither).
        end_lat_deg, end_lon_deg: the same for the end.
        start_route_m, end_route_m: distance of the start / end along the route, m, or None.
    """

    start_m: float
    end_m: float
    track: str
    iri_m_per_km: Optional[float] = None
    gd_n0_m3: Optional[float] = None
    iso_class: Optional[str] = None
    level: str = "OK"
    note: str = ""
    start_lat_deg: Optional[float] = None
    start_lon_deg: Optional[float] = None
    end_lat_deg: Optional[float] = None
    end_lon_deg: Optional[float] = None
    start_route_m: Optional[float] = None
    end_route_m: Optional[float] = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        start, end = scalar(self.start_m, "start_m"), scalar(self.end_m, "end_m")
        if not start < end:
            raise ValueError(f"roughness segment: start_m {start} must be < end_m {end}")
        set_(self, "start_m", start)
        set_(self, "end_m", end)
        if self.track not in TRACKS:
            raise ValueError(f"roughness segment: track {self.track!r} not one of {list(TRACKS)}")
        if self.iri_m_per_km is not None:
            iri = scalar(self.iri_m_per_km, "iri_m_per_km")
            if iri < 0:
                raise ValueError(f"iri_m_per_km: must be >= 0, got {iri}")
            set_(self, "iri_m_per_km", iri)
        if self.gd_n0_m3 is not None:
            gd = scalar(self.gd_n0_m3, "gd_n0_m3")
            if gd <= 0:
                raise ValueError(f"gd_n0_m3: must be > 0, got {gd}")
            set_(self, "gd_n0_m3", gd)
        if self.iso_class is not None and self.iso_class not in ISO_CLASSES:
            raise ValueError(f"iso_class {self.iso_class!r} not one of {list(ISO_CLASSES)}")
        level_byte(self.level)
        text(self.note, "note")
        for end in ("start", "end"):
            lat, lon = getattr(self, f"{end}_lat_deg"), getattr(self, f"{end}_lon_deg")
            if (lat is None) != (lon is None):
                raise ValueError(f"{end}_lat_deg and {end}_lon_deg come together or not at all")
            if lat is not None:
                lat, lon = scalar(lat, f"{end}_lat_deg"), scalar(lon, f"{end}_lon_deg")
                if abs(lat) > 90 or abs(lon) > 180:
                    raise ValueError(f"{end} latitude {lat} / longitude {lon} out of range")
                set_(self, f"{end}_lat_deg", lat)
                set_(self, f"{end}_lon_deg", lon)
        for key in ROUTE_KEYS:
            if getattr(self, key) is not None:
                set_(self, key, scalar(getattr(self, key), key))

    def summary(self) -> str:
        """Return the status message ``"<start>-<end> m: IRI <x> m/km, class <C>"``.

        A note, if any, follows as ``"; <note>"``.
        """
        details = []
        if self.iri_m_per_km is not None:
            details.append(f"IRI {self.iri_m_per_km:.2f} m/km")
        if self.iso_class is not None:
            details.append(f"class {self.iso_class}")
        summary = f"{self.start_m:g}-{self.end_m:g} m" + (
            ": " + ", ".join(details) if details else ""
        )
        return summary + (f"; {self.note}" if self.note else "")


def _status(segment: RoughnessSegment, hardware_id: str) -> StatusSpec:
    values: dict[str, float | str] = {
        "start_m": segment.start_m,
        "end_m": segment.end_m,
        "track": segment.track,
    }
    if segment.iri_m_per_km is not None:
        values["iri_m_per_km"] = segment.iri_m_per_km
    if segment.gd_n0_m3 is not None:
        values["gd_n0_m3"] = segment.gd_n0_m3
    if segment.iso_class is not None:
        values["iso_class"] = segment.iso_class
    for key in (*POSITION_KEYS, *ROUTE_KEYS):
        if getattr(segment, key) is not None:
            values[key] = getattr(segment, key)
    return StatusSpec(
        name=ROUGHNESS_PREFIX + segment.track,
        hardware_id=hardware_id,
        level=segment.level,
        message=segment.summary(),
        values=values,
    )


def roughness_to_msg(
    stamp_ns: int, segments: Iterable[RoughnessSegment], hardware_id: str = "road_id"
) -> DiagnosticArray:
    """Build the ``DiagnosticArray`` of one completed segment: one status per track.

    The layout is in the module docstring.

    ``stamp_ns`` (int ns) is when the segment completed. Raises ValueError when a track
    appears twice (a message carries one segment; publish one message per segment).
    """
    return diagnostic_array(
        stamp_ns, [_status(s, text(hardware_id, "hardware_id")) for s in segments]
    )


def _optional_float(values: dict[str, str], key: str, name: str) -> Optional[float]:
    if key not in values:
        return None
    try:
        number = float(values[key])
    except ValueError:
        raise ValueError(
            f"roughness status {name!r}: {key} = {values[key]!r} is not a number"
        ) from None
    if not math.isfinite(number):
        raise ValueError(f"roughness status {name!r}: {key} = {values[key]!r} is not finite")
    return number


def roughness_from_msg(msg: DiagnosticArray) -> tuple[int, list[RoughnessSegment]]:
    """``(stamp_ns, segments)`` decoded from a ``road/roughness`` message (in message order).

    The note is recovered from the status message after ``"; "``. Raises ValueError
    for a status that is not a roughness status, lacks start_m/end_m/track, disagrees
    between its name and its track value, or holds an unparsable number.
    """
    segments = []
    for spec in diagnostic_statuses(msg):
        values = dict(spec.values)
        if not spec.name.startswith(ROUGHNESS_PREFIX):
            raise ValueError(
                f"status {spec.name!r} is not a roughness status "
                f"(name must start {ROUGHNESS_PREFIX!r})"
            )
        missing = [k for k in ("start_m", "end_m", "track") if k not in values]
        if missing:
            raise ValueError(f"roughness status {spec.name!r}: missing key(s) {missing}")
        if spec.name != ROUGHNESS_PREFIX + values["track"]:
            raise ValueError(
                f"roughness status {spec.name!r}: track value {values['track']!r} "
                "disagrees with the name"
            )
        _, _, note = spec.message.partition("; ")
        segments.append(
            RoughnessSegment(
                start_m=_optional_float(values, "start_m", spec.name),  # type: ignore[arg-type]
                end_m=_optional_float(values, "end_m", spec.name),  # type: ignore[arg-type]
                track=values["track"],
                iri_m_per_km=_optional_float(values, "iri_m_per_km", spec.name),
                gd_n0_m3=_optional_float(values, "gd_n0_m3", spec.name),
                iso_class=values.get("iso_class"),
                level=spec.level,
                note=note,
                **{
                    k: _optional_float(values, k, spec.name) for k in (*POSITION_KEYS, *ROUTE_KEYS)
                },
            )
        )
    return to_ns(msg.header.stamp), segments
