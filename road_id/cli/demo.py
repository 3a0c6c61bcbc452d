"""``road-id demo``: the whole pipeline on the default car and road (see road_id.cli.demo_run)."""

from __future__ import annotations

import argparse
from pathlib import Path

from road_id.cli.demo_run import DemoConfig, run_demo
from road_id.errors import UserError
from road_id.identification import registry
from road_id.model.iso8608 import class_gd_n0


def add(sub: argparse._SubParsersAction) -> None:
    """Register ``road-id demo`` on ``sub``."""
    p = sub.add_parser(
        "demo",
        help="run the whole pipeline on the default car and road",
        description="Train the default model if missing, start bag_recorder, road_identifier and "
        "vehicle_simulator as separate processes, drive the micro car, then score the "
        "live profile against the truth and write a report next to the bag.",
    )
    p.add_argument("--length-m", type=float, default=2000.0)
    p.add_argument("--speed-kmh", type=float, default=80.0)
    p.add_argument("--road-class", default="C")
    p.add_argument("--seed", type=int, default=2026)
    p.add_argument(
        "--time-scale", type=float, default=2.0, help="simulated time per wall time (default 2)"
    )
    p.add_argument(
        "--bags-dir", default="bags", help="where the bag, logs and report go (default ./bags)"
    )
    p.add_argument("--name", default="", help="bag name (default demo_<UTC time>)")
    p.add_argument(
        "--compression", choices=("none", "zstd"), default="none", help="MCAP chunk compression"
    )
    p.add_argument(
        "--method",
        choices=registry.names(),
        default=registry.DEFAULT,
        help=f"the live identifier's method (default {registry.DEFAULT})",
    )
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Check the options in ``args`` and run :func:`~road_id.cli.demo_run.run_demo`; return 0."""
    class_gd_n0(args.road_class)
    if not (args.length_m > 100 and args.speed_kmh > 0 and args.time_scale > 0):
        raise UserError("--length-m must exceed 100 m; --speed-kmh and --time-scale must be > 0")
    run_demo(
        DemoConfig(
            length_m=args.length_m,
            speed_kmh=args.speed_kmh,
            road_class=args.road_class.upper(),
            seed=args.seed,
            time_scale=args.time_scale,
            bags_dir=Path(args.bags_dir),
            name=args.name,
            compression=args.compression,
            method=args.method,
        )
    )
    return 0
