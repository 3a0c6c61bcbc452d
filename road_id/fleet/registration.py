"""Registering passes to one another by their profiles: where each pass was, to centimetres.

GPS places a drive on the route to 1-2 m (:mod:`road_id.fleet.placement`: the receiver's error
wanders over tens of seconds, so a drive's fit averages only a few of its correlation times).
That error matters to a rating: on the acceptance fleet's road, passes GPS placed 1.5 m RMS off
read their 100 m stations' HRI 1.0 % RMS off for it alone (a stretch of profile leaves at one end
and another enters at the other), 3-4 times what the identifiers get wrong. Averaging misplaced
passes blurs the station ends rather than placing them.

Every pass measured the same road, so their profiles say where they were relative to each
other: the offset that maximises the normalised cross-correlation of two passes' profiles over
a stretch is their relative position, to a few centimetres on a road with texture (the same
cross-correlation pavement engineers use to align repeat runs of a profiler). This module
registers every pass to the others in windows along the route and returns, per pass, a slowly
varying shift ``s(x)`` (m): the pass's profile at its own route distance ``x`` is the others'
at ``x + s(x)``. The common frame is the mean of the passes' GPS placements (the shifts of the
passes registered at a window sum to zero there), so its error is their mean error: GPS errors
of independent drives average out (about 1.6 m / sqrt(N)), the relative positions are exact.

Per window (``WINDOW_M`` long, every ``STEP_M``; at least ``MIN_WINDOW_FRACTION`` of its
samples present), the pass's high-passed profile is correlated with a reference over lags up to
``MAX_SHIFT_M`` (the first round, against an anchor pass: :func:`_anchor_group`) or
``REFINE_SHIFT_M`` around the current shift (the next rounds, Gauss-Seidel, against the mean
of the other registered passes in the common frame; a pass not registered yet searches the wide
lags again). A window counts when its peak correlation is at least ``MIN_CORRELATION`` and not
at the edge of the lags; a pass's windows are then cleaned of single outliers (a running median
of three) and the gaps between them filled linearly. A pass is registered with at least
``MIN_WINDOWS`` windows that count (two must agree within ``MAX_PAIR_SPREAD_M``), or, when it has
room for one window only, with one of correlation ``SINGLE_WINDOW_CORRELATION``; else it is
kept where GPS put it and said so. Passes that no pass links to the first anchor's group form
groups of their own, each in the frame of its own passes' mean placement.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import median_filter, uniform_filter1d
from scipy.signal import correlate

from road_id.fleet.onto_grid import onto_grid

WINDOW_M = 100.0
STEP_M = 50.0
MAX_SHIFT_M = 15.0  # about 5 times a GPS placement's along-route error
REFINE_SHIFT_M = 2.0
HIGH_PASS_M = 10.0  # waves longer than this hardly locate a pass; removed before correlating
MIN_CORRELATION = 0.8
MIN_WINDOWS = 2
MAX_PAIR_SPREAD_M = 0.5  # a pass with only two windows: they must agree this well
SINGLE_WINDOW_CORRELATION = 0.9  # a pass with room for one window only: a stronger match
MIN_REFERENCE_FRACTION = 0.9  # of a window's lags the reference must cover
MIN_WINDOW_FRACTION = 0.95  # of a window's samples the pass must have
ROUNDS = 3
ANCHOR_TRIES = 3


@dataclass(frozen=True)
class PassProfile:
    """One pass's rated profile on the route: elevations (m) every ``dx_m`` from ``start_m``.

    ``start_m`` is the route distance (m) of the first sample as GPS placed the pass;
    ``tracks`` as for :func:`road_id.fleet.stations.rate_stretches` (NaN where not rated).
    """

    drive_id: str
    start_m: float
    dx_m: float
    tracks: Mapping[str, np.ndarray]

    @property
    def x_m(self) -> np.ndarray:
        """Route distance (m) of every sample, as placed."""
        return self.start_m + self.dx_m * np.arange(self.size)

    @property
    def size(self) -> int:
        """Number of samples per track."""
        return len(next(iter(self.tracks.values())))

    @property
    def rating_track(self) -> np.ndarray:
        """The track the HRI is rated on: the track average (``avg``) or ``single``."""
        return np.asarray(self.tracks["avg" if "avg" in self.tracks else "single"], dtype=float)


@dataclass(frozen=True)
class Shift:
    """Where a pass lies in the common frame: ``x + shift_m(x)`` for its route distance ``x``.

    ``centre_m`` the windows' centres (m, route distance as placed), ``window_shift_m`` the
    shift there after cleaning and filling, ``correlation`` each window's peak correlation
    (NaN: not measured). ``registered`` False: too few windows counted, the shift is 0.
    """

    centre_m: np.ndarray
    window_shift_m: np.ndarray
    correlation: np.ndarray
    registered: bool

    def at(self, x_m: np.ndarray | float) -> np.ndarray:
        """Shift (m) at route distance(s) ``x_m``; held constant beyond the end windows."""
        if not self.registered or self.centre_m.size == 0:
            return np.zeros_like(np.asarray(x_m, dtype=float))
        return np.interp(x_m, self.centre_m, self.window_shift_m)


def _high_pass(y: np.ndarray, dx: float) -> np.ndarray:
    """``y`` less its running mean over ``HIGH_PASS_M`` (NaN stays NaN, ignored in the mean)."""
    ok = np.isfinite(y)
    size = max(int(round(HIGH_PASS_M / dx)), 3)
    total = uniform_filter1d(np.where(ok, y, 0.0), size, mode="constant")
    count = uniform_filter1d(ok.astype(float), size, mode="constant")
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(ok & (count > 0.5), y - total / count, np.nan)


class _Lattice:
    """The passes' high-passed rating tracks on one grid of spacing ``dx`` (index 0 at 0 m)."""

    def __init__(self, profiles: Sequence[PassProfile]) -> None:
        dx = profiles[0].dx_m
        if any(abs(p.dx_m - dx) > 1e-9 * dx for p in profiles):
            raise ValueError("profiles to register must share one sample spacing")
        self.dx = dx
        self.first = [int(round(p.start_m / dx)) for p in profiles]
        for p, i0 in zip(profiles, self.first):
            if abs(p.start_m - i0 * dx) > 1e-6 * dx:
                raise ValueError(f"profile {p.drive_id} does not start on the {dx:g} m lattice")
        self.y = [_high_pass(p.rating_track, dx) for p in profiles]
        self.lo = min(self.first)
        self.n = max(i0 + y.size for i0, y in zip(self.first, self.y)) - self.lo

    def x(self, i: int) -> np.ndarray:
        """Route distance (m) of pass ``i``'s samples, as placed."""
        return (self.first[i] + np.arange(self.y[i].size)) * self.dx

    def placed(self, i: int, shift: Shift) -> tuple[np.ndarray, np.ndarray]:
        """Pass ``i`` in the common frame on the lattice: values (NaN outside) and coverage."""
        x = self.x(i)
        grid = (self.lo + np.arange(self.n)) * self.dx
        moved = x + shift.at(x)
        out = np.full(self.n, np.nan)
        inside = (grid >= moved[0]) & (grid <= moved[-1])
        out[inside] = np.interp(grid[inside], moved, self.y[i])
        return out, np.isfinite(out)


def _peak(reference: np.ndarray, window: np.ndarray) -> tuple[float, float]:
    """Lag (samples, fractional) of the best normalised correlation, and that correlation.

    ``reference`` is ``window.size + 2 L`` samples; lag 0 is its middle. NaN when the peak is at
    the edge of the lags or the reference is too sparse.
    """
    ok = np.isfinite(reference)
    lags = reference.size - window.size + 1
    if ok.mean() < MIN_REFERENCE_FRACTION or lags < 3:
        return np.nan, np.nan
    own = float(np.sum(window**2))
    if not own > 0:  # a flat window locates nothing
        return np.nan, np.nan
    r = np.where(ok, reference, 0.0)
    num = correlate(r, window, mode="valid")
    energy = np.concatenate([[0.0], np.cumsum(r**2)])
    norm = np.sqrt(np.maximum(energy[window.size :] - energy[:lags], 1e-300))
    ncc = num / (norm * np.sqrt(own))
    k = int(np.argmax(ncc))
    if k == 0 or k == lags - 1:
        return np.nan, float(ncc[k])
    a, b, c = ncc[k - 1], ncc[k], ncc[k + 1]
    denom = a - 2 * b + c
    frac = 0.5 * (a - c) / denom if denom < 0 else 0.0
    return k + frac - (lags - 1) / 2, float(b)


def _clean(raw: np.ndarray) -> np.ndarray:
    """Take a running median of three over the finite windows, then fill the gaps linearly."""
    ok = np.isfinite(raw)
    out = raw.copy()
    if ok.sum() >= 3:
        out[ok] = median_filter(raw[ok], size=3, mode="nearest")
    idx = np.arange(raw.size)
    return np.interp(idx, idx[ok], out[ok]) if ok.any() else np.zeros(raw.size)


def _measure(
    lat: _Lattice, i: int, centres: np.ndarray, shift: Shift, ref: np.ndarray, reach: int
) -> Shift:
    """Shift of pass ``i`` against ``ref`` (the common frame on the lattice), window by window.

    Lags of up to ``reach`` samples around ``shift``; the windows that count are cleaned and
    filled (see module), too few leave the pass unregistered.
    """
    dx, half = lat.dx, int(round(WINDOW_M / (2 * lat.dx)))
    raw, corr = np.full(centres.size, np.nan), np.full(centres.size, np.nan)
    for j, centre in enumerate(centres):
        own = int(round(centre / dx)) - lat.first[i]
        window = lat.y[i][own - half : own + half]
        finite = np.isfinite(window)
        if window.size < 2 * half or finite.mean() < MIN_WINDOW_FRACTION:
            continue
        window = np.where(finite, window, 0.0)  # a few missing samples: left out
        s0 = int(round(float(shift.at(centre)) / dx))
        a = own + lat.first[i] - lat.lo + s0 - half - reach
        b = a + 2 * half + 2 * reach
        if a < 0 or b > lat.n:
            continue
        lag, corr[j] = _peak(ref[a:b], window)
        if np.isfinite(lag) and corr[j] >= MIN_CORRELATION:
            raw[j] = (s0 + lag) * dx
    found = raw[np.isfinite(raw)]
    single = centres.size == 1 and found.size == 1 and corr[0] >= SINGLE_WINDOW_CORRELATION
    pair_ok = found.size > 2 or (found.size == 2 and np.ptp(found) <= MAX_PAIR_SPREAD_M)
    if single or (found.size >= MIN_WINDOWS and pair_ok):
        return Shift(centres, _clean(raw), corr, True)
    return Shift(centres, np.zeros(centres.size), corr, False)


def _first_round(lat: _Lattice, centres: list[np.ndarray]) -> list[Shift]:
    """Register the passes to anchor passes, wide lags: one group per anchor.

    The passes one anchor matches form a group; the passes left try again among themselves, so
    stretches of the route that no pass links (two groups that do not overlap) are each
    registered (each in its own frame, the mean of its passes' placements).
    """
    shifts = [_unmoved(c, registered=False) for c in centres]
    left = list(range(len(centres)))
    while len(left) >= 2:
        group = _anchor_group(lat, centres, left)
        if not group:
            break
        for i, s in group.items():
            shifts[i] = s
        left = [i for i in left if i not in group]
    return shifts


def _anchor_group(lat: _Lattice, centres: list[np.ndarray], candidates: list[int]) -> dict:
    """Return the passes of ``candidates`` one anchor matches (anchor included), {} if none.

    Anchors are tried longest coverage first (at most ``ANCHOR_TRIES``), stopping at one that
    at least half of the other candidates match: a pass of another road cannot be the anchor.
    """
    reach = int(round(MAX_SHIFT_M / lat.dx))
    order = sorted(candidates, key=lambda i: -int(np.isfinite(lat.y[i]).sum()))
    best: dict[int, Shift] = {}
    for anchor in order[:ANCHOR_TRIES]:
        zero = _unmoved(centres[anchor])
        ref = lat.placed(anchor, zero)[0]
        found = {anchor: zero}
        for i in candidates:
            if i != anchor:
                s = _measure(lat, i, centres[i], _unmoved(centres[i]), ref, reach)
                if s.registered:
                    found[i] = s
        if len(found) > max(len(best), 1):
            best = found
        if 2 * (len(found) - 1) >= len(candidates) - 1:
            break
    return best


def _unmoved(centres: np.ndarray, registered: bool = True) -> Shift:
    return Shift(centres, np.zeros(centres.size), np.full(centres.size, np.nan), registered)


def register_passes(profiles: Sequence[PassProfile]) -> dict[str, Shift]:
    """Register every pass to the others (see module); returns each drive's :class:`Shift`."""
    if len(profiles) < 2:
        return {}
    lat = _Lattice(profiles)
    centres = []
    for i in range(len(profiles)):
        x = lat.x(i)
        k0 = np.ceil((x[0] + WINDOW_M / 2) / STEP_M)
        k1 = np.floor((x[-1] - WINDOW_M / 2) / STEP_M)
        centres.append(STEP_M * np.arange(k0, k1 + 1))
    shifts = _gauge(_first_round(lat, centres))
    for _ in range(ROUNDS - 1):
        # Gauss-Seidel: each pass is measured against the others as they are now, its new shift
        # in the sum before the next pass is measured (updating all at once makes two passes
        # that only overlap each other swap their error instead of losing it).
        total, count = np.zeros(lat.n), np.zeros(lat.n)
        for i, s in enumerate(shifts):  # the registered passes' sum: memory O(route)
            if s.registered:
                own, has = lat.placed(i, s)
                total[has] += own[has]
                count += has
        for i, (c, s) in enumerate(zip(centres, shifts)):
            if s.registered:  # leave the pass itself out of its reference
                own, has = lat.placed(i, s)
                total[has] -= own[has]
                count -= has
            with np.errstate(invalid="ignore", divide="ignore"):
                ref = np.where(count > 0, total / count, np.nan)
            reach = REFINE_SHIFT_M if s.registered else MAX_SHIFT_M
            start = s if s.registered else _unmoved(c)
            shifts[i] = _measure(lat, i, c, start, ref, int(round(reach / lat.dx)))
            if shifts[i].registered:
                own, has = lat.placed(i, shifts[i])
                total[has] += own[has]
                count += has
        shifts = _gauge(shifts)
    return {p.drive_id: s for p, s in zip(profiles, shifts)}


def _gauge(shifts: list[Shift]) -> list[Shift]:
    """Make the common frame the mean placement: registered shifts at a window sum to 0."""
    by_centre: dict[float, list[float]] = {}
    for s in shifts:
        if s.registered:
            for c, v in zip(s.centre_m, s.window_shift_m):
                by_centre.setdefault(round(float(c), 6), []).append(float(v))
    mean = {c: float(np.mean(v)) for c, v in by_centre.items()}
    out = []
    for s in shifts:
        if not s.registered:
            out.append(s)
            continue
        m = np.array([mean[round(float(c), 6)] for c in s.centre_m])
        out.append(Shift(s.centre_m, s.window_shift_m - m, s.correlation, True))
    return out


def registered_tracks(
    profile: PassProfile, shift: Shift
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Return the pass's tracks in the common frame on the lattice: grid (m), tracks.

    Each finite run is carried by a cubic spline (:func:`road_id.fleet.onto_grid.onto_grid`);
    no road is invented across a hole.
    """
    x = profile.x_m
    moved = x + shift.at(x)
    dx = profile.dx_m
    grid = dx * np.arange(np.ceil(moved[0] / dx - 1e-9), np.floor(moved[-1] / dx + 1e-9) + 1)
    return grid, {
        k: onto_grid(grid, moved, np.asarray(v, float)) for k, v in profile.tracks.items()
    }
