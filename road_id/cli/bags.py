"""``road-id play`` and ``road-id bag info|recover``: recorded bags."""

from __future__ import annotations

import argparse
from pathlib import Path

from road_id.io.bags import bag_info, recover_bag
from road_id.io.bags.copy import copy_bag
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
    """Publish the bag with its original timing; return 0."""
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
    """Register ``road-id bag info|recover|copy`` on ``sub``."""
    p = sub.add_parser("bag", help="bag utilities: info, recover, copy")
    actions = p.add_subparsers(dest="bag_action", required=True, metavar="ACTION")
    info = actions.add_parser(
        "info",
        help="topics, types, counts and duration of a bag",
        description="Print a bag's summary after checking every chunk "
        "(CRC); exit 1 when a chunk is damaged.",
    )
    info.add_argument("dir", metavar="DIR", help="bag directory")
    info.set_defaults(handler=run_bag_info)
    rec = actions.add_parser(
        "recover",
        help="restore a bag left unfinished by a crash",
        description="Rewrite every unfinished or damaged MCAP file of the "
        "bag from its good chunks and write a fresh "
        "metadata.yaml. Originals are kept as "
        "<file>.mcap.orig.",
    )
    rec.add_argument("dir", metavar="DIR", help="bag directory")
    rec.add_argument(
        "--no-backup",
        action="store_true",
        help="delete the damaged originals after a successful rewrite",
    )
    rec.set_defaults(handler=run_bag_recover)
    cp = actions.add_parser(
        "copy",
        help="copy a bag with this writer (chunk CRCs)",
        description="Copy every message of SRC into a new bag DST, one file "
        "per source file, chunks closed every second of log "
        "time, each with a CRC.",
    )
    cp.add_argument("src", metavar="SRC", help="bag directory to copy")
    cp.add_argument("dst", metavar="DST", help="new bag directory")
    cp.add_argument(
        "--compression",
        choices=("none", "zstd"),
        default=None,
        help="chunk compression (default: the source's)",
    )
    cp.set_defaults(handler=run_bag_copy)


def run_bag_info(args: argparse.Namespace) -> int:
    """Print the bag's summary; return 1 when a chunk is damaged, else 0."""
    info = bag_info(args.dir, verify=True)
    print(info.format())
    return 1 if info.damage else 0


def run_bag_copy(args: argparse.Namespace) -> int:
    """Copy the bag with this writer; return 0."""
    summary = copy_bag(args.src, args.dst, compression=args.compression)
    print(
        f"copied {summary.message_count} messages into {summary.path} "
        f"({len(summary.files)} file(s))"
    )
    return 0


def run_bag_recover(args: argparse.Namespace) -> int:
    """Restore an unfinished or damaged bag and print what was saved; return 0."""
    report = recover_bag(args.dir, keep_backup=not args.no_backup)
    print(report.format())
    return 0
