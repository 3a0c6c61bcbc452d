"""The ``road-id`` command line: offline work on drives, models, profiles and bags.

Each sub-command is a pair ``_add_<name>(subparsers)`` / ``_cmd_<name>(args) -> int``.
Handlers parse nothing themselves: they turn arguments into calls on the core and
print results. User errors raise :class:`road_id.errors.UserError`; ``main`` prints
them without a traceback and exits 2.
"""
from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from road_id.errors import UserError


# --------------------------------------------------------------------------- shared helpers
def _progress_bar(total: int, desc: str, unit: str = "it"):
    """A tqdm bar on stderr (silent when stderr is not a terminal and CI is set)."""
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit=unit, unit_scale=True, leave=False, file=sys.stderr,
                disable=None)


def _vehicle(path: str | None):
    from road_id.model.vehicle import load_vehicle

    return load_vehicle(path)


def _floats(text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None
    if not values:
        raise argparse.ArgumentTypeError("expected at least one number")
    return values


def _classes(text: str) -> tuple[str, ...]:
    from road_id.model.iso8608 import class_gd_n0

    names = tuple(v.strip().upper() for v in text.split(",") if v.strip())
    for name in names:
        try:
            class_gd_n0(name)
        except UserError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
    return names


# --------------------------------------------------------------------------- simulate
def _add_simulate(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("simulate", help="drive the vehicle model over a road and write a CSV",
                       description="Simulate the full car over an ISO 8608 road (or a measured profile) and "
                                   "write time series of road inputs, body accelerations and IMU signals.")
    p.add_argument("--vehicle", help="vehicle YAML (default: the paper's micro car)")
    road = p.add_mutually_exclusive_group()
    road.add_argument("--road-class", default=None, help="ISO 8608 class A-H (geometric-mean level; default C)")
    road.add_argument("--gd", type=float, help="Gd(n0) in m^3, e.g. 256e-6")
    road.add_argument("--road-csv", help="measured profile CSV: distance_m,left_m,right_m (or elevation_m)")
    p.add_argument("--road-method", choices=("fwn", "harmonic"), default="fwn",
                   help="generator: filtered white noise (default) or harmonic superposition")
    p.add_argument("--speed-kmh", type=float, default=80.0, help="constant speed (default 80)")
    span = p.add_mutually_exclusive_group()
    span.add_argument("--length-m", type=float, help="drive length (default 1000 m)")
    span.add_argument("--duration-s", type=float, help="drive duration")
    p.add_argument("--rate-hz", type=float, default=1000.0, help="sample rate (default 1000)")
    p.add_argument("--imu-rate-hz", type=float, default=None, metavar="R",
                   help="an IMU stream at R Hz (any rate, e.g. 397.3) instead of --rate-hz; the "
                        "IMU sits at the vehicle YAML's imu.position_m, turned by "
                        "imu.orientation_rpy_rad")
    p.add_argument("--jitter-s", type=float, default=0.0, metavar="S",
                   help="Gaussian jitter (std, s) of the sample times, e.g. 0.0002")
    p.add_argument("--drop-fraction", type=float, default=0.0, metavar="F",
                   help="fraction of samples dropped at random, e.g. 0.01")
    p.add_argument("--layout", choices=("full", "imu", "body"), default=None,
                   help="CSV columns: every one (default), the IMU layout (default with "
                        "--imu-rate-hz, --jitter-s or --drop-fraction) or the body layout; "
                        "truth columns always")
    p.add_argument("--seed", type=int, default=0, help="road and noise seed (default 0)")
    p.add_argument("--noise", type=float, default=0.0, help="white noise as a fraction of each channel's RMS")
    p.add_argument("--engine", choices=("linear", "multibody"), default="linear",
                   help="the exact 7-DOF model (default) or the MuJoCo multibody virtual experiment")
    p.add_argument("--out", required=True, help="output CSV")
    p.set_defaults(handler=_cmd_simulate)


def _cmd_simulate(args: argparse.Namespace) -> int:
    import numpy as np

    from road_id.io.drive_csv import write_drive_csv
    from road_id.model.iso8608 import class_gd_n0
    from road_id.model.road import make_profile, profile_from_samples
    from road_id.model.simulation import simulate_drive

    vehicle = _vehicle(args.vehicle)
    if not args.speed_kmh > 0:
        raise UserError("--speed-kmh must be > 0")
    stream = args.imu_rate_hz is not None or args.jitter_s or args.drop_fraction
    if args.imu_rate_hz is not None:
        args.rate_hz = args.imu_rate_hz
    if not (args.rate_hz > 0 and np.isfinite(args.rate_hz)):
        raise UserError("--rate-hz (or --imu-rate-hz) must be > 0")
    if not 0 <= args.jitter_s < 0.25 / args.rate_hz:
        raise UserError("--jitter-s must be in [0, a quarter sample period = "
                        f"{0.25 / args.rate_hz:g} s)")
    if not 0 <= args.drop_fraction < 0.5:
        raise UserError("--drop-fraction must be in [0, 0.5)")
    if stream and args.engine == "multibody":
        raise UserError("--imu-rate-hz, --jitter-s and --drop-fraction need --engine linear")
    layout = args.layout or ("imu" if stream else "full")
    if not 0 <= args.noise < 1:
        raise UserError("--noise is a fraction of each channel's RMS, in [0, 1)")
    u = args.speed_kmh / 3.6
    if args.road_csv:
        from road_id.io.profile_csv import read_profile_csv

        table = read_profile_csv(args.road_csv)
        tracks = table.estimate_tracks()
        left = tracks.get("left", tracks.get("single", tracks.get("avg")))
        right = tracks.get("right", left)
        try:
            road = profile_from_samples(table.distance_m, left, right)
        except ValueError as exc:
            raise UserError(f"{args.road_csv}: {exc}") from None
        start = road.x0_m + vehicle.wheelbase_m
        available = road.end_m - start
        length = args.length_m or (args.duration_s * u if args.duration_s else available)
        if length > available + 1e-9:
            raise UserError(f"{args.road_csv} holds {available:.1f} m after the first wheelbase; "
                            f"asked for {length:.1f} m")
    else:
        gd = args.gd if args.gd is not None else class_gd_n0(args.road_class or "C")
        if not gd > 0:
            raise UserError("--gd must be > 0 m^3")
        length = args.length_m or (args.duration_s * u if args.duration_s else 1000.0)
        margin = vehicle.wheelbase_m + 5.0
        road = make_profile(gd, length + 2 * margin, method=args.road_method, seed=args.seed, x0_m=-margin)
        start = 0.0
    if not length > 0:
        raise UserError("the drive must be longer than 0 m")
    duration = length / u
    n = int(round(duration * args.rate_hz)) + 1
    with _progress_bar(n, "simulate", "samples") as bar:
        def progress(done: int) -> None:
            bar.update(done - bar.n)

        if args.engine == "multibody":
            from road_id.model.multibody import simulate_multibody_drive

            drive = simulate_multibody_drive(vehicle, road, u, duration_s=duration, rate_hz=args.rate_hz,
                                             noise=args.noise, seed=args.seed, start_m=start, progress=progress)
        else:
            drive = simulate_drive(vehicle, road, u, duration_s=duration, rate_hz=args.rate_hz, noise=args.noise,
                                   seed=args.seed, start_m=start, progress=progress,
                                   jitter_s=args.jitter_s, drop_fraction=args.drop_fraction)
    write_drive_csv(args.out, drive, layout)
    rms = np.sqrt(np.mean(drive.body_acc_true**2, axis=0))
    print(f"{vehicle.name}: {len(drive)} samples, {drive.distance_m[-1]:.1f} m at {args.speed_kmh:g} km/h "
          f"({args.engine}); body RMS z5'' {rms[0]:.3f} m/s^2, roll {rms[1]:.3f} rad/s^2, "
          f"pitch {rms[2]:.3f} rad/s^2 -> {args.out}")
    return 0


# --------------------------------------------------------------------------- train
def _add_train(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("train", help="simulate training drives and fit an identifier model",
                       description="Simulate drives over ISO roads with the vehicle model (training seeds only) "
                                   "and fit an identifier. Evaluate it with 'road-id evaluate' on held-out drives.")
    p.add_argument("--vehicle", help="vehicle YAML (default: the paper's micro car)")
    p.add_argument("--method", choices=("grnn", "grnn-window", "grnn-paper", "ridge"), default="grnn")
    p.add_argument("--speeds-kmh", type=_floats, default=None,
                   help="training speeds, e.g. 40,60,80,100,120 (default 40 to 120 every 10)")
    p.add_argument("--classes", type=_classes, default=None, help="ISO classes, e.g. B,C,D (default)")
    p.add_argument("--noise", type=float, default=0.05, help="training noise fraction (default 0.05)")
    roll = p.add_mutually_exclusive_group()
    roll.add_argument("--roll", dest="roll", action="store_true", help="use the roll channel (separates tracks)")
    roll.add_argument("--no-roll", dest="roll", action="store_false", help="bounce and pitch only (default)")
    p.add_argument("--length-m", type=float, default=None, help="length of each training drive (default 1500)")
    p.add_argument("--centres", type=int, default=None, help="clustered GRNN with this many k-means centres")
    p.add_argument("--source", choices=("body", "imu"), default="body",
                   help="train on body accelerations or on IMU signals (at the vehicle YAML's IMU pose)")
    p.add_argument("--input-rate-hz", type=float, default=None,
                   help="rate of the simulated training streams (default 1000; match the IMU's)")
    p.add_argument("--out", required=True, help="model file (.npz)")
    p.set_defaults(handler=_cmd_train, roll=False)


def _train_with_progress(vehicle, spec):
    from road_id.identification.training import train

    n_drives = len(spec.speeds_kmh) * (len(spec.classes) + 1)
    if spec.method == "grnn":
        n_drives += len(spec.speeds_kmh) * len(spec.classes)
    with _progress_bar(n_drives, f"train {spec.method}", "drives") as bar:
        def progress(message: str) -> None:
            if message.startswith("simulating"):
                bar.update(1)
            bar.set_postfix_str(message)

        return train(vehicle, spec, progress=progress)


def _cmd_train(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from road_id.identification.model_file import save_model
    from road_id.identification.training import TrainingSpec

    vehicle = _vehicle(args.vehicle)
    spec = TrainingSpec(method=args.method, use_roll=args.roll, source=args.source)
    changes = {k: v for k, v in (("speeds_kmh", args.speeds_kmh), ("classes", args.classes),
                                 ("length_m", args.length_m), ("n_centres", args.centres),
                                 ("input_rate_hz", args.input_rate_hz)) if v is not None}
    try:
        spec = replace(spec, noise=args.noise, **changes)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    model = _train_with_progress(vehicle, spec)
    path = save_model(model, args.out)
    print(f"trained {spec.method} ({'with' if spec.use_roll else 'without'} roll) for {vehicle.name} on "
          f"{len(model.seeds)} drives: speeds {', '.join(f'{s:g}' for s in spec.speeds_kmh)} km/h, classes "
          f"{','.join(spec.classes)}, noise {spec.noise:g} -> {path}")
    return 0


# --------------------------------------------------------------------------- identify
def _add_identify(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("identify", help="estimate the road profile from a recorded drive",
                       description="Estimate the band-limited front-track profile from a drive CSV (body or IMU "
                                   "layout, see road_id.io.drive_csv) or a bag directory.")
    p.add_argument("input", help="drive CSV or rosbag2 directory")
    p.add_argument("--model", help="model file from 'road-id train' (default: the packaged default model)")
    p.add_argument("--method", choices=("grnn", "grnn-window", "grnn-paper", "ridge", "kalman"), default=None,
                   help="identifier (default grnn, or the model's method)")
    p.add_argument("--vehicle", help="vehicle YAML (default: the paper's micro car)")
    p.add_argument("--dx-m", type=float, default=0.1, help="output grid spacing (default 0.1 m)")
    roll = p.add_mutually_exclusive_group()
    roll.add_argument("--roll", dest="roll", action="store_true", default=None,
                      help="use roll: separates the left and right tracks (needs roll in the input; the default "
                           "roll model is trained on first use)")
    roll.add_argument("--no-roll", dest="roll", action="store_false", help="ignore roll")
    p.add_argument("--out", required=True, help="estimate CSV")
    p.set_defaults(handler=_cmd_identify)


def _cmd_identify(args: argparse.Namespace) -> int:
    from road_id.identification.pipeline import identify_input, write_estimate_csv

    vehicle = _vehicle(args.vehicle)
    result = identify_input(args.input, vehicle, model_path=args.model, method=args.method, use_roll=args.roll,
                            dx_m=args.dx_m, progress_bar=_progress_bar)
    write_estimate_csv(args.out, result)
    est = result.estimate
    print(f"{est.method}: {len(est)} points over {est.distance_m[-1] - est.distance_m[0]:.1f} m "
          f"({'left/right separated' if est.tracks_separable else 'axle average; tracks not separable without roll'})"
          f" -> {args.out}")
    for warning in result.warnings:
        print(f"road-id identify: warning: {warning}", file=sys.stderr)
    if result.scores:
        for track, sc in result.scores.items():
            print(f"  vs truth ({track}, {result.band_m[0]:g}-{result.band_m[1]:g} m band): relative RMS error "
                  f"{sc.relative_rms_error:.3f}, correlation {sc.correlation:.3f}")
    return 0


# --------------------------------------------------------------------------- evaluate
def _add_evaluate(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("evaluate", help="score every identifier on held-out drives",
                       description="Run every identifier on held-out drives (fresh seeds, unseen speeds and classes, "
                                   "noise levels, with and without roll, the MuJoCo multibody car) and write JSON, a "
                                   "Markdown table and PNG plots.")
    p.add_argument("--vehicle", help="vehicle YAML (default: the paper's micro car)")
    p.add_argument("--methods", default=",".join(("grnn-paper", "grnn-window", "ridge", "grnn", "kalman")),
                   help="comma-separated methods (default: all)")
    p.add_argument("--quick", action="store_true", help="a smaller grid on shorter drives")
    p.add_argument("--out", default="evaluation", help="output directory (default ./evaluation)")
    p.set_defaults(handler=_cmd_evaluate)


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from pathlib import Path

    from road_id.evaluation.evaluate import ALL_METHODS, evaluate, markdown_table, plan

    methods = tuple(m.strip() for m in args.methods.split(",") if m.strip())
    unknown = [m for m in methods if m not in ALL_METHODS]
    if unknown:
        raise UserError(f"unknown method(s) {', '.join(unknown)}; choose from {', '.join(ALL_METHODS)}")
    vehicle = _vehicle(args.vehicle)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    total = len(plan(methods, args.quick))
    with _progress_bar(total, "evaluate", "cases") as bar:
        def progress(message: str) -> None:
            if not message.startswith("model"):
                bar.update(1)
            bar.set_postfix_str(message)

        ev = evaluate(vehicle, methods, quick=args.quick, progress=progress, plot_dir=out)
    (out / "evaluation.json").write_text(ev.to_json())
    table = markdown_table(ev)
    (out / "evaluation.md").write_text(table)
    print(table)
    print(f"wrote {out / 'evaluation.json'}, {out / 'evaluation.md'} and estimate_<method>.png")
    return 0


# --------------------------------------------------------------------------- iri
def _add_iri(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("iri", help="IRI and ISO 8608 class per road segment of a profile CSV",
                       description="IRI (ASTM E1926), HRI and ISO 8608 class per segment of a profile CSV "
                                   "with distance_m and elevation_m, or left_m,right_m (optionally avg_m).")
    p.add_argument("profile", metavar="PROFILE.csv", help="profile CSV (distance_m and elevation_m or left_m,right_m)")
    p.add_argument("--segment-m", type=float, default=100.0, help="segment length in m (default 100)")
    p.add_argument("--band-m", type=float, nargs=2, default=(0.5, 30.0), metavar=("SHORTEST", "LONGEST"),
                   help="wavelength band (m) of the ISO 8608 fit (default 0.5 30)")
    p.add_argument("--out", metavar="SEGMENTS.csv", help="write the segment table here instead of printing it")
    p.set_defaults(handler=_cmd_iri)


def _cmd_iri(args: argparse.Namespace) -> int:
    import warnings

    from road_id import roughness
    from road_id.io import profile_csv as profile_io

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", roughness.RoughnessWarning)
        table = profile_io.read_profile_csv(args.profile)
        tracks = table.estimate_tracks()
        segments = roughness.segment_roughness(table.distance_m, tracks, args.segment_m, tuple(args.band_m))
        whole = {("hri" if name == "avg" else name): roughness.iri(table.distance_m, y)
                 for name, y in tracks.items()}
        if "left" in tracks and "avg" not in tracks:
            whole["hri"] = roughness.iri(table.distance_m, 0.5 * (tracks["left"] + tracks["right"]))
    for w in dict.fromkeys(str(w.message) for w in caught):
        print(f"road-id iri: warning: {w}", file=sys.stderr)
    print("whole-profile IRI (m/km): " + ", ".join(f"{k} {v:.4f}" for k, v in whole.items()))
    if args.out:
        path = profile_io.write_segments_csv(args.out, segments)
        print(f"{len(segments)} segment rows written to {path}")
        return 0
    cols = profile_io.SEGMENT_COLUMNS
    rows = [profile_io.format_segment_row(s) for s in segments]
    widths = [max(len(c), *(len(r[i]) for r in rows)) if rows else len(c) for i, c in enumerate(cols)]
    print("  ".join(c.rjust(w) for c, w in zip(cols, widths)))
    for r in rows:
        print("  ".join(v.rjust(w) for v, w in zip(r, widths)))
    return 0


# --------------------------------------------------------------------------- report
def _add_report(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("report", help="plots, segment table and an HTML page for a bag or CSV",
                       description="Write PNG plots, segment CSVs and a self-contained index.html for an "
                                   "identified profile CSV (distance_m,left_m,right_m,avg_m and optional "
                                   "truth_left_m,truth_right_m,truth_avg_m; or elevation_m and truth_elevation_m).")
    p.add_argument("input", metavar="INPUT", help="profile CSV (an identify output)")
    p.add_argument("--out", required=True, metavar="DIR", help="folder for the report (created if missing)")
    p.add_argument("--segment-m", type=float, default=100.0, help="segment length in m (default 100)")
    p.add_argument("--band-m", type=float, nargs=2, default=(0.5, 30.0), metavar=("SHORTEST", "LONGEST"),
                   help="wavelength band (m) of the ISO 8608 fit (default 0.5 30)")
    p.add_argument("--title", help="page title (default: the input file name)")
    p.set_defaults(handler=_cmd_report)


def _cmd_report(args: argparse.Namespace) -> int:
    import warnings
    from pathlib import Path

    from road_id import report, roughness

    band = tuple(args.band_m)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", roughness.RoughnessWarning)
        data = report.load_report_input(args.input)
        segments = roughness.segment_roughness(data.distance_m, data.estimate, args.segment_m, band)
        truth_segments = (roughness.segment_roughness(data.distance_m, data.truth, args.segment_m, band)
                          if data.truth else None)
        meta = {"input": data.source, "segment_m": f"{args.segment_m:g}",
                "ISO 8608 fit band (m)": f"{band[0]:g}-{band[1]:g}",
                "length (m)": f"{data.distance_m[-1] - data.distance_m[0]:.2f}"}
        index = report.write_report(args.out, data.distance_m, data.estimate, data.truth, segments,
                                    args.title or f"Road roughness report: {Path(data.source).name}", meta,
                                    truth_segments=truth_segments, band_wavelength_m=band)
    for w in dict.fromkeys(str(w.message) for w in caught):
        print(f"road-id report: warning: {w}", file=sys.stderr)
    print(f"report written to {index}")
    return 0


# --------------------------------------------------------------------------- play
def _add_play(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("play", help="publish a recorded bag with its original timing",
                       description="Publish every message of a rosbag2 bag as recorded, at its "
                                   "original relative timing scaled by --rate (Ctrl-C stops).")
    p.add_argument("bag", metavar="BAG", help="bag directory (rosbag2, MCAP)")
    p.add_argument("--rate", type=float, default=1.0, help="speed factor (default 1.0)")
    p.add_argument("--loop", action="store_true", help="play again from the start at the end")
    p.add_argument("--topics", nargs="+", metavar="T", default=(),
                   help="play only these topics (default: all)")
    p.add_argument("--clock", action="store_true",
                   help="publish /clock with the bag time (for use_sim_time nodes)")
    p.add_argument("--clock-rate", type=float, default=100.0, metavar="HZ",
                   help="/clock rate with --clock (default 100; 0 = with every message)")
    p.add_argument("--start-offset", type=float, default=0.0, metavar="S",
                   help="skip the first S seconds of the bag")
    p.add_argument("--delay", type=float, default=0.5, metavar="S",
                   help="wait S seconds for subscribers to connect before playing (default 0.5)")
    p.add_argument("--wait-for-subscribers", type=int, default=0, metavar="N",
                   help="wait (up to 30 s) until every played topic has N subscribers")
    p.add_argument("--qos-depth", type=int, default=100,
                   help="publisher history depth (deeper keeps reliable subscribers lossless at high rates)")
    p.set_defaults(handler=_cmd_play)


def _cmd_play(args: argparse.Namespace) -> int:
    from pathlib import Path

    from road_id.nodes.bag_player import PlayOptions, run_player

    options = PlayOptions(Path(args.bag), rate=args.rate, loop=args.loop,
                          topics=tuple(args.topics), clock=args.clock,
                          clock_rate_hz=args.clock_rate, start_offset_s=args.start_offset,
                          delay_s=args.delay, qos_depth=args.qos_depth,
                          wait_for_subscribers=args.wait_for_subscribers)
    stats = run_player(options.validate(), args=[])
    counts = ", ".join(f"{t}: {n}" for t, n in sorted(stats.published.items()))
    print(f"played {stats.message_count} messages ({counts}) in {stats.wall_s:.3f} s"
          + (f", {stats.clock_messages} /clock" if args.clock else "")
          + (" - stopped" if stats.stopped else ""))
    return 0


# --------------------------------------------------------------------------- bag
def _add_bag(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bag", help="bag utilities: info, recover")
    actions = p.add_subparsers(dest="bag_action", required=True, metavar="ACTION")
    info = actions.add_parser("info", help="topics, types, counts and duration of a bag")
    info.add_argument("dir", metavar="DIR", help="bag directory")
    info.set_defaults(handler=_cmd_bag_info)
    rec = actions.add_parser("recover", help="restore a bag left unfinished by a crash",
                             description="Rewrite every damaged MCAP file of the bag from its "
                                         "complete chunks and write a fresh metadata.yaml. "
                                         "Damaged originals are kept as <file>.mcap.orig.")
    rec.add_argument("dir", metavar="DIR", help="bag directory")
    rec.add_argument("--no-backup", action="store_true",
                     help="delete the damaged originals after a successful rewrite")
    rec.set_defaults(handler=_cmd_bag_recover)


def _cmd_bag_info(args: argparse.Namespace) -> int:
    from road_id.io.bags import bag_info

    print(bag_info(args.dir).format())
    return 0


def _cmd_bag_recover(args: argparse.Namespace) -> int:
    from road_id.io.bags import recover_bag

    report = recover_bag(args.dir, keep_backup=not args.no_backup)
    print(report.format())
    return 0


# --------------------------------------------------------------------------- demo
def _add_demo(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="run the whole pipeline on the default car and road",
                       description="Train the default model if missing, start bag_recorder, road_identifier and "
                                   "vehicle_simulator as separate processes, drive the micro car, then score the "
                                   "live profile against the truth and write a report next to the bag.")
    p.add_argument("--length-m", type=float, default=2000.0)
    p.add_argument("--speed-kmh", type=float, default=80.0)
    p.add_argument("--road-class", default="C")
    p.add_argument("--seed", type=int, default=2026)
    p.add_argument("--time-scale", type=float, default=2.0, help="simulated time per wall time (default 2)")
    p.add_argument("--bags-dir", default="bags", help="where the bag, logs and report go (default ./bags)")
    p.add_argument("--name", default="", help="bag name (default demo_<UTC time>)")
    p.add_argument("--compression", choices=("none", "zstd"), default="none", help="MCAP chunk compression")
    p.set_defaults(handler=_cmd_demo)


def _cmd_demo(args: argparse.Namespace) -> int:
    from pathlib import Path

    from road_id.demo import DemoConfig, run_demo
    from road_id.model.iso8608 import class_gd_n0

    class_gd_n0(args.road_class)
    if not (args.length_m > 100 and args.speed_kmh > 0 and args.time_scale > 0):
        raise UserError("--length-m must exceed 100 m; --speed-kmh and --time-scale must be > 0")
    run_demo(DemoConfig(length_m=args.length_m, speed_kmh=args.speed_kmh, road_class=args.road_class.upper(),
                        seed=args.seed, time_scale=args.time_scale, bags_dir=Path(args.bags_dir), name=args.name,
                        compression=args.compression))
    return 0


COMMANDS = (_add_simulate, _add_train, _add_identify, _add_evaluate, _add_iri, _add_report,
            _add_play, _add_bag, _add_demo)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="road-id", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in COMMANDS:
        add(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.handler(args) or 0)
    except UserError as exc:
        print(f"road-id {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"road-id {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
