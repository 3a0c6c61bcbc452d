"""Helpers shared by the command handlers: progress bars, argument types, the vehicle."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from tqdm import tqdm

from road_id.errors import UserError
from road_id.identification.training import TrainedModel, TrainingSpec, planned_drives, train
from road_id.model.iso8608 import class_gd_n0
from road_id.model.vehicle import Vehicle, load_vehicle


def progress_bar(total: int, desc: str, unit: str = "it") -> tqdm:
    """Return a tqdm bar on stderr (silent when stderr is not a terminal)."""
    return tqdm(
        total=total,
        desc=desc,
        unit=unit,
        unit_scale=True,
        leave=False,
        file=sys.stderr,
        disable=None,
    )


def vehicle_arg(path: str | None) -> Vehicle:
    """Load the vehicle YAML given with --vehicle, or the paper's micro car."""
    return load_vehicle(path)


def add_vehicle(p: argparse.ArgumentParser) -> None:
    """Add the ``--vehicle`` option (vehicle YAML) to ``p``."""
    p.add_argument("--vehicle", help="vehicle YAML (default: the paper's micro car)")


def floats(text: str) -> tuple[float, ...]:
    """Comma-separated numbers, for argparse."""
    try:
        values = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated numbers, got {text!r}"
        ) from None
    if not values:
        raise argparse.ArgumentTypeError("expected at least one number")
    return values


def classes(text: str) -> tuple[str, ...]:
    """Comma-separated ISO 8608 class names, for argparse."""
    names = tuple(v.strip().upper() for v in text.split(",") if v.strip())
    for name in names:
        try:
            class_gd_n0(name)
        except UserError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
    return names


@contextmanager
def training_bar(spec: TrainingSpec) -> Iterator[Callable[[str], None]]:
    """Yield a progress callback for training ``spec``: a bar counting the simulated drives."""
    with progress_bar(planned_drives(spec), f"train {spec.method}", "drives") as bar:

        def progress(message: str) -> None:
            if message.startswith("simulating"):
                bar.update(1)
            bar.set_postfix_str(message)

        yield progress


def train_with_progress(vehicle: Vehicle, spec: TrainingSpec) -> TrainedModel:
    """Train with a progress bar counting the simulated drives."""
    with training_bar(spec) as progress:
        return train(vehicle, spec, progress=progress)


def warn(command: str, messages) -> None:
    """Print each distinct warning once on stderr."""
    for text in dict.fromkeys(str(m) for m in messages):
        print(f"road-id {command}: warning: {text}", file=sys.stderr)


def output_path(path: str) -> str:
    """Return ``path`` once its folder exists (created if missing), before any work is done."""
    parent = Path(path).expanduser().resolve().parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"cannot write {path}: {exc.strerror}") from None
    if parent.exists() and not parent.is_dir():
        raise UserError(f"cannot write {path}: {parent} is not a folder")
    return path
