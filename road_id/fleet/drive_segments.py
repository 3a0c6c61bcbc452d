"""One drive -> roughness per station of the route: what a batch task computes.

The identified profile (front axle, odometry distance) is placed on the route
(:mod:`road_id.fleet.placement`), resampled onto route distance and cut to whole stations
(``[k station_m, (k + 1) station_m)``), after trimming ``trim_m`` at the trip's start and end
(privacy: where a trip starts and ends is where its driver lives or works), widened by three
times the placement's residual (at least 5 m) so that it holds whatever the GPS error. Each
station gets the
HRI (and with separated tracks the IRI of each), Gd(n0) and ISO class from
:func:`road_id.roughness.segment_roughness`, the valid fraction, the route coordinates of its ends
and an uncertainty of the HRI:

``sigma_hri = hri * max(rms(sigma_avg) / rms(avg), SIGMA_FLOOR)`` over the station, the
estimate's own 1-sigma relative to the profile it estimates (a small relative error of the
profile scales the quarter car's rectified slope, hence the HRI, by the same factor).
Nothing of the GPS fixes is kept beyond the placement.
"""
from __future__ import annotations

import warnings
from dataclasses import asdict, dataclass, field

import numpy as np

from road_id.errors import UserError
from road_id.fleet.placement import Placement, place_by_distance, place_on_route
from road_id.identification.identify import gap_warnings, identify_measurements
from road_id.identification.protocol import Identifier
from road_id.io.drives import DriveInput
from road_id.model.route import Route
from road_id.roughness import RoughnessWarning, segment_roughness
from road_id.series import trapezoid_distance

DEFAULT_TRIM_M = 200.0
DEFAULT_STATION_M = 100.0
SIGMA_FLOOR = 0.005     # relative: the estimate's sigma never claims better than 0.5 %
GRID_DX_M = 0.1
PLACEMENT_GUARD_SIGMAS = 3.0   # trimmed stretch widened by 3 x the placement's residual RMS
MIN_GUARD_M = 5.0


@dataclass
class StationSegment:
    """Roughness of one pass over one station (route distances in m, coordinates in deg)."""

    station: int
    start_m: float
    end_m: float
    t_start_s: float        # drive time (s from its first sample) at the station's start
    t_end_s: float
    start_lat_deg: float
    start_lon_deg: float
    end_lat_deg: float
    end_lon_deg: float
    hri_m_per_km: float
    sigma_hri_m_per_km: float
    iri_left_m_per_km: float | None
    iri_right_m_per_km: float | None
    gd_n0_m3: float
    iso_class: str
    valid_fraction: float


@dataclass
class DriveResult:
    """What a batch task returns for one drive."""

    n_samples: int
    duration_s: float
    length_m: float
    method: str
    placement: Placement
    segments: list[StationSegment]
    warnings: list[str] = field(default_factory=list)
    cpu_s: float = 0.0      # worker CPU time of the task (s): reading, identifying, rating

    def as_dict(self) -> dict:
        return asdict(self)


def _rms(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x**2))) if x.size else float("nan")


def drive_segments(drive: DriveInput, identifier: Identifier, route: Route, *,
                   trim_m: float = DEFAULT_TRIM_M, station_m: float = DEFAULT_STATION_M,
                   start_m: float = 0.0) -> DriveResult:
    """Identify ``drive`` and rate every whole station of ``route`` it covers after trimming.

    Without GPS fixes the drive is placed by distance alone from route distance ``start_m``
    (with a warning). UserError when it cannot be placed or leaves no whole station.
    """
    m = drive.measurements
    notes = list(drive.warnings)
    odo = trapezoid_distance(m.time_s, m.speed_mps)
    if drive.fixes is not None and drive.fixes.time_s.size:
        place = place_on_route(drive.fixes, m.time_s, odo, route)
    else:
        place = place_by_distance(start_m)
        notes.append(f"no GPS position: placed by distance only, from {start_m:g} m of route "
                     f"{route.name}")
    est = identify_measurements(identifier, m)
    notes += gap_warnings(m, est)
    s_first, s_last = place.route_m(odo[0]), place.route_m(odo[-1])
    # The trimmed stretch grows by the placement's uncertainty, so it holds wherever the trip
    # really started.
    guard = trim_m + (max(PLACEMENT_GUARD_SIGMAS * place.residual_rms_m, MIN_GUARD_M)
                      if place.by_gps and trim_m > 0 else 0.0)
    lo = max(np.ceil((s_first + guard) / station_m - 1e-9), 0.0) * station_m
    hi = min(np.floor((s_last - guard) / station_m + 1e-9) * station_m,
             np.floor(route.length_m / station_m + 1e-9) * station_m)
    s_est = place.route_m(est.distance_m)
    lo = max(lo, np.ceil(s_est[0] / station_m - 1e-9) * station_m)
    hi = min(hi, np.floor(s_est[-1] / station_m + 1e-9) * station_m)
    if hi - lo < station_m - 1e-9:
        raise UserError(f"no whole {station_m:g} m station left after trimming {trim_m:g} m at "
                        f"each end of a {s_last - s_first:.0f} m drive")
    grid = np.arange(lo, hi + 1e-9, GRID_DX_M)
    inside = np.ones(grid.size, dtype=bool)
    for a, b in est.gaps:   # no road is invented across a gap of the estimate
        inside &= ~((grid > place.route_m(a)) & (grid < place.route_m(b)))

    def on_grid(values: np.ndarray) -> np.ndarray:
        return np.where(inside, np.interp(grid, s_est, values), np.nan)

    tracks = ({"left": on_grid(est.left_m), "right": on_grid(est.right_m),
               "avg": on_grid(est.avg_m)} if est.tracks_separable
              else {"single": on_grid(est.avg_m)})
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", RoughnessWarning)
        rows = segment_roughness(grid, tracks, station_m)
    notes += [str(w.message) for w in caught]
    avg, sig = on_grid(est.avg_m), on_grid(est.sigma_avg_m)
    t_est = est.time_s
    by_station: dict[int, dict] = {}
    for r in rows:
        k = int(round(r.start_m / station_m))
        if r.end_m - r.start_m < station_m - 1e-6:
            continue
        entry = by_station.setdefault(k, {"start": r.start_m, "end": r.end_m})
        entry[r.track] = r
    segments = []
    for k, e in sorted(by_station.items()):
        main = e.get("hri") or e.get("single")
        if main is None:
            continue
        sel = (grid >= e["start"]) & (grid < e["end"])
        rel = max(_rms(sig[sel]) / max(_rms(avg[sel] - np.nanmean(avg[sel])), 1e-12), SIGMA_FLOOR)
        (lat0, lat1), (lon0, lon1) = route.position_at(np.array([e["start"], e["end"]]))
        d0, d1 = (np.array([e["start"], e["end"]]) - place.offset_m) / place.scale
        left, right = e.get("left"), e.get("right")
        segments.append(StationSegment(
            station=k, start_m=float(e["start"]), end_m=float(e["end"]),
            t_start_s=float(np.interp(d0, est.distance_m, t_est) - m.time_s[0]),
            t_end_s=float(np.interp(d1, est.distance_m, t_est) - m.time_s[0]),
            start_lat_deg=float(lat0), start_lon_deg=float(lon0),
            end_lat_deg=float(lat1), end_lon_deg=float(lon1),
            hri_m_per_km=main.iri_m_per_km, sigma_hri_m_per_km=main.iri_m_per_km * rel,
            iri_left_m_per_km=left.iri_m_per_km if left else None,
            iri_right_m_per_km=right.iri_m_per_km if right else None,
            gd_n0_m3=main.gd_n0_m3, iso_class=main.iso_class,
            valid_fraction=main.valid_fraction))
    if not segments:
        raise UserError("no station had enough valid estimate to rate")
    return DriveResult(n_samples=len(m.time_s), duration_s=float(m.time_s[-1] - m.time_s[0]),
                       length_m=float(odo[-1]), method=identifier.name, placement=place,
                       segments=segments, warnings=list(dict.fromkeys(notes)))
