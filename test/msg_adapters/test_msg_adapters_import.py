"""msg_adapters imports without a ROS context and without road_id's core."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import msg_adapters

PACKAGE_DIR = Path(msg_adapters.__file__).parent


def test_import_needs_no_ros_context_and_no_core():
    code = (
        "import sys, rclpy, msg_adapters as m\n"
        "assert not rclpy.ok(), 'rclpy was initialised by the import'\n"
        "m.imu_to_msg(m.ImuSample(0, 'imu_link', [0, 0, 9.80665], [0, 0, 0]))\n"
        "bad = sorted(n for n in sys.modules if n == 'road_id' or n.startswith('road_id.'))\n"
        "assert not bad, bad\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60
    )
    assert result.returncode == 0, result.stderr


def test_sources_import_only_messages_numpy_and_stdlib():
    allowed = {
        "numpy",
        "builtin_interfaces",
        "std_msgs",
        "sensor_msgs",
        "geometry_msgs",
        "nav_msgs",
        "diagnostic_msgs",
        "rosgraph_msgs",
        "msg_adapters",
        "__future__",
    } | set(sys.stdlib_module_names)
    for path in sorted(PACKAGE_DIR.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            names = (
                [a.name for a in node.names]
                if isinstance(node, ast.Import)
                else [node.module or ""]
                if isinstance(node, ast.ImportFrom)
                else []
            )
            for name in names:
                assert name.split(".")[0] in allowed, f"{path.name} imports {name}"


def test_public_names_exist():
    missing = [name for name in msg_adapters.__all__ if not hasattr(msg_adapters, name)]
    assert not missing
