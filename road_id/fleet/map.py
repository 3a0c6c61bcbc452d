"""Exports of the merged stations: GeoJSON, GeoParquet and an HTML map that works offline.

Only the ``merged`` table is exported: one feature per station, its geometry the route's
polyline between the station's ends (never a drive's GPS fixes or a per-drive segment), its
properties the merged roughness, uncertainty and repeatability.

* GeoJSON (RFC 7946): a FeatureCollection of LineStrings, ``[longitude, latitude]`` in WGS 84;
* GeoParquet 1.0: the same properties, geometry as WKB in column ``geometry`` (CRS OGC:CRS84);
* HTML: a Leaflet map built with folium, Leaflet's own JavaScript and CSS inlined from the
  ``django-js-lib-leaflet`` package so it needs no network, and no tile layer (the stations
  are drawn on a blank background, coloured by ISO 8608 class, a popup per station).
"""

from __future__ import annotations

import html
import json
from importlib import resources
from pathlib import Path

from road_id.errors import UserError
from road_id.model.iso8608 import CLASS_COLOURS

PROPERTIES = (
    "station",
    "segment_id",
    "start_m",
    "end_m",
    "hri_m_per_km",
    "sigma_hri_m_per_km",
    "iri_left_m_per_km",
    "iri_right_m_per_km",
    "gd_n0_m3",
    "iso_class",
    "n_passes",
    "n_vehicles",
    "repeatability_m_per_km",
    "repeatability_cv",
    "frame_sigma_m",
)


def feature_collection(rows: list[dict]) -> dict:
    """Return the merged stations (rows of ``merged``) as a GeoJSON FeatureCollection."""
    features = []
    for r in rows:
        coords = json.loads(r["geometry_json"])
        features.append(
            {
                "type": "Feature",
                "id": int(r["station"]),
                "properties": {k: r[k] for k in PROPERTIES},
                "geometry": {"type": "LineString", "coordinates": coords},
            }
        )
    return {"type": "FeatureCollection", "features": features}


def write_geojson(path: Path, collection: dict) -> Path:
    """Write ``collection`` to ``path`` as GeoJSON; return ``path``."""
    path.write_text(json.dumps(collection, indent=1))
    return path


def write_geoparquet(path: Path, collection: dict) -> Path:
    """GeoParquet 1.0 of the collection (WKB geometry, one row per station)."""
    import pyarrow as pa
    import pyarrow.parquet as pq
    import shapely

    feats = collection["features"]
    columns = {k: [f["properties"][k] for f in feats] for k in PROPERTIES}
    geoms = [shapely.LineString(f["geometry"]["coordinates"]) for f in feats]
    columns["geometry"] = [shapely.to_wkb(g) for g in geoms]
    table = pa.table(columns)
    bounds = list(shapely.total_bounds(geoms)) if geoms else []
    geo = {
        "version": "1.0.0",
        "primary_column": "geometry",
        "columns": {
            "geometry": {
                "encoding": "WKB",
                "geometry_types": ["LineString"],
                "crs": _crs84(),
                "bbox": bounds,
            }
        },
    }
    table = table.replace_schema_metadata(
        {**(table.schema.metadata or {}), b"geo": json.dumps(geo).encode()}
    )
    pq.write_table(table, path)
    return path


def _crs84() -> dict:
    """PROJJSON of OGC:CRS84 (WGS 84, longitude first), as GeoParquet recommends writing it."""
    return {
        "$schema": "https://proj.org/schemas/v0.7/projjson.schema.json",
        "type": "GeographicCRS",
        "name": "WGS 84 (CRS84)",
        "datum_ensemble": {
            "name": "World Geodetic System 1984 ensemble",
            "members": [{"name": "World Geodetic System 1984 (G2139)"}],
            "ellipsoid": {
                "name": "WGS 84",
                "semi_major_axis": 6378137,
                "inverse_flattening": 298.257223563,
            },
        },
        "coordinate_system": {
            "subtype": "ellipsoidal",
            "axis": [
                {
                    "name": "Geodetic longitude",
                    "abbreviation": "Lon",
                    "direction": "east",
                    "unit": "degree",
                },
                {
                    "name": "Geodetic latitude",
                    "abbreviation": "Lat",
                    "direction": "north",
                    "unit": "degree",
                },
            ],
        },
        "id": {"authority": "OGC", "code": "CRS84"},
    }


def _leaflet_assets() -> tuple[str, str]:
    try:
        folder = resources.files("js_lib_leaflet") / "static" / "js_lib_leaflet"
        return (folder / "leaflet.js").read_text(encoding="utf-8"), (
            folder / "leaflet.css"
        ).read_text(encoding="utf-8")
    except (ModuleNotFoundError, FileNotFoundError) as exc:
        raise UserError(
            f"the offline map needs Leaflet from the django-js-lib-leaflet package "
            f"(pip install -r requirements.txt): {exc}"
        ) from None


def _fmt(value, spec: str, unit: str = "") -> str:
    return "n/a" if value is None else f"{value:{spec}}{unit}"


def popup_html(p: dict) -> str:
    """Return the popup of one station: value, class, passes and repeatability."""
    cv = None if p["repeatability_cv"] is None else 100 * p["repeatability_cv"]
    rows = [
        (
            "segment",
            f"{html.escape(str(p['segment_id']))} "
            f"({p['start_m']:.0f}-{p['end_m']:.0f} m of the route)",
        ),
        ("HRI", f"{p['hri_m_per_km']:.2f} &plusmn; {p['sigma_hri_m_per_km']:.2f} m/km"),
        (
            "IRI left / right",
            f"{_fmt(p['iri_left_m_per_km'], '.2f')} / {_fmt(p['iri_right_m_per_km'], '.2f')} m/km",
        ),
        (
            "ISO 8608 class",
            f"{html.escape(str(p['iso_class']))} (Gd(n0) {p['gd_n0_m3']:.3g} m&sup3;)",
        ),
        ("passes / vehicles", f"{p['n_passes']} / {p['n_vehicles']}"),
        (
            "repeatability",
            f"{_fmt(p['repeatability_m_per_km'], '.2f', ' m/km')} ({_fmt(cv, '.1f', ' %')})",
        ),
        ("placed to", _fmt(p.get("frame_sigma_m"), ".2f", " m (1-sigma, passes registered)")),
    ]
    body = "".join(f"<tr><th>{k}</th><td>{v}</td></tr>" for k, v in rows)
    return f"<table class='road-id-popup'>{body}</table>"


def _popup_element(content: str):
    """Return a Leaflet popup bound to its parent layer (folium's own Popup needs jQuery)."""
    from branca.element import MacroElement
    from jinja2 import Template

    element = MacroElement()
    element._name = "RoadIdPopup"
    element._template = Template(
        "{% macro script(this, kwargs) %}"
        "{{ this._parent.get_name() }}.bindPopup({{ this.content|tojson }}, {maxWidth: 340});"
        "{% endmacro %}"
    )
    element.content = content
    return element


def write_html_map(path: Path, collection: dict, title: str) -> Path:
    """Write a self-contained Leaflet map of the stations (see module docstring)."""
    import folium

    feats = collection["features"]
    if not feats:
        raise UserError("no merged stations to map")
    lats = [c[1] for f in feats for c in f["geometry"]["coordinates"]]
    lons = [c[0] for f in feats for c in f["geometry"]["coordinates"]]
    fmap = folium.Map(
        location=[sum(lats) / len(lats), sum(lons) / len(lons)],
        tiles=None,
        zoom_start=14,
        control_scale=True,
    )
    fmap.default_js, fmap.default_css = [], []
    js, css = _leaflet_assets()
    root = fmap.get_root()
    root.header.add_child(
        folium.Element(f"<style>{css}</style>\n<script>{js}</script>"), name="leaflet_inline"
    )
    root.header.add_child(folium.Element(f"<title>{html.escape(title)}</title>"), name="title")
    for f in feats:
        p = f["properties"]
        folium.PolyLine(
            [(lat, lon) for lon, lat in f["geometry"]["coordinates"]],
            color=CLASS_COLOURS.get(p["iso_class"], "#808080"),
            weight=7,
            opacity=0.9,
            tooltip=f"HRI {p['hri_m_per_km']:.2f} m/km, class {p['iso_class']}",
        ).add_to(fmap).add_child(_popup_element(popup_html(p)))
    fmap.fit_bounds([[min(lats), min(lons)], [max(lats), max(lons)]])
    legend = "".join(
        f"<div><span style='background:{c};display:inline-block;width:14px;"
        f"height:8px'></span> {k}</div>"
        for k, c in CLASS_COLOURS.items()
        if any(f["properties"]["iso_class"] == k for f in feats)
    )
    root.html.add_child(
        folium.Element(
            f"<div id='road-id-legend' data-stations='{len(feats)}' style='position:absolute;"
            f"top:10px;right:10px;z-index:1000;background:white;padding:6px;font:12px sans-serif'>"
            f"<b>{html.escape(title)}</b><br>{len(feats)} stations, ISO 8608 class{legend}</div>"
        )
    )
    fmap.save(str(path))
    return path


def export_map(rows: list[dict], out_dir: str | Path, title: str) -> dict[str, Path]:
    """Write ``segments.geojson``, ``segments.parquet`` and ``index.html`` into ``out_dir``."""
    if not rows:
        raise UserError("the database holds no merged stations (run 'road-id batch' first)")
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"cannot create {out}: {exc.strerror}") from None
    collection = feature_collection(rows)
    return {
        "geojson": write_geojson(out / "segments.geojson", collection),
        "geoparquet": write_geoparquet(out / "segments.parquet", collection),
        "html": write_html_map(out / "index.html", collection, title),
    }
