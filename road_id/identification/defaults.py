"""The packaged default models: trained on first use for the given vehicle, then cached.

Cache files live in :func:`road_id.resources.cache_dir` and are named by method, roll, vehicle
digest and model schema, so a changed vehicle file or a new schema trains afresh.
"""
from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from road_id.identification.model_file import SCHEMA, load_model, save_model
from road_id.identification.training import TrainedModel, TrainingSpec, train
from road_id.resources import cache_dir
from road_id.model.vehicle import Vehicle


def default_model_path(vehicle: Vehicle, method: str = "grnn", use_roll: bool = False) -> Path:
    roll = "roll" if use_roll else "noroll"
    return cache_dir() / "models" / f"{method}-{roll}-{vehicle.digest()}-s{SCHEMA}.npz"


def default_model(vehicle: Vehicle, method: str = "grnn", use_roll: bool = False,
                  progress: Callable[[str], None] | None = None) -> TrainedModel:
    """Load the cached default model, training (and caching) it when missing."""
    path = default_model_path(vehicle, method, use_roll)
    if path.is_file():
        return load_model(path, vehicle)
    model = train(vehicle, TrainingSpec(method=method, use_roll=use_roll), progress=progress)
    tmp = path.with_name(path.name + ".tmp.npz")
    save_model(model, tmp)
    tmp.replace(path)  # atomic: a crash mid-write never leaves a truncated cache entry
    return model
