"""Damaged bags.

Flipped bits, a damaged chunk, record header or summary, malformed metadata.yaml, an unclosed
recording. Each is a warning naming the chunk or a one-line error, never a traceback, never a
silently different set of messages.
"""

from __future__ import annotations

import os
import random
import shutil
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader

from road_id.errors import UserError
from road_id.io.bags import ChunkDamage, bag_info, read_messages, recover_bag
from road_id.io.bags.chunks import McapFile

from .conftest import write_drive

SAMPLE = Path(__file__).resolve().parents[3] / "bags" / "sample_c80"


def _chunks(file: Path) -> list:
    with file.open("rb") as fh:
        return sorted(
            make_reader(fh).get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset
        )


def _flip(file: Path, byte: int, bit: int = 0) -> None:
    data = bytearray(file.read_bytes())
    data[byte] ^= 1 << bit
    file.write_bytes(bytes(data))


def _read(bag: Path) -> tuple[list, list[ChunkDamage]]:
    damage: list[ChunkDamage] = []
    return list(read_messages(bag, on_damage=damage.append)), damage


def _is_subsequence(part: list, whole: list) -> bool:
    it = iter(whole)
    return all(any(x == y for y in it) for x in part)


@pytest.mark.parametrize("compression", ["none", "zstd"])
def test_single_bit_flips_are_detected_or_harmless(tmp_path: Path, compression: str) -> None:
    """200 random single-bit flips anywhere in the file.

    What is read is always the original messages or a subsequence of them, and a subsequence
    always comes with a warning.
    """
    bag = tmp_path / "drive"
    original = write_drive(bag, 1000, compression=compression)
    file = bag / "drive_0.mcap"
    pristine = file.read_bytes()
    rng = random.Random(7)
    outcomes = {"same": 0, "warned": 0, "error": 0}
    for _ in range(200):
        file.write_bytes(pristine)
        _flip(file, rng.randrange(len(pristine)), rng.randrange(8))
        try:
            got, damage = _read(bag)
        except UserError:
            outcomes["error"] += 1
            continue
        assert _is_subsequence(got, original)
        if got != original:
            assert damage, "messages went missing without a warning"
            outcomes["warned"] += 1
        else:
            outcomes["same"] += 1
        for d in damage:
            assert d.file == "drive_0.mcap" and "drive_0.mcap" in d.describe()
    # most bytes are chunk data: most flips must be caught
    assert outcomes["warned"] > 100, outcomes


def test_a_damaged_chunk_is_skipped_named_and_recovered_around(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from road_id.cli import main as cli_main

    bag = tmp_path / "drive"
    original = write_drive(bag, 1000, compression="zstd")
    file = bag / "drive_0.mcap"
    chunks = _chunks(file)
    assert len(chunks) == 10
    bad = chunks[4]
    _flip(file, bad.chunk_start_offset + bad.chunk_length // 2, 3)

    got, damage = _read(bag)
    (d,) = damage
    assert (d.file, d.offset, d.length) == (
        "drive_0.mcap",
        bad.chunk_start_offset,
        bad.chunk_length,
    )
    assert (d.start_ns, d.end_ns) == (bad.message_start_time, bad.message_end_time)
    text = d.describe()
    assert f"byte {bad.chunk_start_offset}" in text and "log time 2023-11-14" in text
    assert "+ 0.099 s" in text
    lost = [m for m in original if bad.message_start_time <= m[2] <= bad.message_end_time]
    assert len(lost) == 110 and got == [m for m in original if m not in lost]

    info = bag_info(bag, verify=True)
    assert info.damage == (d,) and info.message_count == 1100  # the summary's count
    assert cli_main(["bag", "info", str(bag)]) == 1
    out = capsys.readouterr().out
    assert "Chunks:       10, 1 DAMAGED" in out and f"DAMAGED: {text}" in out

    report = recover_bag(bag)
    (f,) = report.files
    assert f.status == "recovered" and f.bad_chunks == 1 and f.damage == [d]
    assert report.recovered == {"/imu/data_raw": 900, "/odom": 90}
    assert "1 damaged chunk(s) skipped" in report.format() and text in report.format()
    again, damage = _read(bag)
    assert again == got and not damage
    assert bag_info(bag, verify=True).damage == ()


def test_a_damaged_record_header_in_an_unclosed_file_is_resynchronised(tmp_path: Path) -> None:
    """The length field of a chunk in a file without summary is damaged.

    The walk finds the next good chunk by its CRC, and recovery keeps every chunk after the
    damaged one.
    """
    bag = tmp_path / "drive"
    original = write_drive(bag, 1000)
    file = bag / "drive_0.mcap"
    chunks = _chunks(file)
    bad = chunks[2]
    os.truncate(file, chunks[-1].chunk_start_offset + chunks[-1].chunk_length // 2)
    _flip(file, bad.chunk_start_offset + 1 + 5, 6)  # a high byte of the record length
    with McapFile(file) as mfile:
        assert mfile.status == "unclosed"
    with pytest.raises(
        UserError,
        match=r"not closed.*: 880 messages are recoverable.*"
        r"road-id bag recover",
    ):
        list(read_messages(bag))

    report = recover_bag(bag)
    (f,) = report.files
    kept = [
        m
        for m in original
        if not (bad.message_start_time <= m[2] <= bad.message_end_time)
        and m[2] <= chunks[-2].message_end_time
    ]
    assert report.recovered == {"/imu/data_raw": 800, "/odom": 80}
    assert list(read_messages(bag)) == kept
    assert f.bad_chunks == 1 and f.damage[0].offset == bad.chunk_start_offset
    assert f.lost_record == "a chunk record" and f.lost_messages_unknown


def test_a_damaged_summary_is_read_without_its_index(tmp_path: Path) -> None:
    bag = tmp_path / "drive"
    original = write_drive(bag, 300)
    file = bag / "drive_0.mcap"
    size = file.stat().st_size
    _flip(file, size - 120)  # inside the summary section
    got, damage = _read(bag)
    assert got == original
    assert [d.kind for d in damage] == ["summary"]
    assert "summary fails its CRC" in damage[0].describe()
    info = bag_info(bag, verify=True)
    assert info.message_count == 330 and {t.name: t.message_count for t in info.topics} == {
        "/imu/data_raw": 300,
        "/odom": 30,
    }
    report = recover_bag(bag)
    assert report.files[0].status == "recovered" and report.recovered == {
        "/imu/data_raw": 300,
        "/odom": 30,
    }
    assert _read(bag) == (original, [])


@pytest.mark.parametrize(
    "edit, field",
    [
        (lambda i: i.update(relative_file_paths=5), "relative_file_paths"),
        (lambda i: i.update(relative_file_paths=[None]), "relative_file_paths"),
        (lambda i: i.update(storage_identifier=["mcap"]), "storage_identifier"),
        (lambda i: i.update(topics_with_message_count={"a": 1}), "topics_with_message_count"),
        (
            lambda i: i["topics_with_message_count"][0].update(topic_metadata=3),
            "topics_with_message_count",
        ),
        (
            lambda i: i["topics_with_message_count"][0]["topic_metadata"].update(
                offered_qos_profiles=[{"history": 7}]
            ),
            "/imu/data_raw",
        ),
        (lambda i: i.update(relative_file_paths=["gone.mcap"]), "gone.mcap, which is missing"),
    ],
)
def test_malformed_metadata_is_one_clear_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], edit, field: str
) -> None:
    from road_id.cli import main as cli_main

    bag = tmp_path / "drive"
    write_drive(bag, 50)
    path = bag / "metadata.yaml"
    doc = yaml.safe_load(path.read_text())
    edit(doc["rosbag2_bagfile_information"])
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(UserError, match=field):
        bag_info(bag)
    with pytest.raises(UserError, match=field):
        list(read_messages(bag))
    assert cli_main(["bag", "info", str(bag)]) == 2
    err = capsys.readouterr().err
    assert field in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    if "missing" not in field:  # recovery rebuilds a malformed metadata.yaml
        report = recover_bag(bag)
        assert report.metadata_before in ("unreadable", "present")
        assert report.recovered == {"/imu/data_raw": 50, "/odom": 5}
        assert bag_info(bag).message_count == 55


def test_metadata_that_is_not_a_mapping(tmp_path: Path) -> None:
    bag = tmp_path / "drive"
    write_drive(bag, 5)
    (bag / "metadata.yaml").write_text("- just\n- a list\n")
    with pytest.raises(UserError, match="rosbag2_bagfile_information"):
        bag_info(bag)
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: {version: [}\n")
    with pytest.raises(UserError, match="cannot read"):
        bag_info(bag)


def test_an_unclosed_sample_is_refused_by_info_identify_and_play(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The sample bag cut mid-file and without metadata.yaml, as a SIGKILLed recorder leaves it.

    Every reader names the recoverable count and the recover command.
    """
    from road_id.cli import main as cli_main

    bag = tmp_path / "sample_c80"
    shutil.copytree(SAMPLE, bag)
    (bag / "metadata.yaml").unlink()
    file = bag / "sample_c80_0.mcap"
    chunks = _chunks(file)
    os.truncate(file, chunks[10].chunk_start_offset + 100)
    with McapFile(file) as mfile:
        expected = sum(
            1 for b in mfile.blocks() for r in b.records if type(r).__name__ == "Message"
        )
    assert 10_000 < expected < 37021
    for argv in (
        ["bag", "info", str(bag)],
        ["identify", str(bag), "--out", str(tmp_path / "x.csv")],
        ["report", str(bag), "--out", str(tmp_path / "report")],
        ["play", str(bag)],
    ):
        assert cli_main(argv) == 2, argv
        err = capsys.readouterr().err
        assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
        assert "was not closed" in err and f"{expected} messages are recoverable" in err
        assert f"run 'road-id bag recover {bag}'" in err
    report = recover_bag(bag)
    assert report.message_count == expected
    assert bag_info(bag, verify=True).message_count == expected


def test_a_bag_written_without_crcs_says_damage_cannot_be_detected(tmp_path: Path) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    bag = tmp_path / "old"
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:  # rosbags: CRC 0
        conn = writer.add_connection(
            "/x", "std_msgs/msg/String", typestore=get_typestore(Stores.ROS2_JAZZY)
        )
        writer.write(conn, 1, b"\x00\x01\x00\x00\x02\x00\x00\x00a\x00")
    info = bag_info(bag, verify=True)
    assert info.chunks == 1 and info.unchecked_chunks == 1
    assert "written without CRCs: damage cannot be detected" in info.format()
