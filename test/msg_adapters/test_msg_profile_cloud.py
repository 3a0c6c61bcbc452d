"""msg_adapters.profile_cloud: PointCloud2 layout against the message definition, round trips.

And the refusals of bad input.
"""

from __future__ import annotations

import os
import re
import struct
import sys
from pathlib import Path

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import PointCloud2, PointField

from msg_adapters import ProfileSegment, cloud_to_profile, profile_to_cloud, segment_to_cloud


def cdr(msg):
    return deserialize_message(serialize_message(msg), type(msg))


def _pointfield_constants() -> dict[str, int]:
    """Parse the datatype constants from the installed PointField.msg (not the generated class)."""
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p] + [
        sys.prefix
    ]
    for prefix in prefixes:
        path = Path(prefix) / "share" / "sensor_msgs" / "msg" / "PointField.msg"
        if path.is_file():
            return {
                m[1]: int(m[2])
                for m in re.finditer(r"^uint8\s+(\w+)\s*=\s*(\d+)", path.read_text(), re.M)
            }
    pytest.skip("PointField.msg not found under AMENT_PREFIX_PATH or sys.prefix")


def _profile(n=50, seed=0):
    rng = np.random.default_rng(seed)
    distance = 100.0 + 0.25 * np.arange(n)
    return (
        distance,
        rng.normal(0, 0.01, n),
        rng.normal(0, 0.01, n),
        rng.uniform(0, 0.003, n),
        rng.uniform(0, 0.003, n),
    )


def test_layout_matches_the_definition():
    constants = _pointfield_constants()
    assert constants["FLOAT32"] == 7
    distance, left, right, sl, sr = _profile(n=50)
    msg = cdr(profile_to_cloud(1_000, distance, left, right, 0.6, sl, sr))
    assert msg.header.frame_id == "odom"
    assert [(f.name, f.offset, f.datatype, f.count) for f in msg.fields] == [
        ("x", 0, constants["FLOAT32"], 1),
        ("y", 4, constants["FLOAT32"], 1),
        ("z", 8, constants["FLOAT32"], 1),
        ("sigma", 12, constants["FLOAT32"], 1),
    ]
    assert msg.height == 1 and msg.width == 100
    assert msg.point_step == 16 and msg.row_step == 16 * 100
    assert len(msg.data) == msg.row_step * msg.height == 1600
    assert msg.is_bigendian is False and msg.is_dense is True


def test_bytes_are_little_endian_float32_in_documented_order():
    distance = np.array([1.0, 2.0])
    msg = cdr(profile_to_cloud(0, distance, [0.5, -0.25], [0.125, 2.0], 0.75, [0.01, 0.02], None))
    raw = bytes(msg.data)
    assert raw[:4] == b"\x00\x00\x80\x3f"  # 1.0f little-endian
    points = [struct.unpack_from("<4f", raw, 16 * i) for i in range(4)]
    f32 = lambda v: struct.unpack("<f", struct.pack("<f", v))[0]  # noqa: E731
    assert points == [  # all left points (y = +L/2) then all right points (y = -L/2)
        (1.0, 0.75, 0.5, f32(0.01)),
        (2.0, 0.75, -0.25, f32(0.02)),
        (1.0, -0.75, 0.125, 0.0),
        (2.0, -0.75, 2.0, 0.0),
    ]


def test_round_trip_is_float32_exact():
    distance, left, right, sl, sr = _profile(n=200, seed=3)
    msg = cdr(profile_to_cloud(7_500_000_000, distance, left, right, 0.55, sl, sr, frame_id="map"))
    seg = cloud_to_profile(msg)
    assert isinstance(seg, ProfileSegment) and len(seg) == 200
    assert seg.stamp_ns == 7_500_000_000 and seg.frame_id == "map"
    for got, sent in [
        (seg.distance_m, distance),
        (seg.left_m, left),
        (seg.right_m, right),
        (seg.sigma_left, sl),
        (seg.sigma_right, sr),
    ]:
        assert got.dtype == np.float64
        np.testing.assert_array_equal(got, sent.astype(np.float32).astype(np.float64))
    assert seg.half_track_m == float(np.float32(0.55))
    # float32 elevation error << 1 um
    np.testing.assert_allclose(seg.left_m, left, rtol=0, atol=1e-9)
    again = cloud_to_profile(segment_to_cloud(seg))
    np.testing.assert_array_equal(again.left_m, seg.left_m)
    np.testing.assert_array_equal(again.distance_m, seg.distance_m)


def test_unknown_sigma_is_zero():
    seg = cloud_to_profile(profile_to_cloud(0, [0.0, 0.25], [0.0, 0.0], [0.0, 0.0], 0.6))
    np.testing.assert_array_equal(seg.sigma_left, [0.0, 0.0])
    np.testing.assert_array_equal(seg.sigma_right, [0.0, 0.0])


@pytest.mark.parametrize("field", ["left_m", "right_m", "distance_m", "sigma_left"])
@pytest.mark.parametrize("bad", [np.nan, np.inf, 1e39])  # 1e39 overflows float32 to inf
def test_encode_refuses_non_finite(field, bad):
    args = dict(
        zip(["distance_m", "left_m", "right_m", "sigma_left", "sigma_right"], _profile(n=10))
    )
    args[field] = args[field].copy()
    args[field][4] = bad
    with pytest.raises(ValueError, match=field):
        profile_to_cloud(0, half_track_m=0.6, **args)


def test_encode_refuses_bad_shapes_and_values():
    with pytest.raises(ValueError, match="non-empty"):
        profile_to_cloud(0, [], [], [], 0.6)
    with pytest.raises(ValueError, match="right_m"):
        profile_to_cloud(0, [0.0, 1.0], [0.0, 0.0], [0.0], 0.6)
    with pytest.raises(ValueError, match="sigma_right"):
        profile_to_cloud(0, [0.0], [0.0], [0.0], 0.6, sigma_right=[-0.001])
    with pytest.raises(ValueError, match="half_track_m"):
        profile_to_cloud(0, [0.0], [0.0], [0.0], 0.0)


def _cloud_with_fields(fields, point_step, data, width):
    msg = PointCloud2(
        height=1,
        width=width,
        fields=fields,
        is_bigendian=False,
        point_step=point_step,
        row_step=point_step * width,
        is_dense=True,
    )
    msg.data = data
    return msg


def test_decode_rejects_missing_field():
    good = profile_to_cloud(0, [0.0, 1.0], [0.1, 0.2], [0.3, 0.4], 0.6)
    without_sigma = [f for f in good.fields if f.name != "sigma"]
    with pytest.raises(ValueError, match=r"missing field.*sigma"):
        cloud_to_profile(_cloud_with_fields(without_sigma, 16, bytes(good.data), 4))


def test_decode_rejects_wrong_datatype_and_sizes():
    good = profile_to_cloud(0, [0.0, 1.0], [0.1, 0.2], [0.3, 0.4], 0.6)
    fields = list(good.fields)
    fields[2] = PointField(name="z", offset=8, datatype=PointField.FLOAT64, count=1)
    with pytest.raises(ValueError, match=r"'z' must be FLOAT32.*FLOAT64"):
        cloud_to_profile(_cloud_with_fields(fields, 16, bytes(good.data), 4))
    truncated = _cloud_with_fields(list(good.fields), 16, bytes(good.data)[:-16], 4)
    with pytest.raises(ValueError, match="bytes"):
        cloud_to_profile(truncated)
    points = np.frombuffer(bytes(good.data), dtype="<f4").reshape(4, 4).copy()
    points[3, 1] = 0.5  # right point moved to the left side: 3 left, 1 right
    with pytest.raises(ValueError, match="left-track points"):
        cloud_to_profile(_cloud_with_fields(list(good.fields), 16, points.tobytes(), 4))


def test_decode_accepts_reordered_padded_big_endian_cloud():
    """A third-party layout: extra field, other offsets, big-endian, padded points."""
    fields = [
        PointField(name="intensity", offset=0, datatype=PointField.FLOAT32, count=1),
        PointField(name="sigma", offset=4, datatype=PointField.FLOAT32, count=1),
        PointField(name="z", offset=8, datatype=PointField.FLOAT32, count=1),
        PointField(name="y", offset=12, datatype=PointField.FLOAT32, count=1),
        PointField(name="x", offset=16, datatype=PointField.FLOAT32, count=1),
    ]
    rows = [(9.0, 0.001, 0.02, 0.7, 5.0), (9.0, 0.002, -0.03, -0.7, 5.0)]
    data = b"".join(struct.pack(">5f", *r) + b"\x00" * 4 for r in rows)  # point_step 24
    msg = _cloud_with_fields(fields, 24, data, 2)
    msg.is_bigendian = True
    seg = cloud_to_profile(msg)
    assert seg.distance_m.tolist() == [5.0]
    assert seg.left_m.tolist() == [np.float32(0.02)] and seg.right_m.tolist() == [
        np.float32(-0.03)
    ]
    assert seg.sigma_right.tolist() == [np.float32(0.002)] and seg.half_track_m == np.float32(0.7)


def test_coordinates_are_float64_fields_after_sigma_and_round_trip_exactly():
    constants = _pointfield_constants()
    distance, left, right, sl, sr = _profile(n=30, seed=4)
    lat = 47.3 + 1e-7 * np.arange(30) / 3  # steps of 1 cm: beyond float32
    lon = 8.5 - 1e-7 * np.arange(30) / 7
    route_m = 1234.5678901 + 0.25 * np.arange(30)
    msg = cdr(profile_to_cloud(0, distance, left, right, 0.6, sl, sr, "odom", lat, lon, route_m))
    assert [(f.name, f.offset, f.datatype, f.count) for f in msg.fields][4:] == [
        ("lat_deg", 16, constants["FLOAT64"], 1),
        ("lon_deg", 24, constants["FLOAT64"], 1),
        ("route_m", 32, constants["FLOAT64"], 1),
    ]
    assert msg.point_step == 40 and msg.row_step == 40 * 60 and msg.is_dense is True
    raw = bytes(msg.data)
    assert struct.unpack_from("<3d", raw, 16) == (lat[0], lon[0], route_m[0])
    assert struct.unpack_from("<3d", raw, 40 * 30 + 16) == (lat[0], lon[0], route_m[0])  # right
    seg = cloud_to_profile(msg)
    np.testing.assert_array_equal(seg.lat_deg, lat)
    np.testing.assert_array_equal(seg.lon_deg, lon)
    np.testing.assert_array_equal(seg.route_m, route_m)
    again = cloud_to_profile(segment_to_cloud(seg))
    np.testing.assert_array_equal(again.lon_deg, lon)
    only_route = cloud_to_profile(profile_to_cloud(0, [0.0], [0.0], [0.0], 0.6, route_m=[5.0]))
    assert only_route.lat_deg is None and only_route.route_m.tolist() == [5.0]
    assert [f.offset for f in profile_to_cloud(0, [0.0], [0.0], [0.0], 0.6, route_m=[5.0]).fields][
        4
    ] == 16
    plain = cloud_to_profile(profile_to_cloud(0, [0.0], [0.0], [0.0], 0.6))
    assert plain.lat_deg is None and plain.lon_deg is None and plain.route_m is None


def test_coordinates_refused_without_a_position_or_out_of_range():
    one = dict(stamp_ns=0, distance_m=[0.0, 1.0], left_m=[0.0] * 2, right_m=[0.0] * 2)
    with pytest.raises(ValueError, match="lat_deg: 1 non-finite.*leave the field out"):
        profile_to_cloud(**one, half_track_m=0.6, lat_deg=[47.0, np.nan], lon_deg=[8.0, 8.0])
    with pytest.raises(ValueError, match="together"):
        profile_to_cloud(**one, half_track_m=0.6, lat_deg=[47.0, 47.0])
    with pytest.raises(ValueError, match=r"lon_deg: must be within \+-180"):
        profile_to_cloud(**one, half_track_m=0.6, lat_deg=[47.0] * 2, lon_deg=[8.0, 181.0])
    with pytest.raises(ValueError, match=r"route_m: expected shape \(2,\)"):
        profile_to_cloud(**one, half_track_m=0.6, route_m=[1.0])
    good = profile_to_cloud(**one, half_track_m=0.6, lat_deg=[47.0] * 2, lon_deg=[8.0] * 2)
    lat_only = [f for f in good.fields if f.name != "lon_deg"]
    with pytest.raises(ValueError, match="lat_deg and lon_deg come together"):
        cloud_to_profile(_cloud_with_fields(lat_only, 32, bytes(good.data), 4))
    fields = list(good.fields)
    fields[4] = PointField(name="lat_deg", offset=16, datatype=PointField.FLOAT32, count=1)
    with pytest.raises(ValueError, match="'lat_deg' must be FLOAT64 with count 1, got FLOAT32"):
        cloud_to_profile(_cloud_with_fields(fields, 32, bytes(good.data), 4))
    points = np.frombuffer(bytes(good.data), dtype=np.uint8).reshape(4, 32).copy()
    points[3, 16:24] = np.frombuffer(np.float64(46.0).tobytes(), dtype=np.uint8)
    with pytest.raises(ValueError, match="'lat_deg' differs between the tracks"):
        cloud_to_profile(_cloud_with_fields(list(good.fields), 32, points.tobytes(), 4))
    points[1, 16:24] = points[3, 16:24] = np.frombuffer(np.float64(np.nan).tobytes(), np.uint8)
    with pytest.raises(ValueError, match="PointCloud2: lat_deg: 1 non-finite"):
        cloud_to_profile(_cloud_with_fields(list(good.fields), 32, points.tobytes(), 4))
