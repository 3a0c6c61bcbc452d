"""``ros2 launch road_id pipeline.launch.py`` then Ctrl-C: every node finishes cleanly (issue 11).

Before: Ctrl-C killed ``road_identifier`` with a pybind11 abort (exit -6) or a RuntimeError in
``EventsExecutor.spin_once`` and ``vehicle_simulator`` with a KeyboardInterrupt in destroy_node.
Needs ``ros2 launch`` (launch, launch_ros, ros2cli: a full ROS install); skipped without it.
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

rclpy = pytest.importorskip("rclpy")
pytest.importorskip("launch_ros")
pytest.importorskip("ros2launch")

from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from sensor_msgs.msg import PointCloud2  # noqa: E402

pytestmark = pytest.mark.ros
NODES = ("bag_recorder", "road_identifier", "vehicle_simulator")


def test_ctrl_c_under_ros2_launch_finishes_every_node_cleanly(tmp_path):
    ros2 = shutil.which("ros2", path=f"{Path(sys.executable).parent}:{os.environ['PATH']}")
    if ros2 is None:
        pytest.skip("no ros2 command")
    rclpy.init()
    listener = Node("launch_listener")
    profiles = []
    listener.create_subscription(PointCloud2, "road/profile", profiles.append, 100)
    ex = SingleThreadedExecutor()
    ex.add_node(listener)
    threading.Thread(target=ex.spin, daemon=True).start()
    log = tmp_path / "launch.log"
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}:{os.environ['PATH']}"}
    with open(log, "w") as out:
        # Own process group, signalled as a whole: what a terminal's Ctrl-C does.
        proc = subprocess.Popen(
            [ros2, "launch", "road_id", "pipeline.launch.py"],
            cwd=tmp_path,
            stdout=out,
            stderr=subprocess.STDOUT,
            env=env,
            start_new_session=True,
        )
    try:
        deadline = time.monotonic() + 120
        while len(profiles) < 3 and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.2)
        assert len(profiles) >= 3, log.read_text()[-4000:]  # mid-drive, identifying
        os.killpg(proc.pid, signal.SIGINT)
        assert proc.wait(timeout=40) == 0
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        ex.shutdown(timeout_sec=2)
        listener.destroy_node()
        rclpy.try_shutdown()
    text = log.read_text()
    for name in NODES:
        assert re.search(rf"\[{name}-\d+\]: process has finished cleanly", text), text[-4000:]
    assert "process has died" not in text and "Traceback" not in text, text[-4000:]
