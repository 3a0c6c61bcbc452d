"""The ``road_identifier`` node's identification worker, and its flush when the input stops.

A mixin of :class:`road_id.nodes.road_identifier.RoadIdentifier`. Message callbacks only queue
samples; a worker thread converts and identifies them, so a callback never waits for an update.

The identifier publishes its road a latency behind the input (about 12 s for the smoother-based
default). When the input stops (a bag ends, a sensor dies) that road would wait for the next
sample or for the node to stop; a launch stopping the recorder with it could lose it. Once no
input has come for ``idle_flush_s`` (wall clock), the node resets as after a long gap: the road
it still holds is published (:meth:`RoadIdentifier._reset_state`) and input that comes later
starts a new record.
"""

from __future__ import annotations

import queue
import threading
import time


class IdentifierWorker:
    """Worker thread and idle flush of the road identifier node."""

    def start_worker(self) -> None:
        """Identify in a worker thread: message callbacks only queue samples (a few microseconds).

        They never wait for a sliding-window update (10-20 ms every 0.25 s).
        """
        self._work = queue.SimpleQueue()
        self._worker = threading.Thread(
            target=self._run_worker, name="road_identifier-worker", daemon=True
        )
        self._worker.start()

    def stop_worker(self, timeout_s: float = 5.0) -> None:
        """Identify what is queued (up to ``timeout_s``), then end the worker: before teardown."""
        if self._work is not None:
            self._flush_batch()
            self._work.put(("stop", None, None))
            self._worker.join(timeout_s)
            self._work = None
        self._publish_tail()
        self.stop_calibration()

    def _run_worker(self) -> None:
        while True:
            kind, arr, odom = self._work.get()
            if kind == "stop":
                return
            try:
                if kind == "reset":
                    self._reset_state()
                else:
                    self._identify(arr, odom)
            except Exception as exc:  # keep identifying; logged and diagnosed, never silent
                self.counts["errors"] += 1
                self.last_error = f"{type(exc).__name__}: {exc}"
                self.get_logger().error(
                    f"identification failed on a block of {len(arr)} samples: {exc!r}"
                )

    def mark_input(self) -> None:
        """Note that a sample arrived now (for :meth:`check_idle`)."""
        self.last_input_wall = time.monotonic()
        self._idle_flushed = False

    def check_idle(self, now: float | None = None) -> bool:
        """Publish the road held once no input came for ``idle_flush_s``; True when it did.

        ``now``: monotonic time (s), default the clock's. Once per silence; 0 disables it.
        """
        idle = float(self.p["idle_flush_s"])
        if idle <= 0 or self.last_input_wall is None or self._idle_flushed:
            return False
        if (time.monotonic() if now is None else now) - self.last_input_wall < idle:
            return False
        self._idle_flushed = True
        self._reset(f"no input for {idle:g} s: publishing the road it held")
        return True
