"""The package is laid out as ``ros2 run``/``ros2 launch`` resolve it, in the venv and via colcon.

``ros2 run road_id X`` looks X up as ``<prefix>/lib/road_id/X`` where ``<prefix>`` is the package's
prefix in the ament index (``ament_index_python.get_package_prefix``); this test does the same.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
NODES = ("vehicle_simulator", "road_identifier", "bag_recorder", "bag_player")


def _prefix() -> Path:
    from ament_index_python.packages import get_package_prefix

    return Path(get_package_prefix("road_id"))


def test_ament_index_marker_share_files_and_executables():
    from ament_index_python.packages import get_package_share_directory

    prefix = _prefix()
    assert (prefix / "share" / "ament_index" / "resource_index" / "packages" / "road_id").is_file()
    share = Path(get_package_share_directory("road_id"))
    for rel in (
        "package.xml",
        "config/pipeline.yaml",
        "config/vehicles/micro_car.yaml",
        "launch/pipeline.launch.py",
    ):
        assert (share / rel).is_file(), rel
    for name in NODES:
        exe = prefix / "lib" / "road_id" / name
        assert exe.is_file() and os.access(exe, os.X_OK), exe


def test_package_xml_is_format_3_with_the_runtime_dependencies():
    import xml.etree.ElementTree as ET

    root = ET.parse(REPO / "package.xml").getroot()
    assert root.get("format") == "3" and root.findtext("name") == "road_id"
    deps = {e.text for e in root.iter("exec_depend")}
    assert {
        "rclpy",
        "sensor_msgs",
        "geometry_msgs",
        "nav_msgs",
        "std_msgs",
        "diagnostic_msgs",
    } <= deps
    assert root.find("export/build_type").text == "ament_python"


def test_an_executable_runs_the_way_ros2_run_starts_it():
    exe = _prefix() / "lib" / "road_id" / "vehicle_simulator"
    out = subprocess.run(
        [
            str(exe),
            "--ros-args",
            "-p",
            "length_m:=20.0",
            "-p",
            "time_scale:=20.0",
            "-p",
            "noise:=0.0",
        ],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "PATH": f"{Path(sys.executable).parent}:{os.environ['PATH']}"},
    )
    assert out.returncode == 0, out.stderr
    assert "published 901 IMU samples" in out.stdout + out.stderr


def test_bad_node_parameters_exit_2_with_a_reason():
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "road_id.nodes.vehicle_simulator",
            "--ros-args",
            "-p",
            "speed_kmh:=-5.0",
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 2 and "speed_kmh must be > 0" in out.stdout + out.stderr


@pytest.mark.slow
def test_colcon_builds_the_package_the_ros_way(tmp_path):
    colcon = shutil.which("colcon", path=str(Path(sys.executable).parent))
    assert colcon, "colcon-common-extensions is in requirements.txt"
    src = tmp_path / "src" / "road_id"
    files = subprocess.run(
        ["git", "ls-files"], cwd=REPO, capture_output=True, text=True, check=True
    ).stdout.split()
    for rel in files:
        (src / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(REPO / rel, src / rel)
    out = subprocess.run(
        [colcon, "build", "--event-handlers", "console_direct-"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    install = tmp_path / "install" / "road_id"
    for name in NODES:
        exe = install / "lib" / "road_id" / name
        assert exe.is_file() and os.access(exe, os.X_OK), exe
    assert (
        install / "share" / "ament_index" / "resource_index" / "packages" / "road_id"
    ).is_file()
    assert (install / "share" / "road_id" / "launch" / "pipeline.launch.py").is_file()
