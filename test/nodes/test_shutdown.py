"""SIGINT and SIGTERM mid-run: every node process exits 0 with no traceback (issue 11).

Before: ``vehicle_simulator`` died with ``RCLError: publisher's context is invalid``, and
``road_identifier`` logged ``identification failed ... context is invalid`` or aborted in its
executor, because rclpy's own handlers shut the context down under the running node.
The processes are started the way ``ros2 run`` starts them (``<prefix>/lib/road_id/<name>``).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

rclpy = pytest.importorskip("rclpy")

from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from sensor_msgs.msg import Imu, PointCloud2  # noqa: E402

from road_id.nodes.startup import run_node  # noqa: E402
from road_id.nodes.vehicle_simulator import sensor_qos  # noqa: E402

pytestmark = pytest.mark.ros
BAD_SIGNS = (
    "Traceback",
    "context is invalid",
    "identification failed",
    "RCLError",
    "KeyboardInterrupt",
)


def _executable(name: str) -> list[str]:
    from ament_index_python.packages import get_package_prefix

    return [str(Path(get_package_prefix("road_id")) / "lib" / "road_id" / name)]


def _start(name: str, *params: str) -> subprocess.Popen:
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}:{os.environ['PATH']}"}
    args = [*_executable(name), "--ros-args", *(x for p in params for x in ("-p", p))]
    # Own session: a signal goes to this process only (and SIGINT is not inherited as ignored).
    return subprocess.Popen(
        args,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        start_new_session=True,
    )


def _stop(proc: subprocess.Popen, sig: signal.Signals) -> tuple[int, str]:
    proc.send_signal(sig)
    try:
        out, err = proc.communicate(timeout=20)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        pytest.fail(f"no exit within 20 s of {sig.name}:\n{err[-3000:]}")
    return proc.returncode, out + err


@pytest.fixture
def listener():
    rclpy.init()
    node = Node("shutdown_listener")
    seen = {"imu": 0, "profile": 0}
    node.create_subscription(
        Imu, "imu/data_raw", lambda _: seen.__setitem__("imu", seen["imu"] + 1), sensor_qos(100)
    )
    node.create_subscription(
        PointCloud2,
        "road/profile",
        lambda _: seen.__setitem__("profile", seen["profile"] + 1),
        100,
    )
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    threading.Thread(target=ex.spin, daemon=True).start()
    yield seen
    ex.shutdown(timeout_sec=2)
    node.destroy_node()
    rclpy.try_shutdown()


def _wait(cond, timeout_s: float, procs) -> None:
    deadline = time.monotonic() + timeout_s
    while not cond():
        for p in procs:
            if p.poll() is not None:
                pytest.fail(f"a node exited early ({p.returncode}): {p.stderr.read()[-3000:]}")
        if time.monotonic() > deadline:
            pytest.fail("the pipeline did not get going in time")
        time.sleep(0.1)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_nodes_stop_cleanly_mid_run(listener, sig):
    # Integer literals for doubles (speed_kmh:=80, length_m:=667) used to crash both at start.
    ident = _start(
        "road_identifier", "method:=kalman", "speed_kmh:=80", "qos_reliability:=reliable"
    )
    sim = _start(
        "vehicle_simulator",
        "length_m:=667",
        "qos_reliability:=reliable",
        "wait_for_subscribers:=1",
    )
    try:
        _wait(lambda: listener["profile"] >= 2, 90.0, (ident, sim))  # identifying, mid-drive
        code, text = _stop(ident, sig)
        assert code == 0, text[-3000:]
        assert not [s for s in BAD_SIGNS if s in text], text[-3000:]
        seen = listener["imu"]
        _wait(lambda: listener["imu"] > seen + 100, 20.0, (sim,))  # the simulator is still driving
        code, text = _stop(sim, sig)
        assert code == 0, text[-3000:]
        assert not [s for s in BAD_SIGNS if s in text], text[-3000:]
        assert f"stopped by {sig.name}" in text
    finally:
        for p in (ident, sim):
            if p.poll() is None:
                p.kill()
                p.communicate()


def test_a_signal_during_start_up_ends_the_node_with_exit_0():
    built = []

    def slow_factory():  # e.g. a default model trained on first use
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5.0)
        built.append(True)

    before = signal.getsignal(signal.SIGTERM)
    start = time.monotonic()
    assert run_node(slow_factory, [], lambda node, stop: pytest.fail("spun after a stop")) == 0
    assert time.monotonic() - start < 4.0 and not built
    assert signal.getsignal(signal.SIGTERM) is before  # handlers restored
    assert not rclpy.ok()


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_while_the_node_is_still_importing_ends_it_with_exit_0(sig):
    # Importing rclpy, numpy, scipy and the core takes about a second before run_node installs
    # its handlers; a Ctrl-C then used to print a KeyboardInterrupt traceback from an import.
    proc = _start("road_identifier")
    time.sleep(0.3)
    code, text = _stop(proc, sig)
    assert code == 0, text[-3000:]
    assert "while starting up" in text and not [s for s in BAD_SIGNS if s in text], text[-3000:]


def test_only_a_node_process_guards_its_imports():
    from road_id.nodes.import_guard import node_of_command

    assert node_of_command("/opt/ws/lib/road_id/road_identifier", []) == "road_identifier"
    argv = ["python3", "-X", "dev", "-m", "road_id.nodes.bag_recorder", "--ros-args"]
    assert node_of_command("-m", argv) == "bag_recorder"
    assert node_of_command("/usr/bin/pytest", ["python", "-m", "pytest"]) is None
    assert node_of_command("-m", ["python", "-m", "road_id.nodes.startup"]) is None
