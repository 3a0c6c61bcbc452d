"""Roughness report of an identified profile: PNG plots, segment CSVs and one HTML page.

:func:`write_report` writes into ``out_dir``:

- ``profile.png``: each estimated track against the truth (whole length and, in a second
  column, the first 100 m);
- ``error.png`` (with truth only): estimate minus truth per track;
- ``psd.png``: displacement PSD of each track against the ISO 8608 class bands A-H;
- ``iri.png``: IRI (HRI) per segment, bars coloured by ISO class, truth as markers;
- ``segments.csv`` (and ``segments_truth.csv`` with truth), written by
  :func:`road_id.io.profile_csv.write_segments_csv`;
- ``index.html``: self-contained (plots embedded as base64 PNG), with the segment
  tables printed from the very strings of the CSVs.

Input for ``road-id report`` is loaded by :func:`load_report_input` (one reader per file
kind; profile CSVs as described in :mod:`road_id.io.profile_csv`). Matplotlib runs on Agg.
"""
from __future__ import annotations

import base64
import html
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import scipy.signal  # noqa: E402

from road_id.errors import UserError  # noqa: E402
from road_id.model.iso8608 import CLASSES, displacement_psd  # noqa: E402
from road_id.io.profile_csv import (SEGMENT_COLUMNS, format_segment_row, read_profile_csv,  # noqa: E402
                                write_segments_csv)
from road_id.roughness import (DEFAULT_BAND_WAVELENGTH_M, SegmentRoughness, iri,  # noqa: E402
                               segment_roughness)

CLASS_COLOURS = {"A": "#1a9850", "B": "#66bd63", "C": "#a6d96a", "D": "#fee08b",
                 "E": "#fdae61", "F": "#f46d43", "G": "#d73027", "H": "#a50026"}
TRACK_LABELS = {"left": "left track", "right": "right track", "avg": "track average",
                "single": "profile", "hri": "HRI (track average)"}
ZOOM_LENGTH_M = 100.0
_DPI = 100


@dataclass(frozen=True)
class ReportInput:
    """What a report is made from: distance (m), estimated and (optionally) true tracks (m)."""

    source: str
    distance_m: np.ndarray
    estimate: dict[str, np.ndarray]
    truth: dict[str, np.ndarray] | None


def _read_csv_input(path: Path) -> ReportInput:
    table = read_profile_csv(path)
    return ReportInput(source=str(path), distance_m=table.distance_m,
                       estimate=table.estimate_tracks(), truth=table.truth_tracks())


# File suffix -> reader. Bag input (a reader for .mcap / rosbag2 folders) goes here.
INPUT_READERS: dict[str, Callable[[Path], ReportInput]] = {".csv": _read_csv_input}


def load_report_input(path: str | Path) -> ReportInput:
    """Load a report input file (a profile CSV); bags are read by the caller (road_id.cli)."""
    p = Path(path)
    if not p.exists():
        raise UserError(f"input {p} does not exist")
    reader = INPUT_READERS.get(p.suffix.lower())
    if reader is None:
        raise UserError(f"input {p}: cannot read this kind of file yet "
                        f"(readable: {', '.join(sorted(INPUT_READERS))})")
    return reader(p)


# --------------------------------------------------------------------------- plots
def _save(fig: plt.Figure, path: Path) -> Path:
    fig.savefig(path, dpi=_DPI)
    plt.close(fig)
    return path


def _plot_profiles(path: Path, x: np.ndarray, estimate: Mapping[str, np.ndarray],
                   truth: Mapping[str, np.ndarray] | None) -> Path:
    names = list(estimate)
    fig, axes = plt.subplots(len(names), 2, figsize=(12, 2.6 * len(names) + 0.6), squeeze=False,
                             gridspec_kw={"width_ratios": [3, 1]})
    zoom = x <= x[0] + ZOOM_LENGTH_M
    for row, name in enumerate(names):
        for col, sel in enumerate((slice(None), zoom)):
            ax = axes[row, col]
            if truth and name in truth:
                ax.plot(x[sel], 1000 * truth[name][sel], color="0.3", lw=0.9, label="truth")
            ax.plot(x[sel], 1000 * estimate[name][sel], color="tab:blue", lw=0.8, label="estimate")
            ax.set_ylabel("elevation (mm)")
            ax.grid(alpha=0.3)
            ax.set_title(f"{TRACK_LABELS.get(name, name)}" + (" (first 100 m)" if col else ""), fontsize=10)
        axes[row, 0].legend(loc="upper right", fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("distance (m)")
    fig.tight_layout()
    return _save(fig, path)


def _plot_error(path: Path, x: np.ndarray, estimate: Mapping[str, np.ndarray],
                truth: Mapping[str, np.ndarray]) -> Path | None:
    names = [n for n in estimate if n in truth]
    if not names:
        return None
    fig, axes = plt.subplots(len(names), 1, figsize=(12, 2.2 * len(names) + 0.6), squeeze=False)
    for ax, name in zip(axes[:, 0], names):
        err = estimate[name] - truth[name]
        ok = np.isfinite(err)
        rms_err = math.sqrt(np.mean(err[ok] ** 2)) if ok.any() else math.nan
        rms_true = math.sqrt(np.mean(truth[name][ok] ** 2)) if ok.any() else math.nan
        ax.plot(x, 1000 * err, color="tab:red", lw=0.7)
        ax.set_title(f"{TRACK_LABELS.get(name, name)}: error RMS {1000 * rms_err:.2f} mm "
                     f"(truth RMS {1000 * rms_true:.2f} mm)", fontsize=10)
        ax.set_ylabel("error (mm)")
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("distance (m)")
    fig.tight_layout()
    return _save(fig, path)


def _psd(y: np.ndarray, dx: float) -> tuple[np.ndarray, np.ndarray] | None:
    ok = np.isfinite(y)
    if not ok.all():
        # Longest stretch without gaps.
        edges = np.diff(np.concatenate(([0], ok.astype(np.int8), [0])))
        starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
        if starts.size == 0:
            return None
        k = int(np.argmax(stops - starts))
        y = y[starts[k]:stops[k]]
    if y.size < 16:
        return None
    nperseg = min(y.size, max(16, int(round(200.0 / dx))))
    n, p = scipy.signal.welch(y, fs=1.0 / dx, nperseg=nperseg, detrend="linear")
    return n[1:], p[1:]


def _plot_psd(path: Path, x: np.ndarray, estimate: Mapping[str, np.ndarray],
              truth: Mapping[str, np.ndarray] | None, band: tuple[float, float]) -> Path:
    dx = float((x[-1] - x[0]) / (x.size - 1))
    fig, ax = plt.subplots(figsize=(9, 6))
    n_grid = np.array([1.0 / 200.0, 0.5 / dx])
    names = list(CLASSES)
    for name in names:
        lower, _, upper = CLASSES[name]
        lo = displacement_psd(n_grid, max(lower, CLASSES["A"][2] / 4))
        hi = displacement_psd(n_grid, upper if math.isfinite(upper) else 4 * lower)
        ax.fill_between(n_grid, lo, hi, color=CLASS_COLOURS[name], alpha=0.25, lw=0)
        label_n = n_grid[1] / 1.6
        ax.text(label_n, displacement_psd(np.array([label_n]), CLASSES[name][1])[0], name,
                fontsize=9, va="center", ha="center")
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, (name, y) in enumerate(estimate.items()):
        col = colours[i % len(colours)]
        est = _psd(y, dx)
        if est is not None:
            ax.loglog(*est, color=col, lw=1.0, label=f"{TRACK_LABELS.get(name, name)} estimate")
        if truth and name in truth:
            tr = _psd(truth[name], dx)
            if tr is not None:
                ax.loglog(*tr, color=col, lw=1.0, ls="--", label=f"{TRACK_LABELS.get(name, name)} truth")
    for wavelength in band:
        ax.axvline(1.0 / wavelength, color="0.4", ls=":", lw=1)
    ax.set_xlim(n_grid)
    ax.set_ylim(1e-9, 1e1)
    ax.set_xlabel("spatial frequency n (cycles/m)")
    ax.set_ylabel("displacement PSD Gd(n) (m$^3$)")
    ax.set_title(f"PSD against ISO 8608 classes (dotted: {band[0]:g}-{band[1]:g} m band)", fontsize=10)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8, loc="lower left")
    fig.tight_layout()
    return _save(fig, path)


def _plot_iri(path: Path, segments: Sequence[SegmentRoughness],
              truth_segments: Sequence[SegmentRoughness] | None) -> Path:
    tracks = list(dict.fromkeys(s.track for s in segments))
    fig, axes = plt.subplots(max(1, len(tracks)), 1, figsize=(12, 2.4 * max(1, len(tracks)) + 0.8),
                             squeeze=False)
    for ax, track in zip(axes[:, 0], tracks):
        rows = [s for s in segments if s.track == track]
        ax.bar([s.start_m for s in rows], [s.iri_m_per_km for s in rows],
               width=[s.end_m - s.start_m for s in rows], align="edge",
               color=[CLASS_COLOURS[s.iso_class] for s in rows], edgecolor="0.3", lw=0.5)
        if truth_segments:
            tr = [s for s in truth_segments if s.track == track]
            if tr:
                ax.plot([0.5 * (s.start_m + s.end_m) for s in tr], [s.iri_m_per_km for s in tr],
                        "k_", ms=14, mew=2, label="truth")
                ax.legend(fontsize=8, loc="upper right")
        ax.set_ylabel("IRI (m/km)")
        ax.set_title(TRACK_LABELS.get(track, track), fontsize=10)
        ax.grid(alpha=0.3, axis="y")
    present = sorted({s.iso_class for s in segments})
    handles = [plt.Rectangle((0, 0), 1, 1, color=CLASS_COLOURS[c]) for c in present]
    if handles:
        axes[0, 0].figure.legend(handles, [f"class {c}" for c in present], loc="upper center",
                                 ncol=len(present), fontsize=8)
    axes[-1, 0].set_xlabel("distance (m)")
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    return _save(fig, path)


# --------------------------------------------------------------------------- HTML
def _table(segments: Sequence[SegmentRoughness], table_id: str) -> str:
    head = "".join(f"<th>{html.escape(c)}</th>" for c in SEGMENT_COLUMNS)
    body = "\n".join("<tr>" + "".join(f"<td>{html.escape(v)}</td>" for v in format_segment_row(s)) + "</tr>"
                     for s in segments)
    return f'<table id="{table_id}"><thead><tr>{head}</tr></thead><tbody>\n{body}\n</tbody></table>'


def _img(path: Path | None, alt: str) -> str:
    if path is None:
        return ""
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return f'<figure><img alt="{html.escape(alt)}" src="data:image/png;base64,{data}"><figcaption>' \
           f'{html.escape(alt)} ({html.escape(path.name)})</figcaption></figure>'


_CSS = """body{font-family:DejaVu Sans,Arial,sans-serif;margin:24px;color:#222}
h1{font-size:22px}h2{font-size:17px;margin-top:28px}
table{border-collapse:collapse;font-size:13px}td,th{border:1px solid #bbb;padding:3px 8px;text-align:right}
th{background:#eee}img{max-width:100%;border:1px solid #ddd}figure{margin:12px 0}
figcaption{font-size:12px;color:#555}"""


def _whole_iri(x: np.ndarray, tracks: Mapping[str, np.ndarray]) -> dict[str, float]:
    out = {}
    for name, y in tracks.items():
        try:
            out["hri" if name == "avg" else name] = iri(x, y)
        except UserError:
            pass
    if "left" in tracks and "right" in tracks and "avg" not in tracks:
        try:
            out["hri"] = iri(x, 0.5 * (tracks["left"] + tracks["right"]))
        except UserError:
            pass
    return out


def write_report(out_dir: str | Path, distance_m: np.ndarray, estimate: dict[str, np.ndarray],
                 truth: dict[str, np.ndarray] | None, segments: Sequence[SegmentRoughness], title: str,
                 meta: dict, *, truth_segments: Sequence[SegmentRoughness] | None = None,
                 band_wavelength_m: tuple[float, float] = DEFAULT_BAND_WAVELENGTH_M) -> Path:
    """Write the plots, segment CSV(s) and ``index.html`` into ``out_dir``; return the HTML path.

    ``estimate`` and ``truth`` map tracks (``left``, ``right``, ``avg`` or ``single``) to
    elevations (m) at ``distance_m`` (m); ``segments`` are the estimate's segment rows. With
    truth and no ``truth_segments``, those are computed with the segment length of
    ``segments[0]`` (or ``meta['segment_m']``). ``meta`` entries are listed on the page.
    """
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"cannot create report folder {out}: {exc.strerror or exc}") from None
    x = np.asarray(distance_m, dtype=float)
    est = {k: np.asarray(v, dtype=float) for k, v in estimate.items()}
    tru = {k: np.asarray(v, dtype=float) for k, v in truth.items()} if truth else None
    if tru is not None and truth_segments is None:
        seg_m = float(meta.get("segment_m", segments[0].end_m - segments[0].start_m if segments else 100.0))
        truth_segments = segment_roughness(x, tru, seg_m, band_wavelength_m)

    csv_path = write_segments_csv(out / "segments.csv", segments)
    truth_csv = write_segments_csv(out / "segments_truth.csv", truth_segments) if truth_segments else None
    plots = [
        (_plot_profiles(out / "profile.png", x, est, tru), "Profile: estimate against truth"
         if tru else "Profile"),
        (_plot_error(out / "error.png", x, est, tru) if tru else None, "Error: estimate minus truth"),
        (_plot_psd(out / "psd.png", x, est, tru, band_wavelength_m), "PSD against the ISO 8608 classes"),
        (_plot_iri(out / "iri.png", segments, truth_segments), "IRI per segment, coloured by ISO class"),
    ]

    whole_est = _whole_iri(x, est)
    whole_true = _whole_iri(x, tru) if tru else {}
    summary_rows = "".join(
        f"<tr><td>{html.escape(TRACK_LABELS.get(t, t))}</td><td>{v:.4f}</td>"
        + (f"<td>{whole_true[t]:.4f}</td>" if t in whole_true else ("<td>-</td>" if tru else "")) + "</tr>"
        for t, v in whole_est.items())
    summary_head = ("<tr><th>track</th><th>IRI estimate (m/km)</th>"
                    + ("<th>IRI truth (m/km)</th>" if tru else "") + "</tr>")
    meta_rows = "".join(f"<tr><th>{html.escape(str(k))}</th><td>{html.escape(str(v))}</td></tr>"
                        for k, v in meta.items())
    parts = [
        "<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>",
        f"<h1>{html.escape(title)}</h1>",
        f'<table id="meta">{meta_rows}</table>' if meta_rows else "",
        "<h2>Whole-profile IRI</h2>", f'<table id="whole">{summary_head}{summary_rows}</table>',
        *(_img(p, alt) for p, alt in plots),
        f"<h2>Segments (estimate, {html.escape(csv_path.name)})</h2>", _table(segments, "segments"),
    ]
    if truth_segments and truth_csv is not None:
        parts += [f"<h2>Segments (truth, {html.escape(truth_csv.name)})</h2>",
                  _table(truth_segments, "segments_truth")]
    parts.append("</body></html>")
    index = out / "index.html"
    index.write_text("\n".join(parts) + "\n", encoding="utf-8")
    return index
