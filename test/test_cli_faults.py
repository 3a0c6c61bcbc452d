"""Faulty input through the commands, end to end (issue 11): said in one line, never bridged.

The cases of issue 11 that no lower-level test shows through ``road-id`` itself: NaN time stamps
and a 10 s hole in a drive CSV (``identify`` once drew 222 m of straight line across it and
``iri`` called it class A with ``valid_fraction 1.000``), and a damaged MCAP chunk read by
``identify`` and ``report`` (once a ``ZstdError`` traceback, or with no CRC a silently different
profile). Each command runs in-process through :func:`road_id.cli.main`.
"""

from __future__ import annotations

import csv
import shutil
from pathlib import Path

import numpy as np

from road_id.cli import main
from road_id.io.drive_csv import read_numeric_csv

SAMPLE_BAG = Path(__file__).resolve().parent.parent / "bags" / "sample_c80"


def _damage_drive(src: Path, dst: Path) -> None:
    """Copy the drive with NaN stamps at t = 5 s and no rows from 12 s to 22 s (a 10 s hole)."""
    with src.open(newline="") as f_in, dst.open("w", newline="") as f_out:
        rows = csv.reader(f_in)
        out = csv.writer(f_out)
        out.writerow(next(rows))
        for row in rows:
            t = float(row[0])
            if 12.0 <= t < 22.0:
                continue
            if 5.0 <= t < 5.002:
                row[0] = "nan"
            out.writerow(row)


def test_nan_stamps_and_a_10_s_hole_are_said_and_never_bridged(tmp_path, capsys):
    clean, holed = tmp_path / "drive.csv", tmp_path / "holed.csv"
    assert main(["simulate", "--length-m", "400", "--speed-kmh", "60", "--out", str(clean)]) == 0
    _damage_drive(clean, holed)
    capsys.readouterr()
    est = tmp_path / "est.csv"
    assert main(["identify", str(holed), "--method", "kalman", "--out", str(est)]) == 0
    err = capsys.readouterr().err
    assert "2 input sample(s) without a finite time stamp were left out" in err
    assert "input gap of 10.0" in err and "no estimate across it" in err
    d = read_numeric_csv(est).get("distance_m")
    # The car drove 167 m during the hole (60 km/h for 10 s, at 200 m): no point lies there.
    hole = (d > 205.0) & (d < 362.0)
    assert d.size > 1000 and not hole.any() and np.diff(d).max() > 150.0
    assert "Traceback" not in err
    segments = tmp_path / "segments.csv"
    assert main(["iri", str(est), "--out", str(segments)]) == 0
    err = capsys.readouterr().err
    with segments.open() as handle:
        rows = list(csv.DictReader(handle))
    # The segments over the hole are left out and named, never reported as a smooth road.
    assert rows and not [r for r in rows if float(r["start_m"]) < 300.0 < float(r["end_m"])]
    assert "jumps over 1 hole(s)" in err and "are not reported: hri 2" in err


def _damaged_sample_bag(folder: Path) -> tuple[Path, int]:
    """Copy the sample bag, flip one bit in its middle chunk; return (bag, chunk offset)."""
    from mcap.reader import make_reader

    bag = folder / "bag"
    shutil.copytree(SAMPLE_BAG, bag)
    mcap = next(bag.glob("*.mcap"))
    with mcap.open("rb") as handle:
        chunks = sorted(
            make_reader(handle).get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset
        )
    bad = chunks[len(chunks) // 2]
    data = bytearray(mcap.read_bytes())
    data[bad.chunk_start_offset + bad.chunk_length // 2] ^= 0x10
    mcap.write_bytes(bytes(data))
    return bag, bad.chunk_start_offset


def test_a_damaged_chunk_is_named_by_identify_and_report_and_the_rest_used(
    tmp_path, capsys, caplog
):
    bag, offset = _damaged_sample_bag(tmp_path / "a")
    named = f"damaged chunk at byte {offset}"
    est = tmp_path / "est.csv"
    assert main(["identify", str(bag), "--method", "kalman", "--out", str(est)]) == 0
    err = capsys.readouterr().err
    assert named in caplog.text and "road-id bag recover" in caplog.text
    assert "no estimate across it" in err and "Traceback" not in err  # the lost second: a hole
    d = read_numeric_csv(est).get("distance_m")
    assert d.size > 3000 and np.diff(d).max() > 15.0
    caplog.clear()
    bag, offset = _damaged_sample_bag(tmp_path / "b")  # (each bag's damage is told once)
    assert main(["report", str(bag), "--out", str(tmp_path / "report")]) == 0
    assert f"damaged chunk at byte {offset}" in caplog.text
    assert "Traceback" not in capsys.readouterr().err
    assert (tmp_path / "report" / "index.html").is_file()
