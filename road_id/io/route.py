"""Route files: a GeoJSON LineString (RFC 7946: ``[longitude, latitude]`` in WGS 84 degrees).

Accepted: a bare LineString geometry, a Feature holding one, or a FeatureCollection whose first
LineString feature is the route. ``default`` names the route shipped with the package
(``config/routes/default.geojson``, a made-up 5 km road).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from road_id.errors import UserError
from road_id.model.route import Route
from road_id.resources import share_file

DEFAULT_ROUTE = "config/routes/default.geojson"


def route_file(name: str | Path) -> Path:
    """Return the file of a route argument: ``default`` or a path."""
    if str(name) == "default":
        return share_file(DEFAULT_ROUTE)
    return Path(name)


def _line_coordinates(tree: object, where: str) -> list:
    if not isinstance(tree, dict):
        raise UserError(f"{where}: not a GeoJSON object")
    kind = tree.get("type")
    if kind == "LineString":
        return tree.get("coordinates") or []
    if kind == "Feature":
        return _line_coordinates(tree.get("geometry") or {}, where)
    if kind == "FeatureCollection":
        for feature in tree.get("features") or []:
            geometry = (feature or {}).get("geometry") or {}
            if geometry.get("type") == "LineString":
                return geometry.get("coordinates") or []
        raise UserError(f"{where}: the FeatureCollection holds no LineString feature")
    raise UserError(f"{where}: expected a GeoJSON LineString (or a Feature of one), got {kind!r}")


def route_from_geojson(text: str, where: str = "route", name: str = "route") -> Route:
    """Return a route from GeoJSON text.

    UserError naming ``where`` on anything that is not a line.
    """
    try:
        tree = json.loads(text)
    except json.JSONDecodeError as exc:
        raise UserError(f"{where}: not valid JSON ({exc.msg} at line {exc.lineno})") from None
    coords = _line_coordinates(tree, where)
    try:
        arr = np.asarray(coords, dtype=float)
    except (TypeError, ValueError):
        raise UserError(
            f"{where}: LineString coordinates must be [longitude, latitude] numbers"
        ) from None
    if arr.ndim != 2 or arr.shape[1] < 2 or arr.shape[0] < 2:
        raise UserError(f"{where}: a route needs at least two [longitude, latitude] positions")
    try:
        return Route(lat_deg=arr[:, 1], lon_deg=arr[:, 0], name=name)
    except ValueError as exc:
        raise UserError(f"{where}: {exc}") from None


def read_route(name: str | Path) -> Route:
    """Return the route in a GeoJSON file, or the packaged one for ``default``."""
    path = route_file(name)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise UserError(f"cannot read route {path}: {exc.strerror or exc}") from None
    return route_from_geojson(text, str(path), name=path.stem)


def route_to_geojson(route: Route) -> str:
    """Return the route as a GeoJSON Feature (coordinates rounded to 1e-7 deg, about 1 cm)."""
    coords = [
        [round(float(lon), 7), round(float(lat), 7)]
        for lat, lon in zip(route.lat_deg, route.lon_deg)
    ]
    return json.dumps(
        {
            "type": "Feature",
            "properties": {"name": route.name},
            "geometry": {"type": "LineString", "coordinates": coords},
        }
    )
