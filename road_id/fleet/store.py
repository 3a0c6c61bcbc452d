"""The segment database: one DuckDB file of vehicles, drives, per-pass segments, merged stations.

Tables (units in the column names; route distances in m from the route's start, coordinates in
WGS 84 degrees, roughness in m/km):

* ``meta``: what the database was built with (route name and length, station spacing, trim);
* ``vehicles``: pseudonymous ``vehicle_id``, the vehicle model's digest, ``payload_known``;
* ``drives``: pseudonymous ``drive_id``, its vehicle, ``status`` (``done`` or ``failed`` with a
  ``reason``), the identifier, samples, duration, odometry length, how it was placed;
* ``segments``: one row per pass over a station (drive, vehicle, station, route start/end,
  drive time, start/end coordinates on the route, HRI, its sigma, IRI per track, Gd(n0), ISO
  class, valid fraction);
* ``profiles``: each done drive's rated profile (route distance of its first sample as GPS
  placed it, spacing, track names, float32 elevations in m), for registration;
* ``registration``: per pass and station, the pass's shift into the passes' common frame (m)
  and its HRI rated there (see :mod:`road_id.fleet.registration`), what the merge uses;
* ``merged``: one row per station (see :mod:`road_id.fleet.network`) with its route geometry;
* ``vehicle_gains``: the gains applied to vehicles of unknown payload.

Privacy: ids are HMAC-SHA256 pseudonyms keyed by a secret kept outside the database (a key
file), so the database alone does not tie a row to a file or a car; no GPS fix or raw track is
stored, only station results placed on the route and the rated profiles in route distance
(no time, no coordinate), and stations within the trimmed stretch at
each trip's start and end are never computed.

Every write is one transaction: a drive and its segments appear together or not at all, and the
merged tables are replaced in one go, so a batch killed at any point leaves a consistent
database that a rerun completes.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import os
import secrets
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import asdict
from pathlib import Path

import duckdb
import numpy as np

from road_id.errors import UserError
from road_id.fleet.drive_segments import DriveResult
from road_id.fleet.network import MergedStation, Pass, VehicleGain, merge_passes
from road_id.fleet.registered_passes import registered_passes
from road_id.fleet.registration import PassProfile
from road_id.fleet.stations import Stretch

SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS vehicles (
    vehicle_id TEXT PRIMARY KEY, model_digest TEXT NOT NULL, payload_known BOOLEAN NOT NULL);
CREATE TABLE IF NOT EXISTS drives (
    drive_id TEXT PRIMARY KEY, vehicle_id TEXT NOT NULL, status TEXT NOT NULL, reason TEXT,
    method TEXT, n_samples BIGINT, duration_s DOUBLE, length_m DOUBLE, placed_by_gps BOOLEAN,
    placement_rms_m DOUBLE, n_segments INTEGER, warnings TEXT);
CREATE TABLE IF NOT EXISTS segments (
    drive_id TEXT NOT NULL, vehicle_id TEXT NOT NULL, station INTEGER NOT NULL,
    start_m DOUBLE NOT NULL, end_m DOUBLE NOT NULL, t_start_s DOUBLE, t_end_s DOUBLE,
    start_lat_deg DOUBLE, start_lon_deg DOUBLE, end_lat_deg DOUBLE, end_lon_deg DOUBLE,
    hri_m_per_km DOUBLE NOT NULL, sigma_hri_m_per_km DOUBLE NOT NULL,
    iri_left_m_per_km DOUBLE, iri_right_m_per_km DOUBLE, gd_n0_m3 DOUBLE, iso_class TEXT,
    valid_fraction DOUBLE, PRIMARY KEY (drive_id, station));
CREATE TABLE IF NOT EXISTS merged (
    station INTEGER PRIMARY KEY, segment_id TEXT, start_m DOUBLE, end_m DOUBLE, geometry_json TEXT,
    hri_m_per_km DOUBLE, sigma_hri_m_per_km DOUBLE, iri_left_m_per_km DOUBLE,
    iri_right_m_per_km DOUBLE, gd_n0_m3 DOUBLE, iso_class TEXT, n_passes INTEGER,
    n_vehicles INTEGER, repeatability_m_per_km DOUBLE, repeatability_cv DOUBLE,
    frame_sigma_m DOUBLE);
ALTER TABLE merged ADD COLUMN IF NOT EXISTS frame_sigma_m DOUBLE;
CREATE TABLE IF NOT EXISTS profiles (
    drive_id TEXT PRIMARY KEY, start_m DOUBLE NOT NULL, dx_m DOUBLE NOT NULL,
    n_samples INTEGER NOT NULL, tracks TEXT NOT NULL, elevation_m BLOB NOT NULL);
CREATE TABLE IF NOT EXISTS registration (
    drive_id TEXT NOT NULL, station INTEGER NOT NULL, shift_m DOUBLE, registered BOOLEAN,
    hri_m_per_km DOUBLE, PRIMARY KEY (drive_id, station));
CREATE TABLE IF NOT EXISTS vehicle_gains (
    vehicle_id TEXT PRIMARY KEY, gain DOUBLE, n_stations INTEGER, estimated BOOLEAN);
"""
SEGMENT_COLUMNS = (
    "station",
    "start_m",
    "end_m",
    "t_start_s",
    "t_end_s",
    "start_lat_deg",
    "start_lon_deg",
    "end_lat_deg",
    "end_lon_deg",
    "hri_m_per_km",
    "sigma_hri_m_per_km",
    "iri_left_m_per_km",
    "iri_right_m_per_km",
    "gd_n0_m3",
    "iso_class",
    "valid_fraction",
)
MERGED_COLUMNS = (
    "station",
    "segment_id",
    "start_m",
    "end_m",
    "geometry_json",
    "hri_m_per_km",
    "sigma_hri_m_per_km",
    "iri_left_m_per_km",
    "iri_right_m_per_km",
    "gd_n0_m3",
    "iso_class",
    "n_passes",
    "n_vehicles",
    "repeatability_m_per_km",
    "repeatability_cv",
    "frame_sigma_m",
)
DB_NAME = "segments.duckdb"
KEY_NAME = "pseudonym.key"


def load_key(path: str | Path) -> bytes:
    """Return the pseudonym key in ``path``, created (random, owner-only) when missing."""
    p = Path(path)
    if not p.exists():
        try:
            p.parent.mkdir(parents=True, exist_ok=True)
            fd = os.open(p, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
            with os.fdopen(fd, "w") as f:
                f.write(secrets.token_hex(32))
        except FileExistsError:
            pass
        except OSError as exc:
            raise UserError(f"cannot create the pseudonym key {p}: {exc.strerror}") from None
    try:
        text = p.read_text().strip()
    except OSError as exc:
        raise UserError(f"cannot read the pseudonym key {p}: {exc.strerror}") from None
    if len(text) < 32:
        raise UserError(f"{p}: a pseudonym key needs at least 32 characters")
    return text.encode()


def pseudonym(key: bytes, kind: str, value: str, length: int = 16) -> str:
    """Return a stable pseudonymous id of ``value`` (a file digest, a vehicle label).

    The id is keyed by ``key``.
    """
    return hmac.new(key, f"{kind}:{value}".encode(), hashlib.sha256).hexdigest()[:length]


class SegmentStore:
    """The database file at ``path`` (created with its tables when missing)."""

    def __init__(self, path: str | Path, read_only: bool = False) -> None:
        self.path = Path(path)
        if read_only and not self.path.is_file():
            raise UserError(f"{self.path}: no such database")
        try:
            self.con = duckdb.connect(str(self.path), read_only=read_only)
        except duckdb.Error as exc:
            raise UserError(f"cannot open database {self.path}: {exc}") from None
        if not read_only:
            with self.transaction():
                self.con.execute(SCHEMA)

    def close(self) -> None:
        """Close the database connection."""
        self.con.close()

    def __enter__(self) -> "SegmentStore":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @contextmanager
    def transaction(self) -> Iterator[duckdb.DuckDBPyConnection]:
        """One transaction: committed on success, rolled back on any error."""
        self.con.execute("BEGIN TRANSACTION")
        try:
            yield self.con
        except BaseException:
            self.con.execute("ROLLBACK")
            raise
        self.con.execute("COMMIT")

    # ------------------------------------------------------------------ meta
    def check_meta(self, values: dict[str, str]) -> None:
        """Record the build settings; UserError when the database was built with others."""
        with self.transaction() as con:
            have = dict(con.execute("SELECT key, value FROM meta").fetchall())
            clash = {k: (have[k], v) for k, v in values.items() if k in have and have[k] != v}
            if clash:
                k, (old, new) = next(iter(clash.items()))
                raise UserError(
                    f"{self.path} was built with {k} = {old}, not {new}; use another --out folder"
                )
            for k, v in values.items():
                if k not in have:
                    con.execute("INSERT INTO meta VALUES (?, ?)", [k, v])

    def meta(self) -> dict[str, str]:
        """Return the ``meta`` table as a dict."""
        return dict(self.con.execute("SELECT key, value FROM meta").fetchall())

    # ------------------------------------------------------------------ drives
    def drive_status(self, drive_id: str) -> str | None:
        """Return the status of drive ``drive_id`` (``done``, ``failed``), None if unknown."""
        row = self.con.execute(
            "SELECT status FROM drives WHERE drive_id = ?", [drive_id]
        ).fetchone()
        return row[0] if row else None

    def _vehicle(self, con, vehicle_id: str, digest: str, payload_known: bool) -> None:
        con.execute(
            "INSERT INTO vehicles VALUES (?, ?, ?) ON CONFLICT (vehicle_id) DO UPDATE SET "
            "model_digest = excluded.model_digest, payload_known = excluded.payload_known",
            [vehicle_id, digest, payload_known],
        )

    def write_drive(
        self, drive_id: str, vehicle_id: str, digest: str, payload_known: bool, result: DriveResult
    ) -> None:
        """Record a finished drive and all its segments, in one transaction.

        Replaces a failed try.
        """
        with self.transaction() as con:
            self._vehicle(con, vehicle_id, digest, payload_known)
            con.execute("DELETE FROM segments WHERE drive_id = ?", [drive_id])
            con.execute("DELETE FROM profiles WHERE drive_id = ?", [drive_id])
            con.execute("DELETE FROM drives WHERE drive_id = ?", [drive_id])
            if result.profile is not None:
                self._profile(con, drive_id, result.profile)
            p = result.placement
            con.execute(
                "INSERT INTO drives VALUES (?, ?, 'done', NULL, ?, ?, ?, ?, ?, ?, ?, ?)",
                [
                    drive_id,
                    vehicle_id,
                    result.method,
                    result.n_samples,
                    result.duration_s,
                    result.length_m,
                    p.by_gps,
                    p.residual_rms_m if p.by_gps else None,
                    len(result.segments),
                    json.dumps(result.warnings),
                ],
            )
            rows = [
                [drive_id, vehicle_id, *(asdict(s)[c] for c in SEGMENT_COLUMNS)]
                for s in result.segments
            ]
            marks = ", ".join("?" * (len(SEGMENT_COLUMNS) + 2))
            con.executemany(f"INSERT INTO segments VALUES ({marks})", rows)

    @staticmethod
    def _profile(con, drive_id: str, profile: PassProfile) -> None:
        names = list(profile.tracks)
        data = np.stack([np.asarray(profile.tracks[k], dtype="<f4") for k in names])
        con.execute(
            "INSERT INTO profiles VALUES (?, ?, ?, ?, ?, ?)",
            [
                drive_id,
                profile.start_m,
                profile.dx_m,
                profile.size,
                ",".join(names),
                data.tobytes(),
            ],
        )

    def profiles(self) -> list[PassProfile]:
        """Every done drive's rated profile (route distance as GPS placed it), by drive id."""
        rows = self.con.execute(
            "SELECT drive_id, start_m, dx_m, n_samples, tracks, elevation_m FROM profiles "
            "ORDER BY drive_id"
        ).fetchall()
        out = []
        for drive_id, start, dx, n, names, blob in rows:
            data = np.frombuffer(blob, dtype="<f4").reshape(-1, n).astype(float)
            out.append(PassProfile(drive_id, start, dx, dict(zip(names.split(","), data))))
        return out

    def write_failure(
        self, drive_id: str, vehicle_id: str, digest: str, payload_known: bool, reason: str
    ) -> None:
        """Record a drive that could not be processed, with the reason.

        The next run retries it.
        """
        with self.transaction() as con:
            self._vehicle(con, vehicle_id, digest, payload_known)
            con.execute("DELETE FROM segments WHERE drive_id = ?", [drive_id])
            con.execute("DELETE FROM profiles WHERE drive_id = ?", [drive_id])
            con.execute("DELETE FROM drives WHERE drive_id = ?", [drive_id])
            con.execute(
                "INSERT INTO drives (drive_id, vehicle_id, status, reason) "
                "VALUES (?, ?, 'failed', ?)",
                [drive_id, vehicle_id, reason],
            )

    # ------------------------------------------------------------------ merging
    def passes(self) -> tuple[list[Pass], dict[str, bool]]:
        """Return all segment passes (by station, drive) and each vehicle's ``payload_known``."""
        rows = self.con.execute(
            "SELECT station, vehicle_id, hri_m_per_km, sigma_hri_m_per_km, iri_left_m_per_km, "
            "iri_right_m_per_km, gd_n0_m3, drive_id FROM segments ORDER BY station, drive_id"
        ).fetchall()
        known = dict(self.con.execute("SELECT vehicle_id, payload_known FROM vehicles").fetchall())
        return [Pass(*r) for r in rows], known

    def merge(self, stretches: Sequence[Stretch]) -> tuple[list[MergedStation], list[VehicleGain]]:
        """Recompute the merged stations and vehicle gains from all segments (one transaction).

        ``stretches`` are the network the segments were rated on (their index is ``station``).
        """
        by_index = {st.index: st for st in stretches}
        passes, known = self.passes()
        passes, registered, frame = registered_passes(passes, self.profiles(), stretches)
        merged, gains = merge_passes(
            passes, known, {k: (f.sigma_m, f.relative_hri_sigma) for k, f in frame.items()}
        )
        with self.transaction() as con:
            con.execute("DELETE FROM merged")
            con.execute("DELETE FROM vehicle_gains")
            con.execute("DELETE FROM registration")
            if registered:
                con.executemany(
                    "INSERT INTO registration VALUES (?, ?, ?, ?, ?)",
                    [
                        [r.drive_id, r.station, r.shift_m, r.registered, r.hri_m_per_km]
                        for r in registered
                    ],
                )
            rows = []
            for m in merged:
                st = by_index[m.station]
                d = asdict(m)
                d.update(
                    segment_id=st.segment_id,
                    start_m=st.start_m,
                    end_m=st.end_m,
                    geometry_json=json.dumps([list(c) for c in st.coordinates]),
                )
                rows.append([d[c] for c in MERGED_COLUMNS])
            if rows:
                marks = ", ".join("?" * len(MERGED_COLUMNS))
                con.executemany(f"INSERT INTO merged VALUES ({marks})", rows)
            if gains:
                con.executemany(
                    "INSERT INTO vehicle_gains VALUES (?, ?, ?, ?)",
                    [[g.vehicle_id, g.gain, g.n_stations, g.estimated] for g in gains],
                )
        return merged, gains

    def unregistered_drives(self) -> tuple[int, list[str], list[str]]:
        """Return how many drives the last merge registered, and the ids of those it did not.

        Two lists: drives whose profile matched no other pass, and drives stored without a
        profile (by a version before registration).
        """
        rows = self.con.execute(
            "SELECT r.drive_id, bool_and(r.shift_m IS NULL), any_value(p.drive_id IS NULL) "
            "FROM registration r LEFT JOIN profiles p USING (drive_id) GROUP BY r.drive_id "
            "ORDER BY r.drive_id"
        ).fetchall()
        n = sum(not r[1] for r in rows)
        return n, [r[0] for r in rows if r[1] and not r[2]], [r[0] for r in rows if r[2]]

    def merged_rows(self) -> list[dict]:
        """Return the merged stations as dicts of :data:`MERGED_COLUMNS`, in station order.

        A column a database written by an older version lacks (opened read-only, not migrated)
        reads as None.
        """
        have = {
            r[0]
            for r in self.con.execute(
                "SELECT column_name FROM information_schema.columns WHERE table_name = 'merged'"
            ).fetchall()
        }
        names = [c for c in MERGED_COLUMNS if c in have]
        cur = self.con.execute(f"SELECT {', '.join(names)} FROM merged ORDER BY station")
        return [{c: None for c in MERGED_COLUMNS} | dict(zip(names, r)) for r in cur.fetchall()]

    def table(self, name: str) -> list[tuple]:
        """Every row of a table in a fixed order (for comparisons and exports)."""
        order = {
            "meta": "key",
            "vehicles": "vehicle_id",
            "drives": "drive_id",
            "segments": "drive_id, station",
            "merged": "station",
            "vehicle_gains": "vehicle_id",
            "profiles": "drive_id",
            "registration": "drive_id, station",
        }[name]
        return self.con.execute(f"SELECT * FROM {name} ORDER BY {order}").fetchall()
