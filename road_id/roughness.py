"""Roughness indices of a longitudinal road profile: IRI, HRI and the ISO 8608 class per segment.

Profiles are elevations z (m, up) sampled along the travelled distance x (m, forward).

IRI follows ASTM E1926 (Sayers' golden quarter car, World Bank technical paper 46):
the profile is smoothed by a 250 mm moving average, its slope drives the quarter car
``k1 = 653, k2 = 63.3, c = 6.0, mu = 0.15`` (per unit sprung mass) at 80 km/h, both
slopes start at the 11 m slope ``(z(11 m) - z(0)) / 11``, and the IRI is the mean of the
rectified slope difference ``|z_s' - z_u'|`` in m/km. The quarter car is discretised
exactly for the profile's own spacing (matrix exponential; slope held constant over a
step, as in ASTM E1926), so any spacing works. HRI is the same quarter car run on the
average of the left and right tracks.

The ISO 8608 class comes from a fit of ``Gd(n) = Gd(n0) (n / n0)^-2`` to the profile's
PSD over a wavelength band (default 0.5-30 m), see :func:`fit_gd_n0`.

:func:`segment_roughness` works on a whole profile; :class:`StreamingRoughness` gives
the same rows live, one segment at a time, as samples arrive.

Bad input: a non-increasing distance or a profile shorter than the 11 m start-up raises
:class:`~road_id.errors.UserError`; irregular spacing is resampled to uniform spacing
(linear interpolation) with a :class:`RoughnessWarning`; missing elevations (NaN or inf)
are excluded from the segments they fall in, with a warning that names the stretches.
"""
from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.signal

from road_id.errors import UserError
from road_id.model.iso8608 import N0_CYCLES_PER_M, WAVINESS, classify_gd_n0

# Golden quarter car of ASTM E1926, parameters per unit sprung mass.
GOLDEN_K1 = 653.0       # tyre stiffness, 1/s^2
GOLDEN_K2 = 63.3        # suspension stiffness, 1/s^2
GOLDEN_C = 6.0          # suspension damping, 1/s
GOLDEN_MU = 0.15        # unsprung / sprung mass
IRI_SPEED_M_PER_S = 80.0 / 3.6
STARTUP_LENGTH_M = 11.0
SMOOTHING_BASE_M = 0.25

DEFAULT_BAND_WAVELENGTH_M = (0.5, 30.0)
# A segment is reported only when at least this fraction of it holds valid data.
MIN_VALID_FRACTION = 0.5
# PSD bins closer to Nyquist than this fraction are not used: anti-alias filtering and
# interpolation roll measured or resampled profiles off there.
NYQUIST_MARGIN = 0.8
# Lowest PSD bin used: 2 cycles per record. With the mean removed and a Hann window, the
# first bin is biased low; from the second bin on the estimate is unbiased for a white slope.
MIN_CYCLES_PER_RECORD = 2
MIN_PSD_BINS = 3

_REGULAR_SPACING_RTOL = 1e-3
TRACK_NAMES = ("left", "right", "hri", "single")


class RoughnessWarning(UserWarning):
    """The profile was repaired (resampled) or partly excluded (missing data) before use."""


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


@dataclass(frozen=True)
class IriSteps:
    """The golden quarter car's rectified slope difference at each step of a uniform profile.

    Step ``j`` is driven by the smoothed slope between distances ``centre_m[j] -+ base/2``;
    ``end_m`` is where that slope interval ends. ``rectified_m_per_km`` is ``1000 |z_s' - z_u'|``
    (0 where ``valid`` is false: missing data or a stretch shorter than the start-up).
    """

    centre_m: np.ndarray
    end_m: np.ndarray
    rectified_m_per_km: np.ndarray
    valid: np.ndarray
    dx_m: float
    smoothing_samples: int


# --------------------------------------------------------------------------- quarter car
def quarter_car_matrices() -> tuple[np.ndarray, np.ndarray]:
    """Continuous-time golden quarter car ``dz/dt = A z + B u``.

    State ``z = [z_s, dz_s/dt, z_u, dz_u/dt]`` (sprung and unsprung mass), input ``u`` the
    road. Fed with the profile slope instead of its elevation, the states are slopes (the
    system is linear), which is how ASTM E1926 runs it.
    """
    k1, k2, c, mu = GOLDEN_K1, GOLDEN_K2, GOLDEN_C, GOLDEN_MU
    a = np.array([
        [0.0, 1.0, 0.0, 0.0],
        [-k2, -c, k2, c],
        [0.0, 0.0, 0.0, 1.0],
        [k2 / mu, c / mu, -(k1 + k2) / mu, -c / mu],
    ])
    b = np.array([0.0, 0.0, 0.0, k1 / mu])
    return a, b


def quarter_car_transition(dx_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact discretisation ``z[i+1] = ST z[i] + PR u[i]`` of the golden car for a step of ``dx_m`` metres.

    ``ST = expm(A dt)`` and ``PR = A^-1 (ST - I) B`` with ``dt = dx / (80 km/h)``: the input
    slope is held constant over the step.
    """
    dx = float(dx_m)
    if not math.isfinite(dx) or dx <= 0.0:
        raise UserError(f"sample spacing must be a positive number of metres, got {dx_m!r}")
    a, b = quarter_car_matrices()
    st = scipy.linalg.expm(a * (dx / IRI_SPEED_M_PER_S))
    pr = np.linalg.solve(a, (st - np.eye(4)) @ b)
    return st, pr


def _run_quarter_car(st: np.ndarray, pr: np.ndarray, slopes: np.ndarray,
                     z0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Slope difference ``z_s' - z_u'`` after each step, and the state after the last step.

    Runs ``z[i+1] = ST z[i] + PR u[i]`` by modal decomposition of ST: four decoupled
    first-order recursions in scipy's ``lfilter`` (C speed). ST has two distinct
    complex-conjugate pole pairs (body and wheel hop), so it is diagonalisable.
    """
    lam, vec = np.linalg.eig(st)
    vinv = np.linalg.inv(vec)
    gain = vinv @ pr
    w0 = vinv @ z0
    out_row = vec[0] - vec[2]
    u = slopes.astype(complex)
    out = np.zeros(slopes.size)
    w_last = w0.astype(complex)
    for i in range(4):
        # y[n] = lam y[n-1] + gain u[n] with zi = lam w0 gives y[n] = w[n+1].
        w, _ = scipy.signal.lfilter([gain[i]], [1.0, -lam[i]], u, zi=[lam[i] * w0[i]])
        out += (out_row[i] * w).real
        if w.size:
            w_last[i] = w[-1]
    return out, (vec @ w_last).real


# --------------------------------------------------------------------------- input checks
@dataclass(frozen=True)
class _Uniform:
    x: np.ndarray
    dx: float
    tracks: dict[str, np.ndarray]
    resampled: bool


def _as_1d(values: object, name: str) -> np.ndarray:
    try:
        arr = np.asarray(values, dtype=float)
    except (TypeError, ValueError) as exc:
        raise UserError(f"{name} must be numbers: {exc}") from None
    if arr.ndim != 1:
        raise UserError(f"{name} must be a 1-D array, got shape {arr.shape}")
    return arr


def _uniform_profile(distance_m: object, tracks: Mapping[str, object], min_length_m: float) -> _Uniform:
    """Check the distance axis and put all tracks on one uniform grid (resampling with a warning)."""
    x = _as_1d(distance_m, "distance_m")
    ys = {name: _as_1d(y, f"elevation of track {name!r}") for name, y in tracks.items()}
    for name, y in ys.items():
        if y.size != x.size:
            raise UserError(f"track {name!r} has {y.size} elevations but distance_m has {x.size} samples")
    if x.size < 2:
        raise UserError(f"a profile needs at least 2 samples, got {x.size}")
    bad = np.flatnonzero(~np.isfinite(x))
    if bad.size:
        raise UserError(f"distance_m is not a finite number at sample {bad[0]}")
    steps = np.diff(x)
    bad = np.flatnonzero(steps <= 0.0)
    if bad.size:
        i = bad[0] + 1
        raise UserError(f"distance_m must increase strictly: sample {i} ({x[i]:.6g} m) follows "
                        f"{x[i - 1]:.6g} m")
    length = x[-1] - x[0]
    if length < min_length_m - 1e-9:
        raise UserError(f"the profile is {length:.3f} m long; IRI needs at least {min_length_m:g} m "
                        f"(the ASTM E1926 start-up uses the slope over the first 11 m)")
    dx = float(np.median(steps))
    if np.all(np.abs(steps - dx) <= _REGULAR_SPACING_RTOL * dx):
        return _Uniform(x=x, dx=float(length / (x.size - 1)), tracks=ys, resampled=False)
    n = int(math.floor(length / dx + 1e-9)) + 1
    grid = x[0] + dx * np.arange(n)
    warnings.warn(
        f"irregular sample spacing (from {steps.min():.6g} to {steps.max():.6g} m): resampled by "
        f"linear interpolation to a uniform spacing of {dx:.6g} m ({n} samples)",
        RoughnessWarning, stacklevel=3)
    # np.interp turns an interval next to a missing sample into a missing sample, as it should.
    return _Uniform(x=grid, dx=dx, tracks={k: np.interp(grid, x, y) for k, y in ys.items()},
                    resampled=True)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Inclusive index ranges ``(first, last)`` of the stretches where ``mask`` is true."""
    ok = np.concatenate(([False], mask, [False])).astype(np.int8)
    edges = np.diff(ok)
    starts = np.flatnonzero(edges == 1)
    stops = np.flatnonzero(edges == -1) - 1
    return list(zip(starts.tolist(), stops.tolist()))


def _finite_runs(y: np.ndarray) -> list[tuple[int, int]]:
    """Inclusive index ranges of the stretches where ``y`` is finite."""
    return _runs(np.isfinite(y))


def _describe(x: np.ndarray, ranges: list[tuple[int, int]], limit: int = 8) -> str:
    parts = [f"{x[a]:.2f}-{x[b]:.2f} m" for a, b in ranges[:limit]]
    if len(ranges) > limit:
        parts.append(f"and {len(ranges) - limit} more")
    return ", ".join(parts)


def _warn_missing(x: np.ndarray, y: np.ndarray, label: str) -> None:
    missing = _runs(~np.isfinite(y))
    if missing:
        warnings.warn(f"{label}: elevation missing (NaN/inf) at {_describe(x, missing)}; these "
                      f"stretches are excluded from the segments they fall in", RoughnessWarning,
                      stacklevel=3)


# --------------------------------------------------------------------------- IRI
def _smoothing_samples(dx: float) -> int:
    # ASTM E1926: moving-average base of nint(0.25 m / dx) samples, at least one.
    return max(1, int(math.floor(SMOOTHING_BASE_M / dx + 0.5)))


def _iri_steps_uniform(x: np.ndarray, y: np.ndarray, dx: float, label: str) -> IriSteps:
    k = _smoothing_samples(dx)
    n_steps = x.size - k
    j = np.arange(max(n_steps, 0))
    centre = x[0] + (j + 0.5 * k) * dx
    end = x[0] + (j + 0.5 * (k + 1)) * dx
    rect = np.zeros(j.size)
    valid = np.zeros(j.size, dtype=bool)
    st, pr = quarter_car_transition(dx)
    i11 = int(round(STARTUP_LENGTH_M / dx))
    short: list[tuple[int, int]] = []
    for a, b in _finite_runs(y):
        if b - a < i11:
            short.append((a, b))
            continue
        seg = y[a:b + 1]
        slopes = (seg[k:] - seg[:-k]) / (k * dx)
        s0 = (seg[i11] - seg[0]) / (i11 * dx)
        diff, _ = _run_quarter_car(st, pr, slopes, np.array([s0, 0.0, s0, 0.0]))
        rect[a:a + slopes.size] = 1000.0 * np.abs(diff)
        valid[a:a + slopes.size] = True
    if short:
        warnings.warn(f"{label}: stretches between missing data shorter than the {STARTUP_LENGTH_M:g} m "
                      f"IRI start-up are excluded: {_describe(x, short)}", RoughnessWarning, stacklevel=3)
    return IriSteps(centre_m=centre, end_m=end, rectified_m_per_km=rect, valid=valid, dx_m=dx,
                    smoothing_samples=k)


def iri_steps(distance_m: np.ndarray, elevation_m: np.ndarray) -> IriSteps:
    """Rectified slope difference of the golden car at each step (see :class:`IriSteps`).

    The profile is resampled first if its spacing is irregular (with a warning).
    """
    prof = _uniform_profile(distance_m, {"profile": elevation_m}, STARTUP_LENGTH_M)
    y = prof.tracks["profile"]
    _warn_missing(prof.x, y, "profile")
    return _iri_steps_uniform(prof.x, y, prof.dx, "profile")


def _require_valid(steps: IriSteps) -> None:
    if not steps.valid.any():
        raise UserError("no stretch of the profile without missing data is as long as the "
                        f"{STARTUP_LENGTH_M:g} m IRI start-up; IRI cannot be computed")


def iri_cumulative(distance_m: np.ndarray, elevation_m: np.ndarray) -> np.ndarray:
    """Cumulative IRI (m/km) at each input sample: the mean rectified slope from the start to it.

    Steps whose slope interval ends after a sample do not count for it; samples before the
    first complete step get 0. Missing data is left out of the mean (with a warning).
    """
    steps = iri_steps(distance_m, elevation_m)
    _require_valid(steps)
    x_in = np.asarray(distance_m, dtype=float)
    total = np.cumsum(steps.rectified_m_per_km)
    count = np.cumsum(steps.valid)
    # Number of steps complete at each input sample (end_m is increasing).
    done = np.searchsorted(steps.end_m, x_in + 1e-9 * steps.dx_m, side="right")
    out = np.zeros(x_in.size)
    has = done > 0
    idx = done[has] - 1
    with np.errstate(invalid="ignore", divide="ignore"):
        out[has] = np.where(count[idx] > 0, total[idx] / np.maximum(count[idx], 1), 0.0)
    return out


def iri(distance_m: np.ndarray, elevation_m: np.ndarray) -> float:
    """IRI (m/km) of the whole profile: the mean rectified slope over all valid steps."""
    steps = iri_steps(distance_m, elevation_m)
    _require_valid(steps)
    return float(steps.rectified_m_per_km[steps.valid].mean())


# --------------------------------------------------------------------------- ISO 8608 level
def _check_band(band_wavelength_m: tuple[float, float]) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in band_wavelength_m)
    except (TypeError, ValueError):
        raise UserError(f"band_wavelength_m must be two wavelengths in metres, got {band_wavelength_m!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo < hi):
        raise UserError(f"band_wavelength_m must satisfy 0 < shortest < longest, got {band_wavelength_m!r}")
    return lo, hi


def _gd_bins(y: np.ndarray, dx: float, band: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    """Per-bin estimates of Gd(n0) (m^3) and their weights for one stretch without gaps.

    The slope (first difference) of a waviness-2 road is white, so its periodogram has no
    leakage bias even at the lowest bins of a short record and needs no detrending beyond
    removing the mean slope (the profile's linear trend). Each bin's slope PSD is divided by
    the difference operator's gain ``(2 sin(pi n dx) / dx)^2`` and scaled by ``(n / n0)^2``.
    """
    slope = np.diff(y) / dx
    m = slope.size
    empty = (np.empty(0), np.empty(0))
    if m < 2 * MIN_PSD_BINS + 2:
        return empty
    slope = slope - slope.mean()
    win = scipy.signal.get_window("hann", m, fftbins=True)
    psd = 2.0 * dx * np.abs(np.fft.rfft(slope * win)) ** 2 / np.sum(win ** 2)
    n = np.fft.rfftfreq(m, dx)
    record = m * dx
    n_lo = max(1.0 / band[1], MIN_CYCLES_PER_RECORD / record)
    n_hi = min(1.0 / band[0], NYQUIST_MARGIN * 0.5 / dx)
    sel = (n >= n_lo * (1 - 1e-9)) & (n <= n_hi * (1 + 1e-9)) & (n > 0)
    if np.count_nonzero(sel) < MIN_PSD_BINS:
        return empty
    n = n[sel]
    gain = (2.0 * np.sin(np.pi * n * dx) / dx) ** 2
    gd_n0 = psd[sel] / gain * (n / N0_CYCLES_PER_M) ** WAVINESS
    # Weight 1/n: each octave of the band counts equally, as in a log-log fit.
    return gd_n0, 1.0 / n


def _gd_uniform(y: np.ndarray, dx: float, band: tuple[float, float]) -> float | None:
    vals, weights = [], []
    for a, b in _finite_runs(y):
        v, w = _gd_bins(y[a:b + 1], dx, band)
        vals.append(v)
        weights.append(w)
    if not vals or sum(w.size for w in weights) == 0:
        return None
    v, w = np.concatenate(vals), np.concatenate(weights)
    if v.size == 0:
        return None
    return float(np.sum(v * w) / np.sum(w))


def fit_gd_n0(distance_m: np.ndarray, elevation_m: np.ndarray,
              band_wavelength_m: tuple[float, float] = DEFAULT_BAND_WAVELENGTH_M) -> float:
    """ISO 8608 level Gd(n0) (m^3, n0 = 0.1 cycles/m) of a profile, fitted with waviness 2.

    Fits ``Gd(n) = Gd(n0) (n / n0)^-2`` to a Hann-windowed periodogram of the profile slope
    over the part of the wavelength band the record resolves: wavelengths from
    ``max(shortest, spacing / (0.5 * NYQUIST_MARGIN))`` to ``min(longest, record / 2)``
    (a 100 m segment thus uses 0.5-30 m at 0.25 m spacing but only from 1.25 m at 1 m spacing,
    a 40 m record only up to 20 m). The fit is the 1/n-weighted mean of the per-bin
    ``Gd(n) (n / n0)^2``, which is unbiased when the PSD follows waviness 2 and gives each
    octave equal weight. Stretches between missing samples are pooled.
    """
    band = _check_band(band_wavelength_m)
    prof = _uniform_profile(distance_m, {"profile": elevation_m}, 0.0)
    y = prof.tracks["profile"]
    _warn_missing(prof.x, y, "profile")
    gd = _gd_uniform(y, prof.dx, band)
    if gd is None:
        raise UserError(f"the profile ({prof.x[-1] - prof.x[0]:.3f} m at {prof.dx:.4g} m spacing) is too "
                        f"short or too gappy to resolve the {band[0]:g}-{band[1]:g} m band")
    return gd


# --------------------------------------------------------------------------- segments
def _named_tracks(tracks: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Map input tracks to output tracks: left/right(/hri) or single; ``avg`` (if given) is the HRI input."""
    keys = set(tracks)
    allowed = {"left", "right", "avg", "single"}
    unknown = keys - allowed
    if unknown:
        raise UserError(f"unknown track name(s) {sorted(unknown)}; use 'left' and 'right' "
                        f"(optionally 'avg'), or 'single'")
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
        out["hri"] = 0.5 * (np.asarray(tracks["left"], dtype=float) + np.asarray(tracks["right"], dtype=float))
    return out


def _segment_edges(x0: float, x1: float, segment_m: float) -> list[tuple[float, float]]:
    n_full = int(math.floor((x1 - x0) / segment_m + 1e-9))
    edges = [(x0 + i * segment_m, x0 + (i + 1) * segment_m) for i in range(n_full)]
    tail_start = x0 + n_full * segment_m
    tail = x1 - tail_start
    if tail >= 0.5 * segment_m:
        edges.append((tail_start, x1))
    elif tail > 1e-6 * segment_m:
        warnings.warn(f"the last {tail:.2f} m ({tail_start:.2f}-{x1:.2f} m) are shorter than half a "
                      f"{segment_m:g} m segment and are not reported", RoughnessWarning, stacklevel=3)
    return edges


def segment_roughness(distance_m: np.ndarray, tracks: Mapping[str, np.ndarray], segment_m: float = 100.0,
                      band_wavelength_m: tuple[float, float] = DEFAULT_BAND_WAVELENGTH_M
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
    band = _check_band(band_wavelength_m)
    named = _named_tracks(tracks)
    prof = _uniform_profile(distance_m, named, STARTUP_LENGTH_M)
    x, dx = prof.x, prof.dx
    edges = _segment_edges(float(x[0]), float(x[-1]), seg_len)
    per_track = {}
    for name, y in prof.tracks.items():
        _warn_missing(x, y, f"track {name}")
        per_track[name] = _iri_steps_uniform(x, y, dx, f"track {name}")
    centre = next(iter(per_track.values())).centre_m
    rows: list[SegmentRoughness] = []
    dropped: list[str] = []
    for i, (start, end) in enumerate(edges):
        # Only a segment ending at the last sample includes its end point.
        last = i == len(edges) - 1 and end >= x[-1] - 1e-9 * dx
        got, lost = _segment_rows(start, end, last, x, dx, centre, prof.tracks,
                                  {n: (s.rectified_m_per_km, s.valid) for n, s in per_track.items()}, band)
        rows += got
        dropped += lost
    _warn_dropped(dropped)
    return rows


def _segment_rows(start: float, end: float, last: bool, x: np.ndarray, dx: float, centre: np.ndarray,
                  ys: Mapping[str, np.ndarray], steps: Mapping[str, tuple[np.ndarray, np.ndarray]],
                  band: tuple[float, float]) -> tuple[list[SegmentRoughness], list[str]]:
    """Rows of one segment ``[start, end)`` (``last``: end included) and labels of dropped tracks.

    ``x`` and ``ys`` are the samples, ``centre`` the step centres with each track's
    ``(rectified, valid)`` steps; the step and sample arrays may start anywhere before ``start``.
    """
    lo = int(np.searchsorted(centre, start, side="left"))
    hi = int(np.searchsorted(centre, end, side="right" if last else "left"))
    s_lo = int(np.searchsorted(x, start - 1e-9 * dx, side="left"))
    s_hi = int(np.searchsorted(x, end + 1e-9 * dx, side="right") if last
               else np.searchsorted(x, end - 1e-9 * dx, side="left"))
    rows, dropped = [], []
    for name, (rect, valid) in steps.items():
        ok = valid[lo:hi]
        n_ok = int(np.count_nonzero(ok))
        frac = n_ok / (hi - lo) if hi > lo else 0.0
        gd = _gd_uniform(ys[name][s_lo:s_hi], dx, band) if n_ok else None
        if frac < MIN_VALID_FRACTION or gd is None:
            dropped.append(f"{name} {start:.2f}-{end:.2f} m")
            continue
        rows.append(SegmentRoughness(
            start_m=float(start), end_m=float(end), track=name,
            iri_m_per_km=float(rect[lo:hi][ok].mean()),
            gd_n0_m3=gd, iso_class=classify_gd_n0(gd), valid_fraction=float(frac)))
    return rows, dropped


def _warn_dropped(dropped: list[str]) -> None:
    if dropped:
        shown = ", ".join(dropped[:8]) + (f" and {len(dropped) - 8} more" if len(dropped) > 8 else "")
        warnings.warn(f"segments with less than {MIN_VALID_FRACTION:.0%} valid data (or too gappy for "
                      f"a PSD) are not reported: {shown}", RoughnessWarning, stacklevel=3)


# --------------------------------------------------------------------------- live
@dataclass
class _StreamTrack:
    z: np.ndarray | None = None      # quarter-car state while a run is going on
    run_start: int | None = None     # first sample of the run waiting for its 11 m start-up
    scan: int = 0                    # first sample not yet looked at for a run start
    next_step: int = 0               # first step not yet computed in the current run
    frontier: int = 0                # steps before this index are final


class StreamingRoughness:
    """Segment rows while a drive goes on: push uniformly spaced samples, get each segment once complete.

    Gives the rows :func:`segment_roughness` would give for the whole profile (same
    start-up, gap handling and segment rule), one segment at a time: a segment is
    returned by :meth:`push` as soon as a sample beyond its end has arrived, the trailing
    remainder by :meth:`finish`. Memory stays bounded (about two segments per track).

    ``dx_m`` is the sample spacing (m), ``tracks`` the names pushed (``left``, ``right``,
    optionally ``avg``; or ``single``), ``start_m`` the distance of the first sample.
    Segments dropped for missing data are reported with a :class:`RoughnessWarning`.
    """

    def __init__(self, dx_m: float, tracks: tuple[str, ...] = ("left", "right"), segment_m: float = 100.0,
                 band_wavelength_m: tuple[float, float] = DEFAULT_BAND_WAVELENGTH_M, start_m: float = 0.0):
        self._st, self._pr = quarter_car_transition(dx_m)
        self._dx = float(dx_m)
        self._seg = float(segment_m)
        if not math.isfinite(self._seg) or self._seg <= 0.0:
            raise UserError(f"segment length must be a positive number of metres, got {segment_m!r}")
        self._band = _check_band(band_wavelength_m)
        self._x0 = float(start_m)
        self._inputs = tuple(tracks)
        self._outputs = tuple(_named_tracks({t: np.zeros(0) for t in self._inputs}))
        self._k = _smoothing_samples(self._dx)
        self._i11 = int(round(STARTUP_LENGTH_M / self._dx))
        self._n = 0            # samples received
        self._off = 0          # absolute index of the first buffered sample (and step)
        self._y = {name: np.empty(0) for name in self._outputs}
        self._rect = {name: np.empty(0) for name in self._outputs}
        self._valid = {name: np.empty(0, dtype=bool) for name in self._outputs}
        self._state = {name: _StreamTrack() for name in self._outputs}
        self._next_segment = 0
        self._finished = False

    @property
    def track_names(self) -> tuple[str, ...]:
        """Output track names, in row order (``left, right, hri`` or ``single``)."""
        return self._outputs

    def push(self, samples: Mapping[str, np.ndarray]) -> list[SegmentRoughness]:
        """Append samples (m) for every input track; return the rows of the segments now complete."""
        if self._finished:
            raise UserError("this roughness stream is finished; start a new one")
        if set(samples) != set(self._inputs):
            raise UserError(f"push needs the tracks {list(self._inputs)}, got {sorted(samples)}")
        arrays = {k: _as_1d(v, f"track {k!r}") for k, v in samples.items()}
        sizes = {a.size for a in arrays.values()}
        if len(sizes) != 1:
            raise UserError(f"all tracks must have the same number of new samples, got {sorted(sizes)}")
        if not sizes.pop():
            return []
        for name, y in _named_tracks(arrays).items():
            self._y[name] = np.concatenate((self._y[name], y))
        self._n += next(iter(arrays.values())).size
        n_steps = max(self._n - self._k - self._off, 0)
        for name in self._outputs:
            grow = n_steps - self._rect[name].size
            self._rect[name] = np.concatenate((self._rect[name], np.zeros(grow)))
            self._valid[name] = np.concatenate((self._valid[name], np.zeros(grow, dtype=bool)))
            self._advance(name)
        return self._emit(final=False)

    def finish(self) -> list[SegmentRoughness]:
        """Rows of the last segments (the trailing remainder if at least half a segment long)."""
        if self._finished:
            return []
        rows = self._emit(final=True)
        self._finished = True
        return rows

    def _advance(self, name: str) -> None:
        """Run the quarter car over every step of ``name`` that the samples so far determine."""
        ts, y, off, n, k, i11 = self._state[name], self._y[name], self._off, self._n, self._k, self._i11
        while True:
            if ts.z is None:
                if ts.run_start is None:
                    finite = np.flatnonzero(np.isfinite(y[ts.scan - off:]))
                    if finite.size == 0:
                        ts.scan = n
                        ts.frontier = max(n - k, 0)
                        return
                    ts.run_start = ts.scan + int(finite[0])
                a = ts.run_start
                head = y[a - off:min(a + i11, n - 1) + 1 - off]
                bad = np.flatnonzero(~np.isfinite(head))
                if bad.size:                         # the run is shorter than the start-up
                    ts.run_start, ts.scan = None, a + int(bad[0]) + 1
                    continue
                if a + i11 > n - 1:
                    ts.frontier = a
                    return
                s0 = (y[a + i11 - off] - y[a - off]) / (i11 * self._dx)
                ts.z, ts.next_step = np.array([s0, 0.0, s0, 0.0]), a
            j0 = ts.next_step
            bad = np.flatnonzero(~np.isfinite(y[j0 - off:]))
            b = j0 + int(bad[0]) - 1 if bad.size else n - 1          # last sample of the run so far
            if b - k >= j0:
                seg = y[j0 - off:b + 1 - off]
                slopes = (seg[k:] - seg[:-k]) / (k * self._dx)
                diff, ts.z = _run_quarter_car(self._st, self._pr, slopes, ts.z)
                self._rect[name][j0 - off:b - k + 1 - off] = 1000.0 * np.abs(diff)
                self._valid[name][j0 - off:b - k + 1 - off] = True
                ts.next_step = b - k + 1
            if bad.size:
                ts.z, ts.run_start, ts.scan = None, None, b + 1
                continue
            ts.frontier = ts.next_step
            return

    def _emit(self, final: bool) -> list[SegmentRoughness]:
        rows: list[SegmentRoughness] = []
        dropped: list[str] = []
        if self._n < 2:
            return rows
        dx, x0 = self._dx, self._x0
        x_last = x0 + (self._n - 1) * dx
        frontier = min(ts.frontier for ts in self._state.values())
        edges = _segment_edges(x0, x_last, self._seg) if final else []
        while True:
            i = self._next_segment
            start, end = x0 + i * self._seg, x0 + (i + 1) * self._seg
            if final:
                if i >= len(edges):
                    break
                start, end = edges[i]
                last = i == len(edges) - 1 and end >= x_last - 1e-9 * dx
            else:
                last_step = int(math.ceil((end - x0) / dx - 0.5 * self._k)) - 1
                if x_last <= end + 1e-9 * dx or frontier <= last_step:
                    break
                last = False
            x = x0 + (self._off + np.arange(self._n - self._off)) * dx
            centre = x0 + (self._off + np.arange(self._rect[self._outputs[0]].size) + 0.5 * self._k) * dx
            got, lost = _segment_rows(start, end, last, x, dx, centre, self._y,
                                      {n: (self._rect[n], self._valid[n]) for n in self._outputs}, self._band)
            rows += got
            dropped += lost
            self._next_segment += 1
            if not final:
                self._trim(int(math.floor((end - x0) / dx)) - self._k - 1)
        _warn_dropped(dropped)
        return rows

    def _trim(self, keep_from: int) -> None:
        """Forget samples and steps before ``keep_from`` that no track still needs."""
        for ts in self._state.values():
            need = ts.next_step if ts.z is not None else (ts.run_start if ts.run_start is not None else ts.scan)
            keep_from = min(keep_from, need)
        cut = keep_from - self._off
        if cut <= 0:
            return
        for name in self._outputs:
            self._y[name] = self._y[name][cut:]
            self._rect[name] = self._rect[name][cut:]
            self._valid[name] = self._valid[name][cut:]
        self._off = keep_from
