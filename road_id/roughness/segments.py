"""Roughness per segment of a whole profile: IRI (HRI), Gd(n0) and ISO 8608 class per track."""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from road_id.errors import UserError
from road_id.model.iso8608 import classify_gd_n0
from road_id.roughness.iri import STARTUP_LENGTH_M, check_iri_spacing, iri, iri_steps_uniform
from road_id.roughness.iso_class import DEFAULT_BAND_WAVELENGTH_M, check_band, gd_uniform
from road_id.roughness.profile import RoughnessWarning, uniform_profile, warn_missing

# A segment is reported only when at least this fraction of it holds valid data.
MIN_VALID_FRACTION = 0.5
TRACK_NAMES = ("left", "right", "hri", "single")


@dataclass(frozen=True)
class SegmentRoughness:
    """Roughness of one track over one segment ``[start_m, end_m)`` of travelled distance.

    ``track`` is ``left``, ``right``, ``hri`` (quarter car on the track average) or
    ``single``; ``iri_m_per_km`` is the IRI (HRI for ``hri``) in m/km; ``gd_n0_m3`` the
    fitted ISO 8608 level Gd(n0) in m^3 and ``iso_class`` its class; ``valid_fraction``
    the fraction of the segment's quarter-car steps that had valid profile data.
    """

    start_m: float
    end_m: float
    track: str
    iri_m_per_km: float
    gd_n0_m3: float
    iso_class: str
    valid_fraction: float


def named_tracks(tracks: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Map input tracks to output tracks: left/right(/hri) or single; ``avg`` is the HRI input."""
    keys = set(tracks)
    allowed = {"left", "right", "avg", "single"}
    unknown = keys - allowed
    if unknown:
        raise UserError(
            f"unknown track name(s) {sorted(unknown)}; use 'left' and 'right' "
            f"(optionally 'avg'), or 'single'"
        )
    if "single" in keys:
        if keys != {"single"}:
            raise UserError("track 'single' cannot be combined with other tracks")
        return {"single": tracks["single"]}
    if ("left" in keys) != ("right" in keys):
        raise UserError("give both 'left' and 'right' tracks, or 'single'")
    if not keys:
        raise UserError("no track given")
    out: dict[str, np.ndarray] = {}
    if "left" in keys:
        out["left"] = tracks["left"]
        out["right"] = tracks["right"]
    if "avg" in keys:
        out["hri"] = tracks["avg"]
    else:
        out["hri"] = 0.5 * (
            np.asarray(tracks["left"], dtype=float) + np.asarray(tracks["right"], dtype=float)
        )
    return out


def whole_profile_iri(
    distance_m: np.ndarray, tracks: Mapping[str, np.ndarray], skip_unresolved: bool = False
) -> dict[str, float]:
    """IRI (m/km) of each output track over the whole profile, named as segment rows are.

    ``tracks`` as for :func:`segment_roughness`: ``hri`` is the quarter car on ``avg`` (or on
    ``(left + right) / 2``). ``skip_unresolved`` leaves out a track whose IRI cannot be
    computed (a UserError, e.g. no stretch as long as the start-up) instead of raising.
    """
    out: dict[str, float] = {}
    for name, y in named_tracks(tracks).items():
        try:
            out[name] = iri(distance_m, y)
        except UserError:
            if not skip_unresolved:
                raise
    return out


def segment_edges(x0: float, x1: float, segment_m: float) -> list[tuple[float, float]]:
    """``[start, end)`` of each segment from x0 to x1 (m); a tail under half a segment is cut."""
    n_full = int(math.floor((x1 - x0) / segment_m + 1e-9))
    edges = [(x0 + i * segment_m, x0 + (i + 1) * segment_m) for i in range(n_full)]
    tail_start = x0 + n_full * segment_m
    tail = x1 - tail_start
    if tail >= 0.5 * segment_m:
        edges.append((tail_start, x1))
    elif tail > 1e-6 * segment_m:
        warnings.warn(
            f"the last {tail:.2f} m ({tail_start:.2f}-{x1:.2f} m) are shorter than "
            f"half a {segment_m:g} m segment and are not reported",
            RoughnessWarning,
            stacklevel=3,
        )
    return edges


def segment_roughness(
    distance_m: np.ndarray,
    tracks: Mapping[str, np.ndarray],
    segment_m: float = 100.0,
    band_wavelength_m: tuple[float, float] = DEFAULT_BAND_WAVELENGTH_M,
) -> list[SegmentRoughness]:
    """IRI, Gd(n0) and ISO class of each track over consecutive segments of ``segment_m`` metres.

    ``tracks`` maps ``left`` and ``right`` (optionally ``avg``, the estimator's own
    track average) or ``single`` to elevations (m) at ``distance_m``. With left and right,
    an ``hri`` track (quarter car on ``avg``, else on ``(left + right) / 2``) is added.
    Segments start at the first sample; a trailing remainder of at least half a segment is
    reported as a shorter segment. The quarter car runs continuously through the profile
    (started once, and again after each gap in the data); each segment's IRI is the mean of
    the steps whose slope interval is centred in it. Segments with less than
    ``MIN_VALID_FRACTION`` valid data are left out with a warning. Rows come segment by
    segment, tracks in the order left, right, hri (or single).
    """
    seg_len = float(segment_m)
    if not math.isfinite(seg_len) or seg_len <= 0.0:
        raise UserError(f"segment length must be a positive number of metres, got {segment_m!r}")
    band = check_band(band_wavelength_m)
    named = named_tracks(tracks)
    prof = uniform_profile(distance_m, named, STARTUP_LENGTH_M)
    x, dx = prof.x, prof.dx
    check_iri_spacing(dx)
    edges = segment_edges(float(x[0]), float(x[-1]), seg_len)
    per_track = {}
    for name, y in prof.tracks.items():
        warn_missing(x, y, f"track {name}", prof.hole)
        per_track[name] = iri_steps_uniform(x, y, dx, f"track {name}")
    centre = next(iter(per_track.values())).centre_m
    rows: list[SegmentRoughness] = []
    dropped: list[str] = []
    for i, (start, end) in enumerate(edges):
        # Only a segment ending at the last sample includes its end point.
        last = i == len(edges) - 1 and end >= x[-1] - 1e-9 * dx
        steps = {n: (s.rectified_m_per_km, s.valid) for n, s in per_track.items()}
        got, lost = segment_rows(start, end, last, x, dx, centre, prof.tracks, steps, band)
        rows += got
        dropped += lost
    warn_dropped(dropped)
    return rows


def segment_rows(
    start: float,
    end: float,
    last: bool,
    x: np.ndarray,
    dx: float,
    centre: np.ndarray,
    ys: Mapping[str, np.ndarray],
    steps: Mapping[str, tuple[np.ndarray, np.ndarray]],
    band: tuple[float, float],
    nominal: bool = False,
) -> tuple[list[SegmentRoughness], list[str]]:
    """Rows of one segment ``[start, end)`` (``last``: end included) and labels of dropped tracks.

    ``x`` and ``ys`` are the samples, ``centre`` the step centres with each track's
    ``(rectified, valid)`` steps; the step and sample arrays may start anywhere before
    ``start``. ``nominal``: the samples may cover only part of the segment (a stream that
    starts, restarts or ends inside it); the valid fraction then also counts the part not
    covered as missing.
    """
    lo = int(np.searchsorted(centre, start, side="left"))
    hi = int(np.searchsorted(centre, end, side="right" if last else "left"))
    s_lo = int(np.searchsorted(x, start - 1e-9 * dx, side="left"))
    s_hi = int(
        np.searchsorted(x, end + 1e-9 * dx, side="right")
        if last
        else np.searchsorted(x, end - 1e-9 * dx, side="left")
    )
    coverage = min(1.0, (s_hi - s_lo) * dx / (end - start)) if nominal else 1.0
    rows, dropped = [], []
    for name, (rect, valid) in steps.items():
        ok = valid[lo:hi]
        n_ok = int(np.count_nonzero(ok))
        frac = coverage * n_ok / (hi - lo) if hi > lo else 0.0
        gd = gd_uniform(ys[name][s_lo:s_hi], dx, band) if n_ok else None
        if frac < MIN_VALID_FRACTION or gd is None:
            dropped.append(f"{name} {start:.2f}-{end:.2f} m")
            continue
        rows.append(
            SegmentRoughness(
                start_m=float(start),
                end_m=float(end),
                track=name,
                iri_m_per_km=float(rect[lo:hi][ok].mean()),
                gd_n0_m3=gd,
                iso_class=classify_gd_n0(gd),
                valid_fraction=float(frac),
            )
        )
    return rows, dropped


def warn_dropped(dropped: list[str]) -> None:
    """One RoughnessWarning naming the segments (track and range) left out."""
    if dropped:
        more = f" and {len(dropped) - 8} more" if len(dropped) > 8 else ""
        shown = ", ".join(dropped[:8]) + more
        warnings.warn(
            f"segments with less than {MIN_VALID_FRACTION:.0%} valid data (or too "
            f"gappy for a PSD) are not reported: {shown}",
            RoughnessWarning,
            stacklevel=3,
        )
