"""The reference network a drive is rated on: stretches of the route, each with an id and a shape.

Two kinds:

* fixed stations: ``[k spacing, (k + 1) spacing)`` m along the route (default 100 m), id ``k``,
  shaped like the route between their ends;
* a centreline network: a GeoJSON FeatureCollection of LineStrings with segment ids (the
  feature's ``id``, else its ``segment_id`` or ``id`` property). A feature is a stretch of the
  route when every vertex lies within ``tolerance_m`` of the route; it then covers the route
  between its first and last vertex (in either order) and keeps its own shape for the map.
  Features elsewhere (other roads of the network) are not rated by drives of this route.

Roughness of a stretch comes from :func:`rate_stretches`: the golden quarter car runs once
through the drive's profile and each stretch's IRI is the mean of the steps centred in it, as
:func:`road_id.roughness.segment_roughness` does for equal segments.
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from road_id.errors import UserError
from road_id.model.route import Route
from road_id.roughness.iri import STARTUP_LENGTH_M, iri_steps_uniform
from road_id.roughness.iso_class import DEFAULT_BAND_WAVELENGTH_M, check_band
from road_id.roughness.profile import uniform_profile, warn_missing
from road_id.roughness.segments import SegmentRoughness, named_tracks, segment_rows, warn_dropped

NETWORK_TOLERANCE_M = 20.0
MIN_STRETCH_M = 2 * STARTUP_LENGTH_M


@dataclass(frozen=True)
class Stretch:
    """One rated stretch: index (the database's ``station``), id, route interval, shape."""

    index: int
    segment_id: str
    start_m: float
    end_m: float
    coordinates: tuple[tuple[float, float], ...]  # [longitude, latitude] pairs (deg)


def fixed_stations(route: Route, spacing_m: float = 100.0) -> list[Stretch]:
    """Every whole ``spacing_m`` station of the route."""
    if not spacing_m > 0:
        raise UserError(f"station spacing must be > 0 m, got {spacing_m}")
    out = []
    for k in range(int(np.floor(route.length_m / spacing_m + 1e-9))):
        start, end = k * spacing_m, (k + 1) * spacing_m
        lat, lon = route.stretch(start, end)
        out.append(
            Stretch(
                k,
                str(k),
                start,
                end,
                tuple((round(float(b), 7), round(float(a), 7)) for a, b in zip(lat, lon)),
            )
        )
    return out


def _feature_id(feature: Mapping, i: int) -> str:
    props = feature.get("properties") or {}
    for value in (feature.get("id"), props.get("segment_id"), props.get("id")):
        if value is not None and str(value).strip():
            return str(value)
    raise UserError(
        f"network feature {i + 1} has no segment id (feature 'id' or a 'segment_id' property)"
    )


def network_stretches(
    text: str, route: Route, where: str = "network", tolerance_m: float = NETWORK_TOLERANCE_M
) -> list[Stretch]:
    """Return the features of a centreline network that lie along ``route``.

    See the module docstring.
    """
    try:
        tree = json.loads(text)
    except json.JSONDecodeError as exc:
        raise UserError(f"{where}: not valid JSON ({exc.msg} at line {exc.lineno})") from None
    if not isinstance(tree, dict) or tree.get("type") != "FeatureCollection":
        raise UserError(f"{where}: expected a GeoJSON FeatureCollection of LineStrings")
    found, ids = [], set()
    for i, feature in enumerate(tree.get("features") or []):
        geometry = (feature or {}).get("geometry") or {}
        if geometry.get("type") != "LineString":
            continue
        sid = _feature_id(feature, i)
        if sid in ids:
            raise UserError(f"{where}: segment id {sid!r} appears twice")
        ids.add(sid)
        try:
            coords = np.asarray(geometry.get("coordinates"), dtype=float)[:, :2]
        except (TypeError, ValueError, IndexError):
            raise UserError(f"{where}: feature {sid!r} has malformed coordinates") from None
        if coords.shape[0] < 2 or not np.all(np.isfinite(coords)):
            raise UserError(f"{where}: feature {sid!r} needs two or more finite positions")
        s, off = route.locate(coords[:, 1], coords[:, 0])
        if off.max() > tolerance_m:
            continue
        start, end = float(min(s[0], s[-1])), float(max(s[0], s[-1]))
        if end - start < MIN_STRETCH_M:
            continue
        found.append((start, end, sid, tuple((float(a), float(b)) for a, b in coords)))
    if not found:
        raise UserError(
            f"{where}: no feature lies along route {route.name} (within {tolerance_m:g} m)"
        )
    found.sort()
    return [Stretch(i, sid, a, b, shape) for i, (a, b, sid, shape) in enumerate(found)]


def rate_stretches(
    grid: np.ndarray,
    tracks: Mapping[str, np.ndarray],
    stretches: Sequence[Stretch],
    band_wavelength_m: tuple[float, float] = DEFAULT_BAND_WAVELENGTH_M,
) -> dict[int, dict[str, SegmentRoughness]]:
    """Roughness rows per stretch index and track over one profile (route distance ``grid`` m).

    ``tracks`` as for :func:`road_id.roughness.segment_roughness`. Stretches without enough
    valid data are left out with one RoughnessWarning.
    """
    band = check_band(band_wavelength_m)
    prof = uniform_profile(grid, named_tracks(tracks), STARTUP_LENGTH_M)
    per_track = {}
    for name, y in prof.tracks.items():
        warn_missing(prof.x, y, f"track {name}")
        per_track[name] = iri_steps_uniform(prof.x, y, prof.dx, f"track {name}")
    centre = next(iter(per_track.values())).centre_m
    steps = {n: (s.rectified_m_per_km, s.valid) for n, s in per_track.items()}
    out: dict[int, dict[str, SegmentRoughness]] = {}
    dropped: list[str] = []
    for st in stretches:
        last = st.end_m >= prof.x[-1] - 1e-9 * prof.dx
        with warnings.catch_warnings():
            rows, lost = segment_rows(
                st.start_m, st.end_m, last, prof.x, prof.dx, centre, prof.tracks, steps, band
            )
        dropped += lost
        if rows:
            out[st.index] = {r.track: r for r in rows}
    warn_dropped(dropped)
    return out
