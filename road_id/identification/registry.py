"""The one list of road identifiers.

CLI choices, node parameters, training, model files, ``evaluate`` and the docs all read it;
nothing outside this module branches on a method name.

Two kinds of entry:

* learned: ``estimator`` is a class with ``fit(TrainingDrives)``, ``from_arrays(config, arrays)``,
  ``predict(Decimated, rows)``, ``to_arrays()``, ``config`` and the class flags
  ``separates_tracks`` and ``row_subset`` (see :mod:`road_id.identification.estimators`);
* model-based: ``make(vehicle, use_roll)`` returns an
  :class:`~road_id.identification.protocol.Identifier` directly.

Adding an identifier is one new module and one :class:`Entry` below (docs/identifiers/README.md).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from road_id.errors import UserError
from road_id.identification.estimators import PaperGRNN, ProjectedGRNN, SpeedRidge, WindowGRNN
from road_id.identification.low_latency import LowLatencyGRNN
from road_id.identification.model_based import KalmanIdentifier
from road_id.identification.protocol import Identifier
from road_id.identification.smoother_grnn import SmootherGRNN
from road_id.model.vehicle import Vehicle

DEFAULT = "grnn-smoother"


@dataclass(frozen=True)
class Entry:
    """One identifier: its name, a one-line summary, and how it is built."""

    name: str
    summary: str
    estimator: type | None = None  # learned: the estimator class
    make: Callable[[Vehicle, bool], Identifier] | None = None  # model-based: the factory
    raw_target: bool = False  # estimates the raw elevation (scored against it, as the paper)

    @property
    def learned(self) -> bool:
        """True for a trained identifier (one with an ``estimator`` class)."""
        return self.estimator is not None

    @property
    def separates_tracks(self) -> bool:
        """Whether, given roll, it estimates the left and right tracks separately."""
        return self.estimator.separates_tracks if self.learned else True


ENTRIES: tuple[Entry, ...] = (
    Entry(
        "grnn-smoother",
        "GRNN correction and learned sigma on the Kalman smoother's profile (default; any speed)",
        estimator=SmootherGRNN,
    ),
    Entry(
        "grnn",
        "GRNN over speed-interpolated window filters (+-3 s; uncertainty, OOD flag)",
        estimator=ProjectedGRNN,
    ),
    Entry(
        "ridge",
        "linear window filter (+-1.5 s) per training speed, interpolated in speed",
        estimator=SpeedRidge,
    ),
    Entry(
        "kalman",
        "Kalman filter and fixed-lag smoother on the 7-DOF car (no training)",
        make=KalmanIdentifier,
    ),
    Entry(
        "grnn-lowlatency",
        "the default GRNN on a window reaching 1 s ahead (live use: ~1.1 s latency)",
        estimator=LowLatencyGRNN,
    ),
    Entry(
        "grnn-window",
        "plain sliding-window GRNN (+-0.25 s normalised window)",
        estimator=WindowGRNN,
    ),
    Entry(
        "grnn-paper",
        "the paper's GRNN: instantaneous z5'', z7'' -> raw elevation (no skill)",
        estimator=PaperGRNN,
        raw_target=True,
    ),
)


def names() -> tuple[str, ...]:
    """Every identifier's name, the default first."""
    return tuple(e.name for e in ENTRIES)


def learned_names() -> tuple[str, ...]:
    """Return the names of the identifiers that are trained (and saved as model files)."""
    return tuple(e.name for e in ENTRIES if e.learned)


def entry(name: str) -> Entry:
    """Return the entry called ``name``; a UserError listing the choices otherwise."""
    for e in ENTRIES:
        if e.name == name:
            return e
    raise UserError(f"unknown identifier {name!r}; choose one of {', '.join(names())}")


def learned_entry(name: str) -> Entry:
    """Return the learned entry called ``name``; a UserError if unknown or not trained."""
    e = entry(name)
    if not e.learned:
        raise UserError(
            f"identifier {name!r} needs no training; trained ones: {', '.join(learned_names())}"
        )
    return e
