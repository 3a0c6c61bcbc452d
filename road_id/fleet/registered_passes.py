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
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np

from road_id.errors import UserError
from road_id.fleet.drive_segments import GRID_DX_M
from road_id.fleet.network import Pass
from road_id.fleet.registration import PassProfile, Shift, register_passes, registered_tracks
from road_id.fleet.stations import Stretch, rate_stretches
from road_id.roughness import RoughnessWarning
from road_id.roughness.iri import STARTUP_LENGTH_M

FRAME_PASSES = 4  # passes rated again to measure what the frame's uncertainty does to the HRI


@dataclass(frozen=True)
class FrameUncertainty:
    """The common frame at one station: its placement 1-sigma (m) and the HRI's (relative)."""

    sigma_m: float
    relative_hri_sigma: float


@dataclass(frozen=True)
class RegisteredPass:
    """One pass over one station after registration (``shift_m`` at the station's middle)."""

    drive_id: str
    station: int
    shift_m: float | None  # None: the pass was not registered
    registered: bool  # rated at the registered position (False: kept where GPS placed it)
    hri_m_per_km: float


def _rate(profile: PassProfile, shift: Shift, wanted: Sequence[Stretch]) -> dict:
    """Rate ``wanted`` stretches on the profile moved by ``shift``: rows by index and track.

    Only whole stretches, as a drive's own rating (a stretch the moved profile reaches into
    only partly is left out, not rated on the part it covers).
    """
    grid, tracks = registered_tracks(profile, shift)
    if not grid.size or grid[-1] - grid[0] < STARTUP_LENGTH_M:
        return {}
    tol = 1e-6 * profile.dx_m
    wanted = [st for st in wanted if st.start_m >= grid[0] - tol and st.end_m <= grid[-1] + tol]
    if not wanted:
        return {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RoughnessWarning)
        try:
            return rate_stretches(grid, tracks, wanted)
        except UserError:
            return {}


def _on_lattice(profile: PassProfile) -> bool:
    """Whether the profile is on the rating grid's lattice (``GRID_DX_M`` from route 0)."""
    dx = GRID_DX_M
    return abs(profile.dx_m - dx) <= 1e-9 * dx and (
        abs(profile.start_m / dx - round(profile.start_m / dx)) <= 1e-6
    )


def _hri(row: dict) -> float | None:
    main = row.get("hri") or row.get("single")
    if main is None or not np.isfinite(main.iri_m_per_km) or main.iri_m_per_km <= 0:
        return None
    return float(main.iri_m_per_km)


def frame_uncertainty(
    rows: Sequence[RegisteredPass],
    profiles: Sequence[PassProfile],
    shifts: Mapping[str, Shift],
    by_index: Mapping[int, Stretch],
) -> dict[int, FrameUncertainty]:
    """How well the common frame places each station, and what that does to its HRI.

    The frame is the mean of the registered passes' GPS placements, so its 1-sigma at a station
    is the standard deviation of their shifts there (the spread of their GPS errors) over the
    square root of their number; that assumes independent GPS errors (two passes recorded by one
    receiver at once would claim a perfect frame). Its effect on the HRI is measured, not
    modelled: up to ``FRAME_PASSES`` registered passes that rated the station (the longest
    first) are rated again with the frame moved by plus and minus that sigma; half the change
    (RMS over those passes), relative to the HRI.
    """
    at: dict[int, list[float]] = defaultdict(list)
    for r in rows:
        if r.shift_m is not None:
            at[r.station].append(r.shift_m)
    sigma_m = {k: float(np.std(v, ddof=1) / np.sqrt(len(v))) for k, v in at.items() if len(v) > 1}
    if not sigma_m:
        return {}
    stations = sorted(sigma_m)
    centres = np.array([0.5 * (by_index[k].start_m + by_index[k].end_m) for k in stations])
    moves = np.array([sigma_m[k] for k in stations])
    rated_by: dict[str, set[int]] = defaultdict(set)
    for r in rows:
        if r.registered and r.station in sigma_m:
            rated_by[r.drive_id].add(r.station)
    registered = [p for p in profiles if rated_by.get(p.drive_id)]
    registered.sort(key=lambda p: -p.size)
    changes: dict[int, list[float]] = defaultdict(list)
    for p in registered:  # each station by its first FRAME_PASSES passes
        mine = [
            k for k in stations if k in rated_by[p.drive_id] and len(changes[k]) < FRAME_PASSES
        ]
        if not mine:
            continue
        s = shifts[p.drive_id]
        wanted = [by_index[k] for k in mine]
        moved = []
        for sign in (1.0, -1.0):
            extra = np.interp(s.centre_m + s.window_shift_m, centres, moves)
            moved.append(
                _rate(p, replace(s, window_shift_m=s.window_shift_m + sign * extra), wanted)
            )
        for k in mine:
            h_up, h_down = _hri(moved[0].get(k, {})), _hri(moved[1].get(k, {}))
            if h_up is not None and h_down is not None:
                changes[k].append(abs(h_up - h_down) / (h_up + h_down))
    return {
        k: FrameUncertainty(sigma_m[k], float(np.sqrt(np.mean(np.square(changes[k])))))
        for k in stations
        if changes.get(k)
    }


def registered_passes(
    passes: Sequence[Pass], profiles: Sequence[PassProfile], stretches: Sequence[Stretch]
) -> tuple[list[Pass], list[RegisteredPass], dict[int, FrameUncertainty]]:
    """Return the passes rated where registered, what was done per pass, and the frame's sigma.

    The last is the common frame's uncertainty per station (:func:`frame_uncertainty`).
    """
    on_lattice = [p for p in profiles if _on_lattice(p)]  # others stay GPS-placed
    shifts = register_passes(on_lattice)
    by_index = {st.index: st for st in stretches}
    by_drive: dict[str, list[Pass]] = defaultdict(list)
    for p in passes:
        by_drive[p.drive_id].append(p)
    stored = {pr.drive_id: pr for pr in profiles}
    out: list[Pass] = []
    rows: list[RegisteredPass] = []
    for drive_id, mine in by_drive.items():
        shift = shifts.get(drive_id)
        moved = shift is not None and shift.registered
        wanted = [by_index[p.station] for p in mine if p.station in by_index]
        rated = _rate(stored[drive_id], shift, wanted) if moved else {}
        for p in mine:
            row = rated.get(p.station, {})
            hri = _hri(row)
            st = by_index.get(p.station)
            at = float(shift.at(0.5 * (st.start_m + st.end_m))) if moved and st else None
            if hri is None:
                out.append(p)
                rows.append(RegisteredPass(drive_id, p.station, at, False, p.hri))
                continue
            main = row.get("hri") or row.get("single")
            left, right = row.get("left"), row.get("right")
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
    return out, rows, frame_uncertainty(rows, profiles, shifts, by_index)
