"""sensor_msgs/NavSatFix <-> numpy."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("sensor_msgs.msg")

from sensor_msgs.msg import NavSatStatus  # noqa: E402

from msg_adapters.navsatfix import fix_to_msg, fixes_from_msgs  # noqa: E402


def test_round_trip_sorted_and_invalid_fixes_dropped():
    msgs = [
        fix_to_msg(2_000_000_000, 47.5, 8.5, horizontal_sigma_m=3.0),
        fix_to_msg(1_000_000_000, 47.4, 8.4, alt_m=410.0),
    ]
    lost = fix_to_msg(3_000_000_000, 47.6, 8.6)
    lost.status.status = NavSatStatus.STATUS_NO_FIX
    batch = fixes_from_msgs(msgs + [lost])
    assert len(batch) == 2
    assert batch.stamp_ns.tolist() == [1_000_000_000, 2_000_000_000]
    assert batch.lat_deg.tolist() == [47.4, 47.5] and batch.lon_deg.tolist() == [8.4, 8.5]
    assert batch.alt_m[0] == 410.0 and np.isnan(batch.alt_m[1])
    assert np.isnan(batch.horizontal_sigma_m[0]) and batch.horizontal_sigma_m[1] == 3.0
    assert msgs[0].header.frame_id == "gps"
    assert len(fixes_from_msgs([])) == 0


def test_bad_positions_are_refused():
    with pytest.raises(ValueError, match="out of range"):
        fix_to_msg(0, 91.0, 8.0)
    with pytest.raises(ValueError):
        fix_to_msg(0, float("nan"), 8.0)


def test_known_noise_is_a_known_diagonal_covariance():
    from sensor_msgs.msg import NavSatFix

    msg = fix_to_msg(0, 47.5, 8.5, horizontal_sigma_m=2.0, covariance_known=True)
    assert msg.position_covariance_type == NavSatFix.COVARIANCE_TYPE_DIAGONAL_KNOWN
    assert list(msg.position_covariance)[:5] == [4.0, 0.0, 0.0, 0.0, 4.0]
    assert fixes_from_msgs([msg]).horizontal_sigma_m[0] == 2.0
