"""The report page: plots, segment CSVs and one self-contained ``index.html``.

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
"""

from __future__ import annotations

import base64
import html
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from road_id.errors import UserError
from road_id.io.profile_csv import SEGMENT_COLUMNS, format_segment_row, write_segments_csv
from road_id.report.plots import TRACK_LABELS, plot_error, plot_iri, plot_profiles, plot_psd
from road_id.roughness import (
    DEFAULT_BAND_WAVELENGTH_M,
    SegmentRoughness,
    segment_roughness,
    whole_profile_iri,
)


def _table(segments: Sequence[SegmentRoughness], table_id: str) -> str:
    head = "".join(f"<th>{html.escape(c)}</th>" for c in SEGMENT_COLUMNS)
    body = "\n".join(
        "<tr>" + "".join(f"<td>{html.escape(v)}</td>" for v in format_segment_row(s)) + "</tr>"
        for s in segments
    )
    return (
        f'<table id="{table_id}"><thead><tr>{head}</tr></thead><tbody>\n{body}\n</tbody></table>'
    )


def _img(path: Path | None, alt: str) -> str:
    if path is None:
        return ""
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return (
        f'<figure><img alt="{html.escape(alt)}" src="data:image/png;base64,{data}">'
        f"<figcaption>{html.escape(alt)} ({html.escape(path.name)})</figcaption></figure>"
    )


_CSS = (
    "body{font-family:DejaVu Sans,Arial,sans-serif;margin:24px;color:#222}\n"
    "h1{font-size:22px}h2{font-size:17px;margin-top:28px}\n"
    "table{border-collapse:collapse;font-size:13px}"
    "td,th{border:1px solid #bbb;padding:3px 8px;text-align:right}\n"
    "th{background:#eee}img{max-width:100%;border:1px solid #ddd}figure{margin:12px 0}\n"
    "figcaption{font-size:12px;color:#555}"
)


def write_report(
    out_dir: str | Path,
    distance_m: np.ndarray,
    estimate: dict[str, np.ndarray],
    truth: dict[str, np.ndarray] | None,
    segments: Sequence[SegmentRoughness],
    title: str,
    meta: dict,
    *,
    truth_segments: Sequence[SegmentRoughness] | None = None,
    band_wavelength_m: tuple[float, float] = DEFAULT_BAND_WAVELENGTH_M,
) -> Path:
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
        first_m = segments[0].end_m - segments[0].start_m if segments else 100.0
        seg_m = float(meta.get("segment_m", first_m))
        truth_segments = segment_roughness(x, tru, seg_m, band_wavelength_m)

    csv_path = write_segments_csv(out / "segments.csv", segments)
    truth_csv = None
    if truth_segments:
        truth_csv = write_segments_csv(out / "segments_truth.csv", truth_segments)
    plots = [
        (
            plot_profiles(out / "profile.png", x, est, tru),
            "Profile: estimate against truth" if tru else "Profile",
        ),
        (
            plot_error(out / "error.png", x, est, tru) if tru else None,
            "Error: estimate minus truth",
        ),
        (
            plot_psd(out / "psd.png", x, est, tru, band_wavelength_m),
            "PSD against the ISO 8608 classes",
        ),
        (
            plot_iri(out / "iri.png", segments, truth_segments),
            "IRI per segment, coloured by ISO class",
        ),
    ]

    whole_est = whole_profile_iri(x, est, skip_unresolved=True)
    whole_true = whole_profile_iri(x, tru, skip_unresolved=True) if tru else {}
    summary_rows = "".join(
        f"<tr><td>{html.escape(TRACK_LABELS.get(t, t))}</td><td>{v:.4f}</td>"
        + (f"<td>{whole_true[t]:.4f}</td>" if t in whole_true else ("<td>-</td>" if tru else ""))
        + "</tr>"
        for t, v in whole_est.items()
    )
    summary_head = (
        "<tr><th>track</th><th>IRI estimate (m/km)</th>"
        + ("<th>IRI truth (m/km)</th>" if tru else "")
        + "</tr>"
    )
    meta_rows = "".join(
        f"<tr><th>{html.escape(str(k))}</th><td>{html.escape(str(v))}</td></tr>"
        for k, v in meta.items()
    )
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>",
        f"<h1>{html.escape(title)}</h1>",
        f'<table id="meta">{meta_rows}</table>' if meta_rows else "",
        "<h2>Whole-profile IRI</h2>",
        f'<table id="whole">{summary_head}{summary_rows}</table>',
        *(_img(p, alt) for p, alt in plots),
        f"<h2>Segments (estimate, {html.escape(csv_path.name)})</h2>",
        _table(segments, "segments"),
    ]
    if truth_segments and truth_csv is not None:
        parts += [
            f"<h2>Segments (truth, {html.escape(truth_csv.name)})</h2>",
            _table(truth_segments, "segments_truth"),
        ]
    parts.append("</body></html>")
    index = out / "index.html"
    index.write_text("\n".join(parts) + "\n", encoding="utf-8")
    return index
