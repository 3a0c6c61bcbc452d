"""Honest evaluation: every identifier on held-out drives, against ground truth.

Held-out means: road and noise seeds from ``HELDOUT_SEED_BASE`` (never used in training; checked
against each model's recorded seeds), speeds and classes beyond the training set, and the MuJoCo
multibody virtual experiment, which the identifiers' vehicle model did not produce. The paper's
literal GRNN is also scored on its own training road, labelled as such, to show what evaluating
on training data would have claimed.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from road_id.errors import UserError
from road_id.evaluation.cases import (
    VARYING_HIGH_KMH,
    VARYING_LOW_KMH,
    Case,
    plan,
    simulate_case,
)
from road_id.evaluation.metrics import score
from road_id.evaluation.scoring import road_truth, score_estimate, truth_on_estimate
from road_id.identification import registry
from road_id.identification.defaults import default_model
from road_id.identification.estimators import PAPER_FEATURES, PaperGRNN
from road_id.identification.grnn import GRNN
from road_id.identification.identify import identifier_for_model, identify_measurements
from road_id.identification.profile import ProfileEstimate
from road_id.identification.protocol import Identifier
from road_id.identification.training import (
    HELDOUT_SEED_BASE,
    TRAIN_SEED_BASE,
    TrainedModel,
    simulate_prepared,
)
from road_id.model.simulation import Drive
from road_id.model.vehicle import Vehicle
from road_id.report.plots import plot_estimate
from road_id.roughness import segment_roughness
from road_id.signals import from_drive

ALL_METHODS = registry.names()
__all__ = ["Case", "plan", "simulate_case"]  # re-exported: callers import them from here


@dataclass
class CaseResult:
    """Scores of one evaluation case: per track (and raw, where the method targets it).

    The ``*_within_10pct`` fields are the shares of the ``n_segments`` 100 m segments whose index
    is within 10 % of the truth (None when the drive is too short or, for the left IRI, without
    separate tracks).
    """

    case: Case
    scores: dict[str, dict[str, float]]
    hri_within_10pct: float | None = None
    iri_left_within_10pct: float | None = None
    n_segments: int = 0
    out_of_distribution_fraction: float = 0.0
    note: str = ""

    def as_dict(self) -> dict:
        """Return the result as plain JSON-ready values."""
        return {
            "case": asdict(self.case),
            "scores": self.scores,
            "hri_within_10pct": self.hri_within_10pct,
            "iri_left_within_10pct": self.iri_left_within_10pct,
            "n_segments": self.n_segments,
            "out_of_distribution_fraction": self.out_of_distribution_fraction,
            "note": self.note,
        }


def check_held_out(model: TrainedModel, seeds: list[int]) -> None:
    """Refuse to score a model on any drive it was trained or validated on."""
    overlap = sorted(set(model.seeds) & set(seeds))
    if overlap:
        raise UserError(
            f"refusing to evaluate {model.method} on its own training drives "
            f"(seeds {overlap[:5]}...)"
        )


def _segment_agreement(
    est: ProfileEstimate, truth_distance: np.ndarray, q_front: np.ndarray, separable: bool
) -> tuple[float | None, float | None, int]:
    """Return the shares of 100 m segments whose HRI (and left IRI) is within 10 % of the truth.

    The left IRI share is None unless ``separable``; the count is the number of segments.
    """
    lo, hi = est.distance_m[0] + 20.0, est.distance_m[-1] - 20.0
    if hi - lo < 100.0:
        return None, None, 0
    grid = np.arange(lo, hi, 0.05)
    true_tracks = {
        "left": np.interp(grid, truth_distance, q_front[:, 0]),
        "right": np.interp(grid, truth_distance, q_front[:, 1]),
    }
    est_tracks = {
        "left": np.interp(grid, est.distance_m, est.left_m),
        "right": np.interp(grid, est.distance_m, est.right_m),
    }
    truth_seg = segment_roughness(grid, true_tracks, segment_m=100.0)
    est_seg = segment_roughness(grid, est_tracks, segment_m=100.0)

    def within(track: str) -> tuple[float, int]:
        t = [s.iri_m_per_km for s in truth_seg if s.track == track]
        e = [s.iri_m_per_km for s in est_seg if s.track == track]
        n = min(len(t), len(e))
        ok = [abs(e[i] - t[i]) <= 0.10 * t[i] for i in range(n)]
        return (float(np.mean(ok)) if ok else 0.0), n

    hri, n = within("hri")
    left = within("left")[0] if separable else None
    return hri, left, n


def run_case(
    vehicle: Vehicle,
    case: Case,
    models: dict[tuple[str, bool], TrainedModel],
    drive: Drive | None = None,
) -> tuple[CaseResult, ProfileEstimate, np.ndarray]:
    """Identify one case's held-out drive and score it against the truth.

    Returns the result, the estimate and the band-limited truth (len(est), 3) at its points.
    ``drive`` defaults to :func:`simulate_case`; learned methods take their model from ``models``.
    """
    drive = drive or simulate_case(vehicle, case)
    m = from_drive(drive, source=case.source, use_roll=case.use_roll)
    entry = registry.entry(case.method)
    identifier: Identifier
    if entry.learned:
        model = models[case.model_key]
        check_held_out(model, [case.seed])
        identifier = identifier_for_model(model, case.vehicle(vehicle))
    else:
        identifier = entry.make(case.vehicle(vehicle), case.use_roll)
    try:
        est = identify_measurements(identifier, m)
    except UserError as exc:  # e.g. a speed outside a learned model's range: no estimate at all
        empty = ProfileEstimate(*(np.empty(0) for _ in range(8)), case.method, False)
        return (
            CaseResult(case=case, scores={}, note=f"no estimate: {exc}"),
            empty,
            np.empty((0, 3)),
        )
    band = identifier.band_m
    dist, q_front = road_truth(drive)  # the road itself, not its heights at the samples
    raw = entry.raw_target
    scores = score_estimate(est, dist, q_front, band)
    result = {k: v.as_dict() for k, v in scores.items()}
    if raw:
        result.update(
            {
                f"raw_{k}": v.as_dict()
                for k, v in score_estimate(est, dist, q_front, band, raw=True).items()
            }
        )
    hri, left, n = _segment_agreement(est, dist, q_front, est.tracks_separable)
    truth = truth_on_estimate(est, dist, q_front, band)
    return (
        CaseResult(
            case=case,
            scores=result,
            hri_within_10pct=hri,
            iri_left_within_10pct=left,
            n_segments=n,
            out_of_distribution_fraction=est.out_of_distribution_fraction,
            note=_lift_off_note(drive, est, truth),
        ),
        est,
        truth,
    )


LIFT_OFF_STRETCH_M = 0.0  # margin (m) around the road passed while a front tyre was airborne


def lift_off_stretches(drive: Drive, est: ProfileEstimate) -> tuple[float, np.ndarray | None]:
    """Share of the time a front tyre is off the road, and the lift-off stretch mask of ``est``.

    A lift-off stretch is the road the front axle passed while a front tyre was in the air
    (widened by :data:`LIFT_OFF_STRETCH_M` each side); (0, None) for a drive without tyre
    forces.
    """
    contact = getattr(drive, "in_contact", None)
    if contact is None or len(est) < 2:
        return 0.0, None
    airborne = ~contact[:, :2].all(axis=1)  # either front tyre in the air
    at_points = np.interp(est.time_s, drive.time_s, airborne.astype(float)) > 0
    k = int(round(LIFT_OFF_STRETCH_M / float(np.median(np.diff(est.distance_m)))))
    stretch = np.convolve(at_points.astype(float), np.ones(2 * k + 1), "same") > 0
    return float(np.mean(airborne)), stretch


def _ratio(values: np.ndarray, stretch: np.ndarray | None, rms: bool = False) -> float:
    if stretch is None or not stretch.any() or stretch.all():
        return float("nan")
    f = (lambda v: np.sqrt(np.mean(v**2))) if rms else np.mean
    return float(f(values[stretch]) / f(values[~stretch]))


def lift_off_sigma_ratio(drive: Drive, est: ProfileEstimate) -> tuple[float, float]:
    """Share of the time a front tyre is off the road, and sigma there over sigma elsewhere.

    (0, nan) for a drive without tyre forces or without lift-off (see :func:`lift_off_stretches`).
    """
    share, stretch = lift_off_stretches(drive, est)
    return share, _ratio(est.sigma_avg_m, stretch)


def _lift_off_note(drive: Drive, est: ProfileEstimate, truth: np.ndarray) -> str:
    if getattr(drive, "tyre_model", "point") != "lift_off":
        return ""  # a point tyre never leaves the road (it may pull)
    share, stretch = lift_off_stretches(drive, est)
    if not share or stretch is None:
        return ""
    sigma = _ratio(est.sigma_avg_m, stretch)
    error = _ratio(est.avg_m - truth[:, 2], stretch, rms=True)
    return (
        f"a front tyre off the road {100 * share:.0f} % of the time "
        f"({100 * np.mean(stretch):.0f} % of the road); there sigma is {sigma:.2f}x and the "
        f"RMS error {error:.2f}x the rest; flagged as a tyre probably in the air: "
        f"{100 * est.lift_off_fraction:.0f} % of the points"
    )


@dataclass
class Evaluation:
    """All case results, and the paper-GRNN-on-its-training-road illustration if run."""

    results: list[CaseResult] = field(default_factory=list)
    training_road: dict[str, dict[str, float]] = field(default_factory=dict)
    latency_s: dict[str, float] = field(default_factory=dict)  # live, at LATENCY_SPEED_KMH

    def to_json(self) -> str:
        """Return the evaluation as indented JSON."""
        return json.dumps(
            {
                "results": [r.as_dict() for r in self.results],
                "paper_grnn_on_its_training_road": self.training_road,
                "latency_s_at_80_kmh": self.latency_s,
            },
            indent=2,
        )


def evaluate(
    vehicle: Vehicle,
    methods: tuple[str, ...] = ALL_METHODS,
    quick: bool = False,
    models: dict[tuple[str, bool], TrainedModel] | None = None,
    progress: Callable[[str], None] | None = None,
    plot_dir: Path | None = None,
) -> Evaluation:
    """Run the grid; trains (or loads cached) default models for the learned methods as needed."""
    say = progress or (lambda _m: None)
    cases = plan(methods, quick)
    models = dict(models or {})
    for case in cases:
        if registry.entry(case.method).learned and case.model_key not in models:
            say(
                f"model {case.method} {'with' if case.use_roll else 'without'} roll, "
                f"{case.input_text}"
            )
            models[case.model_key] = default_model(
                case.vehicle(vehicle),
                case.method,
                case.use_roll,
                source=case.source,
                input_rate_hz=case.rate_hz,
            )
    out = Evaluation()
    for case in cases:
        say(
            f"{case.method} {case.label} {case.speed_kmh:g} km/h {case.road_class} "
            f"noise {case.noise:g}"
            f"{' roll' if case.use_roll else ''} {case.engine}"
        )
        result, est, truth = run_case(vehicle, case, models)
        out.results.append(result)
        if plot_dir is not None and case.label == "base":
            plot_estimate(
                plot_dir / f"estimate_{case.method}.png",
                est,
                truth,
                title=f"{case.method}: held-out road, {case.speed_kmh:g} km/h "
                f"class {case.road_class}, {100 * case.noise:g} % noise",
            )
    for method in dict.fromkeys(c.method for c in cases):
        out.latency_s[method] = live_latency_s(vehicle, method, models.get((method, False)))
    paper = [key for key in models if key[0] == PaperGRNN.method and not key[1]]
    if paper:
        out.training_road = _paper_on_training_road(vehicle, models[paper[0]])
    return out


LATENCY_SPEED_KMH = 80.0


def live_latency_s(vehicle: Vehicle, method: str, model: TrainedModel | None) -> float:
    """Seconds from the front axle passing a point to the node publishing it, at 80 km/h.

    For a 1 kHz stream; learned methods need their ``model``.
    """
    entry = registry.entry(method)
    if entry.learned:
        if model is None:
            return float("nan")
        identifier = identifier_for_model(model, vehicle)
    else:
        identifier = entry.make(vehicle, False)
    return float(identifier.stream(1000.0, 0.1, 0.5).latency_s(LATENCY_SPEED_KMH / 3.6))


def _paper_on_training_road(vehicle: Vehicle, model: TrainedModel, spread: float = 0.02) -> dict:
    """Score the paper's GRNN on its own training road: what it would claim (NOT accuracy).

    A paper-literal GRNN with a small spread (the paper's spread is not reported; MATLAB users
    pick small ones) is fitted on one training drive, rebuilt exactly as training made it, then
    scored on that same drive and on a held-out drive of the same speed and class.
    """
    spec = model.spec
    seed = model.seeds[0] if model.seeds else TRAIN_SEED_BASE + 1
    kw = dict(
        length_m=spec.length_m,
        noise=spec.noise,
        input_rate_hz=spec.input_rate_hz,
        rate_hz=spec.rate_hz,
        band_m=spec.band_m,
        use_roll=False,
    )
    train_drive = simulate_prepared(vehicle, spec.speeds_kmh[0], spec.classes[0], seed, **kw)
    held_out = simulate_prepared(
        vehicle, spec.speeds_kmh[0], spec.classes[0], HELDOUT_SEED_BASE - 1, **kw
    )
    X = train_drive.dec.acc[:, [0, 2]]
    std = X.std(axis=0)
    memoriser = PaperGRNN(
        config=PAPER_FEATURES,
        grnn=GRNN(spread).fit(X / std, train_drive.target_raw),
        input_std=std,
    )
    out: dict = {
        "spread": spread,
        "note": "scored on its own training road: not a valid accuracy figure",
    }
    for name, d in (("training_road", train_drive), ("held_out_road", held_out)):
        est = memoriser.predict(d.dec)
        inner = slice(200, -200)
        out[name] = {
            "raw_left": score(est.value[inner, 0], d.target_raw[inner, 0]).as_dict(),
            "band_avg": score(est.value[inner, 2], d.target_band[inner, 2]).as_dict(),
        }
    return out


def markdown_table(ev: Evaluation) -> str:
    """Tabulate the results in Markdown, one row per case.

    Each row: relative RMS error / correlation on the 0.5-30 m band (and raw for the paper).
    """
    lines = [
        "| method | case | speed km/h | class | noise | roll | engine | input | avg err / corr | "
        "left err / corr | "
        "HRI within 10 % | IRI left within 10 % |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in ev.results:
        c = r.case
        avg = r.scores.get("avg", {})
        left = r.scores.get("left", {}) if c.use_roll else {}
        fmt = lambda s: f"{s['relative_rms_error']:.3f} / {s['correlation']:.3f}" if s else "-"  # noqa: E731
        pct = lambda v: "-" if v is None else f"{100 * v:.0f} % of {r.n_segments}"  # noqa: E731
        speed = (
            f"{VARYING_LOW_KMH:g}-{VARYING_HIGH_KMH:g} varying"
            if c.speed_profile == "varying"
            else f"{c.speed_kmh:g}"
        )
        engine = c.engine + (" (lift-off tyres)" if c.tyre_model == "lift_off" else "")
        if r.note.startswith("no estimate"):
            avg = left = {}
        lines.append(
            f"| {c.method} | {c.label} | {speed} | {c.road_class} | {c.noise:g} | "
            f"{'yes' if c.use_roll else 'no'} | {engine} | {c.input_text} | {fmt(avg)} | "
            f"{fmt(left)} | "
            f"{pct(r.hri_within_10pct)} | {pct(r.iri_left_within_10pct)} |"
        )
    if ev.latency_s:
        lines.append("")
        lines.append(
            f"Live latency at {LATENCY_SPEED_KMH:g} km/h (front axle over a point to its "
            "estimate published): "
            + ", ".join(f"{k} {v:.1f} s" for k, v in ev.latency_s.items())
            + "."
        )
    notes = [r for r in ev.results if r.note]
    if notes:
        lines.append("")
        for r in notes:
            c = r.case
            lines.append(
                f"- {c.method}, {c.label}, class {c.road_class}, {c.engine}"
                f"{' (lift-off tyres)' if c.tyre_model == 'lift_off' else ''}: {r.note}"
            )
    if ev.training_road:
        t, h = ev.training_road["training_road"], ev.training_road["held_out_road"]
        lines.append("")
        lines.append(
            "Why the paper looked good: a paper-literal GRNN "
            f"(spread {ev.training_road['spread']:g}) scored on "
            "its own training road reaches raw front-left correlation "
            f"{t['raw_left']['correlation']:.3f} "
            f"(error {t['raw_left']['relative_rms_error']:.3f}); "
            "the same model on a held-out road of the "
            f"same class and speed: correlation {h['raw_left']['correlation']:.3f} (error "
            f"{h['raw_left']['relative_rms_error']:.3f}). "
            "Only the held-out figure is an accuracy figure."
        )
    return "\n".join(lines) + "\n"
