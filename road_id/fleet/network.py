"""Merging passes onto the reference network: fixed stations along a route, many passes each.

Every pass (one drive over one station) brings an HRI with its 1-sigma. Per station:

* vehicles whose payload is unknown (``payload_known`` false) read with a gain error (a heavier
  car responds less to the same road). When the fleet has vehicles of known payload, each
  other vehicle's gain is the median, over the stations both cover, of the known vehicles'
  merged HRI divided by its own; its passes are scaled by it (at least ``MIN_GAIN_STATIONS``
  shared stations, else the vehicle is left unscaled and flagged);
* the merged HRI is the inverse-variance weighted mean of the passes. Its 1-sigma is the
  standard error from the passes' own scatter, ``std / sqrt(n)``, when there are two passes or
  more; a single pass keeps its own sigma. (An identifier's sigma is a pointwise profile error:
  it ranks the passes well, but for the model-based smoother it includes long waves the IRI
  ignores, so it overstates the HRI's error; the passes' scatter does not.);
* repeatability is the sample standard deviation of the passes' HRI (m/km) and its ratio to the
  merged HRI (coefficient of variation), with the number of passes and of vehicles.

Per-track IRI (when separated) is merged the same way with the HRI's weights; Gd(n0) as the
weighted geometric mean, and the ISO class from it.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass

import numpy as np

from road_id.model.iso8608 import classify_gd_n0

MIN_GAIN_STATIONS = 5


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


def merge_passes(
    passes: list[Pass], payload_known: dict[str, bool]
) -> tuple[list[MergedStation], list[VehicleGain]]:
    """Return merged stations (in station order) and the vehicle gains that were applied."""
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
            )
        )
    return merged, gains
