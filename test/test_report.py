"""The roughness report: files, HTML numbers equal to the CSVs, and a headless Chromium render."""

from __future__ import annotations

import csv
import os
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from road_id.cli import main
from road_id.errors import UserError
from road_id.io.profile_csv import write_profile_csv
from road_id.report import load_report_input, write_report
from road_id.roughness import segment_roughness

CHROMIUM = "/usr/bin/chromium"


def _drive(n: int = 2400, dx: float = 0.25, seed: int = 0) -> tuple[np.ndarray, dict, dict]:
    rng = np.random.default_rng(seed)
    x = np.arange(n) * dx
    left = (
        0.01 * np.sin(2 * np.pi * x / 23.0)
        + 0.004 * np.sin(2 * np.pi * x / 3.1)
        + np.cumsum(rng.normal(0, 4e-4, n))
    )
    right = 0.8 * left + 0.003 * np.sin(2 * np.pi * x / 1.9)
    truth = {"left": left, "right": right, "avg": 0.5 * (left + right)}
    estimate = {k: v + rng.normal(0, 5e-4, n) for k, v in truth.items()}
    return x, estimate, truth


class _Tables(HTMLParser):
    """Collects the cell texts of every <table id=...> by id."""

    def __init__(self) -> None:
        super().__init__()
        self.tables: dict[str, list[list[str]]] = {}
        self._id: str | None = None
        self._row: list[str] | None = None
        self._cell: list[str] | None = None

    def handle_starttag(self, tag: str, attrs: list) -> None:
        if tag == "table":
            self._id = dict(attrs).get("id")
            self.tables[self._id] = []
        elif tag == "tr" and self._id:
            self._row = []
        elif tag in ("td", "th") and self._row is not None:
            self._cell = []

    def handle_endtag(self, tag: str) -> None:
        if tag in ("td", "th") and self._cell is not None and self._row is not None:
            self._row.append("".join(self._cell))
            self._cell = None
        elif tag == "tr" and self._row is not None and self._id:
            self.tables[self._id].append(self._row)
            self._row = None
        elif tag == "table":
            self._id = None

    def handle_data(self, data: str) -> None:
        if self._cell is not None:
            self._cell.append(data)


def _tables(index: Path) -> dict[str, list[list[str]]]:
    parser = _Tables()
    parser.feed(index.read_text(encoding="utf-8"))
    return parser.tables


def _csv_rows(path: Path) -> list[list[str]]:
    with path.open(newline="") as handle:
        return list(csv.reader(handle))


def test_report_files_and_html_numbers_equal_the_csv(tmp_path: Path) -> None:
    x, estimate, truth = _drive()
    segments = segment_roughness(x, estimate, 100.0)
    index = write_report(
        tmp_path / "rep", x, estimate, truth, segments, "Test drive", {"speed": "80 km/h"}
    )
    out = index.parent
    for name in (
        "index.html",
        "profile.png",
        "error.png",
        "psd.png",
        "iri.png",
        "segments.csv",
        "segments_truth.csv",
    ):
        assert (
            (out / name).stat().st_size > 1000 if name.endswith(".png") else (out / name).exists()
        ), name
    tables = _tables(index)
    assert tables["segments"] == _csv_rows(out / "segments.csv")
    assert tables["segments_truth"] == _csv_rows(out / "segments_truth.csv")
    assert len(tables["segments"]) == 1 + len(segments)
    html_text = index.read_text()
    assert html_text.count("data:image/png;base64,") == 4  # self-contained
    assert "Test drive" in html_text and "80 km/h" in html_text


def test_report_without_truth(tmp_path: Path) -> None:
    x, estimate, _ = _drive(n=800)
    single = {"single": estimate["left"]}
    index = write_report(tmp_path, x, single, None, segment_roughness(x, single), "No truth", {})
    assert not (tmp_path / "error.png").exists() and not (tmp_path / "segments_truth.csv").exists()
    tables = _tables(index)
    assert "segments_truth" not in tables
    assert tables["segments"] == _csv_rows(tmp_path / "segments.csv")


def test_cli_report_from_identify_csv(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    x, estimate, truth = _drive()
    cols = {f"{k}_m": v for k, v in estimate.items()} | {
        f"truth_{k}_m": v for k, v in truth.items()
    }
    path = write_profile_csv(tmp_path / "identified.csv", x, cols)
    loaded = load_report_input(path)
    assert set(loaded.estimate) == {"left", "right", "avg"} and set(loaded.truth or {}) == {
        "left",
        "right",
        "avg",
    }
    assert main(["report", str(path), "--out", str(tmp_path / "r"), "--segment-m", "200"]) == 0
    assert "report written to" in capsys.readouterr().out
    rows = _csv_rows(tmp_path / "r" / "segments.csv")
    assert [r[:3] for r in rows[1:4]] == [
        ["0.000", "200.000", "left"],
        ["0.000", "200.000", "right"],
        ["0.000", "200.000", "hri"],
    ]
    assert _tables(tmp_path / "r" / "index.html")["segments"] == rows


def test_report_input_errors(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(UserError, match="does not exist"):
        load_report_input(tmp_path / "missing.csv")
    other = tmp_path / "drive.xyz"
    other.write_text("x")
    with pytest.raises(UserError, match="cannot read this kind of file"):
        load_report_input(other)
    assert main(["report", str(other), "--out", str(tmp_path / "r")]) == 2
    assert "road-id report: error:" in capsys.readouterr().err


def _chromium() -> str | None:
    if os.access(CHROMIUM, os.X_OK):
        return CHROMIUM
    return shutil.which("chromium")


@pytest.mark.slow
def test_report_renders_in_headless_chromium(tmp_path: Path) -> None:
    browser = _chromium()
    if browser is None:
        message = f"{CHROMIUM} not found; run: bash tools/ensure_chromium.sh"
        if os.environ.get("CI"):
            pytest.fail(message)
        pytest.skip(message)
    x, estimate, truth = _drive()
    index = write_report(
        tmp_path / "rep", x, estimate, truth, segment_roughness(x, estimate), "Render", {}
    )
    shot = tmp_path / "shot.png"
    cmd = [
        browser,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        f"--user-data-dir={tmp_path / 'profile'}",
        f"--screenshot={shot}",
        "--window-size=1200,1600",
        index.resolve().as_uri(),
    ]
    result = subprocess.run(
        cmd, capture_output=True, text=True, timeout=120, stdin=subprocess.DEVNULL
    )
    assert shot.exists(), f"no screenshot (exit {result.returncode}): {result.stderr[-2000:]}"
    import matplotlib.image

    pixels = matplotlib.image.imread(shot)
    assert pixels.shape[:2] == (1600, 1200)
    grey = pixels[..., :3].mean(axis=2)
    assert grey.std() > 0.05  # not blank
    assert (grey < 0.5).mean() > 0.01  # some dark ink: text and plot lines
