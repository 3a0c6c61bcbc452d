"""msg_adapters.diagnostics and .roughness: levels, value formatting, round trips through CDR."""

from __future__ import annotations

import os
import re
import sys
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.serialization import deserialize_message, serialize_message

from msg_adapters import (
    RoughnessSegment,
    StatusSpec,
    diagnostic_array,
    diagnostic_statuses,
    diagnostic_values,
    format_value,
    roughness_from_msg,
    roughness_to_msg,
)


def cdr(msg):
    return deserialize_message(serialize_message(msg), type(msg))


def _level_constants() -> dict[str, int]:
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p] + [
        sys.prefix
    ]
    for prefix in prefixes:
        path = Path(prefix) / "share" / "diagnostic_msgs" / "msg" / "DiagnosticStatus.msg"
        if path.is_file():
            return {
                m[1]: int(m[2])
                for m in re.finditer(r"^byte\s+(\w+)\s*=\s*(\d+)", path.read_text(), re.M)
            }
    pytest.skip("DiagnosticStatus.msg not found under AMENT_PREFIX_PATH or sys.prefix")


def test_levels_match_the_definition():
    constants = _level_constants()
    assert set(constants) == {"OK", "WARN", "ERROR", "STALE"}
    specs = [StatusSpec(name=f"s/{name}", level=name) for name in constants]
    msg = cdr(diagnostic_array(0, specs))
    assert [ord(s.level) for s in msg.status] == [constants[name] for name in constants]
    assert [s.level for s in diagnostic_statuses(msg)] == list(constants)


def test_values_round_trip_and_parse_back_exactly():
    rng = np.random.default_rng(0)
    floats = {
        f"f{i}": float(v)
        for i, v in enumerate(rng.normal(0, 1e3, 20) * 10.0 ** rng.integers(-9, 9, 20))
    }
    values = {
        "count": 42,
        "ok": True,
        "off": False,
        "mode": "imu",
        "np_int": np.int64(-7),
        "np_float": np.float32(0.1),
        **floats,
    }
    spec = StatusSpec(
        name="road_identifier: input",
        hardware_id="road_id",
        level="WARN",
        message="2 invalid samples",
        values=values,
    )
    msg = cdr(diagnostic_array(5_000_000_000, [spec]))
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (5, 0)
    status = msg.status[0]
    assert (status.name, status.hardware_id, status.message) == (
        "road_identifier: input",
        "road_id",
        "2 invalid samples",
    )
    got = diagnostic_values(msg)["road_identifier: input"]
    assert list(got) == list(values)  # order preserved
    assert (
        got["count"] == "42"
        and got["ok"] == "True"
        and got["off"] == "False"
        and got["mode"] == "imu"
    )
    assert got["np_int"] == "-7" and float(got["np_float"]) == float(np.float32(0.1))
    for key, value in floats.items():
        assert float(got[key]) == value


def test_bad_values_and_levels_are_refused():
    with pytest.raises(ValueError, match="latency_ms.*non-finite"):
        diagnostic_array(0, [StatusSpec(name="a", values={"latency_ms": float("nan")})])
    with pytest.raises(ValueError, match="'x'.*unsupported type"):
        format_value([1, 2], "x")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="level"):
        StatusSpec(name="a", level="FINE")
    with pytest.raises(ValueError, match="unique"):
        diagnostic_array(0, [StatusSpec(name="a"), StatusSpec(name="a")])


def test_decode_rejects_repeated_keys():
    msg = DiagnosticArray(
        status=[
            DiagnosticStatus(
                name="a", values=[KeyValue(key="k", value="1"), KeyValue(key="k", value="2")]
            )
        ]
    )
    with pytest.raises(ValueError, match="repeated"):
        diagnostic_values(msg)


def test_roughness_round_trip():
    segments = [
        RoughnessSegment(
            100.0, 200.0, "left", iri_m_per_km=2.345678, gd_n0_m3=2.5e-4, iso_class="C"
        ),
        RoughnessSegment(
            100.0,
            200.0,
            "right",
            iri_m_per_km=3.1,
            gd_n0_m3=6.1e-4,
            iso_class="D",
            level="WARN",
            note="12.5 m NaN excluded; see log",
        ),
        # Class not computed: keys left out.
        RoughnessSegment(100.0, 200.0, "hri", iri_m_per_km=1.9),
    ]
    msg = cdr(roughness_to_msg(9_000_000_000, segments))
    values = diagnostic_values(msg)
    assert list(values) == [
        "road_id/roughness/left",
        "road_id/roughness/right",
        "road_id/roughness/hri",
    ]
    assert values["road_id/roughness/left"] == {
        "start_m": "100.0",
        "end_m": "200.0",
        "track": "left",
        "iri_m_per_km": "2.345678",
        "gd_n0_m3": "0.00025",
        "iso_class": "C",
    }
    assert set(values["road_id/roughness/hri"]) == {"start_m", "end_m", "track", "iri_m_per_km"}
    assert msg.status[0].message == "100-200 m: IRI 2.35 m/km, class C"
    assert msg.status[0].hardware_id == "road_id"
    stamp, back = roughness_from_msg(msg)
    assert stamp == 9_000_000_000 and back == segments


def test_roughness_refusals():
    with pytest.raises(ValueError, match="track"):
        RoughnessSegment(0, 100, "middle")
    with pytest.raises(ValueError, match="start_m"):
        RoughnessSegment(100, 100, "left")
    with pytest.raises(ValueError, match="iri_m_per_km"):
        RoughnessSegment(0, 100, "left", iri_m_per_km=float("nan"))
    with pytest.raises(ValueError, match="iso_class"):
        RoughnessSegment(0, 100, "left", iso_class="Z")
    with pytest.raises(ValueError, match="unique"):
        roughness_to_msg(0, [RoughnessSegment(0, 100, "left"), RoughnessSegment(100, 200, "left")])
    foreign = diagnostic_array(0, [StatusSpec(name="road_identifier: input")])
    with pytest.raises(ValueError, match="not a roughness status"):
        roughness_from_msg(foreign)


def test_roughness_coordinates_round_trip_and_are_left_out_when_unknown():
    placed = RoughnessSegment(
        0.0,
        100.0,
        "left",
        iri_m_per_km=2.5,
        start_lat_deg=47.3769123456789,
        start_lon_deg=8.5417123456789,
        end_lat_deg=47.3778,
        end_lon_deg=8.5431,
        start_route_m=1234.5678,
        end_route_m=1334.5678,
    )
    half = RoughnessSegment(100.0, 200.0, "right", end_lat_deg=47.38, end_lon_deg=8.545)
    msg = cdr(roughness_to_msg(1_000, [placed, half]))
    keys = [{kv.key for kv in s.values} for s in msg.status]
    assert {"start_lat_deg", "start_lon_deg", "end_lat_deg", "end_lon_deg"} <= keys[0]
    assert {"start_route_m", "end_route_m"} <= keys[0]
    assert "start_lat_deg" not in keys[1] and "end_lon_deg" in keys[1]
    assert "end_route_m" not in keys[1]
    _, back = roughness_from_msg(msg)
    assert back == [placed, half]  # exact: the shortest round-trip repr of each degree
    bare = cdr(roughness_to_msg(1_000, [RoughnessSegment(0.0, 100.0, "single")]))
    assert not {kv.key for kv in bare.status[0].values} & {"start_lat_deg", "end_lat_deg"}


def test_roughness_coordinates_refused_when_half_given_or_out_of_range():
    with pytest.raises(ValueError, match="come together"):
        RoughnessSegment(0, 100, "left", start_lat_deg=47.0)
    with pytest.raises(ValueError, match="out of range"):
        RoughnessSegment(0, 100, "left", end_lat_deg=91.0, end_lon_deg=8.0)
    with pytest.raises(ValueError, match="end_lon_deg"):
        RoughnessSegment(0, 100, "left", end_lat_deg=47.0, end_lon_deg=float("nan"))
    with pytest.raises(ValueError, match="start_route_m"):
        RoughnessSegment(0, 100, "left", start_route_m=float("inf"))
