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
Nothing of the GPS fixes is kept beyond the placement. The rated profile (route distance, the
rated stations and up to ``PROFILE_MARGIN_M`` beyond them, ends on a ``PROFILE_QUANTUM_M`` grid)
is returned too, for registering the passes to each other (:mod:`road_id.fleet.registration`).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field

import numpy as np

from road_id.errors import UserError
from road_id.fleet.onto_grid import onto_grid
from road_id.fleet.placement import Placement, place_by_distance, place_on_route
from road_id.fleet.registration import PassProfile
from road_id.fleet.stations import Stretch, fixed_stations, rate_stretches
from road_id.identification.identify import gap_warnings, identify_measurements
from road_id.identification.protocol import Identifier
from road_id.io.drives import DriveInput
from road_id.model.route import Route
from road_id.roughness import RoughnessWarning
from road_id.series import trapezoid_distance

DEFAULT_TRIM_M = 200.0
DEFAULT_STATION_M = 100.0
SIGMA_FLOOR = 0.005  # relative: the estimate's sigma never claims better than 0.5 %
GRID_DX_M = 0.05  # divides the IRI's 250 mm moving average exactly (0.1 m is 2.5 samples)
PLACEMENT_GUARD_SIGMAS = 3.0  # trimmed stretch widened by 3 x the placement's residual RMS
MIN_GUARD_M = 5.0
PROFILE_MARGIN_M = 10.0  # profile kept beyond the rated stations, for registration
PROFILE_QUANTUM_M = 10.0  # the kept profile's ends lie on this grid of route distance


@dataclass
class StationSegment:
    """Roughness of one pass over one station (route distances in m, coordinates in deg)."""

    station: int
    start_m: float
    end_m: float
    t_start_s: float  # drive time (s) at the station's start, from the first rated station's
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
    profile: PassProfile | None = None  # the rated profile on the route, for registration
    warnings: list[str] = field(default_factory=list)
    cpu_s: float = 0.0  # worker CPU time of the task (s): reading, identifying, rating

    def as_dict(self) -> dict:
        """Return the result as nested plain dicts."""
        return asdict(self)


def _rms(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x**2))) if x.size else float("nan")


def drive_segments(
    drive: DriveInput,
    identifier: Identifier,
    route: Route,
    *,
    trim_m: float = DEFAULT_TRIM_M,
    station_m: float = DEFAULT_STATION_M,
    start_m: float = 0.0,
    stretches: Sequence[Stretch] | None = None,
) -> DriveResult:
    """Identify ``drive`` and rate every whole station of ``route`` it covers after trimming.

    ``stretches`` (:mod:`road_id.fleet.stations`) replace the fixed ``station_m`` stations,
    e.g. by a centreline network's segments. Without GPS fixes the drive is placed by distance
    alone from route distance ``start_m`` (with a warning). UserError when it cannot be placed
    or leaves no whole stretch.
    """
    m = drive.measurements
    notes = list(drive.warnings)
    odo = trapezoid_distance(m.time_s, m.speed_mps)
    if drive.fixes is not None and drive.fixes.time_s.size:
        place = place_on_route(drive.fixes, m.time_s, odo, route)
    else:
        place = place_by_distance(start_m)
        notes.append(
            f"no GPS position: placed by distance only, from {start_m:g} m of route {route.name}"
        )
    est = identify_measurements(identifier, m)
    notes += gap_warnings(m, est)
    s_first, s_last = place.route_m(odo[0]), place.route_m(odo[-1])
    # The trimmed stretch grows by the placement's uncertainty, so it holds wherever the trip
    # really started.
    guard = trim_m + (
        max(PLACEMENT_GUARD_SIGMAS * place.residual_rms_m, MIN_GUARD_M)
        if place.by_gps and trim_m > 0
        else 0.0
    )
    s_est = place.route_m(est.distance_m)
    lo = max(s_first + guard, s_est[0], 0.0) - 1e-9
    hi = min(s_last - guard, s_est[-1], route.length_m) + 1e-9
    covered = [
        st
        for st in (stretches if stretches is not None else fixed_stations(route, station_m))
        if st.start_m >= lo and st.end_m <= hi
    ]
    if not covered:
        what = "stretch of the network" if stretches is not None else f"{station_m:g} m station"
        raise UserError(
            f"no whole {what} left after trimming {trim_m:g} m at each end of a "
            f"{s_last - s_first:.0f} m drive"
        )
    # The grid is the route's 0.05 m lattice over the rated stations and up to PROFILE_MARGIN_M
    # beyond them (what lets the merge rate a pass that registration moves), its ends on a
    # PROFILE_QUANTUM_M grid inside [lo, hi]: the stored profile's extent must not tell where
    # the trip started or ended more finely than that.
    q = PROFILE_QUANTUM_M
    first = max(min(st.start_m for st in covered) - PROFILE_MARGIN_M, np.ceil(lo / q - 1e-9) * q)
    last = min(max(st.end_m for st in covered) + PROFILE_MARGIN_M, np.floor(hi / q + 1e-9) * q)
    grid = GRID_DX_M * np.arange(
        np.ceil(first / GRID_DX_M - 1e-6), np.floor(last / GRID_DX_M + 1e-6) + 1
    )
    inside = np.ones(grid.size, dtype=bool)
    for a, b in est.gaps:  # no road is invented across a gap of the estimate
        inside &= ~((grid > place.route_m(a)) & (grid < place.route_m(b)))

    def on_grid(values: np.ndarray) -> np.ndarray:
        return np.where(inside, onto_grid(grid, s_est, values), np.nan)

    tracks = (
        {"left": on_grid(est.left_m), "right": on_grid(est.right_m), "avg": on_grid(est.avg_m)}
        if est.tracks_separable
        else {"single": on_grid(est.avg_m)}
    )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", RoughnessWarning)
        rated = rate_stretches(grid, tracks, covered)
    notes += [str(w.message) for w in caught]
    avg, sig = on_grid(est.avg_m), on_grid(est.sigma_avg_m)
    t_est = est.time_s
    by_station = {
        st.index: {"start": st.start_m, "end": st.end_m, **rated[st.index]}
        for st in covered
        if st.index in rated
    }
    # Times count from the first rated station's start, not from the drive's first sample: with
    # the stations' route positions and the drive's speed, the latter would tell where the trip
    # started (within the trimmed stretch).
    first_start = min(e["start"] for e in by_station.values()) if by_station else 0.0
    t_ref = float(np.interp((first_start - place.offset_m) / place.scale, est.distance_m, t_est))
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
        segments.append(
            StationSegment(
                station=k,
                start_m=float(e["start"]),
                end_m=float(e["end"]),
                t_start_s=float(np.interp(d0, est.distance_m, t_est) - t_ref),
                t_end_s=float(np.interp(d1, est.distance_m, t_est) - t_ref),
                start_lat_deg=float(lat0),
                start_lon_deg=float(lon0),
                end_lat_deg=float(lat1),
                end_lon_deg=float(lon1),
                hri_m_per_km=main.iri_m_per_km,
                sigma_hri_m_per_km=main.iri_m_per_km * rel,
                iri_left_m_per_km=left.iri_m_per_km if left else None,
                iri_right_m_per_km=right.iri_m_per_km if right else None,
                gd_n0_m3=main.gd_n0_m3,
                iso_class=main.iso_class,
                valid_fraction=main.valid_fraction,
            )
        )
    if not segments:
        raise UserError("no station had enough valid estimate to rate")
    profile = PassProfile(
        drive_id="",
        start_m=float(grid[0]),
        dx_m=GRID_DX_M,
        tracks={k: v.astype(np.float32) for k, v in tracks.items()},
    )
    return DriveResult(
        profile=profile,
        n_samples=len(m.time_s),
        duration_s=float(m.time_s[-1] - m.time_s[0]),
        length_m=float(odo[-1]),
        method=identifier.name,
        placement=place,
        segments=segments,
        warnings=list(dict.fromkeys(notes)),
    )
