"""``road-id batch``: many drives on Dask distributed into one segment database."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import yaml

from road_id.cli.common import progress_bar
from road_id.cli.inputs import load_drive
from road_id.errors import UserError
from road_id.fleet.batch import DriveJob, run_batch
from road_id.fleet.cluster import CONNECT_TIMEOUT_S, TlsFiles, connect
from road_id.fleet.drive_segments import DEFAULT_TRIM_M
from road_id.identification import registry
from road_id.io.route import read_route


def add(sub: argparse._SubParsersAction) -> None:
    """Add the ``batch`` subcommand and its options."""
    p = sub.add_parser(
        "batch",
        help="identify many drives on a Dask cluster into a database",
        description="Identify drives (CSVs with lat_deg, lon_deg or bags) in "
        "parallel on Dask distributed, rate every 100 m station of "
        "the route they drive, and merge the passes of all vehicles "
        "into OUT/segments.duckdb (docs/fleet.md). A rerun skips "
        "drives already done.",
    )
    p.add_argument("inputs", nargs="*", metavar="INPUT", help="drive CSVs or bag directories")
    p.add_argument(
        "--manifest",
        metavar="FLEET.yaml",
        help="drives with their vehicles: 'vehicles: {LABEL: {model: YAML, "
        "payload_known: BOOL}}' and 'drives: [{path: P, vehicle: LABEL}]'",
    )
    p.add_argument("--out", required=True, metavar="DIR", help="folder of the database")
    p.add_argument(
        "--route",
        default="default",
        metavar="ROUTE.geojson|default",
        help="the route the drives follow (default: the packaged 5 km route)",
    )
    p.add_argument(
        "--network",
        metavar="CENTRELINES.geojson",
        help="rate the segments of this centreline network (LineStrings with segment "
        "ids) that lie along the route, instead of 100 m stations",
    )
    p.add_argument("--vehicle", help="vehicle YAML of every INPUT (default: the micro car)")
    p.add_argument(
        "--vehicle-label",
        default=None,
        help="which car drove the INPUTs (default: the vehicle YAML's name)",
    )
    p.add_argument(
        "--method",
        choices=registry.names(),
        default=None,
        help=f"identifier (default {registry.DEFAULT})",
    )
    p.add_argument("--model", help="model file from 'road-id train'")
    p.add_argument(
        "--trim-m",
        type=float,
        default=DEFAULT_TRIM_M,
        help=f"privacy: metres dropped at each trip's start and end (default {DEFAULT_TRIM_M:g})",
    )
    p.add_argument("--key-file", help="pseudonym key (default OUT/pseudonym.key, created)")
    where = p.add_mutually_exclusive_group()
    where.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="a running Dask scheduler, tcp://HOST:PORT or tls://HOST:PORT",
    )
    where.add_argument(
        "--workers", type=int, default=2, help="workers of the local cluster (default 2)"
    )
    p.add_argument(
        "--connect-timeout-s",
        type=float,
        default=CONNECT_TIMEOUT_S,
        help=f"give up on the scheduler after this long (default {CONNECT_TIMEOUT_S:g})",
    )
    p.add_argument(
        "--insecure", action="store_true", help="allow plain TCP to a scheduler on another host"
    )
    p.add_argument("--tls-ca-file", help="TLS: the CA certificate of the cluster (PEM)")
    p.add_argument("--tls-cert", help="TLS: this client's certificate (PEM)")
    p.add_argument("--tls-key", help="TLS: this client's private key (PEM)")
    p.set_defaults(handler=run)


def read_manifest(path: str) -> list[DriveJob]:
    """Return the drives of a fleet manifest (paths relative to its folder)."""
    base = Path(path).resolve().parent
    try:
        tree = yaml.safe_load(Path(path).read_text())
    except OSError as exc:
        raise UserError(f"cannot read {path}: {exc.strerror}") from None
    except yaml.YAMLError as exc:
        raise UserError(f"{path}: not valid YAML ({str(exc).splitlines()[0]})") from None
    if not isinstance(tree, dict) or not isinstance(tree.get("drives"), list):
        raise UserError(f"{path}: expected a 'drives' list (and optionally 'vehicles')")
    vehicles = tree.get("vehicles") or {}
    if not isinstance(vehicles, dict):
        raise UserError(f"{path}: 'vehicles' must map labels to {{model, payload_known}}")
    jobs = []
    for i, entry in enumerate(tree["drives"]):
        if not isinstance(entry, dict) or "path" not in entry:
            raise UserError(f"{path}: drive {i + 1} needs a 'path'")
        label = str(entry.get("vehicle", "vehicle"))
        spec = vehicles.get(label) or {}
        if label not in vehicles and vehicles:
            raise UserError(f"{path}: drive {i + 1} names vehicle {label!r}, not in 'vehicles'")
        model = spec.get("model")
        jobs.append(
            DriveJob(
                path=str(base / entry["path"]),
                vehicle_path=str(base / model) if model else None,
                vehicle_label=label,
                payload_known=bool(spec.get("payload_known", True)),
            )
        )
    return jobs


def _tls(args: argparse.Namespace) -> TlsFiles | None:
    given = [args.tls_ca_file, args.tls_cert, args.tls_key]
    if not any(given):
        return None
    if not all(given):
        raise UserError("TLS needs all of --tls-ca-file, --tls-cert and --tls-key")
    return TlsFiles(*given)


def run(args: argparse.Namespace) -> int:
    """Run ``road-id batch``; return the exit status."""
    if args.manifest and args.inputs:
        raise UserError("give INPUTs or --manifest, not both")
    if args.manifest:
        jobs = read_manifest(args.manifest)
    else:
        if not args.inputs:
            raise UserError("no input: give drive CSVs or bags, or --manifest")
        label = args.vehicle_label or (Path(args.vehicle).stem if args.vehicle else "micro_car")
        jobs = [
            DriveJob(path=p, vehicle_path=args.vehicle, vehicle_label=label) for p in args.inputs
        ]
    route = read_route(args.route)
    network = None
    if args.network:
        try:
            network = (Path(args.network).read_text(encoding="utf-8"), args.network)
        except OSError as exc:
            raise UserError(f"cannot read network {args.network}: {exc.strerror}") from None
    tls = _tls(args)
    if not args.connect_timeout_s > 0:
        raise UserError("--connect-timeout-s must be > 0")
    client = connect(args.scheduler, args.workers, tls, args.insecure, args.connect_timeout_s)
    cluster = None if args.scheduler else client.cluster
    try:
        with progress_bar(len(jobs), "batch", "drives") as bar:

            def on_result(path: str, status: str, message: str) -> None:
                bar.update(1)
                bar.clear()
                if status == "failed":
                    print(
                        f"road-id batch: warning: {path} failed: {message}",
                        file=sys.stderr,
                        flush=True,
                    )
                else:
                    print(f"{status} {path}: {message}", flush=True)
                bar.refresh()

            summary = run_batch(
                jobs,
                args.out,
                route,
                client,
                method=args.method,
                model_path=args.model,
                trim_m=args.trim_m,
                key_file=args.key_file,
                on_result=on_result,
                load=load_drive,
                network=network,
            )
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    print(
        f"{len(summary.done)} drives done, {len(summary.skipped)} skipped (already done), "
        f"{len(summary.failed)} failed; {summary.n_stations} stations merged -> "
        f"{summary.database}"
    )
    if summary.unregistered:
        print(
            f"registration: {summary.n_registered} drives placed by their profiles; kept where "
            f"GPS placed them (their profile matches no other pass: another road, a drive too "
            f"noisy, or too few passes): {', '.join(summary.unregistered)}"
        )
    if summary.n_without_profile:
        print(
            f"registration: {summary.n_without_profile} drives of earlier batches have no stored "
            "profile and stay where GPS placed them; rerun them into a new database to register"
        )
    return 0
