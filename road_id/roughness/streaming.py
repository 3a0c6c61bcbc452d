"""Live roughness: the rows of :func:`segment_roughness`, segment by segment, as samples arrive."""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from road_id.errors import UserError
from road_id.roughness.iri import (STARTUP_LENGTH_M, quarter_car_transition, run_quarter_car,
                                   smoothing_samples)
from road_id.roughness.iso_class import DEFAULT_BAND_WAVELENGTH_M, check_band
from road_id.roughness.profile import as_1d
from road_id.roughness.segments import (SegmentRoughness, named_tracks, segment_edges,
                                        segment_rows, warn_dropped)


@dataclass
class _StreamTrack:
    z: np.ndarray | None = None      # quarter-car state while a run is going on
    run_start: int | None = None     # first sample of the run waiting for its 11 m start-up
    scan: int = 0                    # first sample not yet looked at for a run start
    next_step: int = 0               # first step not yet computed in the current run
    frontier: int = 0                # steps before this index are final


class StreamingRoughness:
    """Segment rows while a drive goes on: push uniformly spaced samples, get complete segments.

    Gives the rows :func:`segment_roughness` would give for the whole profile (same
    start-up, gap handling and segment rule), one segment at a time: a segment is
    returned by :meth:`push` as soon as a sample beyond its end has arrived, the trailing
    remainder by :meth:`finish`. Memory stays bounded (about two segments per track).

    ``dx_m`` is the sample spacing (m), ``tracks`` the names pushed (``left``, ``right``,
    optionally ``avg``; or ``single``), ``start_m`` the distance of the first sample.
    Segments dropped for missing data are reported with a :class:`RoughnessWarning`.
    """

    def __init__(self, dx_m: float, tracks: tuple[str, ...] = ("left", "right"),
                 segment_m: float = 100.0,
                 band_wavelength_m: tuple[float, float] = DEFAULT_BAND_WAVELENGTH_M,
                 start_m: float = 0.0) -> None:
        self._st, self._pr = quarter_car_transition(dx_m)
        self._dx = float(dx_m)
        self._seg = float(segment_m)
        if not math.isfinite(self._seg) or self._seg <= 0.0:
            raise UserError(f"segment length must be a positive number of metres, "
                            f"got {segment_m!r}")
        self._band = check_band(band_wavelength_m)
        self._x0 = float(start_m)
        self._inputs = tuple(tracks)
        self._outputs = tuple(named_tracks({t: np.zeros(0) for t in self._inputs}))
        self._k = smoothing_samples(self._dx)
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
        """Append samples (m) for every input track; return the rows of segments now complete."""
        if self._finished:
            raise UserError("this roughness stream is finished; start a new one")
        if set(samples) != set(self._inputs):
            raise UserError(f"push needs the tracks {list(self._inputs)}, got {sorted(samples)}")
        arrays = {k: as_1d(v, f"track {k!r}") for k, v in samples.items()}
        sizes = {a.size for a in arrays.values()}
        if len(sizes) != 1:
            raise UserError(f"all tracks must have the same number of new samples, "
                            f"got {sorted(sizes)}")
        if not sizes.pop():
            return []
        for name, y in named_tracks(arrays).items():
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
        ts, y, off, n = self._state[name], self._y[name], self._off, self._n
        k, i11 = self._k, self._i11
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
            b = j0 + int(bad[0]) - 1 if bad.size else n - 1      # last sample of the run so far
            if b - k >= j0:
                seg = y[j0 - off:b + 1 - off]
                slopes = (seg[k:] - seg[:-k]) / (k * self._dx)
                diff, ts.z = run_quarter_car(self._st, self._pr, slopes, ts.z)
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
        edges = segment_edges(x0, x_last, self._seg) if final else []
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
            n_steps = self._rect[self._outputs[0]].size
            centre = x0 + (self._off + np.arange(n_steps) + 0.5 * self._k) * dx
            steps = {n: (self._rect[n], self._valid[n]) for n in self._outputs}
            got, lost = segment_rows(start, end, last, x, dx, centre, self._y, steps, self._band)
            rows += got
            dropped += lost
            self._next_segment += 1
            if not final:
                self._trim(int(math.floor((end - x0) / dx)) - self._k - 1)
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
        for name in self._outputs:
            self._y[name] = self._y[name][cut:]
            self._rect[name] = self._rect[name][cut:]
            self._valid[name] = self._valid[name][cut:]
        self._off = keep_from
