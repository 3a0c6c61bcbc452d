"""Live roughness: the rows of :func:`segment_roughness`, segment by segment, as samples arrive.

Segments are placed by the absolute distance of the samples (e.g. odometry's, in the odom
frame): segment ``k`` is ``[origin + k L, origin + (k + 1) L)`` whatever distance the stream
starts at, and a row reports the segment it is labelled with, never road from elsewhere.

The samples of one *run* lie on one grid of spacing ``dx``. A hole shorter than a segment
(distances jump forward) is filled with missing samples, so the segments across it carry
their true valid fraction. A longer hole, a backward jump (a reset of the distance) or
:meth:`StreamingRoughness.reset` close the run: its segments are reported at once, the
last one as partial (its valid fraction counts the part not driven as missing), and the
next samples start a new run. Nothing is spliced across.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from road_id.errors import UserError
from road_id.roughness.iri import (
    STARTUP_LENGTH_M,
    check_iri_spacing,
    quarter_car_transition,
    run_quarter_car,
    smoothing_samples,
)
from road_id.roughness.iso_class import DEFAULT_BAND_WAVELENGTH_M, check_band
from road_id.roughness.profile import RoughnessWarning, as_1d
from road_id.roughness.segments import SegmentRoughness, named_tracks, segment_rows, warn_dropped

# A sample within this fraction of a spacing of its grid point counts as on the grid.
_ON_GRID_TOL = 1e-2


@dataclass
class _StreamTrack:
    z: np.ndarray | None = None  # quarter-car state while a run is going on
    run_start: int | None = None  # first sample of the run waiting for its 11 m start-up
    scan: int = 0  # first sample not yet looked at for a run start
    next_step: int = 0  # first step not yet computed in the current run
    frontier: int = 0  # steps before this index are final


@dataclass(frozen=True)
class _Settings:
    dx: float
    segment_m: float
    origin_m: float
    band: tuple[float, float]
    outputs: tuple[str, ...]
    st: np.ndarray
    pr: np.ndarray
    k: int
    i11: int


class _Run:
    """Samples on one grid ``x0 + i dx`` (NaN where missing) and their segments so far."""

    def __init__(self, x0: float, cfg: _Settings) -> None:
        self.x0 = float(x0)
        self.cfg = cfg
        seg = cfg.segment_m
        self._b0 = cfg.origin_m + math.floor((self.x0 - cfg.origin_m) / seg + 1e-9) * seg
        self.n = 0  # samples received
        self._off = 0  # run index of the first buffered sample (and step)
        self._y = {name: np.empty(0) for name in cfg.outputs}
        self._rect = {name: np.empty(0) for name in cfg.outputs}
        self._valid = {name: np.empty(0, dtype=bool) for name in cfg.outputs}
        self._state = {name: _StreamTrack() for name in cfg.outputs}
        self._next_segment = 0

    @property
    def x_last(self) -> float:
        """Distance (m) of the last sample received."""
        return self.x0 + (self.n - 1) * self.cfg.dx

    def append(self, named: Mapping[str, np.ndarray]) -> list[SegmentRoughness]:
        """Add the next samples of every output track; rows of the segments now complete."""
        for name, y in named.items():
            self._y[name] = np.concatenate((self._y[name], y))
        self.n += next(iter(named.values())).size
        n_steps = max(self.n - self.cfg.k - self._off, 0)
        for name in self.cfg.outputs:
            grow = n_steps - self._rect[name].size
            self._rect[name] = np.concatenate((self._rect[name], np.zeros(grow)))
            self._valid[name] = np.concatenate((self._valid[name], np.zeros(grow, dtype=bool)))
            self._advance(name)
        return self._emit(final=False)

    def close(self) -> list[SegmentRoughness]:
        """Rows of every segment not reported yet; the last one may be partial."""
        return self._emit(final=True)

    def _advance(self, name: str) -> None:
        """Run the quarter car over every step of ``name`` that the samples so far determine."""
        ts, y, off, n = self._state[name], self._y[name], self._off, self.n
        k, i11, dx = self.cfg.k, self.cfg.i11, self.cfg.dx
        while True:
            if ts.z is None:
                if ts.run_start is None:
                    finite = np.flatnonzero(np.isfinite(y[ts.scan - off :]))
                    if finite.size == 0:
                        ts.scan = n
                        ts.frontier = max(n - k, 0)
                        return
                    ts.run_start = ts.scan + int(finite[0])
                a = ts.run_start
                head = y[a - off : min(a + i11, n - 1) + 1 - off]
                bad = np.flatnonzero(~np.isfinite(head))
                if bad.size:  # the run is shorter than the start-up
                    ts.run_start, ts.scan = None, a + int(bad[0]) + 1
                    continue
                if a + i11 > n - 1:
                    ts.frontier = a
                    return
                s0 = (y[a + i11 - off] - y[a - off]) / (i11 * dx)
                ts.z, ts.next_step = np.array([s0, 0.0, s0, 0.0]), a
            j0 = ts.next_step
            bad = np.flatnonzero(~np.isfinite(y[j0 - off :]))
            b = j0 + int(bad[0]) - 1 if bad.size else n - 1  # last sample of the run so far
            if b - k >= j0:
                seg = y[j0 - off : b + 1 - off]
                slopes = (seg[k:] - seg[:-k]) / (k * dx)
                diff, ts.z = run_quarter_car(self.cfg.st, self.cfg.pr, slopes, ts.z)
                self._rect[name][j0 - off : b - k + 1 - off] = 1000.0 * np.abs(diff)
                self._valid[name][j0 - off : b - k + 1 - off] = True
                ts.next_step = b - k + 1
            if bad.size:
                ts.z, ts.run_start, ts.scan = None, None, b + 1
                continue
            ts.frontier = ts.next_step
            return

    def _emit(self, final: bool) -> list[SegmentRoughness]:
        rows: list[SegmentRoughness] = []
        dropped: list[str] = []
        if self.n < 2:
            return rows
        cfg, dx, x0 = self.cfg, self.cfg.dx, self.x0
        x_last = self.x_last
        frontier = min(ts.frontier for ts in self._state.values())
        while True:
            start = self._b0 + self._next_segment * cfg.segment_m
            end = start + cfg.segment_m
            if final:
                if start >= x_last - 1e-9 * dx:
                    break
                last = end >= x_last - 1e-9 * dx
            else:
                last_step = int(math.ceil((end - x0) / dx - 0.5 * cfg.k)) - 1
                if x_last <= end + 1e-9 * dx or frontier <= last_step:
                    break
                last = False
            x = x0 + (self._off + np.arange(self.n - self._off)) * dx
            n_steps = self._rect[cfg.outputs[0]].size
            centre = x0 + (self._off + np.arange(n_steps) + 0.5 * cfg.k) * dx
            steps = {n: (self._rect[n], self._valid[n]) for n in cfg.outputs}
            got, lost = segment_rows(
                start, end, last, x, dx, centre, self._y, steps, cfg.band, nominal=True
            )
            rows += got
            dropped += lost
            self._next_segment += 1
            if not final:
                self._trim(int(math.floor((end - x0) / dx)) - cfg.k - 1)
        warn_dropped(dropped)
        return rows

    def _trim(self, keep_from: int) -> None:
        """Forget samples and steps before ``keep_from`` that no track still needs."""
        for ts in self._state.values():
            if ts.z is not None:
                need = ts.next_step
            else:
                need = ts.run_start if ts.run_start is not None else ts.scan
            keep_from = min(keep_from, need)
        cut = keep_from - self._off
        if cut <= 0:
            return
        for name in self.cfg.outputs:
            self._y[name] = self._y[name][cut:]
            self._rect[name] = self._rect[name][cut:]
            self._valid[name] = self._valid[name][cut:]
        self._off = keep_from


class StreamingRoughness:
    """Segment rows while a drive goes on: push samples with their distances, get segments.

    Gives the rows :func:`segment_roughness` gives for the whole profile (same start-up, gap
    handling and quarter car; for a profile that starts on a segment boundary the rows are
    the same, except that the last segment is reported whole and partly driven where the
    batch reports a shorter one), one segment at a time: a segment is returned by
    :meth:`push` as soon as a sample beyond its end has arrived and its steps are final.
    Segments are placed by absolute distance (module docstring); a segment the stream only
    partly drove (its start, a long hole, a reset, the end) reports its true valid fraction
    and is left out, with a :class:`RoughnessWarning`, below ``MIN_VALID_FRACTION``. Memory
    stays bounded (about two segments per track).

    ``dx_m`` is the sample spacing (m; at most 1 m, see
    :func:`~road_id.roughness.iri.check_iri_spacing`), ``tracks`` the names pushed (``left``,
    ``right``, optionally ``avg``; ``avg`` alone (rows ``hri``); or ``single``), ``origin_m``
    the distance (m) where segment 0 starts. ``holes`` counts the forward jumps seen,
    ``restarts`` the backward ones.
    """

    def __init__(
        self,
        dx_m: float,
        tracks: tuple[str, ...] = ("left", "right"),
        segment_m: float = 100.0,
        band_wavelength_m: tuple[float, float] = DEFAULT_BAND_WAVELENGTH_M,
        origin_m: float = 0.0,
    ) -> None:
        st, pr = quarter_car_transition(dx_m)
        dx = float(dx_m)
        check_iri_spacing(dx)
        seg = float(segment_m)
        if not math.isfinite(seg) or seg <= 0.0:
            raise UserError(
                f"segment length must be a positive number of metres, got {segment_m!r}"
            )
        if not math.isfinite(float(origin_m)):
            raise UserError(f"origin_m must be a finite distance in metres, got {origin_m!r}")
        self._inputs = tuple(tracks)
        outputs = tuple(named_tracks({t: np.zeros(0) for t in self._inputs}))
        self._cfg = _Settings(
            dx=dx,
            segment_m=seg,
            origin_m=float(origin_m),
            band=check_band(band_wavelength_m),
            outputs=outputs,
            st=st,
            pr=pr,
            k=smoothing_samples(dx),
            i11=int(round(STARTUP_LENGTH_M / dx)),
        )
        self._run: _Run | None = None
        self._finished = False
        self.holes = 0
        self.restarts = 0

    @property
    def track_names(self) -> tuple[str, ...]:
        """Output track names, in row order (``left, right, hri``, ``hri`` or ``single``)."""
        return self._cfg.outputs

    def push(
        self, samples: Mapping[str, np.ndarray], distance_m: np.ndarray
    ) -> list[SegmentRoughness]:
        """Append samples (m) of every input track at ``distance_m`` (m, absolute).

        Returns the rows of the segments now complete. The distances step by ``dx_m``
        within a run (a forward jump is a hole, a backward one a restart, see the module
        docstring); a distance off the run's grid is a UserError.
        """
        if self._finished:
            raise UserError("this roughness stream is finished; start a new one")
        if set(samples) != set(self._inputs):
            raise UserError(f"push needs the tracks {list(self._inputs)}, got {sorted(samples)}")
        arrays = {k: as_1d(v, f"track {k!r}") for k, v in samples.items()}
        d = as_1d(distance_m, "distance_m")
        sizes = {a.size for a in arrays.values()} | {d.size}
        if len(sizes) != 1:
            raise UserError(
                f"all tracks and distance_m must have the same number of new "
                f"samples, got {sorted(sizes)}"
            )
        bad = np.flatnonzero(~np.isfinite(d))
        if bad.size:
            raise UserError(f"distance_m is not finite at new sample {bad[0]}")
        named = named_tracks(arrays)
        rows: list[SegmentRoughness] = []
        i = 0
        while i < d.size:
            if self._run is None:
                self._run = _Run(d[i], self._cfg)
            taken, closed = self._place(d[i:], {k: v[i:] for k, v in named.items()})
            rows += closed
            i += taken
        return rows

    def reset(self) -> list[SegmentRoughness]:
        """Close the current run (e.g. the identifier was reset): rows of its open segments."""
        if self._run is None:
            return []
        rows = self._run.close()
        self._run = None
        return rows

    def finish(self) -> list[SegmentRoughness]:
        """Rows of the last segments (the last one partial unless it ends at the last sample)."""
        if self._finished:
            return []
        rows = self.reset()
        self._finished = True
        return rows

    def _place(
        self, d: np.ndarray, named: Mapping[str, np.ndarray]
    ) -> tuple[int, list[SegmentRoughness]]:
        """Add the leading samples that continue the current run: (how many taken, rows).

        Takes no sample when the first one does not continue the run; the run is then
        filled up to it (a short hole) or closed (a long hole or a backward jump).
        """
        run, dx = self._run, self._cfg.dx
        assert run is not None
        pos = (d - run.x0) / dx
        idx = np.rint(pos)
        follows = (idx == run.n + np.arange(d.size)) & (np.abs(pos - idx) <= _ON_GRID_TOL)
        count = d.size if follows.all() else int(np.argmin(follows))
        if count:
            return count, run.append({k: v[:count] for k, v in named.items()})
        gap = int(idx[0]) - run.n
        if gap >= 0 and abs(pos[0] - idx[0]) > _ON_GRID_TOL:
            raise UserError(
                f"distance_m {d[0]:.6g} m is not on the {dx:g} m grid of this "
                f"roughness stream (its run started at {run.x0:.6g} m)"
            )
        if 0 < gap and gap * dx < self._cfg.segment_m:
            self.holes += 1
            warnings.warn(
                f"roughness stream: distance jumps from {run.x_last:.2f} to "
                f"{d[0]:.2f} m; the {gap} samples between count as missing in "
                f"their segments",
                RoughnessWarning,
                stacklevel=4,
            )
            return 0, run.append({k: np.full(gap, np.nan) for k in named})
        if gap > 0:
            self.holes += 1
            what = f"jumps forward from {run.x_last:.2f} to {d[0]:.2f} m (more than a segment)"
        else:
            self.restarts += 1
            what = f"goes back from {run.x_last:.2f} to {d[0]:.2f} m (a reset)"
        warnings.warn(
            f"roughness stream: distance {what}: the open segments are closed "
            f"as partial and a new run starts",
            RoughnessWarning,
            stacklevel=4,
        )
        rows = self.reset()
        return 0, rows
