"""Which identifier a batch gives each drive: the default model of the drive's own rate."""

from __future__ import annotations

import numpy as np

from road_id.fleet.batch import DriveJob, _identifiers
from road_id.io.drive_csv import peek_rate_hz


def _csv(path, rate_hz: float, rows: int = 100):
    t = np.arange(rows) / rate_hz
    lines = ["time_s,speed_mps,accel_z_mps2"] + [f"{v:.9g},20,0.1" for v in t]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_peek_rate_reads_the_first_stamps(tmp_path):
    assert abs(peek_rate_hz(_csv(tmp_path / "a.csv", 200.0)) - 200.0) < 1e-6
    assert abs(peek_rate_hz(_csv(tmp_path / "b.csv", 1000.0, rows=3)) - 1000.0) < 1e-6
    (tmp_path / "c.csv").write_text("distance_m\n1\n2\n")
    assert peek_rate_hz(tmp_path / "c.csv") is None  # no time_s: the full read says why
    assert peek_rate_hz(tmp_path / "missing.csv") is None


def test_drives_at_two_rates_get_one_identifier_each(tmp_path):
    jobs = [
        DriveJob(str(_csv(tmp_path / "slow1.csv", 200.0))),
        DriveJob(str(_csv(tmp_path / "fast.csv", 1000.0))),
        DriveJob(str(_csv(tmp_path / "slow2.csv", 200.0))),
    ]
    _, identifiers, keys = _identifiers(jobs, "kalman", None)
    assert len(identifiers) == 2
    assert keys[jobs[0].path] == keys[jobs[2].path] != keys[jobs[1].path]
    assert sorted(k[1] for k in identifiers) == [200.0, 1000.0]
