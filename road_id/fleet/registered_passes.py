"""Rating every pass where the passes agree it was: the merge's input after registration.

:func:`road_id.fleet.registration.register_passes` finds each pass's shift into the common
frame; here each registered pass's stored profile is moved by it and its stations are rated
again (:func:`road_id.fleet.stations.rate_stretches`, the same quarter car as the drive's own
rating). A pass keeps the value GPS placement gave it when it was not registered or when the
moved profile no longer covers enough of a station to rate it; its sigma keeps its relative
size.
"""

from __future__ import annotations

import warnings
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from road_id.errors import UserError
from road_id.fleet.network import Pass
from road_id.fleet.registration import PassProfile, register_passes, registered_tracks
from road_id.fleet.stations import Stretch, rate_stretches
from road_id.roughness import RoughnessWarning
from road_id.roughness.iri import STARTUP_LENGTH_M


@dataclass(frozen=True)
class RegisteredPass:
    """One pass over one station after registration (``shift_m`` at the station's middle)."""

    drive_id: str
    station: int
    shift_m: float | None  # None: the pass was not registered
    registered: bool  # rated at the registered position (False: kept where GPS placed it)
    hri_m_per_km: float


def registered_passes(
    passes: Sequence[Pass], profiles: Sequence[PassProfile], stretches: Sequence[Stretch]
) -> tuple[list[Pass], list[RegisteredPass]]:
    """Return the passes rated at their registered positions, and what was done per pass."""
    shifts = register_passes(profiles)
    by_index = {st.index: st for st in stretches}
    by_drive: dict[str, list[Pass]] = defaultdict(list)
    for p in passes:
        by_drive[p.drive_id].append(p)
    stored = {pr.drive_id: pr for pr in profiles}
    out: list[Pass] = []
    rows: list[RegisteredPass] = []
    for drive_id, mine in by_drive.items():
        shift = shifts.get(drive_id)
        rated = {}
        if shift is not None and shift.registered:
            grid, tracks = registered_tracks(stored[drive_id], shift)
            wanted = [by_index[p.station] for p in mine if p.station in by_index]
            if grid.size and grid[-1] - grid[0] >= STARTUP_LENGTH_M and wanted:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", RoughnessWarning)
                    try:
                        rated = rate_stretches(grid, tracks, wanted)
                    except UserError:
                        rated = {}
        for p in mine:
            row = rated.get(p.station, {})
            main = row.get("hri") or row.get("single")
            st = by_index.get(p.station)
            centre = None if st is None else 0.5 * (st.start_m + st.end_m)
            at = (
                float(shift.at(centre))
                if shift is not None and shift.registered and centre
                else None
            )
            if main is None or not np.isfinite(main.iri_m_per_km) or main.iri_m_per_km <= 0:
                out.append(p)
                rows.append(RegisteredPass(drive_id, p.station, at, False, p.hri))
                continue
            left, right = row.get("left"), row.get("right")
            hri = float(main.iri_m_per_km)
            out.append(
                replace(
                    p,
                    hri=hri,
                    sigma=p.sigma * hri / p.hri if p.hri > 0 else p.sigma,
                    iri_left=left.iri_m_per_km if left else p.iri_left,
                    iri_right=right.iri_m_per_km if right else p.iri_right,
                    gd_n0_m3=main.gd_n0_m3,
                )
            )
            rows.append(RegisteredPass(drive_id, p.station, at, True, hri))
    return out, rows
