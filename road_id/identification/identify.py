"""Choose an identifier and run it over a record's measurements.

``Measurements -> Identifier -> ProfileEstimate``. The identifier comes from the registry: a
learned one from a model file or the packaged default model (trained on first use for the given
vehicle), or a model-based one built from the vehicle. No file is read here except a model file;
the caller (CLI, demo, node) loads the drive and decides what to do with the estimate.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

from road_id.errors import UserError
from road_id.identification import registry
from road_id.identification.defaults import default_model
from road_id.identification.learned import LearnedIdentifier
from road_id.identification.model_file import load_model
from road_id.identification.profile import DEFAULT_OUTPUT_DX_M, ProfileEstimate
from road_id.identification.protocol import Identifier
from road_id.identification.smoother_identifier import SmootherGRNNIdentifier
from road_id.identification.training import TrainedModel
from road_id.model.vehicle import Vehicle
from road_id.signals import Measurements


def identifier_for_model(model: TrainedModel, vehicle: Vehicle) -> Identifier:
    """Return the identifier that applies a trained model to measurements of ``vehicle``.

    A model whose estimator works on the smoother's profile gets the smoother of ``vehicle``.
    """
    if getattr(model.estimator, "profile_stage", False):
        return SmootherGRNNIdentifier(model, vehicle)
    return LearnedIdentifier(model)


def build_identifier(
    vehicle: Vehicle,
    *,
    method: str | None = None,
    model_path: str | Path | None = None,
    use_roll: bool | None = None,
    progress: Callable[[str], None] | None = None,
    source: str = "body",
    input_rate_hz: float | None = None,
) -> Identifier:
    """Build the identifier to use: ``method``, else the model file's, else the registry default.

    ``use_roll=None`` means the model's choice (the default model: no roll). A model file must
    match the vehicle and the method when both are given. Without one, a learned method uses the
    default model trained on what it will see: ``source`` 'body' or 'imu' (at the vehicle's IMU
    pose), at the training rate picked for the stream's nominal ``input_rate_hz``.
    """
    if model_path is not None:
        model = load_model(model_path, vehicle)
        if method is not None and method != model.method:
            raise UserError(f"--method {method} does not match the model's method {model.method}")
        if use_roll is not None and use_roll != model.config.use_roll:
            raise UserError(
                f"{model_path} was trained {'with' if model.config.use_roll else 'without'} "
                f"roll; drop --roll/--no-roll or train another model"
            )
        return identifier_for_model(model, vehicle)
    entry = registry.entry(method or registry.DEFAULT)
    roll = bool(use_roll)
    if entry.learned:
        model = default_model(
            vehicle,
            entry.name,
            roll,
            progress=progress,
            source=source,
            input_rate_hz=input_rate_hz,
        )
        return identifier_for_model(model, vehicle)
    return entry.make(vehicle, roll)


def identify_measurements(
    identifier: Identifier, m: Measurements, dx_m: float = DEFAULT_OUTPUT_DX_M
) -> ProfileEstimate:
    """Return the identifier's band-limited profile of a whole record."""
    if identifier.use_roll and not m.has_roll:
        raise UserError(
            f"the {identifier.name} identifier uses roll; the input has no "
            "roll_acc_radps2 or gyro_x_radps"
        )
    if not identifier.use_roll and m.has_roll:
        m = replace(m, has_roll=False)
    est = identifier.estimate(m, dx_m)
    if len(est) == 0:
        raise UserError(
            "no valid estimate: the drive is too short for the identifier's window or "
            "has no valid data"
        )
    return est


def gap_warnings(m: Measurements, est: ProfileEstimate) -> list[str]:
    """List what the user should know about an estimate: masked input, holes, OOD, lift-off."""
    out = []
    bad = m.gaps.invalid_samples
    if bad:
        out.append(f"{bad} input sample(s) were NaN/Inf or otherwise invalid and were masked")
    for a, b in est.gaps:
        out.append(f"no estimate from {a:.1f} m to {b:.1f} m (invalid input or standstill)")
    if est.out_of_distribution_fraction > 0.01:
        out.append(
            f"{100 * est.out_of_distribution_fraction:.1f} % of the estimate lies outside "
            "the training data (speed or signal level); treat it with care"
        )
    if est.lift_off_fraction > 0.01:
        out.append(
            f"a tyre was probably off the road at {100 * est.lift_off_fraction:.1f} % of the "
            "points (the linear car would need less than a tenth of its static tyre load): "
            "the road under an airborne tyre is estimated, not measured; sigma is raised there"
        )
    return out
