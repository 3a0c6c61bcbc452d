"""``road-id train``: simulate training drives and fit a learned identifier."""

from __future__ import annotations

import argparse
from dataclasses import replace

from road_id.cli.common import (
    add_vehicle,
    classes,
    floats,
    output_path,
    train_with_progress,
    vehicle_arg,
)
from road_id.errors import UserError
from road_id.identification import registry
from road_id.identification.model_file import save_model
from road_id.identification.training import ENGINES, TrainingSpec
from road_id.model.multibody_mjcf import TYRE_MODELS


def add(sub: argparse._SubParsersAction) -> None:
    """Register ``road-id train`` on ``sub``."""
    p = sub.add_parser(
        "train",
        help="simulate training drives and fit an identifier model",
        description="Simulate drives over ISO roads with the vehicle model (training "
        "seeds only) and fit an identifier. Evaluate it with 'road-id "
        "evaluate' on held-out drives.",
    )
    add_vehicle(p)
    p.add_argument("--method", choices=registry.learned_names(), default=registry.DEFAULT)
    p.add_argument(
        "--speeds-kmh",
        type=floats,
        default=None,
        help="training speeds, e.g. 40,60,80,100,120 (default 40 to 120 every 10; "
        "grnn-smoother: 30 to 130 every 20)",
    )
    p.add_argument(
        "--classes", type=classes, default=None, help="ISO classes, e.g. B,C,D (default)"
    )
    p.add_argument(
        "--noise", type=float, default=0.05, help="training noise fraction (default 0.05)"
    )
    roll = p.add_mutually_exclusive_group()
    roll.add_argument(
        "--roll", dest="roll", action="store_true", help="use the roll channel (separates tracks)"
    )
    roll.add_argument(
        "--no-roll", dest="roll", action="store_false", help="bounce and pitch only (default)"
    )
    p.add_argument(
        "--length-m",
        type=float,
        default=None,
        help="length of each training drive (default 1500; grnn-smoother 600)",
    )
    p.add_argument(
        "--centres", type=int, default=None, help="clustered GRNN with this many k-means centres"
    )
    p.add_argument(
        "--source",
        choices=("body", "imu"),
        default="body",
        help="train on body accelerations or on IMU signals (at the vehicle YAML's IMU pose)",
    )
    p.add_argument(
        "--input-rate-hz",
        type=float,
        default=None,
        help="rate of the simulated training streams (default 1000; match the IMU's)",
    )
    p.add_argument(
        "--window-s",
        type=floats,
        default=None,
        help="window of a window-based identifier, BEFORE,AFTER in s around each estimate "
        "(e.g. --window-s=-3,1; AFTER is the look-ahead, the live latency)",
    )
    p.add_argument(
        "--engine",
        choices=ENGINES,
        default="linear",
        help="simulate the training drives with the 7-DOF 'linear' car (default) or the "
        "MuJoCo 'multibody' car",
    )
    p.add_argument(
        "--tyre-model",
        choices=TYRE_MODELS,
        default="point",
        help="multibody tyre: 'point' (bilateral, default) or 'lift_off' (can leave the road; "
        "lift-off happens on rough classes, D-E, at speed)",
    )
    p.add_argument("--out", required=True, help="model file (.npz)")
    p.set_defaults(handler=run, roll=False)


def _window(values: tuple[float, ...] | None) -> tuple[float, float] | None:
    if values is None:
        return None
    if len(values) != 2 or not all(abs(v) < 60.0 for v in values) or values[0] > values[1]:
        raise UserError(
            "--window-s takes BEFORE,AFTER in s, e.g. --window-s=-3,1 (each within +-60 s)"
        )
    return (values[0], values[1])


def run(args: argparse.Namespace) -> int:
    """Train the identifier described by ``args`` and save the model to ``--out``; return 0."""
    out = output_path(args.out)
    vehicle = vehicle_arg(args.vehicle)
    if args.centres is not None and args.centres < 1:
        raise UserError("--centres must be at least 1")
    if args.length_m is not None and not 0 < args.length_m < float("inf"):
        raise UserError("--length-m must be a finite number > 0")
    changes = {
        k: v
        for k, v in (
            ("speeds_kmh", args.speeds_kmh),
            ("classes", args.classes),
            ("length_m", args.length_m),
            ("n_centres", args.centres),
            ("input_rate_hz", args.input_rate_hz),
            ("window_s", _window(args.window_s)),
        )
        if v is not None
    }
    try:
        spec = replace(
            TrainingSpec.for_method(
                args.method,
                use_roll=args.roll,
                source=args.source,
                engine=args.engine,
                tyre_model=args.tyre_model,
            ),
            noise=args.noise,
            **changes,
        )
    except ValueError as exc:
        raise UserError(str(exc)) from None
    model = train_with_progress(vehicle, spec)
    path = save_model(model, out)
    print(
        f"trained {spec.method} ({'with' if spec.use_roll else 'without'} roll) for "
        f"{vehicle.name} on {len(model.seeds)} drives: speeds "
        f"{', '.join(f'{s:g}' for s in spec.speeds_kmh)} km/h, classes "
        f"{','.join(spec.classes)}, noise {spec.noise:g}"
        + ("" if spec.engine == "linear" else f", {spec.engine} car, {spec.tyre_model} tyre")
        + f" -> {path}"
    )
    return 0
