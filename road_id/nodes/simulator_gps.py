"""The ``vehicle_simulator``'s GPS: a route on the Earth and ``fix`` consistent with ``odom``.

With ``route`` set ('default' = the packaged route, or a GeoJSON LineString file), the drive runs
along the route from its first vertex: odometry distance d (m, odom frame) is route distance d.
The fixes are planned at start-up with :func:`road_id.model.route.gps_fixes` (the receiver model
:class:`road_id.model.route.GpsModel`, seeded by ``seed``) and published as
``sensor_msgs/NavSatFix`` (:func:`msg_adapters.navsatfix.fix_to_msg`: status FIX, GPS service,
``frame_id`` ``gps_frame``, altitude unknown (NaN), covariance ``COVARIANCE_TYPE_DIAGONAL_KNOWN``
with the model's per-axis horizontal variance ``gps_sigma_m^2 + gps_white_m^2``) when the
simulated time reaches their stamps. ``length_m`` 0 drives the whole route; a route shorter than
``length_m`` is refused at start-up. ``road_seed`` >= 0 drives the route's own road (the one
``road-id simulate --route R --road-seed N`` drives), so repeated live passes see the same road.
"""

from __future__ import annotations

import math

import numpy as np

from msg_adapters.navsatfix import fix_to_msg
from road_id.errors import UserError
from road_id.model.route import GpsModel, Route, gps_fixes
from road_id.nodes.common.parameters import ParamSpec

GPS_SPECS: dict[str, ParamSpec] = {
    "route": ParamSpec(
        "",
        "route driven and published as fix: 'default' (the packaged 5 km route) or a GeoJSON "
        "LineString file; '' = no route, no fix",
    ),
    "gps_rate_hz": ParamSpec(10.0, "fix rate, Hz (at most imu_rate_hz)", low=0.0, low_open=True),
    "gps_sigma_m": ParamSpec(
        2.5, "slowly wandering GPS error per horizontal axis, 1-sigma, m", low=0.0
    ),
    "gps_tau_s": ParamSpec(30.0, "correlation time of the wandering error, s", low=0.0),
    "gps_white_m": ParamSpec(0.5, "white GPS error per fix and axis, 1-sigma, m", low=0.0),
    "gps_frame": ParamSpec("gps", "frame_id of fix (the antenna)"),
    "road_seed": ParamSpec(
        -1,
        ">= 0 (with a route): the route's road of 'road-id simulate --route R --road-seed N', "
        "the same on every pass; -1 = a road from seed",
        low=-1,
    ),
}


class FixPlan:
    """The drive's fixes (stamps from the drive's start, s; WGS 84 deg), published in order."""

    def __init__(self, p: dict[str, object], route: Route, speed_mps: float, length_m: float):
        model = GpsModel(
            rate_hz=float(p["gps_rate_hz"]),
            sigma_m=float(p["gps_sigma_m"]),
            tau_s=float(p["gps_tau_s"]),
            white_m=float(p["gps_white_m"]),
        )
        duration = length_m / speed_mps
        self.route = route
        self.time_s, self.lat_deg, self.lon_deg = gps_fixes(
            self.route, np.array([0.0, duration]), np.array([0.0, length_m]), model, int(p["seed"])
        )
        self.sigma_m = math.hypot(model.sigma_m, model.white_m)  # per horizontal axis
        self.frame_id = str(p["gps_frame"])
        self.published = 0

    def due(self, t_s: float, epoch_ns: int) -> list:
        """NavSatFix messages of the fixes due by simulated time ``t_s`` not yet published."""
        out = []
        while self.published < self.time_s.size and self.time_s[self.published] <= t_s + 1e-9:
            k = self.published
            out.append(
                fix_to_msg(
                    epoch_ns + int(round(self.time_s[k] * 1e9)),
                    self.lat_deg[k],
                    self.lon_deg[k],
                    horizontal_sigma_m=self.sigma_m,
                    frame_id=self.frame_id,
                    covariance_known=True,
                )
            )
            self.published += 1
        return out


def route_length_m(route: Route, wanted_m: float) -> float:
    """Return the drive length on a route: ``wanted_m`` (0 = all of it); refuse a longer one."""
    if wanted_m > route.length_m + 1e-9:
        raise UserError(
            f"vehicle_simulator: route {route.name} is {route.length_m:.1f} m long; "
            f"length_m asks for {wanted_m:.1f} m"
        )
    return wanted_m or route.length_m


def check_gps(p: dict[str, object]) -> str | None:
    """Why the GPS parameters do not fit the others, or None."""
    if p["route"] and float(p["gps_rate_hz"]) > float(p["imu_rate_hz"]):
        return "gps_rate_hz must be at most imu_rate_hz (fixes go out with IMU samples)"
    if int(p["road_seed"]) >= 0 and (not p["route"] or p["road_csv"]):
        return "road_seed needs a route and no road_csv (it fixes the road along the route)"
    return None


def route_track(route: Route, gd_n0_m3: float, road_seed: int, wheelbase_m: float):
    """Return the road along ``route`` for ``road_seed``, from the rear axle's start position.

    The profile of :func:`road_id.fleet.simulate.route_road` (what ``road-id simulate --route``
    drives), cut to start at x = -wheelbase: a fixed road's drive starts with the rear axle at
    the profile's start, so odometry distance 0 is route distance 0.
    """
    from road_id.fleet.simulate import route_road
    from road_id.model.road import TrackProfile

    road = route_road(route, gd_n0_m3, road_seed, wheelbase_m)
    i0 = int(round((-wheelbase_m - road.x0_m) / road.dx_m))
    return TrackProfile(
        x0_m=road.x0_m + i0 * road.dx_m,
        dx_m=road.dx_m,
        left_m=road.left_m[i0:],
        right_m=road.right_m[i0:],
    )
