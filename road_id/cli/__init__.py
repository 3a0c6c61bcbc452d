"""The ``road-id`` command line: offline work on drives, models, profiles and bags.

One module per command group; each has ``add(subparsers)`` and a handler ``run(args) -> int``
that turns arguments into calls on the core and prints results. User errors raise
:class:`road_id.errors.UserError`; :func:`main` prints them without a traceback and exits 2.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from road_id.cli import (
    bags,
    batch,
    calibrate,
    demo,
    evaluate,
    identify,
    map,
    roughness,
    simulate,
    train,
)
from road_id.errors import UserError

COMMANDS = (
    simulate.add,
    train.add,
    identify.add,
    evaluate.add,
    roughness.add_iri,
    roughness.add_report,
    bags.add_play,
    bags.add_bag,
    demo.add,
    calibrate.add,
    batch.add,
    map.add,
)


def build_parser() -> argparse.ArgumentParser:
    """Build the ``road-id`` parser with one subcommand per entry of :data:`COMMANDS`."""
    parser = argparse.ArgumentParser(prog="road-id", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in COMMANDS:
        add(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``road-id`` on ``argv`` (default: sys.argv); return the exit status.

    A :class:`~road_id.errors.UserError` is printed as one line on stderr (status 2).
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.handler(args) or 0)
    except UserError as exc:
        print(f"road-id {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"road-id {args.command}: interrupted", file=sys.stderr)
        return 130
