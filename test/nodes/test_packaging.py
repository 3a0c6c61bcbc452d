"""Packaging for a full ROS install: package.xml declares what the code imports; README works.

Issue 11: package.xml lacked launch, launch_ros, ament_index_python, rcl_interfaces,
builtin_interfaces and every pip-only dependency; the README's ``ros2 bag play bags/sample_c80``
did not exist from the workspace it builds in.
"""

from __future__ import annotations

import ast
import re
import xml.etree.ElementTree as ET
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
# Top-level Python modules -> the package.xml key that provides them in a ROS install.
ROS_MODULES = {
    "rclpy",
    "rcl_interfaces",
    "builtin_interfaces",
    "std_msgs",
    "sensor_msgs",
    "geometry_msgs",
    "nav_msgs",
    "diagnostic_msgs",
    "rosgraph_msgs",
    "ament_index_python",
    "launch",
    "launch_ros",
    "lifecycle_msgs",
}
PYTHON_KEYS = {
    "numpy": "python3-numpy",
    "scipy": "python3-scipy",
    "yaml": "python3-yaml",
    "ruamel": "python3-ruamel.yaml",
    "matplotlib": "python3-matplotlib",
    "tqdm": "python3-tqdm",
    "rosbags": "python3-rosbags-pip",
    "mcap": "mcap-ros2-support",
    "mcap_ros2": "mcap-ros2-support",
    "mujoco": "python3-mujoco-pip",
}


def _imported_modules() -> set[str]:
    found = set()
    for path in [
        *REPO.glob("road_id/**/*.py"),
        *REPO.glob("msg_adapters/**/*.py"),
        *REPO.glob("launch/*.py"),
    ]:
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                found |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                found.add(node.module.split(".")[0])
    return found


def _exec_depends() -> set[str]:
    return {e.text for e in ET.parse(REPO / "package.xml").getroot().iter("exec_depend")}


def test_package_xml_declares_every_ros_and_python_dependency_the_code_imports():
    imported = _imported_modules()
    deps = _exec_depends()
    missing = {m for m in imported & ROS_MODULES if m not in deps}
    missing |= {PYTHON_KEYS[m] for m in imported & set(PYTHON_KEYS) if PYTHON_KEYS[m] not in deps}
    assert not missing, f"package.xml lacks exec_depend on {sorted(missing)}"
    assert {
        "launch",
        "launch_ros",
        "ament_index_python",
        "rcl_interfaces",
        "builtin_interfaces",
    } <= deps


def test_package_xml_is_valid_for_catkin_pkg():
    from catkin_pkg.package import parse_package

    package = parse_package(str(REPO / "package.xml"))  # validates: raises on a malformed manifest
    assert package.name == "road_id" and package.package_format == 3


def _pins(path: Path) -> dict[str, str]:
    pins = {}
    for line in path.read_text().splitlines():
        m = re.match(r"^([A-Za-z0-9_.\-\[\]]+)==([^\s#]+)", line.strip())
        if m:
            pins[m.group(1).lower()] = m.group(2)
    return pins


def test_requirements_ros_lists_the_pip_only_dependencies_with_the_same_pins():
    ros = _pins(REPO / "requirements-ros.txt")
    venv = _pins(REPO / "requirements.txt")
    assert set(ros) == {"rosbags", "mcap", "mcap-ros2-support", "mujoco"}
    assert all(venv[name] == version for name, version in ros.items())


def test_readme_ros_install_commands_use_paths_that_exist_in_the_workspace():
    text = (REPO / "README.md").read_text()
    section = text[text.index("## In a full ROS 2 install") :]
    section = section[: section.index("\n## ", 3)]
    block = re.search(r"```bash\n(.*?)```", section, re.S).group(1)
    assert "requirements-ros.txt" in block and "rosdep install" in block
    # The workspace holds this repository as src/road_id; every path named must exist there.
    for path in re.findall(r"(?:ros2 bag play|-r) (src/road_id/\S+)", block):
        assert (REPO / path.removeprefix("src/road_id/")).exists(), path
    assert re.search(r"ros2 bag play src/road_id/bags/\S+", block)
    assert not re.search(r"ros2 bag play bags/", block)
