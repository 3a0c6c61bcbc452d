"""Trained-model files: a versioned ``.npz`` of plain arrays, loaded with ``allow_pickle=False``.

Layout: ``schema`` (int), ``meta_json`` (a JSON string: method, training spec, vehicle digest and
name, band, rates, window, training seeds) and the estimator's arrays. Loading validates the
schema, the method, every array the method needs and, when a vehicle is given, that the model
was trained for it; any failure is a :class:`~road_id.errors.UserError` that says what is wrong.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from road_id.errors import UserError
from road_id.identification.estimators import PAPER_FEATURES, PLAIN_WINDOW
from road_id.identification.features import FeatureConfig
from road_id.identification.registry import learned_entry, learned_names
from road_id.identification.training import TrainedModel, TrainingSpec
from road_id.model.vehicle import Vehicle

SCHEMA = 1


def save_model(model: TrainedModel, path: str | Path) -> Path:
    """Write ``model`` to ``path`` (``.npz`` appended when missing)."""
    path = Path(path)
    if path.suffix != ".npz":
        path = path.with_suffix(path.suffix + ".npz")
    cfg = model.config
    meta = {
        "method": model.method,
        "spec": model.spec.as_dict(),
        "vehicle_digest": model.vehicle_digest,
        "vehicle_name": model.vehicle_name,
        "seeds": model.seeds,
        "features": {
            "rate_hz": cfg.rate_hz,
            "window_s": list(cfg.window_s),
            "tap_step": cfg.tap_step,
            "use_roll": cfg.use_roll,
        },
    }
    arrays = model.estimator.to_arrays()
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(
        path, schema=np.array(SCHEMA), meta_json=np.array(json.dumps(meta)), **arrays
    )
    return path


def _spec_from(d: dict) -> TrainingSpec:
    d = dict(d)
    for key in ("speeds_kmh", "classes", "window_s", "band_m"):
        d[key] = tuple(d[key])
    d["lift_off"] = tuple((float(u), str(c)) for u, c in d.get("lift_off", ()))
    return TrainingSpec(**d)


def load_model(path: str | Path, vehicle: Vehicle | None = None) -> TrainedModel:
    """Read and validate a model file.

    With ``vehicle``, a model trained for another vehicle is refused (UserError).
    """
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except FileNotFoundError:
        raise UserError(f"model file {path} does not exist") from None
    except IsADirectoryError:
        raise UserError(f"{path} is a folder, not a model file") from None
    # Damaged bytes fail anywhere in zipfile, zlib or numpy's header parser (zlib.error,
    # tokenize.TokenError, SyntaxError, ...): every failure to decode the file means the same.
    except Exception as exc:
        raise UserError(
            f"{path} is not a readable road_id model file (corrupt or truncated?): "
            f"{type(exc).__name__}: {exc}"
        ) from None
    if "schema" not in arrays or "meta_json" not in arrays:
        raise UserError(f"{path} is not a road_id model file (no schema/meta_json)")
    try:
        schema = int(arrays.pop("schema"))
    except (TypeError, ValueError, OverflowError):
        raise UserError(f"{path}: the model schema is not an integer") from None
    if schema != SCHEMA:
        raise UserError(
            f"{path}: model schema {schema} is not supported "
            f"(this road_id reads schema {SCHEMA}); "
            "retrain with 'road-id train'"
        )
    try:
        meta = json.loads(str(arrays.pop("meta_json")))
        method = meta["method"]
        spec = _spec_from(meta["spec"])
        f = meta["features"]
        digest, name = str(meta["vehicle_digest"]), str(meta["vehicle_name"])
        config = FeatureConfig(
            rate_hz=float(f["rate_hz"]),
            window_s=tuple(f["window_s"]),
            tap_step=int(f["tap_step"]),
            use_roll=bool(f["use_roll"]),
        )
    except (KeyError, TypeError, ValueError, AttributeError, UserError) as exc:
        raise UserError(f"{path}: model metadata is invalid: {exc}") from None
    if method not in learned_names():
        raise UserError(f"{path}: unknown method {method!r} (known: {', '.join(learned_names())})")
    # IMU models are tied to the IMU pose too; body models to the dynamics (or, as written before
    # the pose was split off, to both).
    accepted = {vehicle.digest(include_imu=True)} if vehicle is not None else set()
    if vehicle is not None and spec.source != "imu":
        accepted.add(vehicle.digest(include_imu=False))
    if vehicle is not None and digest not in accepted:
        ours = vehicle.digest(include_imu=spec.source == "imu")
        raise UserError(
            f"{path} was trained for vehicle '{name}' ({digest}), "
            f"not for '{vehicle.name}' ({ours})"
            + (
                "; an IMU model is also tied to imu.position_m and imu.orientation_rpy_rad"
                if spec.source == "imu"
                else ""
            )
            + "; retrain with 'road-id train --vehicle ...'"
        )
    # A trained model holds only finite numbers: a NaN weight would make every estimate NaN.
    for key, array in arrays.items():
        if array.dtype.kind in "fc" and not np.all(np.isfinite(array)):
            raise UserError(f"{path}: model array {key} holds NaN/Inf (corrupt file?)")
    try:
        seeds = [int(x) for x in meta.get("seeds", [])]
        estimator = learned_entry(method).estimator.from_arrays(config, arrays)
    except (KeyError, ValueError, TypeError, IndexError) as exc:
        raise UserError(f"{path}: model arrays are invalid for method {method}: {exc}") from None
    return TrainedModel(
        spec=spec,
        estimator=estimator,
        vehicle_digest=digest,
        vehicle_name=name,
        seeds=seeds,
    )


__all__ = ["SCHEMA", "load_model", "save_model", "PAPER_FEATURES", "PLAIN_WINDOW"]
