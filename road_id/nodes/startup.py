"""How every road_id node's ``main`` starts and stops: orderly on SIGINT and SIGTERM, exit 0.

rclpy's own signal handlers shut the context down from a separate thread the moment a signal
arrives, while the node may still be publishing (``RCLError: publisher's context is invalid``),
identifying in its worker, or inside an executor (``RuntimeError``/abort in ``spin_once``).
So :func:`run_node` initialises rclpy with ``SignalHandlerOptions.NO`` and installs Python
handlers that only *request* a stop; the node's loop ends, then teardown runs in order
(the node's own threads, the executor, the node, the context). ``ros2 launch`` sends SIGINT
(and SIGTERM after its timeout); a terminal's Ctrl-C sends SIGINT to the whole group as well,
so a second signal is harmless.

A signal while the node is still being built (a default model may be trained on first use)
ends start-up at once with exit 0.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

import rclpy
from rclpy.signals import SignalHandlerOptions

from road_id.errors import UserError

N = TypeVar("N")
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class _StartupInterrupted(BaseException):
    """A stop signal arrived while the node was still being built.

    A BaseException, like KeyboardInterrupt: no ``except Exception`` in start-up code swallows it.
    """


class StopRequest:
    """Set by SIGINT or SIGTERM; the node's loop polls or waits on it."""

    def __init__(self) -> None:
        self.event = threading.Event()
        self.signal_name: str | None = None
        self._armed = False
        self._callbacks: list[Callable[[], None]] = []
        self._previous: dict[int, Any] = {}

    def install(self) -> None:
        """Handle the stop signals here, keeping the previous handlers for :meth:`restore`."""
        self._previous = {s: signal.signal(s, self._on_signal) for s in STOP_SIGNALS}

    def restore(self) -> None:
        """Put back the signal handlers that :meth:`install` replaced."""
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous = {}

    def arm(self) -> None:
        """From now on a signal sets the event and runs the callbacks, not ending start-up."""
        self._armed = True
        if self.event.is_set():
            raise _StartupInterrupted

    def on_stop(self, callback: Callable[[], None]) -> None:
        """Call ``callback`` (main thread, from the signal handler) when a stop is requested."""
        self._callbacks.append(callback)

    def is_set(self) -> bool:
        """Tell whether a stop was requested."""
        return self.event.is_set()

    def wait(self, timeout_s: float) -> bool:
        """Wait up to ``timeout_s`` (s) for a stop; True if one was requested."""
        return self.event.wait(timeout_s)

    def set(self) -> None:
        """Request a stop and run the callbacks."""
        self.event.set()
        for callback in self._callbacks:
            callback()

    def _on_signal(self, signum: int, _frame: Any) -> None:
        self.signal_name = signal.Signals(signum).name
        self.set()
        if not self._armed:
            raise _StartupInterrupted


def run_node(
    factory: Callable[[], N], args: Sequence[str] | None, spin: Callable[[N, StopRequest], None]
) -> int:
    """Init rclpy, build the node, ``spin(node, stop)`` until it returns, then tear down in order.

    Returns the process exit code: 0 after a normal end or a stop signal, 2 with the reason
    printed when the node refuses its parameters (:class:`UserError`).
    """
    stop = StopRequest()
    stop.install()
    try:
        rclpy.init(
            args=list(args) if args is not None else None,
            signal_handler_options=SignalHandlerOptions.NO,
        )
        try:
            node = factory()
        except UserError as exc:
            print(exc, flush=True)
            return 2
        try:
            stop.arm()
            spin(node, stop)
        finally:
            node.destroy_node()
        return 0
    except _StartupInterrupted:
        return 0
    finally:
        rclpy.try_shutdown()
        stop.restore()
