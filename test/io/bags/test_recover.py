"""recover_bag and `road-id bag recover|info`.

Truncated files, a real crash, intact bags, unknown types, refusals.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.rosbag2 import Reader, StoragePlugin, Writer

from road_id.errors import UserError
from road_id.io.bags import deserialize, read_messages, recover_bag

from .conftest import T0_NS, make_imu, official_hash
from .conftest import write_drive as _write_drive

ROOT = Path(__file__).resolve().parents[3]


def _chunks(file: Path) -> list:
    with file.open("rb") as fh:
        return sorted(
            make_reader(fh).get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset
        )


@pytest.mark.parametrize("compression", ["none", "zstd"])
def test_truncated_file_gives_back_every_complete_chunk(bag_path: Path, compression: str) -> None:
    original = _write_drive(bag_path, 1000, compression=compression)
    file = bag_path / "drive_0.mcap"
    chunks = _chunks(file)
    assert len(chunks) == 10
    cut_chunk = chunks[6]
    cut = cut_chunk.chunk_start_offset + cut_chunk.chunk_length // 2  # inside chunk 7 of 10
    os.truncate(file, cut)
    truncated = file.read_bytes()
    (bag_path / "metadata.yaml").unlink()
    with pytest.raises(UserError, match="recover"):
        list(read_messages(bag_path))

    report = recover_bag(bag_path)

    # the reference: what the original's index says lies in chunks complete before the cut
    last_complete = chunks[5].message_end_time
    expected = [m for m in original if m[2] <= last_complete]
    assert len(expected) == 660  # 600 Imu + 60 Odometry
    recovered = list(read_messages(bag_path))
    assert recovered == expected  # same topics, types, stamps and bytes, in order
    assert report.recovered == {"/imu/data_raw": 600, "/odom": 60}
    assert report.metadata_before == "missing" and report.previous == {}
    (f,) = report.files
    assert f.status == "recovered" and f.lost_messages_unknown and report.messages_lost_unknown
    assert f.lost_record == "a chunk record" and 0 < f.lost_bytes < cut_chunk.chunk_length
    assert f.backup is not None and f.backup.read_bytes() == truncated
    assert "lost tail" in report.format() and "/imu/data_raw: 600" in report.format()
    info = yaml.safe_load((bag_path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["message_count"] == 660
    assert info["relative_file_paths"] == ["drive_0.mcap"]
    hashes = {
        t["topic_metadata"]["name"]: t["topic_metadata"]["type_description_hash"]
        for t in info["topics_with_message_count"]
    }
    assert hashes == {
        "/imu/data_raw": official_hash("sensor_msgs/msg/Imu"),
        "/odom": official_hash("nav_msgs/msg/Odometry"),
    }
    with file.open("rb") as fh:  # a complete MCAP file again, chunks compressed as before
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        assert {c.compression for c in reader.get_summary().chunk_indexes} == {
            "" if compression == "none" else "zstd"
        }
        decoded = list(reader.iter_decoded_messages(topics=["/odom"]))
    assert [m.pose.pose.position.x for *_, m in decoded] == [0.5 * i for i in range(60)]
    with Reader(bag_path) as rosbags_reader:
        assert rosbags_reader.message_count == 660


def test_a_killed_recording_is_recovered_up_to_the_last_written_chunk(bag_path: Path) -> None:
    # A real crash: the process ends with os._exit, no close, Python buffers lost.
    script = f"""
import os, sys
sys.path.insert(0, {str(ROOT)!r})
sys.path.insert(0, {str(ROOT / "test" / "io")!r})
from bags.conftest import imu_bytes, T0_NS
from road_id.io.bags import BagWriter
w = BagWriter({str(bag_path)!r}, max_duration_s=0.5, chunk_interval_s=0).open()
w.add_topic("/imu/data_raw", "sensor_msgs/msg/Imu")
for i in range(1000):
    w.write("/imu/data_raw", T0_NS + i * 1_000_000, imu_bytes(i))
    if i == 899:
        w.flush()
os._exit(0)
"""
    proc = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 0, proc.stderr
    names = sorted(p.name for p in bag_path.iterdir())
    assert names == ["drive_0.mcap", "drive_1.mcap", "metadata.yaml"]
    # the stale metadata lists file 0 only: reading it alone would pass for the whole drive
    with pytest.raises(
        UserError,
        match=r"was not closed .*drive_1\.mcap not listed.*: 900 "
        r"messages are recoverable \(400 in complete chunks.*"
        r"run 'road-id bag recover ",
    ):
        list(read_messages(bag_path))

    report = recover_bag(bag_path, keep_backup=False)

    assert [f.status for f in report.files] == ["intact", "recovered"]
    assert report.previous == {"/imu/data_raw": 500} and report.metadata_before == "present"
    assert report.recovered == {"/imu/data_raw": 900}
    got = list(read_messages(bag_path))
    assert [m[2] for m in got] == [T0_NS + i * 1_000_000 for i in range(900)]
    # decoded: CDR padding bytes are unspecified, so bytes differ between processes
    assert [deserialize(m[3], m[1]) for m in got] == [make_imu(i) for i in range(900)]
    assert sorted(p.name for p in bag_path.iterdir()) == names  # no backup kept
    info = yaml.safe_load((bag_path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert [f["message_count"] for f in info["files"]] == [500, 400]


def test_truncation_before_any_complete_chunk_recovers_nothing_but_says_so(bag_path: Path) -> None:
    _write_drive(bag_path, 300)
    file = bag_path / "drive_0.mcap"
    first = _chunks(file)[0]
    os.truncate(file, first.chunk_start_offset + 40)
    report = recover_bag(bag_path)
    (f,) = report.files
    assert f.status == "empty" and f.message_count == 0 and f.lost_messages_unknown
    assert report.recovered == {} and report.previous == {"/imu/data_raw": 300, "/odom": 30}
    assert list(read_messages(bag_path)) == []
    assert (bag_path / "drive_0.mcap.orig").stat().st_size == first.chunk_start_offset + 40


def test_an_intact_bag_is_left_as_it_is(bag_path: Path) -> None:
    original = _write_drive(bag_path, 200, max_duration_s=0.1)
    before = {p.name: p.read_bytes() for p in bag_path.glob("*.mcap")}
    old_meta = yaml.safe_load((bag_path / "metadata.yaml").read_text())
    report = recover_bag(bag_path)
    assert all(f.status == "intact" for f in report.files) and not report.changed
    assert {p.name: p.read_bytes() for p in bag_path.glob("*.mcap")} == before
    assert yaml.safe_load((bag_path / "metadata.yaml").read_text()) == old_meta
    assert list(read_messages(bag_path)) == original


def test_a_type_unknown_here_is_recovered_from_its_stored_definition(bag_path: Path) -> None:
    # written by rosbags directly, with a definition no installed package provides
    bag_path.mkdir()
    inner = bag_path / "drive_0"
    with Writer(inner, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection(
            "/wheel", "my_msgs/msg/Wheel", msgdef="float64 speed\n", rihs01="RIHS01_" + "ab" * 32
        )
        for i in range(5):
            writer.write(conn, T0_NS + i, (b"\x00\x01\x00\x00" + bytes([i]) * 8))
    (inner / "drive_0.mcap").replace(bag_path / "drive_0.mcap")
    (inner / "metadata.yaml").unlink()
    inner.rmdir()
    data = (bag_path / "drive_0.mcap").read_bytes()
    (bag_path / "drive_0.mcap").write_bytes(data[:-30])  # footer gone
    report = recover_bag(bag_path)
    assert report.recovered == {"/wheel": 5}
    assert not report.messages_lost_unknown
    assert [m[2:] for m in read_messages(bag_path)] == [
        (T0_NS + i, b"\x00\x01\x00\x00" + bytes([i]) * 8) for i in range(5)
    ]
    meta = yaml.safe_load((bag_path / "metadata.yaml").read_text())
    topic = meta["rosbag2_bagfile_information"]["topics_with_message_count"][0]["topic_metadata"]
    assert topic["type"] == "my_msgs/msg/Wheel"
    assert (
        topic["type_description_hash"].startswith("RIHS01_")
        and len(topic["type_description_hash"]) == 71
    )


def test_not_a_bag_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from road_id.cli import main as cli_main

    (tmp_path / "notes.txt").write_text("hello")
    with pytest.raises(UserError, match="not a rosbag2 bag directory"):
        recover_bag(tmp_path)
    assert cli_main(["bag", "recover", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "not a rosbag2 bag directory" in err and "Traceback" not in err
    assert cli_main(["bag", "recover", str(tmp_path / "missing")]) == 2
    assert "not a directory" in capsys.readouterr().err
    assert cli_main(["bag", "info", str(tmp_path)]) == 2
    assert "no metadata.yaml" in capsys.readouterr().err


def test_cli_info_and_recover(bag_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from road_id.cli import main as cli_main

    _write_drive(bag_path, 300)
    assert cli_main(["bag", "info", str(bag_path)]) == 0
    out = capsys.readouterr().out
    assert "/imu/data_raw" in out and "300 msgs" in out and "Messages:     330" in out
    file = bag_path / "drive_0.mcap"
    os.truncate(file, file.stat().st_size - 10)
    assert cli_main(["bag", "recover", str(bag_path)]) == 0
    out = capsys.readouterr().out
    assert "drive_0.mcap: recovered, 330 messages" in out and "(no messages in it)" in out
