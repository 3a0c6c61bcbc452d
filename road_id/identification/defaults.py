"""The default models: trained on first use for the given vehicle and input, then cached.

A model is trained on what it will see: body accelerations for body-layout inputs, simulated
IMU signals (specific force and gyro rates with their noise, at the vehicle's IMU pose) for IMU
inputs. Cache files live in :func:`road_id.resources.cache_dir` and are named by method, roll,
source, vehicle digest (with the IMU pose for IMU models) and model schema, so a changed vehicle
file, a moved or turned IMU, or a new schema trains afresh; ``--model`` bypasses all this.
"""
from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from road_id.identification.model_file import SCHEMA, load_model, save_model
from road_id.identification.training import TrainedModel, TrainingSpec, train
from road_id.resources import cache_dir
from road_id.model.vehicle import Vehicle


def default_model_path(vehicle: Vehicle, method: str = "grnn", use_roll: bool = False,
                       source: str = "body") -> Path:
    roll = "roll" if use_roll else "noroll"
    digest = vehicle.digest(include_imu=source == "imu")
    tag = "" if source == "body" else f"-{source}"
    return cache_dir() / "models" / f"{method}-{roll}{tag}-{digest}-s{SCHEMA}.npz"


def default_model(vehicle: Vehicle, method: str = "grnn", use_roll: bool = False,
                  progress: Callable[[str], None] | None = None, source: str = "body") -> TrainedModel:
    """Load the cached default model for this vehicle and input ``source`` ('body' or 'imu'),
    training (and caching) it when missing; ``progress`` hears of each training step."""
    path = default_model_path(vehicle, method, use_roll, source)
    if path.is_file():
        return load_model(path, vehicle)
    model = train(vehicle, TrainingSpec(method=method, use_roll=use_roll, source=source), progress=progress)
    tmp = path.with_name(path.name + ".tmp.npz")
    save_model(model, tmp)
    tmp.replace(path)  # atomic: a crash mid-write never leaves a truncated cache entry
    return model
