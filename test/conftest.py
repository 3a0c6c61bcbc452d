"""Test-session setup: isolate DDS so parallel runs and other machines' nodes never meet.

A unique ROS_DOMAIN_ID per test run (derived from the pid) and localhost-only discovery.
"""

from __future__ import annotations

import os

os.environ["ROS_DOMAIN_ID"] = str(1 + os.getpid() % 100)
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("MPLBACKEND", "Agg")

# Trained default models go to a fresh per-run cache, so every test run trains with the code under
# test (and subprocess nodes started by tests inherit it). Set ROAD_ID_TEST_CACHE to reuse one.
import tempfile  # noqa: E402

os.environ["ROAD_ID_CACHE"] = os.environ.get("ROAD_ID_TEST_CACHE") or tempfile.mkdtemp(
    prefix="road_id_test_cache_"
)

import pytest  # noqa: E402


@pytest.fixture(scope="session")
def micro_car():
    from road_id.model.vehicle import load_vehicle

    return load_vehicle()


@pytest.fixture(scope="session")
def default_grnn(micro_car):
    """Provide the packaged default identifier (grnn, no roll), trained once per test run."""
    from road_id.identification.defaults import default_model

    return default_model(micro_car, "grnn", False)
