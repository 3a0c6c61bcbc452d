"""Live calibration against offline: the node's path with ``calibrate:=true`` on held-out drives.

Per case (a car unlike its book, a 4 km class C drive at 3 % noise, the IMU off the centroid):
the live path of the ``road_identifier`` node without ROS (:class:`road_id.streaming.
ImuStreamConverter` -> :class:`road_id.identification.online.OnlineIdentifier` over a
:class:`road_id.identification.calibrating_stream.CalibratingIdentifier`, 20-sample chunks as the
node batches them at 1 kHz) against ``road-id identify --calibrate`` on the same record (the fit
on the whole drive, the identifier built for the fitted car: a learned stage trained for it on
first use). Reported: where the live car first switched, the live fit at 3 km (response off the
true car, every true scale inside its interval), and the axle-average relative RMS error of both
over the kilometre after 3 km; in brackets offline with the book car's learned stage on the
fitted car's smoother, as live.

    python -m road_id.evaluation.online_calibration [--method kalman] [--rate 1000]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time

import numpy as np

from road_id.calibration.compare import response_error
from road_id.calibration.fit import calibrate
from road_id.calibration.online import OnlineCalibrator
from road_id.calibration.parameters import scaled_vehicle
from road_id.evaluation.scoring import score_estimate
from road_id.identification import dataset, registry
from road_id.identification.calibrating_stream import CalibratingIdentifier, identifier_on_car
from road_id.identification.identify import build_identifier, identify_measurements
from road_id.identification.online import OnlineIdentifier
from road_id.identification.profile import DEFAULT_OUTPUT_DX_M, ProfileEstimate
from road_id.identification.training import HELDOUT_SEED_BASE
from road_id.model.road import make_profile
from road_id.model.simulation import Drive, simulate_drive
from road_id.model.vehicle import Vehicle, load_vehicle
from road_id.signals import from_imu
from road_id.streaming import ImuStreamConverter

SEED_BASE = HELDOUT_SEED_BASE + 95_000
LEVER_ARM_M = (0.6, 0.3, 0.25)  # the IMU off the centroid (m, body axes)
CASES = (  # label, scales on the book car, km/h, Gd(n0) m^3
    ("payload +22 %", {"mass": 1.22}, 68.0, 220e-6),
    ("dampers at 70 %", {"damping_front": 0.7, "damping_rear": 0.7}, 86.0, 330e-6),
    (
        "mass +13 %, dampers 80 %, tyres 90 %",
        {"mass": 1.13, "damping_front": 0.8, "damping_rear": 0.8, "tyre": 0.9},
        62.0,
        260e-6,
    ),
    ("the book car", {}, 78.0, 300e-6),
)


def held_out_drive(
    truth: Vehicle,
    kmh: float,
    gd_n0_m3: float,
    seed: int,
    rate_hz: float = 1000.0,
    length_m: float = 4000.0,
) -> Drive:
    """Simulate one case's drive: ``length_m`` at ``kmh`` on a road of level ``gd_n0_m3``.

    3 % noise; the front axle at road coordinate 0 at t = 0, so ``distance_m`` starts at 0 m.
    """
    u = kmh / 3.6
    road = make_profile(gd_n0_m3, length_m + 20.0, seed=seed, x0_m=-10.0)
    return simulate_drive(
        truth,
        road,
        u,
        duration_s=length_m / u,
        rate_hz=rate_hz,
        noise=0.03,
        seed=seed,
        start_m=0.0,
    )


def live_case(
    book: Vehicle,
    scales: dict,
    kmh: float,
    gd_n0_m3: float,
    seed: int,
    method: str,
    rate_hz: float = 1000.0,
    length_m: float = 4000.0,
) -> dict:
    """Run one case live and offline; return the figures (see module docstring)."""
    truth = scaled_vehicle(book, scales)
    u = kmh / 3.6
    drive = held_out_drive(truth, kmh, gd_n0_m3, seed, rate_hz, length_m)
    base = build_identifier(book, method=method, source="imu", input_rate_hz=rate_hz)
    pose = book.imu_pose

    def calibrator(grid_hz: float) -> OnlineCalibrator:
        # The roll rate too, as offline: the IMU measures it whether or not it is identified.
        return OnlineCalibrator(book, grid_hz, use_roll=True, imu_position_m=book.imu_position_m)

    online = OnlineIdentifier(CalibratingIdentifier(base, book, calibrator), rate_hz)
    stream = online.stream
    conv = ImuStreamConverter(rate_hz, pose=pose, use_roll=True)
    parts, first_switch_m, at_3km = [], None, None
    cpu = time.process_time()
    for a in range(0, len(drive), 20):
        s = slice(a, a + 20)
        chunk = conv.push(
            drive.time_s[s], drive.speed_mps[s], drive.specific_force[s], drive.gyro[s]
        )
        if len(chunk):
            parts += online.push(
                chunk.time_s,
                chunk.speed_mps,
                chunk.body_acc,
                distance_start_m=0.0,
                valid=chunk.valid,
                imu=chunk.imu,
            )
        d = float(drive.distance_m[min(a + 20, len(drive)) - 1])
        if first_switch_m is None and stream.in_handover:
            first_switch_m = d
        if at_3km is None and d >= 3000.0:
            at_3km = (stream.status, stream.car)
    parts += online.flush()
    cpu = time.process_time() - cpu
    live = ProfileEstimate.concatenate(parts)
    m = from_imu(
        drive.time_s,
        drive.speed_mps,
        drive.specific_force,
        drive.gyro,
        pose=pose,
        input_rate_hz=rate_hz,
    )
    offline_fit = calibrate(book, m)
    fitted_identifier = build_identifier(
        offline_fit.fitted, method=method, source="imu", input_rate_hz=rate_hz
    )
    offline = identify_measurements(fitted_identifier, m)
    distance = dataset.front_axle_distance(m.time_s, m.speed_mps)

    def kilometre_error(est: ProfileEstimate) -> float:
        part = est.subset((est.distance_m > 3000.0) & (est.distance_m <= 4000.0))
        score = score_estimate(part, distance, drive.q[:, :2], base.band_m)["avg"]
        return float(score.relative_rms_error)

    # The learned stage of the book car on the fitted car's smoother (what the live path does).
    book_stage = identify_measurements(identifier_on_car(base, offline_fit.fitted), m)
    status, car = at_3km
    cal = status.calibration
    d = live.distance_m
    return {
        "first_switch_m": first_switch_m,
        "state_at_3km": status.state,
        "live_scales_at_3km": {e.parameter.name: (e.scale, e.low, e.high) for e in cal.estimates}
        if cal
        else {},
        "truth_inside": bool(cal)
        and all(e.low <= scales.get(e.parameter.name, 1.0) <= e.high for e in cal.estimates),
        "live_fit_response_off": response_error(cal.fitted, truth) if cal else None,
        "car_in_use_response_off": response_error(car, truth),
        "offline_response_off": response_error(offline_fit.fitted, truth),
        "book_response_off": response_error(book, truth),
        "live_error": kilometre_error(live),
        "offline_error": kilometre_error(offline),
        "offline_book_stage_error": kilometre_error(book_stage),
        "switches": stream.switches,
        "each_point_once": bool(np.allclose(np.diff(d), DEFAULT_OUTPUT_DX_M, rtol=0, atol=1e-6)),
        "live_cpu_s": cpu,
        "drive_s": length_m / u,
    }


def main(argv: list[str] | None = None) -> int:
    """Print the live-against-offline table for every case."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--method", default=registry.DEFAULT, choices=("kalman", "grnn-smoother"))
    p.add_argument("--rate", type=float, default=1000.0, help="IMU rate, Hz")
    p.add_argument("--cases", default="0,1,2,3", help="which cases, by index (default: all)")
    args = p.parse_args(argv)
    book = dataclasses.replace(load_vehicle(), imu_position_m=LEVER_ARM_M)
    print(
        f"{args.method}, IMU at {LEVER_ARM_M} m, {args.rate:g} Hz, 4 km, class C, 3 % noise\n\n"
        "| true car | km/h | first switch | live fit at 3 km (95 %) | response off: book / live "
        "at 3 km / car in use / offline | error 3-4 km live / offline (book car's stage) | "
        "live CPU / drive |\n|---|---|---|---|---|---|---|"
    )
    for i in (int(k) for k in args.cases.split(",")):
        label, scales, kmh, gd = CASES[i]
        r = live_case(book, scales, kmh, gd, SEED_BASE + i, args.method, args.rate)
        fit = ", ".join(
            f"{k} {v:.3f} [{lo:.3f}, {hi:.3f}]"
            for k, (v, lo, hi) in r["live_scales_at_3km"].items()
        )
        switch = "-" if r["first_switch_m"] is None else f"{r['first_switch_m']:.0f} m"
        print(
            f"| {label} | {kmh:g} | {switch} | {r['state_at_3km']}: {fit}"
            f"{'' if r['truth_inside'] else ' (truth outside)'} | {r['book_response_off']:.3f} / "
            f"{r['live_fit_response_off'] or float('nan'):.3f} / "
            f"{r['car_in_use_response_off']:.3f} / {r['offline_response_off']:.3f} | "
            f"{r['live_error']:.4f} / {r['offline_error']:.4f} "
            f"({r['offline_book_stage_error']:.4f}) | "
            f"{r['live_cpu_s']:.0f} s / {r['drive_s']:.0f} s |",
            flush=True,
        )
        if not r["each_point_once"]:
            print("  (the live profile has a hole or a repeated point)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
