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

from road_id.identification import registry
from road_id.identification.model_file import SCHEMA, load_model, save_model
from road_id.identification.training import TrainedModel, TrainingSpec, train
from road_id.model.vehicle import Vehicle
from road_id.resources import cache_dir

# Streams are simulated for training at one of these rates: the fastest not above the input's
# (10 % tolerance), so a model sees the band and the noise density of what it will identify.
TRAINING_RATES_HZ = (100.0, 200.0, 400.0, 1000.0)


def training_rate_hz(input_rate_hz: float | None) -> float:
    """Return the simulated rate (Hz) of the default model for an input at ``input_rate_hz``.

    ``None`` means 1 kHz.
    """
    if input_rate_hz is None:
        return TRAINING_RATES_HZ[-1]
    fitting = [r for r in TRAINING_RATES_HZ if r <= 1.1 * input_rate_hz]
    return fitting[-1] if fitting else TRAINING_RATES_HZ[0]


def default_model_path(
    vehicle: Vehicle,
    method: str = registry.DEFAULT,
    use_roll: bool = False,
    source: str = "body",
    input_rate_hz: float | None = None,
) -> Path:
    """Return the cache path of the default model for this vehicle, method, roll, source, rate."""
    roll = "roll" if use_roll else "noroll"
    digest = vehicle.digest(include_imu=source == "imu")
    tag = "" if source == "body" else f"-{source}"
    rate = training_rate_hz(input_rate_hz)
    tag += "" if rate == TRAINING_RATES_HZ[-1] else f"-r{rate:g}"
    # An estimator whose features changed bumps its version: an older cache entry is not read.
    version = getattr(registry.learned_entry(method).estimator, "model_version", 1)
    tag += "" if version == 1 else f"-v{version}"
    return cache_dir() / "models" / f"{method}-{roll}{tag}-{digest}-s{SCHEMA}.npz"


def default_model(
    vehicle: Vehicle,
    method: str = registry.DEFAULT,
    use_roll: bool = False,
    progress: Callable[[str], None] | None = None,
    source: str = "body",
    input_rate_hz: float | None = None,
) -> TrainedModel:
    """Return the default model for this vehicle and input.

    ``source`` is 'body' or 'imu' (then at the vehicle's IMU pose), ``input_rate_hz`` the stream's
    nominal rate (picks the training rate).

    Loaded from the cache, or trained (``progress`` hears of each step) and cached when missing.
    """
    path = default_model_path(vehicle, method, use_roll, source, input_rate_hz)
    if path.is_file():
        return load_model(path, vehicle)
    spec = TrainingSpec.for_method(
        method,
        use_roll=use_roll,
        source=source,
        input_rate_hz=training_rate_hz(input_rate_hz),
    )
    model = train(vehicle, spec, progress=progress)
    tmp = path.with_name(path.name + ".tmp.npz")
    save_model(model, tmp)
    tmp.replace(path)  # atomic: a crash mid-write never leaves a truncated cache entry
    return model
