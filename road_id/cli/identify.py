"""``road-id identify``: the road profile of a recorded drive (CSV or bag)."""

from __future__ import annotations

import argparse
import sys

from road_id.cli.calibrate import calibrated_vehicle
from road_id.cli.common import add_vehicle, output_path, progress_bar, vehicle_arg, warn
from road_id.cli.inputs import identify_file
from road_id.errors import UserError
from road_id.identification import registry
from road_id.io.estimate_csv import write_estimate_csv
from road_id.io.route import read_route


def add(sub: argparse._SubParsersAction) -> None:
    """Register ``road-id identify`` on ``sub``."""
    p = sub.add_parser(
        "identify",
        help="estimate the road profile from a recorded drive",
        description="Estimate the band-limited front-track profile from a drive CSV "
        "(body or IMU layout, see road_id.io.drive_csv) or a bag "
        "directory.",
    )
    p.add_argument("input", help="drive CSV or rosbag2 directory")
    p.add_argument(
        "--model", help="model file from 'road-id train' (default: the packaged default model)"
    )
    p.add_argument(
        "--method",
        choices=registry.names(),
        default=None,
        help=f"identifier (default {registry.DEFAULT}, or the model's method)",
    )
    add_vehicle(p)
    p.add_argument("--dx-m", type=float, default=0.1, help="output grid spacing (default 0.1 m)")
    roll = p.add_mutually_exclusive_group()
    roll.add_argument(
        "--roll",
        dest="roll",
        action="store_true",
        default=None,
        help="use roll: separates the left and right tracks (needs roll in the "
        "input; the default roll model is trained on first use)",
    )
    roll.add_argument("--no-roll", dest="roll", action="store_false", help="ignore roll")
    p.add_argument(
        "--calibrate",
        action="store_true",
        help="fit the car to this drive first (road-id calibrate) and identify on the "
        "fitted car; a learned default model is trained for it on first use",
    )
    p.add_argument(
        "--route",
        metavar="ROUTE.geojson|default",
        help="the route the drive follows: positions from the drive's GPS fixes are snapped onto "
        "it and a route_m column is written (without it: a local fit of the fixes)",
    )
    p.add_argument("--out", required=True, help="estimate CSV")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Identify the drive in ``args`` and write the estimate CSV to ``--out``; return 0."""
    if not 0 < args.dx_m <= 1.0:
        raise UserError("--dx-m must be > 0 and at most 1 m")
    out = output_path(args.out)
    vehicle = vehicle_arg(args.vehicle)
    route = read_route(args.route) if args.route else None
    if args.calibrate:
        vehicle = calibrated_vehicle(args.input, vehicle, args.model is not None)
    with progress_bar(0, "training the default model (first use)", "steps") as bar:

        def progress(message: str) -> None:
            bar.update(1)
            bar.set_postfix_str(message)

        result = identify_file(
            args.input,
            vehicle,
            model_path=args.model,
            method=args.method,
            use_roll=args.roll,
            dx_m=args.dx_m,
            progress=progress,
            route=route,
        )
    est = result.estimate
    write_estimate_csv(out, est, result.truth, result.positions)
    layout = (
        "left/right separated"
        if est.tracks_separable
        else "axle average; tracks not separable without roll"
    )
    print(
        f"{est.method}: {len(est)} points over "
        f"{est.distance_m[-1] - est.distance_m[0]:.1f} m ({layout}) -> {out}"
    )
    if result.positions is not None:
        placed = int(result.positions.placed.sum())
        how = f"snapped onto route {route.name}" if route is not None else "local fit"
        print(f"  position: {placed} of {len(est)} points placed from GPS fixes ({how})")
    warn("identify", result.warnings)
    for track, sc in result.scores.items():
        print(
            f"  vs truth ({track}, {result.band_m[0]:g}-{result.band_m[1]:g} m band): "
            f"relative RMS error {sc.relative_rms_error:.3f}, correlation {sc.correlation:.3f}"
        )
    sys.stdout.flush()
    return 0
