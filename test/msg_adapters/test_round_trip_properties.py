"""Property tests of msg_adapters: random values survive encode -> CDR -> decode exactly.

Encoders take any finite value and give it back bit for bit after rclpy's CDR serialization
(float32 for the profile cloud), and refuse NaN/Inf with the documented ValueError, so that no
node publishes NaN. Decoders of garbled ``PointCloud2`` messages return a profile or raise
ValueError, never another exception.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message

from msg_adapters import (
    AccelSample,
    ImuSample,
    OdometrySample,
    RoughnessSegment,
    StatusSpec,
    accel_from_msg,
    accel_to_msg,
    cloud_to_profile,
    diagnostic_array,
    diagnostic_statuses,
    from_ns,
    imu_from_msg,
    imu_to_msg,
    odometry_from_msg,
    odometry_to_msg,
    profile_to_cloud,
    roughness_from_msg,
    roughness_to_msg,
    to_ns,
)

FAST = settings(max_examples=60, deadline=None)
finite = st.floats(allow_nan=False, allow_infinity=False)
non_finite = st.sampled_from([math.nan, math.inf, -math.inf])
vec3 = st.lists(finite, min_size=3, max_size=3)
stamps = st.integers(-(2**31) * 10**9, (2**31 - 1) * 10**9 + 999_999_999)
frames = st.text(st.characters(codec="ascii", exclude_categories=["Cc"]), max_size=12)


# What a ROS string can carry: UTF-8 without NUL (no lone surrogates, category Cs).
ros_text = st.text(st.characters(exclude_characters="\x00", exclude_categories=["Cs"]), max_size=8)


def cdr(msg):
    return deserialize_message(serialize_message(msg), type(msg))


@FAST
@given(stamps)
def test_stamps_round_trip(ns):
    assert to_ns(cdr(from_ns(ns))) == ns


@FAST
@given(stamps, frames, vec3, vec3, st.lists(st.floats(0, 1e6), min_size=3, max_size=3))
def test_imu_round_trip(ns, frame, force, rate, variances):
    cov = np.diag(variances).ravel()
    sample = ImuSample(ns, frame, force, rate, cov, cov)
    back = imu_from_msg(cdr(imu_to_msg(sample)))
    assert back.stamp_ns == ns and back.frame_id == frame
    np.testing.assert_array_equal(back.specific_force_mps2, force)
    np.testing.assert_array_equal(back.angular_velocity_radps, rate)
    np.testing.assert_array_equal(back.linear_acceleration_covariance, cov)


@FAST
@given(vec3, st.integers(0, 5), non_finite)
def test_imu_and_accel_refuse_nan(values, at, bad):
    values = list(values)
    values[at % 3] = bad
    with pytest.raises(ValueError):
        imu_to_msg(ImuSample(0, "imu_link", values, [0.0, 0.0, 0.0]))
    with pytest.raises(ValueError):
        accel_to_msg(AccelSample(0, "base_link", [0.0, 0.0, 0.0], values))


@FAST
@given(stamps, frames, vec3, vec3)
def test_accel_round_trip(ns, frame, linear, angular):
    back = accel_from_msg(cdr(accel_to_msg(AccelSample(ns, frame, linear, angular))))
    assert back.stamp_ns == ns and back.frame_id == frame
    np.testing.assert_array_equal(back.linear_mps2, linear)
    np.testing.assert_array_equal(back.angular_radps2, angular)


@FAST
@given(stamps, finite, finite, st.one_of(finite, non_finite))
def test_odometry_round_trip_and_refusal(ns, distance, speed, maybe_bad):
    back = odometry_from_msg(cdr(odometry_to_msg(OdometrySample(ns, distance, speed))))
    assert (back.stamp_ns, back.distance_m, back.speed_mps) == (ns, distance, speed)
    if not math.isfinite(maybe_bad):
        with pytest.raises(ValueError):
            odometry_to_msg(OdometrySample(ns, distance, maybe_bad))


float32 = st.floats(width=32, allow_nan=False, allow_infinity=False)
sigma32 = st.floats(0, width=32, allow_infinity=False)


@FAST
@given(
    st.lists(st.tuples(float32, float32, sigma32), min_size=1, max_size=40),
    st.floats(0.5, 4.0, width=32),
)
def test_profile_cloud_round_trip_is_float32_exact(rows, half):
    d = np.cumsum(np.full(len(rows), 0.25))
    left, right, sigma = (np.array(c, dtype=float) for c in zip(*rows))
    seg = cloud_to_profile(cdr(profile_to_cloud(5, d, left, right, half, sigma, sigma)))
    np.testing.assert_array_equal(seg.left_m, left)
    np.testing.assert_array_equal(seg.right_m, right)
    np.testing.assert_array_equal(seg.sigma_left, sigma)
    np.testing.assert_array_equal(seg.distance_m, d.astype(np.float32))


latitudes = st.floats(-90, 90, allow_nan=False)
longitudes = st.floats(-180, 180, allow_nan=False)


@FAST
@given(
    st.lists(st.tuples(latitudes, longitudes, finite), min_size=1, max_size=40),
    st.booleans(),
    st.booleans(),
)
def test_profile_cloud_coordinates_round_trip_bit_for_bit(rows, with_lat_lon, with_route):
    lat, lon, route_m = (np.array(c, dtype=float) for c in zip(*rows))
    d = np.cumsum(np.full(len(rows), 0.25))
    z = np.zeros(len(rows))
    msg = profile_to_cloud(
        5,
        d,
        z,
        z,
        0.6,
        lat_deg=lat if with_lat_lon else None,
        lon_deg=lon if with_lat_lon else None,
        route_m=route_m if with_route else None,
    )
    assert msg.point_step == 16 + 8 * (2 * with_lat_lon + with_route)
    seg = cloud_to_profile(cdr(msg))
    for got, sent, present in (
        (seg.lat_deg, lat, with_lat_lon),
        (seg.lon_deg, lon, with_lat_lon),
        (seg.route_m, route_m, with_route),
    ):
        if present:
            assert got.tobytes() == sent.tobytes()  # float64, exact (-0.0 included)
        else:
            assert got is None


@FAST
@given(st.integers(1, 20), st.integers(0, 19), non_finite, st.sampled_from(["lat", "route"]))
def test_profile_cloud_refuses_a_non_finite_coordinate(n, at, bad, which):
    column = np.full(n, 45.0)
    column[at % n] = bad
    kwargs = (
        {"lat_deg": column, "lon_deg": np.full(n, 7.0)} if which == "lat" else {"route_m": column}
    )
    with pytest.raises(ValueError, match="non-finite"):
        profile_to_cloud(0, np.arange(n, dtype=float), np.zeros(n), np.zeros(n), 0.6, **kwargs)


@FAST
@given(st.integers(1, 20), st.integers(0, 19), st.one_of(non_finite, st.just(1e39)))
def test_profile_cloud_refuses_what_float32_cannot_hold(n, at, bad):
    z = np.zeros(n)
    z[at % n] = bad
    with pytest.raises(ValueError):
        profile_to_cloud(0, np.arange(n, dtype=float), z, np.zeros(n), 0.6)


@FAST
@given(
    st.binary(max_size=200),
    st.integers(0, 40),
    st.integers(0, 4),
    st.integers(0, 64),
    st.integers(0, 400),
)
def test_a_garbled_cloud_decodes_or_is_a_value_error(data, width, height, point_step, row_step):
    msg = profile_to_cloud(
        0, [0.0, 0.25], [0.01, 0.02], [0.0, 0.01], 0.6, lat_deg=[1.0, 2.0], lon_deg=[3.0, 4.0]
    )
    msg.data, msg.width, msg.height = data, width, height
    msg.point_step, msg.row_step = point_step, row_step
    try:
        seg = cloud_to_profile(msg)
    except ValueError:
        return
    assert len(seg.distance_m) == len(seg.left_m) == len(seg.right_m) >= 1


@FAST
@given(
    st.dictionaries(
        ros_text,
        st.one_of(st.booleans(), st.integers(-(2**63), 2**63 - 1), finite, ros_text),
        max_size=6,
    ),
    stamps,
)
def test_diagnostic_values_round_trip(values, ns):
    spec = StatusSpec(name="road_id: test", level="WARN", message="m", values=values)
    (back,) = diagnostic_statuses(cdr(diagnostic_array(ns, [spec])))
    assert back.level == "WARN" and set(back.values) == set(values)
    for key, value in values.items():
        got = back.values[key]
        if isinstance(value, bool):
            assert got == str(value)
        elif isinstance(value, int):
            assert int(got) == value
        elif isinstance(value, float):
            assert float(got) == value  # repr of a float parses back exactly
        else:
            assert got == value


@FAST
@given(ros_text, ros_text)
def test_a_nul_or_a_lone_surrogate_in_a_string_is_refused(before, after):
    bad = before + "\x00" + after  # CDR would end the string at the NUL
    with pytest.raises(ValueError, match="NUL"):
        diagnostic_array(0, [StatusSpec(name="road_id: test", values={"key": bad})])
    with pytest.raises(ValueError, match="NUL"):
        imu_to_msg(ImuSample(0, bad, [0.0, 0.0, 9.8], [0.0, 0.0, 0.0]))
    with pytest.raises(ValueError, match="UTF-8"):  # a lone surrogate has no UTF-8 form
        diagnostic_array(0, [StatusSpec(name="x", values={"k": before + "\ud800" + after})])


@FAST
@given(
    st.floats(-1e6, 1e6),
    st.floats(0.001, 1e4),
    st.sampled_from(["left", "right", "single", "hri"]),
    st.one_of(st.none(), st.floats(0, 1e3)),
    st.one_of(st.none(), st.floats(1e-12, 1e-2)),
    st.one_of(st.none(), st.sampled_from(list("ABCDEFGH"))),
)
def test_roughness_round_trip(start, length, track, iri, gd, cls):
    end = start + length
    assume(start < end)
    seg = RoughnessSegment(start, end, track, iri, gd, cls, level="OK", note="n")
    ns, (back,) = roughness_from_msg(cdr(roughness_to_msg(7, [seg])))
    assert ns == 7 and back.track == track and back.iso_class == cls
    assert (back.start_m, back.end_m) == (start, end)
    assert back.iri_m_per_km == iri and back.gd_n0_m3 == gd
