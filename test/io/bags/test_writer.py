"""BagWriter.

Bags read back by rosbags and by mcap + mcap-ros2-support, rosbag2 v9 metadata, splitting,
zstd, refusals.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from road_id.errors import UserError
from road_id.io.bags import BagWriter, bag_info, deserialize, message_definition, read_messages

from .conftest import T0_NS, imu_bytes, make_imu, official_hash

IMU = "sensor_msgs/msg/Imu"
INF = QosTime(9223372036, 854775807)
SENSOR_QOS = Qos(
    QosHistory.UNKNOWN,
    0,
    QosReliability.BEST_EFFORT,
    QosDurability.VOLATILE,
    INF,
    INF,
    QosLiveliness.AUTOMATIC,
    INF,
    False,
)


def _write_imu(path: Path, n: int, period_ns: int = 1_000_000, **kwargs) -> None:
    with BagWriter(path, **kwargs) as writer:
        writer.add_topic("/imu/data_raw", IMU, [SENSOR_QOS])
        for i in range(n):
            writer.write("/imu/data_raw", T0_NS + i * period_ns, imu_bytes(i))


def _check_imu_fields(i: int, accel_x: float, accel_z: float, gyro_y: float, frame: str) -> None:
    ref = make_imu(i)
    assert (accel_x, accel_z, gyro_y, frame) == (
        ref.linear_acceleration.x,
        ref.linear_acceleration.z,
        ref.angular_velocity.y,
        "imu_link",
    )


def test_rosbags_reader_reads_back_every_message_and_field(bag_path: Path) -> None:
    n = 250
    _write_imu(bag_path, n)
    store = get_typestore(Stores.ROS2_JAZZY)  # rosbags' own CDR decoder, independent of rclpy
    with Reader(bag_path) as reader:
        assert reader.message_count == n
        stamps = []
        for i, (conn, stamp, raw) in enumerate(reader.messages()):
            assert conn.topic == "/imu/data_raw" and conn.msgtype == IMU
            msg = store.deserialize_cdr(raw, conn.msgtype)
            _check_imu_fields(
                i,
                msg.linear_acceleration.x,
                msg.linear_acceleration.z,
                msg.angular_velocity.y,
                msg.header.frame_id,
            )
            stamps.append(stamp)
    assert stamps == [T0_NS + i * 1_000_000 for i in range(n)]


def test_mcap_ros2_support_decodes_the_file(bag_path: Path) -> None:
    n = 120
    _write_imu(bag_path, n)
    files = sorted(bag_path.glob("*.mcap"))
    assert [f.name for f in files] == ["drive_0.mcap"]
    with files[0].open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None and summary.statistics.message_count == n
        decoded = list(reader.iter_decoded_messages())
    assert len(decoded) == n
    for i, (schema, channel, message, msg) in enumerate(decoded):
        assert schema.name == IMU and schema.encoding == "ros2msg"
        assert channel.topic == "/imu/data_raw" and channel.message_encoding == "cdr"
        assert message.log_time == T0_NS + i * 1_000_000
        _check_imu_fields(
            i,
            msg.linear_acceleration.x,
            msg.linear_acceleration.z,
            msg.angular_velocity.y,
            msg.header.frame_id,
        )
        assert msg.header.stamp.nanosec == (i % 1000) * 1_000_000


def test_metadata_is_rosbag2_jazzy_version_9(bag_path: Path) -> None:
    with BagWriter(bag_path, custom_data={"vehicle": "micro_car"}) as writer:
        writer.add_topic("/imu/data_raw", IMU, [SENSOR_QOS])
        writer.add_topic("/odom", "nav_msgs/Odometry")  # short form accepted, no QoS known
        for i in range(10):
            writer.write("/imu/data_raw", T0_NS + i * 10_000_000, imu_bytes(i))
    doc = yaml.safe_load((bag_path / "metadata.yaml").read_text())
    info = doc["rosbag2_bagfile_information"]
    assert list(info) == [
        "version",
        "storage_identifier",
        "duration",
        "starting_time",
        "message_count",
        "topics_with_message_count",
        "compression_format",
        "compression_mode",
        "relative_file_paths",
        "files",
        "custom_data",
        "ros_distro",
    ]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["ros_distro"] == "jazzy" and info["custom_data"] == {"vehicle": "micro_car"}
    assert info["message_count"] == 10
    assert info["starting_time"] == {"nanoseconds_since_epoch": T0_NS}
    assert info["duration"] == {"nanoseconds": 90_000_000}
    assert info["relative_file_paths"] == ["drive_0.mcap"]
    assert info["files"] == [
        {
            "path": "drive_0.mcap",
            "starting_time": {"nanoseconds_since_epoch": T0_NS},
            "duration": {"nanoseconds": 90_000_000},
            "message_count": 10,
        }
    ]
    assert info["compression_format"] == "" and info["compression_mode"] == ""
    imu, odom = info["topics_with_message_count"]
    assert imu["message_count"] == 10 and odom["message_count"] == 0
    meta = imu["topic_metadata"]
    assert meta["name"] == "/imu/data_raw" and meta["type"] == IMU
    assert meta["serialization_format"] == "cdr"
    assert meta["type_description_hash"] == official_hash(IMU)
    assert odom["topic_metadata"]["type"] == "nav_msgs/msg/Odometry"
    assert odom["topic_metadata"]["type_description_hash"] == official_hash(
        "nav_msgs/msg/Odometry"
    )
    assert odom["topic_metadata"]["offered_qos_profiles"] == []
    assert meta["offered_qos_profiles"] == [
        {
            "history": "unknown",
            "depth": 0,
            "reliability": "best_effort",
            "durability": "volatile",
            "deadline": {"sec": 9223372036, "nsec": 854775807},
            "lifespan": {"sec": 9223372036, "nsec": 854775807},
            "liveliness": "automatic",
            "liveliness_lease_duration": {"sec": 9223372036, "nsec": 854775807},
            "avoid_ros_namespace_conventions": False,
        }
    ]
    # rosbags reads the QoS back, from metadata.yaml and from the MCAP channel alike
    with Reader(bag_path) as reader:
        conns = {c.topic: c for c in reader.connections}
        assert conns["/imu/data_raw"].ext.offered_qos_profiles == [SENSOR_QOS]
        assert len(list(reader.messages())) == 10


def test_qos_given_as_rosbag2_yaml_string(bag_path: Path) -> None:
    text = (
        "- history: keep_last\n  depth: 10\n  reliability: reliable\n  durability: volatile\n"
        "  deadline:\n    sec: 0\n    nsec: 0\n  lifespan:\n    sec: 0\n    nsec: 0\n"
        "  liveliness: automatic\n  liveliness_lease_duration:\n    sec: 0\n    nsec: 0\n"
        "  avoid_ros_namespace_conventions: false\n"
    )
    with BagWriter(bag_path) as writer:
        spec = writer.add_topic("/odom", "nav_msgs/msg/Odometry", text)
    qos = spec.offered_qos_profiles[0]
    assert (qos.history, qos.depth, qos.reliability) == (
        QosHistory.KEEP_LAST,
        10,
        QosReliability.RELIABLE,
    )
    assert bag_info(bag_path).topic("/odom").offered_qos_profiles == (qos,)


def test_split_by_duration_keeps_every_message(bag_path: Path) -> None:
    n, period = 500, 20_000_000  # 10 s at 50 Hz
    _write_imu(bag_path, n, period, max_duration_s=3.0)
    info = yaml.safe_load((bag_path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    names = [f"drive_{k}.mcap" for k in range(4)]
    assert info["relative_file_paths"] == names
    assert sorted(p.name for p in bag_path.iterdir()) == sorted(names + ["metadata.yaml"])
    counts = [f["message_count"] for f in info["files"]]
    assert counts == [150, 150, 150, 50]  # files start every 3.0 s of log time
    for k, f in enumerate(info["files"]):
        assert f["starting_time"]["nanoseconds_since_epoch"] == T0_NS + k * 3_000_000_000
        with (bag_path / f["path"]).open("rb") as fh:  # each file is a complete MCAP file
            assert make_reader(fh).get_summary().statistics.message_count == counts[k]
    assert info["message_count"] == n
    assert info["duration"]["nanoseconds"] == (n - 1) * period
    got = [
        (stamp, deserialize(raw, t).linear_acceleration.x)
        for _, t, stamp, raw in read_messages(bag_path)
    ]
    assert got == [(T0_NS + i * period, make_imu(i).linear_acceleration.x) for i in range(n)]
    with Reader(bag_path) as reader:
        assert reader.message_count == n and len(list(reader.messages())) == n


def test_split_by_size(bag_path: Path) -> None:
    _write_imu(bag_path, 600, max_size_bytes=64 * 1024)
    info = bag_info(bag_path)
    assert len(info.files) >= 3
    assert info.message_count == 600 and len(list(read_messages(bag_path))) == 600
    sizes = [(bag_path / f).stat().st_size for f in info.files]
    assert max(sizes[:-1]) < 2 * 64 * 1024


def test_zstd_chunks_are_compressed_and_readable(bag_path: Path, tmp_path: Path) -> None:
    n = 2000
    _write_imu(bag_path, n, compression="zstd", chunk_interval_s=0)
    plain = tmp_path / "plain"
    _write_imu(plain, n)
    with (bag_path / "drive_0.mcap").open("rb") as fh:
        chunks = make_reader(fh).get_summary().chunk_indexes
    assert chunks and all(c.compression == "zstd" for c in chunks)
    assert all(c.compressed_size < c.uncompressed_size for c in chunks)
    assert (bag_path / "drive_0.mcap").stat().st_size < (plain / "plain_0.mcap").stat().st_size
    assert bag_info(bag_path).chunk_compression == "zstd"
    assert [r for *_, r in read_messages(bag_path)] == [r for *_, r in read_messages(plain)]
    with (bag_path / "drive_0.mcap").open("rb") as fh:
        decoded = list(
            make_reader(fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages()
        )
    assert len(decoded) == n
    assert decoded[-1][3].angular_velocity.y == make_imu(n - 1).angular_velocity.y


def test_refuses_to_overwrite(bag_path: Path) -> None:
    _write_imu(bag_path, 3)
    before = sorted((p.name, p.stat().st_size) for p in bag_path.iterdir())
    with pytest.raises(UserError, match="exists already"):
        BagWriter(bag_path).open()
    assert sorted((p.name, p.stat().st_size) for p in bag_path.iterdir()) == before
    (bag_path.parent / "afile").write_text("x")
    with pytest.raises(UserError, match="exists already"):
        BagWriter(bag_path.parent / "afile").open()


def test_close_leaves_a_valid_bag_after_an_error_and_when_empty(
    bag_path: Path, tmp_path: Path
) -> None:
    with pytest.raises(RuntimeError), BagWriter(bag_path) as writer:
        writer.add_topic("/imu/data_raw", IMU)
        writer.write("/imu/data_raw", T0_NS, imu_bytes(0))
        raise RuntimeError("the recording loop failed")
    assert bag_info(bag_path).message_count == 1
    empty = tmp_path / "empty"
    with BagWriter(empty):
        pass
    info = bag_info(empty)
    assert (info.message_count, info.topics, info.files) == (0, (), ("empty_0.mcap",))


def test_bad_input_is_refused_with_a_reason(bag_path: Path) -> None:
    with pytest.raises(UserError, match="compression"):
        BagWriter(bag_path, compression="lz5")
    with pytest.raises(UserError, match="max_duration_s"):
        BagWriter(bag_path, max_duration_s=-1)
    with BagWriter(bag_path) as writer:
        with pytest.raises(UserError, match="unknown message type"):
            writer.add_topic("/x", "no_such_msgs/msg/Thing")
        with pytest.raises(UserError, match="invalid message type name"):
            writer.add_topic("/x", "Imu")
        with pytest.raises(UserError, match="not added"):
            writer.write("/never_added", T0_NS, b"\x00\x01\x00\x00")
        writer.add_topic("/imu", IMU)
        with pytest.raises(UserError, match="already recorded as"):
            writer.add_topic("/imu", "std_msgs/msg/String")
    with pytest.raises(UserError, match="closed"):
        writer.write("/imu", T0_NS, imu_bytes(0))
    assert not bag_path.with_name("x").exists()


def test_a_type_missing_from_the_typestore_comes_from_its_msg_file() -> None:
    # nav_msgs/Goals is new in Jazzy's interfaces and absent from rosbags' Jazzy store
    msgdef, rihs01 = message_definition("nav_msgs/msg/Goals")
    assert rihs01 == official_hash("nav_msgs/msg/Goals")
    assert msgdef.startswith("std_msgs/Header header\ngeometry_msgs/PoseStamped[] goals\n")
    assert "MSG: geometry_msgs/PoseStamped" in msgdef


def test_a_full_disk_ends_the_bag_with_every_earlier_file_intact(
    bag_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """ENOSPC injected below the MCAP files, as a full disk raises it.

    A size-limited raw file under the buffer.
    """
    import errno
    import io

    from road_id.io.bags import BagWriteError, recover_bag, storage
    from road_id.io.bags.chunks import McapFile

    space = [200_000]

    class SmallDisk(io.FileIO):
        def write(self, b) -> int:  # type: ignore[override]
            if len(b) > space[0]:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            space[0] -= len(b)
            return super().write(b)

    monkeypatch.setattr(storage, "_create", lambda p: io.BufferedWriter(SmallDisk(p, "xb")))
    writer = BagWriter(
        bag_path, max_size_bytes=64 * 1024, chunk_interval_s=0, chunk_size_bytes=8 * 1024
    ).open()
    writer.add_topic("/imu/data_raw", IMU)
    written = 0
    with pytest.raises(BagWriteError) as failure:
        for i in range(100_000):
            writer.write("/imu/data_raw", T0_NS + i * 1_000_000, imu_bytes(i))
            written += 1
    text = str(failure.value)
    assert "No space left on device" in text and "recording stopped" in text
    assert "Complete files listed in metadata.yaml: drive_0.mcap, drive_1.mcap" in text
    assert "Incomplete: drive_2.mcap" in text and f"road-id bag recover {bag_path}" in text
    with pytest.raises(BagWriteError):  # the bag stays ended
        writer.write("/imu/data_raw", T0_NS, imu_bytes(0))
    summary = writer.close()  # no second error
    assert summary.files == ("drive_0.mcap", "drive_1.mcap")
    info = yaml.safe_load((bag_path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["relative_file_paths"] == ["drive_0.mcap", "drive_1.mcap"]
    for name in summary.files:
        with McapFile(bag_path / name) as mfile:
            assert mfile.status == "closed"
            assert all(block.damage is None for block in mfile.blocks())
    with pytest.raises(UserError, match="drive_2.mcap not listed"):
        bag_info(bag_path)
    space[0] = 10**9  # space freed
    report = recover_bag(bag_path)
    assert [f.status for f in report.files] == ["intact", "intact", "recovered"]
    got = [stamp for _, _, stamp, _ in read_messages(bag_path)]
    # every message up to the last complete chunk of the incomplete file
    assert got == [T0_NS + i * 1_000_000 for i in range(len(got))]
    assert summary.message_count < len(got) < written


def test_records_are_what_rosbag2_writes_and_every_chunk_has_a_crc(bag_path: Path) -> None:
    import zlib

    from mcap.stream_reader import StreamReader, get_chunk_data_stream

    _write_imu(bag_path, 3000, compression="zstd", chunk_size_bytes=64 * 1024)
    file = bag_path / "drive_0.mcap"
    with file.open("rb") as fh:
        reader = make_reader(fh)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        (channel,) = summary.channels.values()
        assert channel.message_encoding == "cdr"
        assert set(channel.metadata) == {"offered_qos_profiles", "topic_type_hash"}
        assert channel.metadata["topic_type_hash"] == official_hash(IMU)
        assert channel.metadata["offered_qos_profiles"].startswith("- history: unknown")
        assert summary.schemas[channel.schema_id].encoding == "ros2msg"
        (meta,) = [m for m in reader.iter_metadata() if m.name == "rosbag2"]
        assert meta.metadata["ROS_DISTRO"] == "jazzy"
        assert yaml.safe_load(meta.metadata["serialized_metadata"])["message_count"] == 3000
    chunks = [
        r for r in StreamReader(str(file), emit_chunks=True).records if type(r).__name__ == "Chunk"
    ]
    assert len(chunks) == len(summary.chunk_indexes) > 5
    for chunk in chunks:  # the CRC of the uncompressed records, as the MCAP spec defines it
        stream, length = get_chunk_data_stream(chunk)
        assert chunk.uncompressed_crc != 0
        assert zlib.crc32(stream.read(length)) == chunk.uncompressed_crc
