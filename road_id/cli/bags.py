"""``road-id play`` and ``road-id bag info|recover``: recorded bags."""

from __future__ import annotations

import argparse
from pathlib import Path

from road_id.io.bags import bag_info, recover_bag
from road_id.nodes.bag_player import PlayOptions, run_player


def add_play(sub: argparse._SubParsersAction) -> None:
    """Register ``road-id play`` on ``sub``."""
    p = sub.add_parser(
        "play",
        help="publish a recorded bag with its original timing",
        description="Publish every message of a rosbag2 bag as recorded, at its "
        "original relative timing scaled by --rate (Ctrl-C stops).",
    )
    p.add_argument("bag", metavar="BAG", help="bag directory (rosbag2, MCAP)")
    p.add_argument("--rate", type=float, default=1.0, help="speed factor (default 1.0)")
    p.add_argument("--loop", action="store_true", help="play again from the start at the end")
    p.add_argument(
        "--topics",
        nargs="+",
        metavar="T",
        default=(),
        help="play only these topics (default: all)",
    )
    p.add_argument(
        "--clock",
        action="store_true",
        help="publish /clock with the bag time (for use_sim_time nodes)",
    )
    p.add_argument(
        "--clock-rate",
        type=float,
        default=100.0,
        metavar="HZ",
        help="/clock rate with --clock (default 100; 0 = with every message)",
    )
    p.add_argument(
        "--start-offset",
        type=float,
        default=0.0,
        metavar="S",
        help="skip the first S seconds of the bag",
    )
    p.add_argument(
        "--delay",
        type=float,
        default=0.5,
        metavar="S",
        help="wait S seconds for subscribers to connect before playing (default 0.5)",
    )
    p.add_argument(
        "--wait-for-subscribers",
        type=int,
        default=0,
        metavar="N",
        help="wait (up to 30 s) until every played topic has N subscribers",
    )
    p.add_argument(
        "--qos-depth",
        type=int,
        default=100,
        help="publisher history depth (deeper keeps reliable subscribers lossless at high rates)",
    )
    p.set_defaults(handler=run_play)


def run_play(args: argparse.Namespace) -> int:
    """Publish the bag given in ``args`` and print what was played; return 0."""
    options = PlayOptions(
        Path(args.bag),
        rate=args.rate,
        loop=args.loop,
        topics=tuple(args.topics),
        clock=args.clock,
        clock_rate_hz=args.clock_rate,
        start_offset_s=args.start_offset,
        delay_s=args.delay,
        qos_depth=args.qos_depth,
        wait_for_subscribers=args.wait_for_subscribers,
    )
    stats = run_player(options.validate(), args=[])
    counts = ", ".join(f"{t}: {n}" for t, n in sorted(stats.published.items()))
    print(
        f"played {stats.message_count} messages ({counts}) in {stats.wall_s:.3f} s"
        + (f", {stats.clock_messages} /clock" if args.clock else "")
        + (" - stopped" if stats.stopped else "")
    )
    return 0


def add_bag(sub: argparse._SubParsersAction) -> None:
    """Register ``road-id bag info|recover`` on ``sub``."""
    p = sub.add_parser("bag", help="bag utilities: info, recover")
    actions = p.add_subparsers(dest="bag_action", required=True, metavar="ACTION")
    info = actions.add_parser("info", help="topics, types, counts and duration of a bag")
    info.add_argument("dir", metavar="DIR", help="bag directory")
    info.set_defaults(handler=run_bag_info)
    rec = actions.add_parser(
        "recover",
        help="restore a bag left unfinished by a crash",
        description="Rewrite every damaged MCAP file of the bag from its "
        "complete chunks and write a fresh metadata.yaml. "
        "Damaged originals are kept as <file>.mcap.orig.",
    )
    rec.add_argument("dir", metavar="DIR", help="bag directory")
    rec.add_argument(
        "--no-backup",
        action="store_true",
        help="delete the damaged originals after a successful rewrite",
    )
    rec.set_defaults(handler=run_bag_recover)


def run_bag_info(args: argparse.Namespace) -> int:
    """Print the topics, types, counts and duration of the bag in ``args``; return 0."""
    print(bag_info(args.dir).format())
    return 0


def run_bag_recover(args: argparse.Namespace) -> int:
    """Rewrite the damaged files of the bag in ``args`` and print what was done; return 0."""
    report = recover_bag(args.dir, keep_backup=not args.no_backup)
    print(report.format())
    return 0
