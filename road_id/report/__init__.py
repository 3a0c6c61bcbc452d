"""Roughness report of an identified profile: PNG plots, segment CSVs and one HTML page.

- ``inputs``: what a report is made from (:func:`load_report_input`: profile CSVs as described
  in :mod:`road_id.io.profile_csv`, or a bag folder);
- ``plots``: every plot (matplotlib on Agg), the evaluation's estimate plot included;
- ``html``: :func:`write_report`, the plots, segment CSVs and ``index.html`` together.
"""

from road_id.report.html import write_report
from road_id.report.inputs import INPUT_READERS, ReportInput, load_report_input
from road_id.report.plots import CLASS_COLOURS, TRACK_LABELS, ZOOM_LENGTH_M, plot_estimate

__all__ = [
    "CLASS_COLOURS",
    "INPUT_READERS",
    "ReportInput",
    "TRACK_LABELS",
    "ZOOM_LENGTH_M",
    "load_report_input",
    "plot_estimate",
    "write_report",
]
