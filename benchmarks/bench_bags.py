"""Measure bag write and read throughput against rosbags.

BagWriter (public mcap Writer, chunk CRCs) and the checked reader, against rosbags' Writer and
Reader (the engine of the previous writer and reader).

Writes 20,000 serialized ``sensor_msgs/Imu`` messages (1 kHz for 20 s) into a fresh bag,
uncompressed and zstd, chunks closed by size only, and reads every message back.
Prints messages per second of each and the ratio against rosbags, measured in this run.
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

from rosbags.rosbag2 import CompressionFormat, CompressionMode, Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from benchmarks._timing import best_time
from road_id.io.bags import BagWriter, read_messages

N = 20_000
T0 = 1_700_000_000_000_000_000
IMU = "sensor_msgs/msg/Imu"


def _payloads() -> list[bytes]:
    store = get_typestore(Stores.ROS2_JAZZY)
    imu = store.types[IMU]
    h = store.types["std_msgs/msg/Header"]
    t = store.types["builtin_interfaces/msg/Time"]
    q = store.types["geometry_msgs/msg/Quaternion"]
    v = store.types["geometry_msgs/msg/Vector3"]
    import numpy as np

    out = []
    for i in range(N):
        msg = imu(
            h(t(i // 1000, (i % 1000) * 1_000_000), "imu_link"),
            q(0.0, 0.0, 0.0, 1.0),
            np.zeros(9),
            v(0.001 * i, 0.0, 0.0),
            np.zeros(9),
            v(0.0, 0.0, 9.80665 + 1e-4 * i),
            np.zeros(9),
        )
        out.append(bytes(store.serialize_cdr(msg, IMU)))
    return out


def main() -> None:
    """Run the write and read benchmark and print messages per second and ratios."""
    payloads = _payloads()
    tmp = Path(tempfile.mkdtemp(prefix="bench_bags_"))
    store = get_typestore(Stores.ROS2_JAZZY)
    count = [0]

    def fresh(name: str) -> Path:
        count[0] += 1
        return tmp / f"{name}{count[0]}"

    def ours(compression: str) -> Path:
        path = fresh("ours")
        with BagWriter(path, compression=compression, chunk_interval_s=0) as writer:
            writer.add_topic("/imu/data_raw", IMU)
            for i, data in enumerate(payloads):
                writer.write("/imu/data_raw", T0 + i * 1_000_000, data)
        return path

    def theirs(compression: str) -> Path:
        path = fresh("rosbags")
        writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
        if compression == "zstd":
            writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        with writer:
            conn = writer.add_connection("/imu/data_raw", IMU, typestore=store)
            for i, data in enumerate(payloads):
                writer.write(conn, T0 + i * 1_000_000, data)
        return path

    try:
        for compression in ("none", "zstd"):
            t_theirs = best_time(lambda c=compression: theirs(c))
            t_ours = best_time(lambda c=compression: ours(c))
            print(
                f"   write {compression:4s}  rosbags Writer (baseline) "
                f"{N / t_theirs:10,.0f} msg/s"
                f"   BagWriter {N / t_ours:10,.0f} msg/s   {t_theirs / t_ours:5.2f}x"
            )
            ours_bag, theirs_bag = ours(compression), theirs(compression)

            def read_ours(bag: Path = ours_bag) -> int:
                return sum(1 for _ in read_messages(bag))

            def read_theirs(bag: Path = theirs_bag) -> int:
                with Reader(bag) as reader:
                    return sum(1 for _ in reader.messages())

            assert read_ours() == read_theirs() == N
            r_theirs, r_ours = best_time(read_theirs), best_time(read_ours)
            print(
                f"   read  {compression:4s}  rosbags Reader (baseline) "
                f"{N / r_theirs:10,.0f} msg/s"
                f"   read_messages (CRC checked) {N / r_ours:10,.0f} msg/s"
                f"   {r_theirs / r_ours:5.2f}x"
            )
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
