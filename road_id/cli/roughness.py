"""``road-id iri`` and ``road-id report``: roughness indices and reports of a profile."""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

import numpy as np

from road_id import report, roughness
from road_id.calibration.vehicle_yaml import calibration_meta
from road_id.cli.common import warn
from road_id.errors import UserError
from road_id.io import profile_csv
from road_id.io.bag_drive import PROFILE_TOPIC, TRUTH_TOPIC, read_profile_topic, truth_on_grid


def _add_band(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--segment-m", type=float, default=100.0, help="segment length in m (default 100)"
    )
    p.add_argument(
        "--band-m",
        type=float,
        nargs=2,
        default=(0.5, 30.0),
        metavar=("SHORTEST", "LONGEST"),
        help="wavelength band (m) of the ISO 8608 fit (default 0.5 30)",
    )


def add_iri(sub: argparse._SubParsersAction) -> None:
    """Register ``road-id iri`` on ``sub``."""
    p = sub.add_parser(
        "iri",
        help="IRI and ISO 8608 class per road segment of a profile CSV",
        description="IRI (ASTM E1926), HRI and ISO 8608 class per segment of a "
        "profile CSV with distance_m and elevation_m, or "
        "left_m,right_m (optionally avg_m).",
    )
    p.add_argument(
        "profile",
        metavar="PROFILE.csv",
        help="profile CSV (distance_m and elevation_m or left_m,right_m)",
    )
    _add_band(p)
    p.add_argument(
        "--out", metavar="SEGMENTS.csv", help="write the segment table here instead of printing it"
    )
    p.set_defaults(handler=run_iri)


def run_iri(args: argparse.Namespace) -> int:
    """Print (or write) the IRI, HRI and ISO class of every segment; return 0."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", roughness.RoughnessWarning)
        table = profile_csv.read_profile_csv(args.profile)
        tracks = table.index_tracks()  # the axle average alone when left/right were not separated
        segments = roughness.segment_roughness(
            table.distance_m, tracks, args.segment_m, tuple(args.band_m)
        )
        whole = roughness.whole_profile_iri(table.distance_m, tracks)
    warn("iri", (w.message for w in caught))
    if not table.tracks_separable:
        print(
            "road-id iri: note: left_m and right_m are the axle average (tracks not separated "
            "without roll): HRI only",
            file=sys.stderr,
        )
    print("whole-profile IRI (m/km): " + ", ".join(f"{k} {v:.4f}" for k, v in whole.items()))
    if args.out:
        path = profile_csv.write_segments_csv(args.out, segments)
        print(f"{len(segments)} segment rows written to {path}")
        return 0
    cols = profile_csv.SEGMENT_COLUMNS
    rows = [profile_csv.format_segment_row(s) for s in segments]
    widths = [
        max(len(c), *(len(r[i]) for r in rows)) if rows else len(c) for i, c in enumerate(cols)
    ]
    print("  ".join(c.rjust(w) for c, w in zip(cols, widths)))
    for r in rows:
        print("  ".join(v.rjust(w) for v, w in zip(r, widths)))
    return 0


def add_report(sub: argparse._SubParsersAction) -> None:
    """Register ``road-id report`` on ``sub``."""
    p = sub.add_parser(
        "report",
        help="plots, segment table and an HTML page for a bag or CSV",
        description="Write PNG plots, segment CSVs and a self-contained index.html "
        "for an identified profile CSV (distance_m,left_m,right_m,avg_m "
        "and optional truth_left_m,truth_right_m,truth_avg_m; or "
        "elevation_m and truth_elevation_m) or a bag.",
    )
    p.add_argument("input", metavar="INPUT", help="profile CSV (an identify output) or a bag")
    p.add_argument(
        "--out", required=True, metavar="DIR", help="folder for the report (created if missing)"
    )
    _add_band(p)
    p.add_argument("--title", help="page title (default: the input file name)")
    p.add_argument(
        "--vehicle",
        help="vehicle YAML the profile was identified with; a fitted one "
        "(road-id calibrate) lists its fitted parameters",
    )
    p.set_defaults(handler=run_report)


def run_report(args: argparse.Namespace) -> int:
    """Write the plots, segment CSVs and HTML page of a profile or a bag; return 0."""
    band = tuple(args.band_m)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", roughness.RoughnessWarning)
        data = (
            report_input_from_bag(args.input)
            if Path(args.input).is_dir()
            else report.load_report_input(args.input)
        )
        segments = roughness.segment_roughness(
            data.distance_m, data.estimate, args.segment_m, band
        )
        truth_segments = (
            roughness.segment_roughness(data.distance_m, data.truth, args.segment_m, band)
            if data.truth
            else None
        )
        meta = {
            "input": data.source,
            "segment_m": f"{args.segment_m:g}",
            "ISO 8608 fit band (m)": f"{band[0]:g}-{band[1]:g}",
            "length (m)": f"{data.distance_m[-1] - data.distance_m[0]:.2f}",
        }
        if args.vehicle:
            meta.update({"vehicle": args.vehicle, **calibration_meta(args.vehicle)})
        title = args.title or f"Road roughness report: {Path(data.source).name}"
        index = report.write_report(
            args.out,
            data.distance_m,
            data.estimate,
            data.truth,
            segments,
            title,
            meta,
            truth_segments=truth_segments,
            band_wavelength_m=band,
        )
    warn("report", (w.message for w in caught))
    print(f"report written to {index}")
    return 0


def report_input_from_bag(bag_dir: str | Path, dx_m: float = 0.1) -> report.ReportInput:
    """Read a bag's live profile (and its band-limited truth) onto a uniform grid, for reports."""
    live = read_profile_topic(bag_dir, PROFILE_TOPIC)
    if live is None:
        raise UserError(
            f"{bag_dir}: no {PROFILE_TOPIC} recorded; run "
            f"'road-id identify {bag_dir} --out est.csv' and report on est.csv"
        )
    grid = np.arange(live.distance_m[0], live.distance_m[-1], dx_m)
    left, right = (
        np.interp(grid, live.distance_m, live.left_m),
        np.interp(grid, live.distance_m, live.right_m),
    )
    separable = not np.allclose(left, right)
    estimate = {"left": left, "right": right} if separable else {"avg": left}
    truth = None
    raw = read_profile_topic(bag_dir, TRUTH_TOPIC)
    if raw is not None:
        g, _, band = truth_on_grid(raw)
        t_left, t_right = np.interp(grid, g, band[:, 0]), np.interp(grid, g, band[:, 1])
        truth = (
            {"left": t_left, "right": t_right} if separable else {"avg": 0.5 * (t_left + t_right)}
        )
    return report.ReportInput(source=str(bag_dir), distance_m=grid, estimate=estimate, truth=truth)
