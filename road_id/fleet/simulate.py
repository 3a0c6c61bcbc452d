"""Simulated drives along a route: one road per route and road seed, any number of passes.

The road profile is generated in route distance (m), so every pass of every vehicle over the
same route and road seed meets the same road; the drive seed fixes only the sensor and GPS
noise. Vehicles with a payload are the nominal vehicle with extra sprung mass (and the inertia
of a load spread like the body's).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from road_id.model.road import TrackProfile, make_profile
from road_id.model.route import GpsModel, Route, gps_fixes
from road_id.model.simulation import Drive, simulate_drive
from road_id.model.vehicle import Vehicle

ROAD_MARGIN_M = 5.0  # road generated beyond the wheelbase before the route start and after its end


@dataclass
class RouteDrive:
    """A simulated drive on a route: the drive and its GPS fixes (time s, lat/lon deg)."""

    drive: Drive
    fix_time_s: np.ndarray
    lat_deg: np.ndarray
    lon_deg: np.ndarray
    route_start_m: float  # route distance of the front axle at the first sample


def route_road(
    route: Route, gd_n0_m3: float, road_seed: int, wheelbase_m: float, method: str = "fwn"
) -> TrackProfile:
    """Return the road along ``route`` for ``road_seed``: x is the route distance (m)."""
    margin = wheelbase_m + ROAD_MARGIN_M
    return make_profile(
        gd_n0_m3, route.length_m + 2 * margin, method=method, seed=road_seed, x0_m=-margin
    )


def with_payload(vehicle: Vehicle, payload_kg: float) -> Vehicle:
    """``vehicle`` with ``payload_kg`` at its centroid, spread like the body (inertia scaled)."""
    if payload_kg == 0:
        return vehicle
    scale = (vehicle.mass_kg + payload_kg) / vehicle.mass_kg
    if not scale > 0:
        raise ValueError(f"payload {payload_kg} kg leaves no sprung mass")
    return dataclasses.replace(
        vehicle,
        mass_kg=vehicle.mass_kg * scale,
        roll_inertia_kgm2=vehicle.roll_inertia_kgm2 * scale,
        pitch_inertia_kgm2=vehicle.pitch_inertia_kgm2 * scale,
    )


def simulate_route_drive(
    vehicle: Vehicle,
    route: Route,
    road: TrackProfile,
    speed_mps: float,
    *,
    rate_hz: float = 1000.0,
    noise: float = 0.0,
    seed: int = 0,
    start_m: float = 0.0,
    length_m: float | None = None,
    gps: GpsModel | None = None,
    progress=None,
) -> RouteDrive:
    """Drive ``route`` forward from ``start_m`` for ``length_m`` (default: to its end).

    ``road`` comes from :func:`route_road`; ``noise`` and ``seed`` as in
    :func:`~road_id.model.simulation.simulate_drive`; fixes from ``gps`` (default
    :class:`GpsModel`), seeded by ``seed``.
    """
    available = route.length_m - start_m
    length = available if length_m is None else float(length_m)
    if not 0 < length <= available + 1e-9:
        raise ValueError(
            f"the route holds {available:.1f} m after {start_m:.1f} m; asked for {length:.1f} m"
        )
    drive = simulate_drive(
        vehicle,
        road,
        speed_mps,
        duration_s=length / speed_mps,
        rate_hz=rate_hz,
        noise=noise,
        seed=seed,
        start_m=start_m,
        progress=progress,
    )
    fix_t, lat, lon = gps_fixes(
        route, drive.time_s, start_m + drive.distance_m, gps or GpsModel(), seed
    )
    return RouteDrive(
        drive=drive, fix_time_s=fix_t, lat_deg=lat, lon_deg=lon, route_start_m=float(start_m)
    )


# --------------------------------------------------------------------------- a simulated fleet
@dataclass(frozen=True)
class FleetScenario:
    """Vehicles (payload in kg each, unknown to the identifier when > 0) driving one route.

    Each vehicle makes ``passes`` drives over the whole route; pass ``j`` of vehicle ``i``
    drives at ``speeds_kmh[(i + j) % len(speeds_kmh)]``, with noise seed ``1000 i + j``.
    """

    payloads_kg: tuple[float, ...] = (0.0, 0.0, 0.0, 150.0, 250.0)
    passes: int = 4
    speeds_kmh: tuple[float, ...] = (50.0, 60.0, 70.0, 80.0, 90.0)
    road_seed: int = 7
    gd_n0_m3: float = 256e-6
    rate_hz: float = 200.0
    noise: float = 0.03


def write_fleet(
    folder, route: Route, vehicle: Vehicle, scenario: FleetScenario, route_file: str = "default"
) -> tuple[str, TrackProfile]:
    """Simulate the fleet's drives as CSVs in ``folder`` with a ``fleet.yaml`` manifest.

    Returns the manifest's path and the true road (x in route distance).
    """
    from pathlib import Path

    import yaml

    from road_id.io.drive_csv import write_drive_csv

    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    road = route_road(route, scenario.gd_n0_m3, scenario.road_seed, vehicle.wheelbase_m)
    drives, vehicles = [], {}
    for i, payload in enumerate(scenario.payloads_kg):
        label = f"car{i}"
        vehicles[label] = {"payload_known": payload == 0}
        loaded = with_payload(vehicle, payload)
        for j in range(scenario.passes):
            speed = scenario.speeds_kmh[(i + j) % len(scenario.speeds_kmh)] / 3.6
            run = simulate_route_drive(
                loaded,
                route,
                road,
                speed,
                rate_hz=scenario.rate_hz,
                noise=scenario.noise,
                seed=1000 * i + j,
            )
            name = f"{label}_pass{j}.csv"
            write_drive_csv(
                out / name, run.drive, fixes=(run.fix_time_s, run.lat_deg, run.lon_deg)
            )
            drives.append({"path": name, "vehicle": label})
    manifest = out / "fleet.yaml"
    manifest.write_text(
        yaml.safe_dump(
            {"route": route_file, "vehicles": vehicles, "drives": drives}, sort_keys=False
        )
    )
    return str(manifest), road


def true_station_hri(
    road: TrackProfile, route: Route, station_m: float = 100.0, dx_m: float = 0.05
) -> dict[int, float]:
    """HRI (m/km) of the true road's axle average over each station of the route."""
    from road_id.roughness import segment_roughness

    end = np.floor(route.length_m / station_m + 1e-9) * station_m
    grid = np.arange(0.0, end + 1e-9, dx_m)
    avg = np.interp(grid, road.distance_m, 0.5 * (road.left_m + road.right_m))
    rows = segment_roughness(grid, {"single": avg}, station_m)
    return {
        int(round(r.start_m / station_m)): r.iri_m_per_km
        for r in rows
        if r.end_m - r.start_m >= station_m - 1e-6
    }
