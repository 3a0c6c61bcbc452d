"""FixTrack: odometry distances placed between GPS fixes, never across an outage (no rclpy)."""

from __future__ import annotations

import numpy as np
import pytest

from road_id.nodes.fix_track import FixTrack

U = 20.0  # m/s


def _drive(track: FixTrack, t_fix: np.ndarray, odom_first: bool = True) -> None:
    """Odometry at 50 Hz over 0-10 s (distance 100 + U t); fixes at ``t_fix`` (lat = t)."""
    odom = np.arange(0.0, 10.0 + 1e-9, 0.02)

    def add_odometry() -> None:
        for t in odom:
            track.add_odometry(t, 100.0 + U * t)

    if odom_first:
        add_odometry()
    for t in t_fix:
        track.add_fix(t, float(t), 8.0)
    if not odom_first:
        add_odometry()


@pytest.mark.parametrize("method", ["raw", "local"])
def test_distances_between_fixes_are_interpolated_whatever_the_arrival_order(method):
    for odom_first in (True, False):
        track = FixTrack(gap_s=3.0, method=method)
        _drive(track, np.arange(0.0, 10.0 + 1e-9, 0.1), odom_first)
        lat, lon = track.position_at([100.0, 150.0, 233.0, 300.0])
        np.testing.assert_allclose(lat, [0.0, 2.5, 6.65, 10.0], atol=1e-9)  # lat = the fix time
        np.testing.assert_allclose(lon, 8.0)
        lat, _ = track.position_at([99.0, 301.0])  # before the first fix, after the last
        assert np.all(np.isnan(lat))


@pytest.mark.parametrize("method", ["raw", "local"])
def test_nothing_is_placed_across_an_outage_or_without_odometry(method):
    t_fix = np.concatenate([np.arange(0.0, 4.0, 0.1), np.arange(7.5, 10.0 + 1e-9, 0.1)])
    track = FixTrack(gap_s=3.0, method=method)  # fixes 3.6 s apart around 4-7.5 s: an outage
    _drive(track, t_fix)
    lat, _ = track.position_at([150.0, 200.0, 220.0, 260.0])  # t = 2.5, 5, 6, 8 s
    assert np.isfinite(lat[0]) and np.isnan(lat[1]) and np.isnan(lat[2]) and np.isfinite(lat[3])
    alone = FixTrack()
    for t in np.arange(0.0, 5.0, 0.1):
        alone.add_fix(t, 47.0, 8.0)
    assert np.all(np.isnan(alone.position_at([0.0, 10.0])[0]))  # no odometry: no distance
    assert np.isnan(FixTrack().position_at(0.0)[0][0]) and FixTrack().newest_fix_s is None
    with pytest.raises(ValueError, match="needs a route"):
        FixTrack(method="route")


@pytest.mark.parametrize("method", ["raw", "local"])
def test_an_odometry_jump_is_not_driving_and_the_latest_pass_wins(method):
    track = FixTrack(method=method)
    for t in np.arange(0.0, 4.0 + 1e-9, 0.02):
        track.add_odometry(t, U * t if t < 2.0 else 1000.0 + U * (t - 2.0))  # reset at 2 s
    for t in np.arange(0.0, 4.0 + 1e-9, 0.1):
        track.add_fix(t, float(t), 8.0)
    lat, _ = track.position_at([500.0, 20.0, 1020.0])
    assert np.isnan(lat[0])  # inside the jump: no fix pair drove it
    np.testing.assert_allclose(lat[1:], [1.0, 3.0], atol=1e-9)
    again = FixTrack(
        method=method
    )  # back and forth over 0-20 m: the newer pass places the distance
    for t in np.arange(0.0, 2.0 + 1e-9, 0.02):
        again.add_odometry(t, 20.0 - abs(U * (t - 1.0)))
    for t in np.arange(0.0, 2.0 + 1e-9, 0.1):
        again.add_fix(t, float(t), 8.0)
    np.testing.assert_allclose(again.position_at(10.0)[0], [1.5], atol=1e-9)


def test_history_is_bounded_to_keep_s_without_lookups():
    track = FixTrack(keep_s=10.0)
    for t in np.arange(0.0, 1000.0, 0.02):  # 50 000 odometry samples, 10 000 fixes, no lookup
        track.add_odometry(t, U * t)
        if abs(t * 10 - round(t * 10)) < 1e-6:
            track.add_fix(t, 47.0, 8.0)
    assert len(track._odom.array) + len(track._odom.pending) < 4096 + 10 * 50 + 1
    assert track.newest_fix_s == pytest.approx(999.9) and track.received == 10_000
    lat, _ = track.position_at([U * 995.0, U * 900.0])  # 900 s: older than keep_s, dropped
    assert np.isfinite(lat[0]) and np.isnan(lat[1])
