"""road_identifier diagnostics tell the truth: each fault of issue 11 gives WARN/ERROR and why.

Callbacks are called directly with crafted messages (deterministic, no DDS timing); the
diagnostics period is advanced with explicit clock values where a duration matters.
"""

from __future__ import annotations

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from rclpy.parameter import Parameter  # noqa: E402

from msg_adapters import OdometrySample, diagnostic_statuses, make_imu_msg, odometry_to_msg  # noqa: E402
from road_id.model.simulation import DriveStream  # noqa: E402
from road_id.nodes.common.health import CounterWindow  # noqa: E402
from road_id.nodes.road_identifier import RoadIdentifier  # noqa: E402

pytestmark = pytest.mark.ros
U = 80 / 3.6
T0_NS = 1_000_000_000_000


@pytest.fixture
def ros():
    rclpy.init()
    yield
    rclpy.try_shutdown()


@pytest.fixture(scope="module")
def ridge_model_file(tmp_path_factory, micro_car):
    from road_id.identification.model_file import save_model
    from road_id.identification.training import TrainingSpec, train

    model = train(
        micro_car,
        TrainingSpec(
            method="ridge",
            speeds_kmh=(80.0,),
            classes=("C",),
            length_m=600.0,
            # A short window: these drives are 250 m and mask stretches of them.
            window_s=(-1.5, 1.5),
        ),
    )
    return str(save_model(model, tmp_path_factory.mktemp("m") / "ridge.npz"))


@pytest.fixture(scope="module")
def drive(micro_car):
    s = DriveStream(micro_car, U, noise=0.05, seed=11, length_m=250.0)
    return s.next_chunk(s.total_samples)


def _node(model_file: str, **params) -> RoadIdentifier:
    overrides = [
        Parameter("method", value="ridge"),
        Parameter("model_file", value=model_file),
        *(Parameter(k, value=v) for k, v in params.items()),
    ]
    return RoadIdentifier(parameter_overrides=overrides)


def _feed(node: RoadIdentifier, c, rows, force=None) -> None:
    force = c.specific_force if force is None else force
    for i in rows:
        node._on_imu(
            make_imu_msg(
                T0_NS + int(round(c.time_s[i] * 1e9)), force[i], c.gyro[i], check_finite=False
            )
        )


def _odom(node: RoadIdentifier, c, i: int) -> None:
    node._on_odom(
        odometry_to_msg(
            OdometrySample(
                stamp_ns=T0_NS + int(round(c.time_s[i] * 1e9)),
                distance_m=float(c.distance_m[i]),
                speed_mps=U,
            )
        )
    )


def _collect(node: RoadIdentifier) -> list:
    out = []
    original = node._publish

    def capture(est, t):
        out.append(est)
        original(est, t)  # the node's own bookkeeping (last output time, roughness) still runs

    node._publish = capture
    return out


def _diagnose(node: RoadIdentifier, now: float | None = None) -> tuple[str, str, dict]:
    """Publish one diagnostics message and return (level, message, values) of the node's status."""
    sent = []
    node.pub_diag.publish = sent.append
    node._publish_diagnostics(now)
    status = diagnostic_statuses(sent[-1])[0]
    return status.level, status.message, dict(status.values)


def test_clean_input_is_ok_and_the_rate_is_measured_beyond_2000_hz(ros, drive, ridge_model_file):
    node = _node(ridge_model_file, speed_kmh=80.0)
    node._window = CounterWindow(node.counts, 100.0)
    _feed(node, drive, range(5000))
    node._flush_batch()
    level, message, values = _diagnose(node, now=101.0)  # 5000 samples in one second
    assert (level, message) == ("OK", "identifying")
    assert float(values["input_rate_hz"]) == pytest.approx(
        5000.0
    )  # a 2000-entry window saturated at 2000
    node.destroy_node()


def test_identification_errors_are_warned_then_an_error_with_the_reason(
    ros, drive, ridge_model_file
):
    node = _node(ridge_model_file, speed_kmh=80.0)
    _feed(node, drive, range(2020))  # the input's rate is measured over its first 2 s
    node._flush_batch()
    _diagnose(node)

    def broken(*args, **kwargs):
        raise FloatingPointError("singular matrix")

    node.identifier.push = broken
    node.start_worker()
    _feed(
        node, drive, range(2020, 2220)
    )  # ten 20-sample blocks; each one that reaches the identifier fails
    node.stop_worker()
    errors = node.counts["errors"]
    assert errors >= 8
    level, message, _ = _diagnose(node)
    assert (
        level == "ERROR"
        and f"{errors} identification error(s)" in message
        and "singular matrix" in message
    )
    node.start_worker()
    _feed(node, drive, range(2220, 2240))  # one more failure in the next period: a WARN
    node.stop_worker()
    level, message, _ = _diagnose(node)
    assert level == "WARN" and "1 identification error(s)" in message
    node.destroy_node()


def test_invalid_samples_above_a_share_warn(ros, drive, ridge_model_file):
    node = _node(ridge_model_file, speed_kmh=80.0)
    force = drive.specific_force.copy()
    force[1000:1030, 2] = np.nan  # 30 of 2100 received: 1.4 %
    _feed(node, drive, range(2100), force)  # the rate is measured over the first 2 s
    node._flush_batch()
    level, message, values = _diagnose(node)
    assert node.counts["invalid"] == 30
    assert level == "WARN" and "30 of 2100 samples rejected (30 NaN/Inf" in message
    node.destroy_node()


@pytest.mark.parametrize("spike", [1e30, 1000.0])
def test_implausible_samples_are_masked_counted_warned_and_the_estimate_stays(
    ros, drive, ridge_model_file, spike
):
    clean, spiked = (
        _node(ridge_model_file, speed_kmh=80.0),
        _node(ridge_model_file, speed_kmh=80.0),
    )
    out_clean, out_spiked = _collect(clean), _collect(spiked)
    force = drive.specific_force.copy()
    force[5000, 2] = spike
    _feed(clean, drive, range(len(drive)))
    _feed(spiked, drive, range(len(drive)), force)
    clean._flush_batch()
    spiked._flush_batch()
    assert spiked.counts["implausible"] == 1 and spiked.counts["invalid"] == 0
    level, message, _ = _diagnose(spiked)
    assert level == "WARN" and "1 beyond the sensor range" in message
    a = {round(d, 3): z for e in out_clean for d, z in zip(e.distance_m, e.avg_m)}
    b = {round(d, 3): z for e in out_spiked for d, z in zip(e.distance_m, e.avg_m)}
    both = sorted(set(a) & set(b))
    # Masked like NaN: every sliding window holding the sample is left out (about +-35 m with this
    # ridge model), never filled in; the rest of the road is published as without the spike.
    lost = np.array(sorted(set(a) - set(b)))
    assert lost.size and np.all(np.abs(lost - drive.distance_m[5000]) < 40.0)
    assert set(b) <= set(a)
    diff = np.array([b[d] - a[d] for d in both])
    assert np.all(np.isfinite(diff))
    # Unmasked, 1000 m/s^2 gave 0.24 m spikes and 1e30 |z| ~ 1e26 m; masked: a few mm at most.
    assert np.max(np.abs(diff)) < 0.005, np.max(np.abs(diff))
    clean.destroy_node()
    spiked.destroy_node()


def test_no_output_for_longer_than_latency_plus_margin_is_an_error(ros, drive, ridge_model_file):
    node = _node(ridge_model_file, speed_kmh=80.0)
    node.identifier.push = lambda *a, **k: []  # input flows, nothing comes out
    _feed(node, drive, range(200))
    node._flush_batch()
    start = node.feeding_since_wall
    limit = node.identifier.latency_s + 0.25 + 2.0
    assert _diagnose(node, now=start + limit - 0.5)[0] == "OK"
    level, message, _ = _diagnose(node, now=start + limit + 0.5)
    assert level == "ERROR" and "no road output for" in message
    node.destroy_node()


def test_resets_and_gaps_warn_with_the_reason(ros, drive, ridge_model_file):
    node = _node(ridge_model_file, speed_kmh=80.0)
    _feed(node, drive, range(2100))  # the rate is measured over the first 2 s
    _diagnose(node)
    _feed(node, drive, range(2100, 2200))
    _feed(node, drive, [2600])  # 0.401 s gap: bridged with 400 masked samples
    node._on_imu(
        make_imu_msg(T0_NS + int(3.6e9), drive.specific_force[0], drive.gyro[0])
    )  # 1 s gap
    level, message, _ = _diagnose(node)
    assert node.counts["resets"] == 1 and node.counts["bridged"] == 400
    assert level == "WARN" and "1 reset(s): 1.00 s gap in the input" in message
    assert "400 samples missing" in message
    node.destroy_node()


def test_stale_odometry_stops_the_road_and_says_so(ros, micro_car, ridge_model_file):
    s = DriveStream(micro_car, U, noise=0.05, seed=12, length_m=400.0)
    drive = s.next_chunk(s.total_samples)
    node = _node(ridge_model_file)
    out = _collect(node)
    for start in range(0, 6000, 20):  # 6 s with odometry at 50 Hz
        _odom(node, drive, start)
        _feed(node, drive, range(start, start + 20))
    node._flush_batch()
    assert out and _diagnose(node)[0] == "OK"
    emitted_before = node.published_points
    _feed(node, drive, range(6000, 9000))  # the odometry stops; the IMU goes on for 3 s
    node._flush_batch()
    level, message, _ = _diagnose(node)
    assert level == "WARN" and "odometry stale" in message and "no road output" in message
    # Only samples within odom_stale_s (0.5 s) of the last odometry may still have become road.
    last = max(d for e in out for d in e.distance_m)
    assert last < drive.distance_m[5980] + 0.5 * U + 0.1
    grown = node.published_points - emitted_before
    for start in range(9000, len(drive) - 20, 20):  # odometry resumes
        _odom(node, drive, start)
        _feed(node, drive, range(start, start + 20))
    node._flush_batch()
    assert node.counts["resets"] == 1  # the held stretch is a gap, never bridged with an old speed
    d = np.concatenate([e.distance_m for e in out])
    assert not np.any(
        (d > drive.distance_m[5980] + 0.5 * U + 0.1) & (d < drive.distance_m[9000] - 0.5 * U)
    )
    assert node.published_points > emitted_before + grown
    node.destroy_node()


def test_waiting_for_odometry_and_no_input_warn(ros, ridge_model_file):
    node = _node(ridge_model_file)
    level, message, _ = _diagnose(node)
    assert level == "WARN" and "waiting for odometry" in message and "no input" in message
    node.destroy_node()


def test_diagnostics_period_changes_live(ros, ridge_model_file):
    node = _node(ridge_model_file, speed_kmh=80.0)
    result = node.set_parameters([Parameter("diagnostics_period_s", value=5)])[
        0
    ]  # an integer literal
    assert result.successful
    assert (
        node.diag_timer.timer_period_ns == 5_000_000_000 and node.p["diagnostics_period_s"] == 5.0
    )
    node.destroy_node()


def _segments(node: RoadIdentifier) -> list:
    from msg_adapters import roughness_from_msg

    sent = []
    node.pub_roughness.publish = sent.append
    return sent, lambda: [s for m in sent for s in roughness_from_msg(m)[1]]


def test_roughness_segments_lie_in_the_odom_frame_and_never_span_a_hole(
    ros, micro_car, ridge_model_file
):
    s = DriveStream(micro_car, U, noise=0.05, seed=13, length_m=700.0)
    drive = s.next_chunk(s.total_samples)
    node = _node(ridge_model_file)
    out = _collect(node)
    _, segments = _segments(node)
    offset = 500.0  # odometry's x at the start of the drive
    force = drive.specific_force.copy()
    force[12_000:12_300, 2] = (
        np.nan
    )  # a 0.3 s hole (6.7 m of road): masked, left out of the profile
    for start in range(0, len(drive) - 20, 20):
        node._on_odom(
            odometry_to_msg(
                OdometrySample(
                    stamp_ns=T0_NS + int(round(drive.time_s[start] * 1e9)),
                    distance_m=offset + float(drive.distance_m[start]),
                    speed_mps=U,
                )
            )
        )
        _feed(node, drive, range(start, start + 20), force)
    node._flush_batch()
    rows = segments()
    first = min(e.distance_m[0] for e in out)
    assert rows and first > offset
    # Every segment is 100 m of odom x on the odom frame's own grid (multiples of segment_m, so
    # passes and resets share stations: road_id.roughness.streaming).
    for r in rows:
        assert r.end_m - r.start_m == pytest.approx(100.0, abs=0.2)
        assert r.start_m / 100.0 == pytest.approx(round(r.start_m / 100.0), abs=1e-3)
    # The hole lies in the profile: a segment over it is flagged (or dropped), never spliced whole.
    hole = offset + drive.distance_m[12_000]
    over = [r for r in rows if r.start_m <= hole <= r.end_m]
    d = np.concatenate([e.distance_m for e in out])
    assert not np.any(np.abs(d - hole) < 3.0)  # the identifier left the hole out
    assert all(r.level == "WARN" and "missing" in r.note for r in over)
    assert over or node.counts["segments_dropped"] > 0
    assert any(r.level == "OK" for r in rows if r.end_m < hole)
    node.destroy_node()


def test_an_off_nominal_clock_is_measured_and_used(ros, micro_car, ridge_model_file):
    """A sensor at 980 Hz on a node told 1000 Hz: resampled at 980 Hz, as offline.

    It publishes what a node told the true rate publishes. Taking the parameter instead (the
    resampler's lattice drifting across the stamps) moved this profile by up to 1.5e-4 of its
    RMS, and a rate far off it is refused (below).
    """
    rate = 980.0
    s = DriveStream(micro_car, U, rate_hz=rate, noise=0.05, seed=13, length_m=250.0)
    c = s.next_chunk(s.total_samples)
    told, right = (
        _node(ridge_model_file, speed_kmh=80.0),
        _node(ridge_model_file, speed_kmh=80.0, input_rate_hz=rate),
    )
    out_told, out_right = _collect(told), _collect(right)
    for node in (told, right):
        _feed(node, c, range(len(c)))
        node._flush_batch()
    assert told.rate_gate.rate_hz == pytest.approx(rate, rel=1e-6)
    assert told.converter.resampler.rate_hz == right.converter.resampler.rate_hz
    level, message, values = _diagnose(told)
    assert level == "OK" and float(values["measured_input_rate_hz"]) == pytest.approx(rate)
    a = {round(d, 3): z for e in out_told for d, z in zip(e.distance_m, e.avg_m)}
    b = {round(d, 3): z for e in out_right for d, z in zip(e.distance_m, e.avg_m)}
    both = sorted(set(a) & set(b))
    assert len(both) > 1500
    diff = np.array([a[d] - b[d] for d in both])
    assert np.max(np.abs(diff)) <= 1e-6 * np.std([b[d] for d in both])
    told.destroy_node()
    right.destroy_node()


def test_a_rate_far_off_the_parameter_is_refused_with_both_rates(ros, drive, ridge_model_file):
    node = _node(ridge_model_file, speed_kmh=80.0, input_rate_hz=400.0)  # the sensor: 1 kHz
    out = _collect(node)
    _feed(node, drive, range(len(drive)))
    node._flush_batch()
    level, message, _ = _diagnose(node)
    assert level == "ERROR" and "1000.0 Hz (measured from its stamps)" in message
    assert "input_rate_hz = 400 Hz" in message
    assert not out and node.counts["refused"] == len(drive)
    node.destroy_node()
