"""Evaluation of calibration: cars unlike their book, identified with and without calibrating.

Each case is a held-out drive (road and noise seeds from the evaluation range) of the book car
changed as a real car changes: a payload, worn dampers, soft tyres, and all at once, measured by
an IMU (specific force and gyro rates at 1 kHz; the all-at-once car's IMU off the centroid, where
the book file says it is). The identifier is told only the book car. Per case: the fitted scales
with their 95 % intervals against the true ones, how far the book car's and the fitted car's
bounce and pitch response are from the true car's (0.5-20 Hz), and per method the axle-average
relative RMS error (0.5-30 m band) and the HRI agreement of 100 m segments, on the book car and
on the fitted car. ``road-id evaluate --calibration`` runs it.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from road_id.calibration.compare import response_error
from road_id.calibration.errors import CalibrationError, NotConverged
from road_id.calibration.fit import calibrate
from road_id.calibration.parameters import scaled_vehicle
from road_id.evaluation.evaluate import _segment_agreement
from road_id.evaluation.scoring import score_estimate
from road_id.identification import dataset, registry
from road_id.identification.identify import build_identifier, identify_measurements
from road_id.identification.training import HELDOUT_SEED_BASE
from road_id.model.iso8608 import class_gd_n0
from road_id.model.road import make_profile
from road_id.model.simulation import simulate_drive
from road_id.model.vehicle import Vehicle
from road_id.roughness import RoughnessWarning
from road_id.signals import from_drive

SEED_BASE = HELDOUT_SEED_BASE + 90_000
OFF_CENTROID_M = (0.6, -0.35, 0.25)  # an IMU ahead, right of centre and above the centroid


@dataclass(frozen=True)
class CalibrationCase:
    """A car (scale factors on the book car) and its held-out drive.

    ``source``: what is measured, 'imu' (specific force and gyro at ``imu_position_m``, body
    axes from the centroid, m; the book file is told that position) or 'body' (centroid
    accelerations).
    """

    label: str
    scales: dict
    speed_kmh: float
    length_m: float
    seed: int
    source: str = "imu"
    imu_position_m: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def book(self, book: Vehicle) -> Vehicle:
        """Return the book car as the case's vehicle file states it (with the IMU position)."""
        return replace(book, imu_position_m=tuple(self.imu_position_m))


def calibration_cases(quick: bool = False) -> list[CalibrationCase]:
    """Payload, worn dampers, soft tyres, all three, and the book car itself."""
    length = 1500.0 if quick else 2800.0
    cars = (
        ("book car", {}),
        ("payload +22 %", {"mass": 1.22}),
        ("dampers at 70 %", {"damping_front": 0.7, "damping_rear": 0.7}),
        ("tyres at 85 %", {"tyre": 0.85}),
        (
            "mass +13 %, dampers 80 %, tyres 90 %",
            {"mass": 1.13, "damping_front": 0.8, "damping_rear": 0.8, "tyre": 0.9},
        ),
    )
    speeds = (75.0, 68.0, 86.0, 80.0, 62.0)
    positions = ((0.0, 0.0, 0.0),) * 4 + (OFF_CENTROID_M,)
    return [
        CalibrationCase(label, scales, speed, length, SEED_BASE + i, "imu", position)
        for i, ((label, scales), speed, position) in enumerate(zip(cars, speeds, positions))
    ]


@dataclass
class CalibrationResult:
    """One case: response errors of the book and fitted car, fitted scales, method scores."""

    case: CalibrationCase
    response_error_book: float
    response_error_fitted: float | None
    fitted_scales: dict = field(default_factory=dict)  # name -> [scale, low, high] (95 %)
    scores: dict = field(default_factory=dict)  # method -> {'book'|'fitted': {error, hri}}
    note: str = ""

    def as_dict(self) -> dict:
        """Return the result as nested plain dicts."""
        return asdict(self)


def _identify(car: Vehicle, drive, method: str, source: str) -> dict[str, float]:
    m = from_drive(drive, source=source, use_roll=False)
    identifier = build_identifier(car, method=method, source=source, input_rate_hz=drive.rate_hz)
    est = identify_measurements(identifier, m)
    distance = dataset.front_axle_distance(m.time_s, m.speed_mps)
    error = score_estimate(est, distance, drive.q[:, :2], identifier.band_m)["avg"]
    with warnings.catch_warnings():  # a short last segment is left out, as it should be
        warnings.simplefilter("ignore", RoughnessWarning)
        hri, _, n = _segment_agreement(est, distance, drive.q[:, :2], False)
    return {"error": float(error.relative_rms_error), "hri_within_10pct": hri, "segments": n}


def run_calibration_case(
    book: Vehicle, case: CalibrationCase, methods: tuple[str, ...]
) -> CalibrationResult:
    """Simulate the case's drive, calibrate on it, and identify on the book and fitted car."""
    book = case.book(book)
    truth = scaled_vehicle(book, case.scales)
    u = case.speed_kmh / 3.6
    road = make_profile(class_gd_n0("C"), case.length_m + 20.0, seed=case.seed, x0_m=-10.0)
    drive = simulate_drive(  # the IMU where the vehicle file puts it
        truth, road, u, duration_s=case.length_m / u, noise=0.03, seed=case.seed, start_m=0.0
    )
    result = CalibrationResult(case, response_error(book, truth), None)
    try:  # the fit takes the roll rate too: the gyro measures it anyway
        cal = calibrate(book, from_drive(drive, source=case.source, use_roll=True))
        # as identify --calibrate and the node: the book car when the fit is consistent with it
        fitted: Vehicle | None = cal.car_to_use
        if cal.book_consistent:
            result.note = "the book car lies inside every 95 % interval: identified on it"
        result.response_error_fitted = response_error(cal.fitted, truth)
        result.fitted_scales = {
            e.parameter.name: [round(e.scale, 4), round(e.low, 4), round(e.high, 4)]
            for e in cal.estimates
        }
    except (CalibrationError, NotConverged) as exc:
        fitted, result.note = None, str(exc)
    for method in methods:
        result.scores[method] = {"book": _identify(book, drive, method, case.source)}
        if fitted is not None:
            result.scores[method]["fitted"] = _identify(fitted, drive, method, case.source)
    return result


def evaluate_calibration(
    book: Vehicle,
    methods: tuple[str, ...] = ("kalman", registry.DEFAULT),
    quick: bool = False,
    progress: Callable[[str], None] | None = None,
) -> list[CalibrationResult]:
    """Every calibration case; learned methods train a default model per fitted car (cached)."""
    out = []
    for case in calibration_cases(quick):
        if progress is not None:
            progress(f"calibration {case.label}")
        out.append(run_calibration_case(book, case, methods))
    return out


def _input_text(case: CalibrationCase) -> str:
    if case.source != "imu":
        return case.source
    if not any(case.imu_position_m):
        return "IMU at the centroid"
    return "IMU at (" + ", ".join(f"{v:g}" for v in case.imu_position_m) + ") m"


def calibration_table(results: list[CalibrationResult]) -> str:
    """Markdown: response error and identification error without and with calibration."""
    methods = sorted({m for r in results for m in r.scores})
    head = (
        "| true car | input | km/h | response off, book / fitted | fitted scales [95 %] / true | "
        + " | ".join(
            f"{m} error book / fitted | {m} HRI within 10 % book / fitted" for m in methods
        )
        + " |"
    )
    lines = [head, "|" + "---|" * (5 + 2 * len(methods))]

    def pct(v):
        return "-" if v is None or (isinstance(v, float) and np.isnan(v)) else f"{100 * v:.0f} %"

    for r in results:
        fitted = "-" if r.response_error_fitted is None else f"{r.response_error_fitted:.3f}"
        scales = (
            ", ".join(
                f"{k} {v[0]:.3f} [{v[1]:.3f}, {v[2]:.3f}] / {r.case.scales.get(k, 1.0):g}"
                for k, v in r.fitted_scales.items()
            )
            or r.note
        )
        cells = []
        for m in methods:
            s = r.scores.get(m, {})
            b, f = s.get("book", {}), s.get("fitted", {})
            cells.append(
                f"{b.get('error', float('nan')):.3f} / {f['error']:.3f}"
                if f
                else f"{b.get('error', float('nan')):.3f} / -"
            )
            cells.append(f"{pct(b.get('hri_within_10pct'))} / {pct(f.get('hri_within_10pct'))}")
        lines.append(
            f"| {r.case.label} | {_input_text(r.case)} | {r.case.speed_kmh:g} | "
            f"{r.response_error_book:.3f} / "
            f"{fitted} | {scales} | " + " | ".join(cells) + " |"
        )
    return "\n".join(lines) + "\n"
