"""Batch processing of many drives on Dask distributed: one task per drive, results as they come.

The client (this process) reads each input, identifies it by its content (SHA-256; its
pseudonymous id is an HMAC of that), skips drives already done in the database, and submits
one task per drive with the drive's bytes, so workers on other machines need no shared disk.
Workers identify the drive and rate its stations (:func:`road_id.fleet.drive_segments`); the
client writes each result in its own transaction as soon as it arrives, and merges all segments
onto the stations at the end. A drive that fails (unreadable, not on the route, a worker that
died) is recorded with its reason and the rest go on. At most ``2 x workers`` drives are in
flight, so memory stays bounded whatever the number of inputs.
"""

from __future__ import annotations

import hashlib
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from road_id.errors import UserError
from road_id.fleet.drive_segments import (
    DEFAULT_STATION_M,
    DEFAULT_TRIM_M,
    DriveResult,
    drive_segments,
)
from road_id.fleet.stations import Stretch, fixed_stations, network_stretches
from road_id.fleet.store import DB_NAME, KEY_NAME, SegmentStore, load_key, pseudonym
from road_id.io.drive_csv import peek_rate_hz
from road_id.io.drives import DriveInput, read_drive_csv
from road_id.io.route import route_from_geojson, route_to_geojson
from road_id.model.route import Route
from road_id.model.vehicle import load_vehicle

Loader = Callable[[Path], DriveInput]


@dataclass(frozen=True)
class DriveJob:
    """One input: a drive CSV or bag directory, its vehicle model and its vehicle's label."""

    path: str
    vehicle_path: str | None = None  # vehicle YAML (None: the default micro car)
    vehicle_label: str = "vehicle"  # which physical car (pseudonymised before storing)
    payload_known: bool = True  # whether the vehicle YAML holds its actual load


@dataclass
class BatchSummary:
    """What a batch did."""

    done: list[str] = field(default_factory=list)
    cpu_s: float = 0.0  # summed worker CPU time of the done drives (s)
    driving_s: float = 0.0  # summed duration of the done drives (s)
    skipped: list[str] = field(default_factory=list)
    failed: list[tuple[str, str]] = field(default_factory=list)
    n_stations: int = 0
    n_registered: int = 0  # drives the merge placed by their profiles (road_id.fleet.registration)
    unregistered: list[str] = field(default_factory=list)  # inputs kept where GPS placed them
    n_without_profile: int = 0  # drives stored by a version that kept no profile
    database: Path | None = None


def input_digest(path: str | Path) -> str:
    """SHA-256 of a file's bytes, or of a directory's files (names and bytes, sorted)."""
    p = Path(path)
    h = hashlib.sha256()
    try:
        if p.is_dir():
            for f in sorted(q for q in p.rglob("*") if q.is_file()):
                h.update(str(f.relative_to(p)).encode() + b"\0")
                h.update(f.read_bytes())
        else:
            h.update(p.read_bytes())
    except OSError as exc:
        raise UserError(f"cannot read {p}: {exc.strerror or exc}") from None
    return h.hexdigest()


def pack_input(path: str | Path) -> dict[str, bytes]:
    """Return the input's files as ``{relative name: bytes}`` (one entry for a file)."""
    p = Path(path)
    if p.is_dir():
        return {str(f.relative_to(p)): f.read_bytes() for f in sorted(p.rglob("*")) if f.is_file()}
    return {p.name: p.read_bytes()}


def process_packed(
    files: dict[str, bytes],
    is_dir: bool,
    load: Loader,
    identifier,
    route_geojson: str,
    trim_m: float,
    stretches: list[Stretch],
    name: str = "drive",
) -> tuple[str, DriveResult | str]:
    """Worker side: ``("done", DriveResult)`` or ``("failed", reason)``, never an exception.

    ``load`` reads the unpacked drive (a CSV or bag path); ``name`` replaces the worker's
    temporary path in reasons.
    """
    root = Path("drive")
    cpu0 = time.process_time()
    try:
        route = route_from_geojson(route_geojson)
        with tempfile.TemporaryDirectory(prefix="road_id_drive_") as tmp:
            root = Path(tmp) / "drive"
            root.mkdir()
            for name, data in files.items():
                target = root / name
                target.parent.mkdir(parents=True, exist_ok=True)
                target.write_bytes(data)
            drive = load(root if is_dir else root / next(iter(files)))
            result = drive_segments(drive, identifier, route, trim_m=trim_m, stretches=stretches)
            result.cpu_s = time.process_time() - cpu0
            return "done", result
    except UserError as exc:
        reason = str(exc)
    except Exception as exc:  # noqa: BLE001 - one bad drive must not stop the batch
        reason = f"{type(exc).__name__}: {exc}"
    where = str(root) if is_dir else str(root / next(iter(files), ""))
    return "failed", reason.replace(where, name).replace(str(root), name)


def _identifiers(jobs: Sequence[DriveJob], method: str | None, model_path: str | None):
    """Return the vehicles by YAML path, the identifiers by key and each job's key.

    Without a model file a learned method's default model is the one trained at the rate
    picked for the drive's own (a drive CSV's first time stamps; a bag: 1 kHz), as
    ``road-id identify`` picks it: a model trained at 1 kHz read the 200 Hz fleet drives'
    HRI 0.3 % lower (docs/fleet.md).
    """
    from road_id.identification.defaults import training_rate_hz
    from road_id.identification.identify import build_identifier

    vehicles, identifiers, keys = {}, {}, {}
    for job in jobs:
        if job.vehicle_path not in vehicles:
            vehicles[job.vehicle_path] = load_vehicle(job.vehicle_path)
        rate = None
        if model_path is None and not Path(job.path).is_dir():
            rate = peek_rate_hz(job.path)
        key = (vehicles[job.vehicle_path].digest(), training_rate_hz(rate))
        if key not in identifiers:
            identifiers[key] = build_identifier(
                vehicles[job.vehicle_path],
                method=method,
                model_path=model_path,
                input_rate_hz=rate,
            )
        keys[job.path] = key
    return vehicles, identifiers, keys


def run_batch(
    jobs: Sequence[DriveJob],
    out_dir: str | Path,
    route: Route,
    client,
    *,
    method: str | None = None,
    model_path: str | None = None,
    trim_m: float = DEFAULT_TRIM_M,
    station_m: float = DEFAULT_STATION_M,
    key_file: str | Path | None = None,
    max_in_flight: int | None = None,
    load: Loader = read_drive_csv,
    network: tuple[str, str] | None = None,
    on_result: Callable[[str, str, str], None] | None = None,
) -> BatchSummary:
    """Process ``jobs`` on ``client`` into ``out_dir/segments.duckdb`` (see module docstring).

    ``on_result(input, status, message)`` is called as each drive finishes (status ``done``,
    ``failed`` or ``skipped``). ``load`` reads a drive on the workers (default: CSVs only; the
    CLI passes its loader of CSVs and bags, which needs ROS message support on the workers).
    ``network`` is ``(GeoJSON text, name)`` of a centreline network to rate instead of the
    fixed ``station_m`` stations (:mod:`road_id.fleet.stations`).
    """
    from distributed import as_completed

    if not trim_m >= 0:
        raise UserError("--trim-m must be >= 0")
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"cannot create {out}: {exc.strerror}") from None
    key = load_key(key_file or out / KEY_NAME)
    notify = on_result or (lambda *_: None)
    summary = BatchSummary(database=out / DB_NAME)
    vehicles, identifiers, keys = _identifiers(jobs, method, model_path)
    route_text = route_to_geojson(route)
    if network is None:
        stretches = fixed_stations(route, station_m)
        reference = f"stations every {station_m:g} m"
    else:
        stretches = network_stretches(network[0], route, network[1])
        reference = f"network {hashlib.sha256(network[0].encode()).hexdigest()[:16]}"
    with SegmentStore(out / DB_NAME) as store:
        store.check_meta(
            {
                "route": route.name,
                "route_length_m": f"{route.length_m:.1f}",
                "reference": reference,
                "trim_m": f"{trim_m:g}",
            }
        )
        pending, seen = [], {}
        for job in jobs:
            if not Path(job.path).exists():
                reason = f"{job.path}: no such file or directory"
                summary.failed.append((job.path, reason))
                notify(job.path, "failed", reason)
                continue
            drive_id = pseudonym(key, "drive", input_digest(job.path))
            if drive_id in seen:
                summary.skipped.append(job.path)
                notify(job.path, "skipped", f"same content as {seen[drive_id]}")
                continue
            seen[drive_id] = job.path
            if store.drive_status(drive_id) == "done":
                summary.skipped.append(job.path)
                notify(job.path, "skipped", "already in the database")
                continue
            pending.append((job, drive_id))
        scattered = {k: client.scatter(i, broadcast=True) for k, i in identifiers.items()}
        limit = max_in_flight or max(2, 2 * len(client.scheduler_info().get("workers", {})))
        futures = as_completed(loop=client.loop)
        queue = list(pending)
        running = {}

        def submit_next() -> None:
            job, drive_id = queue.pop(0)
            digest = vehicles[job.vehicle_path].digest()
            data = client.scatter([pack_input(job.path)], hash=False)[0]
            future = client.submit(
                process_packed,
                data,
                Path(job.path).is_dir(),
                load,
                scattered[keys[job.path]],
                route_text,
                trim_m,
                stretches,
                Path(job.path).name,
                key=f"drive-{drive_id}",
                pure=False,
                retries=0,
            )
            running[future.key] = (job, drive_id, digest, data)
            futures.add(future)

        while queue and len(running) < limit:
            submit_next()
        for future in futures:
            job, drive_id, digest, data = running.pop(future.key)
            vehicle_id = pseudonym(key, "vehicle", job.vehicle_label, 12)
            try:
                status, value = future.result()
            except Exception as exc:  # noqa: BLE001 - a lost worker fails this drive only
                status, value = "failed", f"the task failed: {type(exc).__name__}: {exc}"
            future.release()
            data.release()
            if status == "done":
                store.write_drive(drive_id, vehicle_id, digest, job.payload_known, value)
                summary.done.append(job.path)
                summary.cpu_s += value.cpu_s
                summary.driving_s += value.duration_s
                notify(job.path, "done", f"{len(value.segments)} stations")
            else:
                store.write_failure(drive_id, vehicle_id, digest, job.payload_known, value)
                summary.failed.append((job.path, value))
                notify(job.path, "failed", value)
            if queue:
                submit_next()
        merged, _ = store.merge(stretches)
        summary.n_stations = len(merged)
        summary.n_registered, unmatched, no_profile = store.unregistered_drives()
        summary.unregistered = [seen.get(d, f"drive {d} of an earlier batch") for d in unmatched]
        summary.n_without_profile = len(no_profile)
    return summary
