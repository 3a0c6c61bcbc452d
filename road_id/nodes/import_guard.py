"""A stop signal while a node process is still importing ends it quietly with exit 0.

Importing a node (rclpy, numpy, scipy, the core) takes about a second before
:func:`road_id.nodes.startup.run_node` installs its own handlers; a Ctrl-C in that second used to
end in a ``KeyboardInterrupt`` traceback from deep inside an import, and SIGTERM in exit -15.
``road_id/nodes/__init__.py`` is the first road_id code a node process runs (both as
``<prefix>/lib/road_id/<name>`` and as ``python -m road_id.nodes.<name>``), so it calls
:func:`guard_node_imports`, which installs the handlers only when this process was started to run
a node: a program that merely imports ``road_id.nodes`` (tests, the CLI) keeps its own.
Standard library only, so that it is in place before anything heavy is imported.
"""

from __future__ import annotations

import os
import signal
import sys
from collections.abc import Sequence
from typing import Any

NODE_NAMES = ("vehicle_simulator", "road_identifier", "bag_recorder", "bag_player")
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def node_of_command(argv0: str, orig_argv: Sequence[str]) -> str | None:
    """Return the node this command line runs (``<dir>/<node>`` or ``-m road_id.nodes.<node>``).

    ``argv0`` is ``sys.argv[0]``, ``orig_argv`` the interpreter's own command line
    (``sys.orig_argv``); None when the process runs something else.
    """
    name = os.path.basename(argv0)
    if name in NODE_NAMES:
        return name
    for flag, module in zip(orig_argv, orig_argv[1:]):
        if flag == "-m" and module.startswith("road_id.nodes."):
            node = module.rsplit(".", 1)[1]
            return node if node in NODE_NAMES else None
    return None


def _quiet_exit(signum: int, _frame: Any) -> None:
    print(
        f"{signal.Signals(signum).name} while starting up: stopped before the node ran",
        file=sys.stderr,
        flush=True,
    )
    raise SystemExit(0)


def guard_node_imports() -> bool:
    """In a node process, make SIGINT/SIGTERM end start-up with exit 0; True if installed."""
    if node_of_command(sys.argv[0] if sys.argv else "", getattr(sys, "orig_argv", ())) is None:
        return False
    for sig in STOP_SIGNALS:
        signal.signal(sig, _quiet_exit)
    return True
