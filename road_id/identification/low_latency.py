"""``grnn-lowlatency``: the default GRNN's design with a short look-ahead, for live use.

The same two stages as ``grnn`` (speed-interpolated ridge filters, then a GRNN correction:
:class:`~road_id.identification.estimators.ProjectedGRNN`), trained on a window that reaches
only :data:`LOOKAHEAD_S` past the estimate time instead of 3 s, so a point is published about
1.1 s after the front axle passed it. Shorter look-aheads cost accuracy fast: the band-limited
target is itself a zero-phase filter of the road. Figures: docs/identifiers/grnn-lowlatency.md.
"""

from __future__ import annotations

from typing import ClassVar

from road_id.identification.estimators import ProjectedGRNN

LOOKAHEAD_S = 1.0
HISTORY_S = 3.0


class LowLatencyGRNN(ProjectedGRNN):
    """:class:`ProjectedGRNN` trained on a (-3 s, +0.3 s) window."""

    method = "grnn-lowlatency"
    training_defaults: ClassVar[dict] = {"window_s": (-HISTORY_S, LOOKAHEAD_S)}
