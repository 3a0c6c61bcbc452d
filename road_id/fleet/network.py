"""Merging passes onto the reference network: fixed stations along a route, many passes each.

Every pass (one drive over one station) brings an HRI with its 1-sigma. Per station:

* vehicles whose payload is unknown (``payload_known`` false) read with a gain error (a heavier
  car responds less to the same road). When the fleet has vehicles of known payload, each
  other vehicle's gain is the median, over the stations both cover, of the known vehicles'
  merged HRI divided by its own; its passes are scaled by it (at least ``MIN_GAIN_STATIONS``
  shared stations, else the vehicle is left unscaled and flagged);
* the merged HRI is the inverse-variance weighted mean of the passes. Its 1-sigma is the
  standard error from the passes' own scatter, ``std / sqrt(n)``, when there are two passes or
  more; a single pass keeps its own sigma;
* the variance of a pass is its drive's, measured from the passes themselves when the drives
  are known and there are enough of them (``MIN_DRIVES`` drives of ``MIN_SCATTER_STATIONS``
  stations): the mean square of each pass's relative deviation from the weighted mean of the
  other drives' passes over the same station (gains applied), over all the drive's stations
  (``SCATTER_ROUNDS`` rounds: the first with equal weights, each next weighting the reference
  by the variances of the one before). A drive with
  fewer stations keeps its identifier's sigma scaled by the median ratio of measured to
  identifier sigma. The identifier's sigma is a pointwise profile error dominated by long
  waves the IRI hardly reads: on the fleet acceptance it was larger for the slow passes
  (7.9 % at 50 km/h, 5.2 % at 90 km/h, grnn-smoother) whose HRI error is the smallest
  (0.3-0.4 % scatter against 1.2-1.6 %), so weighting by it favoured the worst passes;
* repeatability is the sample standard deviation of the passes' HRI (m/km) and its ratio to the
  merged HRI (coefficient of variation), with the number of passes and of vehicles.

Per-track IRI (when separated) is merged the same way with the HRI's weights; Gd(n0) as the
weighted geometric mean, and the ISO class from it.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Mapping
from dataclasses import dataclass, replace

import numpy as np

from road_id.model.iso8608 import classify_gd_n0

MIN_GAIN_STATIONS = 5
MIN_DRIVES = 3  # drives needed to measure each drive's scatter against the others
MIN_SCATTER_STATIONS = 5  # stations a drive needs for its own scatter to be measured
SCATTER_ROUNDS = 3
MIN_RELATIVE_SIGMA = 1e-3  # a measured drive never claims better than 0.1 %


@dataclass(frozen=True)
class Pass:
    """One pass over one station."""

    station: int
    vehicle_id: str
    hri: float
    sigma: float
    iri_left: float | None
    iri_right: float | None
    gd_n0_m3: float
    drive_id: str = ""  # which drive (pass) it came from; empty: unknown


@dataclass(frozen=True)
class MergedStation:
    """The merged roughness of one station."""

    station: int
    hri_m_per_km: float
    sigma_hri_m_per_km: float
    iri_left_m_per_km: float | None
    iri_right_m_per_km: float | None
    gd_n0_m3: float
    iso_class: str
    n_passes: int
    n_vehicles: int
    repeatability_m_per_km: float | None
    repeatability_cv: float | None
    frame_sigma_m: float | None = None  # 1-sigma of where the passes' common frame puts it


@dataclass(frozen=True)
class VehicleGain:
    """The gain applied to a vehicle of unknown payload (1.0 when not estimated)."""

    vehicle_id: str
    gain: float
    n_stations: int
    estimated: bool


def _weighted(passes: list[Pass], gains: dict[str, float]) -> tuple[np.ndarray, np.ndarray]:
    h = np.array([p.hri * gains.get(p.vehicle_id, 1.0) for p in passes])
    s = np.array([p.sigma * gains.get(p.vehicle_id, 1.0) for p in passes])
    return h, 1.0 / np.maximum(s, 1e-9) ** 2


def vehicle_gains(passes: list[Pass], payload_known: dict[str, bool]) -> list[VehicleGain]:
    """Gains of the vehicles of unknown payload against those of known payload (see module)."""
    known = [p for p in passes if payload_known.get(p.vehicle_id, True)]
    unknown_ids = sorted({p.vehicle_id for p in passes} - {p.vehicle_id for p in known})
    if not unknown_ids:
        return []
    reference: dict[int, float] = {}
    by_station: dict[int, list[Pass]] = defaultdict(list)
    for p in known:
        by_station[p.station].append(p)
    for k, group in by_station.items():
        h, w = _weighted(group, {})
        reference[k] = float(np.sum(w * h) / np.sum(w))
    out = []
    for vid in unknown_ids:
        ratios = [
            reference[p.station] / p.hri
            for p in passes
            if p.vehicle_id == vid and p.station in reference and p.hri > 0
        ]
        stations_shared = len(
            {p.station for p in passes if p.vehicle_id == vid and p.station in reference}
        )
        if stations_shared >= MIN_GAIN_STATIONS:
            out.append(VehicleGain(vid, float(np.median(ratios)), stations_shared, True))
        else:
            out.append(VehicleGain(vid, 1.0, stations_shared, False))
    return out


def drive_scatter_sigmas(passes: list[Pass], payload_known: dict[str, bool]) -> list[Pass]:
    """Return the passes with each drive's sigma measured from the passes (see module).

    Unchanged when the drives are not known or too few have enough stations.
    """
    drives = np.array([p.drive_id for p in passes])
    counts = defaultdict(int)
    for d in drives:
        counts[d] += 1
    measured = {d for d, c in counts.items() if d and c >= MIN_SCATTER_STATIONS}
    if len(measured) < MIN_DRIVES:
        return passes
    station = np.array([p.station for p in passes])
    hri = np.array([p.hri for p in passes])
    current = [replace(p, sigma=max(p.hri, 1e-12)) for p in passes]  # equal relative weights
    for _ in range(SCATTER_ROUNDS):
        gain = {g.vehicle_id: g.gain for g in vehicle_gains(current, payload_known)}
        g = np.array([gain.get(p.vehicle_id, 1.0) for p in current])
        h = hri * g
        w = 1.0 / np.maximum(np.array([p.sigma for p in current]) * g, 1e-12) ** 2
        index = {k: i for i, k in enumerate(np.unique(station))}
        k = np.array([index[s] for s in station])
        total_w = np.bincount(k, w)
        total_h = np.bincount(k, w * h)
        rel = {}
        for d in measured:  # the other drives' passes over the same stations
            mine = drives == d
            others_w = total_w[k[mine]] - np.bincount(k[mine], w[mine], total_w.size)[k[mine]]
            others_h = (
                total_h[k[mine]] - np.bincount(k[mine], (w * h)[mine], total_w.size)[k[mine]]
            )
            ok = others_w > 0
            if ok.sum() >= MIN_SCATTER_STATIONS:
                dev = h[mine][ok] / (others_h[ok] / others_w[ok]) - 1.0
                rel[d] = max(float(np.sqrt(np.mean(dev**2))), MIN_RELATIVE_SIGMA)
        if len(rel) < MIN_DRIVES:
            return passes
        ratio = float(
            np.median([rel[p.drive_id] * p.hri / p.sigma for p in passes if p.drive_id in rel])
        )
        current = [
            replace(p, sigma=rel[p.drive_id] * p.hri if p.drive_id in rel else p.sigma * ratio)
            for p in passes
        ]
    return current


def merge_passes(
    passes: list[Pass],
    payload_known: dict[str, bool],
    frame: Mapping[int, tuple[float, float]] | None = None,
) -> tuple[list[MergedStation], list[VehicleGain]]:
    """Return merged stations (in station order) and the vehicle gains that were applied.

    ``frame`` per station: the registered passes' common frame's placement 1-sigma (m) and
    the relative HRI sigma it causes (:mod:`road_id.fleet.registered_passes`); the latter is
    added in quadrature to the merged sigma, which the passes' scatter alone would understate:
    every pass shares the frame.
    """
    passes = drive_scatter_sigmas(passes, payload_known)
    gains = vehicle_gains(passes, payload_known)
    factor = {g.vehicle_id: g.gain for g in gains}
    by_station: dict[int, list[Pass]] = defaultdict(list)
    for p in passes:
        by_station[p.station].append(p)
    merged = []
    for k in sorted(by_station):
        group = sorted(by_station[k], key=lambda p: (p.vehicle_id, p.hri))
        h, w = _weighted(group, factor)
        mean = float(np.sum(w * h) / np.sum(w))
        sigma = float(1.0 / np.sqrt(np.sum(w)))
        n = len(group)
        rep = rep_cv = None
        if n >= 2:
            rep = float(np.std(h, ddof=1))
            sigma = rep / np.sqrt(n)
            rep_cv = rep / mean if mean > 0 else None
        frame_m, frame_rel = (frame or {}).get(k, (None, 0.0))
        sigma = float(np.hypot(sigma, frame_rel * mean))

        def track(name: str) -> float | None:
            vals = [
                (getattr(p, name) * factor.get(p.vehicle_id, 1.0), wi)
                for p, wi in zip(group, w)
                if getattr(p, name) is not None
            ]
            if not vals:
                return None
            v, wv = np.array(vals).T
            return float(np.sum(wv * v) / np.sum(wv))

        gd = np.array([p.gd_n0_m3 * factor.get(p.vehicle_id, 1.0) ** 2 for p in group])
        gd_mean = float(np.exp(np.sum(w * np.log(np.maximum(gd, 1e-30))) / np.sum(w)))
        merged.append(
            MergedStation(
                station=k,
                hri_m_per_km=mean,
                sigma_hri_m_per_km=sigma,
                iri_left_m_per_km=track("iri_left"),
                iri_right_m_per_km=track("iri_right"),
                gd_n0_m3=gd_mean,
                iso_class=classify_gd_n0(gd_mean),
                n_passes=n,
                n_vehicles=len({p.vehicle_id for p in group}),
                repeatability_m_per_km=rep,
                repeatability_cv=rep_cv,
                frame_sigma_m=frame_m,
            )
        )
    return merged, gains
