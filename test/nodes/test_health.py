"""Diagnostic rules on their own: counters per period, levels and reasons (no rclpy)."""

from __future__ import annotations

from road_id.nodes.common.health import (
    CounterWindow,
    IdentifierHealth,
    identifier_status,
    simulator_status,
)


def test_counter_window_counts_per_period_and_survives_a_restart():
    w = CounterWindow({"received": 0}, 0.0)
    assert w.advance({"received": 12_000}, 2.0) == (
        {"received": 12_000},
        2.0,
    )  # 6 kHz: no saturation
    assert w.advance({"received": 12_500}, 3.0) == ({"received": 500}, 1.0)
    assert w.advance({"received": 40}, 4.0) == ({"received": 40}, 1.0)  # counters restarted


def test_every_reason_is_named_worst_level_first():
    h = IdentifierHealth(
        window_s=1.0,
        counts={"received": 1000, "invalid": 50, "errors": 1, "resets": 1},
        odometry_age_s=2.0,
        since_output_s=9.0,
        output_limit_s=4.0,
        last_error="E!",
        last_reset="1.00 s gap in the input",
    )
    level, message = identifier_status(h)
    assert level == "ERROR" and message.startswith("no road output for 9.0 s")
    for part in (
        "1 identification error(s) in 1.0 s: E!",
        "odometry stale",
        "50 of 1000 samples rejected",
        "1 reset(s): 1.00 s gap in the input",
    ):
        assert part in message


def test_ok_only_when_nothing_is_wrong():
    ok = IdentifierHealth(
        window_s=1.0,
        counts={"received": 1000, "invalid": 5},
        odometry_age_s=0.01,
        since_output_s=1.0,
        output_limit_s=4.0,
    )
    assert identifier_status(ok) == ("OK", "identifying")  # 0.5 % NaN: below the 1 % share


def test_simulator_lag():
    assert simulator_status(0.65, 1.0, 3.5)[0] == "WARN"
    assert "0.65x" in simulator_status(0.65, 1.0, 3.5)[1]
    assert simulator_status(1.0, 1.0, 0.01) == ("OK", "publishing at 1.00x real time")
    assert simulator_status(0.5, 1.0, 9.0, finished=True) == (
        "WARN",
        "drive finished at 0.50x real time overall (requested 1x), "
        "9.00 s behind schedule at the end",
    )
    assert simulator_status(1.0, 1.0, 0.01, finished=True)[0] == "OK"


def test_stale_gps_fixes_warn_only_once_fixes_came():
    base = dict(window_s=1.0, counts={"received": 1000}, since_output_s=1.0, output_limit_s=4.0)
    level, message = identifier_status(IdentifierHealth(**base, fix_age_s=4.2, fix_stale_s=3.0))
    assert level == "WARN" and message.startswith("GPS fixes stale: newest is 4.2 s older")
    fresh = IdentifierHealth(**base, fix_age_s=0.1, fix_stale_s=3.0)
    assert identifier_status(fresh) == ("OK", "identifying")
    never = IdentifierHealth(**base, fix_age_s=None)  # no fix ever: none expected
    assert identifier_status(never) == ("OK", "identifying")


def test_tyres_off_the_road_warn_and_a_smooth_road_is_ok():
    calm = IdentifierHealth(window_s=1.0, counts={"received": 1000}, lift_off=0.01)
    assert identifier_status(calm) == ("OK", "identifying")
    rough = IdentifierHealth(window_s=1.0, counts={"received": 1000}, lift_off=0.3)
    level, message = identifier_status(rough)
    assert level == "WARN"
    assert "a tyre probably off the road on 30 % of the latest stretch" in message
