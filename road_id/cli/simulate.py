"""``road-id simulate``: drive the vehicle model over a road and write a drive CSV."""

from __future__ import annotations

import argparse

import numpy as np

from road_id.cli.common import add_vehicle, output_path, progress_bar, vehicle_arg
from road_id.errors import UserError
from road_id.fleet.simulate import route_road, simulate_route_drive
from road_id.io.drive_csv import write_drive_csv
from road_id.io.road_csv import read_road_csv
from road_id.io.route import read_route
from road_id.model.drive_plan import plan_drive
from road_id.model.iso8608 import class_gd_n0
from road_id.model.multibody import simulate_multibody_drive
from road_id.model.route import GpsModel
from road_id.model.simulation import simulate_drive


def add(sub: argparse._SubParsersAction) -> None:
    """Register ``road-id simulate`` on ``sub``."""
    p = sub.add_parser(
        "simulate",
        help="drive the vehicle model over a road and write a CSV",
        description="Simulate the full car over an ISO 8608 road (or a measured "
        "profile) and write time series of road inputs, body "
        "accelerations and IMU signals.",
    )
    add_vehicle(p)
    road = p.add_mutually_exclusive_group()
    road.add_argument(
        "--road-class", default=None, help="ISO 8608 class A-H (geometric-mean level; default C)"
    )
    road.add_argument("--gd", type=float, help="Gd(n0) in m^3, e.g. 256e-6")
    road.add_argument(
        "--road-csv", help="measured profile CSV: distance_m,left_m,right_m (or elevation_m)"
    )
    p.add_argument(
        "--road-method",
        choices=("fwn", "harmonic"),
        default="fwn",
        help="generator: filtered white noise (default) or harmonic superposition",
    )
    p.add_argument("--speed-kmh", type=float, default=80.0, help="constant speed (default 80)")
    span = p.add_mutually_exclusive_group()
    span.add_argument("--length-m", type=float, help="drive length (default 1000 m)")
    span.add_argument("--duration-s", type=float, help="drive duration")
    p.add_argument("--rate-hz", type=float, default=1000.0, help="sample rate (default 1000)")
    p.add_argument(
        "--imu-rate-hz",
        type=float,
        default=None,
        metavar="R",
        help="an IMU stream at R Hz (any rate, e.g. 397.3) instead of --rate-hz; the IMU sits at "
        "the vehicle YAML's imu.position_m, turned by imu.orientation_rpy_rad",
    )
    p.add_argument(
        "--jitter-s",
        type=float,
        default=0.0,
        metavar="S",
        help="Gaussian jitter (std, s) of the sample times, e.g. 0.0002",
    )
    p.add_argument(
        "--drop-fraction",
        type=float,
        default=0.0,
        metavar="F",
        help="fraction of samples dropped at random, e.g. 0.01",
    )
    p.add_argument(
        "--layout",
        choices=("full", "imu", "body"),
        default=None,
        help="CSV columns: every one (default), the IMU layout (default with --imu-rate-hz, "
        "--jitter-s or --drop-fraction) or the body layout; truth columns always",
    )
    p.add_argument("--seed", type=int, default=0, help="road and noise seed (default 0)")
    p.add_argument(
        "--route",
        metavar="ROUTE.geojson|default",
        help="drive this GeoJSON LineString route from its start (default length: all of it) and "
        "write GPS fixes as lat_deg, lon_deg (docs/fleet.md)",
    )
    p.add_argument(
        "--road-seed",
        type=int,
        help="with --route: the road's seed, so passes see the same road (default --seed); "
        "--seed then fixes the noise",
    )
    p.add_argument("--gps-rate-hz", type=float, default=10.0, help="GPS fix rate (default 10)")
    p.add_argument(
        "--noise", type=float, default=0.0, help="white noise as a fraction of each channel's RMS"
    )
    p.add_argument(
        "--engine",
        choices=("linear", "multibody"),
        default="linear",
        help="the exact 7-DOF model (default) or the MuJoCo multibody virtual experiment",
    )
    p.add_argument(
        "--tyre-model",
        choices=("point", "lift_off"),
        default="point",
        help="with --engine multibody: a bilateral point tyre (default) or a push-only one that "
        "leaves the road (its share of time in the air is printed)",
    )
    p.add_argument("--out", required=True, help="output CSV")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Simulate the drive described by ``args`` and write its drive CSV to ``--out``; return 0."""
    vehicle = vehicle_arg(args.vehicle)
    if not 0 < args.speed_kmh < float("inf"):
        raise UserError("--speed-kmh must be a finite number > 0")
    for flag, value in (("--length-m", args.length_m), ("--duration-s", args.duration_s)):
        if value is not None and not 0 < value < float("inf"):
            raise UserError(f"{flag} must be a finite number > 0")
    stream = args.imu_rate_hz is not None or args.jitter_s or args.drop_fraction
    rate_hz = args.imu_rate_hz if args.imu_rate_hz is not None else args.rate_hz
    if not 0 < rate_hz < float("inf"):
        raise UserError("--rate-hz (or --imu-rate-hz) must be a finite number > 0")
    if not 0 <= args.jitter_s < 0.25 / rate_hz:
        raise UserError(
            f"--jitter-s must be in [0, a quarter sample period = {0.25 / rate_hz:g} s)"
        )
    if not 0 <= args.drop_fraction < 0.5:
        raise UserError("--drop-fraction must be in [0, 0.5)")
    if args.tyre_model != "point" and args.engine != "multibody":
        raise UserError(
            "--tyre-model lift_off needs --engine multibody (the linear car's tyre pulls)"
        )
    if stream and args.engine == "multibody":
        raise UserError("--imu-rate-hz, --jitter-s and --drop-fraction need --engine linear")
    layout = args.layout or ("imu" if stream else "full")
    if not 0 <= args.noise < 1:
        raise UserError("--noise is a fraction of each channel's RMS, in [0, 1)")
    out = output_path(args.out)
    if args.route is not None:
        return run_route(args, vehicle, out)
    road = read_road_csv(args.road_csv) if args.road_csv else None
    gd = (
        None
        if road is not None
        else (args.gd if args.gd is not None else class_gd_n0(args.road_class or "C"))
    )
    plan = plan_drive(
        vehicle,
        args.speed_kmh / 3.6,
        length_m=args.length_m,
        duration_s=args.duration_s,
        gd_n0_m3=gd,
        road=road,
        road_method=args.road_method,
        seed=args.seed,
    )
    n = int(round(plan.duration_s * rate_hz)) + 1
    # Timing faults are a property of the IMU stream, which only the linear engine simulates.
    timing = (
        {"tyre_model": args.tyre_model}
        if args.engine == "multibody"
        else {"jitter_s": args.jitter_s, "drop_fraction": args.drop_fraction}
    )
    simulate = simulate_multibody_drive if args.engine == "multibody" else simulate_drive
    with progress_bar(n, "simulate", "samples") as bar:

        def progress(done: int) -> None:
            bar.update(done - bar.n)

        drive = simulate(
            vehicle,
            plan.road,
            plan.speed_mps,
            duration_s=plan.duration_s,
            rate_hz=rate_hz,
            noise=args.noise,
            seed=args.seed,
            start_m=plan.start_m,
            progress=progress,
            **timing,
        )
    write_drive_csv(out, drive, layout)
    rms = np.sqrt(np.mean(drive.body_acc_true**2, axis=0))
    print(
        f"{vehicle.name}: {len(drive)} samples, {drive.distance_m[-1]:.1f} m at "
        f"{args.speed_kmh:g} km/h ({args.engine}); body RMS z5'' {rms[0]:.3f} m/s^2, "
        f"roll {rms[1]:.3f} rad/s^2, pitch {rms[2]:.3f} rad/s^2 -> {out}"
    )
    contact = getattr(drive, "in_contact", None)
    if args.tyre_model == "lift_off" and contact is not None:
        air = 100 * (~contact).mean(axis=0)
        print(
            "tyres in the air (FL, FR, RL, RR): "
            + ", ".join(f"{a:.1f} %" for a in air)
            + " of the time"
        )
    return 0


def run_route(args: argparse.Namespace, vehicle, out: str) -> int:
    """``simulate --route``: a drive along a route over its seeded road, with GPS fixes."""
    if args.road_csv or args.engine != "linear":
        raise UserError(
            "--route drives a generated road with the linear model; drop --road-csv and --engine"
        )
    if not 0 < args.gps_rate_hz <= args.rate_hz:
        raise UserError("--gps-rate-hz must be > 0 and at most --rate-hz")
    route = read_route(args.route)
    speed = args.speed_kmh / 3.6
    length = args.length_m if args.duration_s is None else args.duration_s * speed
    if length is not None and length > route.length_m:
        raise UserError(f"the route is {route.length_m:.1f} m long; asked for {length:.1f} m")
    gd = args.gd if args.gd is not None else class_gd_n0(args.road_class or "C")
    road_seed = args.seed if args.road_seed is None else args.road_seed
    road = route_road(route, gd, road_seed, vehicle.wheelbase_m, method=args.road_method)
    run = simulate_route_drive(
        vehicle,
        route,
        road,
        speed,
        rate_hz=args.rate_hz,
        noise=args.noise,
        seed=args.seed,
        length_m=length,
        gps=GpsModel(rate_hz=args.gps_rate_hz),
    )
    write_drive_csv(out, run.drive, fixes=(run.fix_time_s, run.lat_deg, run.lon_deg))
    print(
        f"{vehicle.name}: {len(run.drive)} samples, {run.drive.distance_m[-1]:.1f} m of route "
        f"{route.name} ({route.length_m:.0f} m) at {args.speed_kmh:g} km/h, road seed "
        f"{road_seed}, {run.fix_time_s.size} GPS fixes -> {out}"
    )
    return 0
