"""``road-id map``: GeoJSON, GeoParquet and an offline HTML map of a segment database."""

from __future__ import annotations

import argparse
from pathlib import Path

from road_id.fleet.map import export_map
from road_id.fleet.store import SegmentStore


def add(sub: argparse._SubParsersAction) -> None:
    """Add the ``map`` subcommand and its options."""
    p = sub.add_parser(
        "map",
        help="GeoJSON, GeoParquet and an HTML map of merged stations",
        description="Export the merged stations of a 'road-id batch' database "
        "(never raw positions): segments.geojson, segments.parquet "
        "(GeoParquet) and index.html (Leaflet, works offline).",
    )
    p.add_argument("database", metavar="DB", help="segments.duckdb from 'road-id batch'")
    p.add_argument("--out", required=True, metavar="DIR", help="folder for the exports")
    p.add_argument("--title", help="map title (default: the database's route)")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Run ``road-id map``; return the exit status."""
    with SegmentStore(args.database, read_only=True) as store:
        rows = store.merged_rows()
        meta = store.meta()
    title = args.title or f"Road roughness: route {meta.get('route', '?')}"
    files = export_map(rows, args.out, title)
    print(f"{len(rows)} stations -> " + ", ".join(str(Path(p)) for p in files.values()))
    return 0
