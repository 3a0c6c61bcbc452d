"""The ``road_identifier`` node's parameters: descriptors, ranges, what may change live."""

from __future__ import annotations

from road_id.fleet.positions import DEFAULT_WINDOW_M
from road_id.identification import registry
from road_id.identification.calibrating_stream import FOLLOW_THE_CAR
from road_id.nodes.common.parameters import ParamSpec
from road_id.plausibility import DEFAULT_RANGE

SPECS: dict[str, ParamSpec] = {
    "input": ParamSpec(
        "imu", "'imu' (imu/data_raw) or 'accel' (body/accel)", choices=("imu", "accel")
    ),
    "method": ParamSpec(registry.DEFAULT, "identification method", choices=registry.names()),
    "model_file": ParamSpec(
        "", "trained model (.npz); '' = the packaged default model for the vehicle"
    ),
    "vehicle_file": ParamSpec("", "vehicle YAML; '' = the paper's micro car"),
    "use_roll": ParamSpec(False, "identify both tracks (needs gyro x or angular.x)"),
    "speed_kmh": ParamSpec(
        0.0,
        "> 0: fixed forward speed in km/h instead of odometry (changes live "
        "between fixed speeds; switching to odometry needs a restart)",
        low=0.0,
        high=500.0,
        live=True,
    ),
    "input_rate_hz": ParamSpec(1000.0, "nominal input sample rate, Hz", low=1.0, high=100_000.0),
    "update_period_s": ParamSpec(
        0.25, "sliding-window update period, s", low=0.0, low_open=True, high=60.0, live=True
    ),
    "segment_m": ParamSpec(100.0, "roughness segment length, m", low=0.0, low_open=True),
    # Gd(n0) is fitted inside the estimate's pass band: its 0.5 m and 30 m edges are attenuated.
    "iso_fit_band_m": ParamSpec(
        [1.0, 20.0], "[shortest, longest] wavelength of the Gd(n0) fit, m", low=0.0, low_open=True
    ),
    "max_gap_s": ParamSpec(
        0.5,
        "longest stamp gap bridged with masked samples; longer resets, s",
        low=0.0,
        low_open=True,
        live=True,
    ),
    "idle_flush_s": ParamSpec(
        5.0,
        "no input for this long (wall clock, s): publish the road held and start a new record "
        "with the next sample; 0 never",
        low=0.0,
        live=True,
    ),
    "odom_timeout_s": ParamSpec(
        5.0,
        "how long IMU samples wait for odometry before they are dropped, s",
        low=0.0,
        low_open=True,
        live=True,
    ),
    "odom_stale_s": ParamSpec(
        0.5,
        "odometry older than this (vs the IMU stamp) is stale: no road on it, s",
        low=0.0,
        low_open=True,
        live=True,
    ),
    "output_margin_s": ParamSpec(
        2.0, "ERROR when no road comes for latency + update period + this, s", low=0.0, live=True
    ),
    "accel_range_mps2": ParamSpec(
        DEFAULT_RANGE.accel_mps2,
        "accelerometer full scale: beyond it a sample is implausible and masked, m/s^2",
        low=0.0,
        low_open=True,
        live=True,
    ),
    "gyro_range_radps": ParamSpec(
        DEFAULT_RANGE.gyro_radps,
        "gyro full scale (input 'imu'), rad/s",
        low=0.0,
        low_open=True,
        live=True,
    ),
    "angular_accel_range_radps2": ParamSpec(
        DEFAULT_RANGE.angular_accel_radps2,
        "angular acceleration bound (input 'accel'), rad/s^2",
        low=0.0,
        low_open=True,
        live=True,
    ),
    "rejected_share_warn": ParamSpec(
        0.01,
        "WARN when rejected samples exceed this share of those received in a diagnostics period",
        low=0.0,
        high=1.0,
        live=True,
    ),
    "diagnostics_period_s": ParamSpec(
        1.0, "period of /diagnostics, s", low=0.0, low_open=True, high=3600.0, live=True
    ),
    "qos_depth": ParamSpec(1000, "input history depth", low=1, high=1_000_000),
    "qos_reliability": ParamSpec(
        "best_effort",
        "input QoS: best_effort matches any publisher; reliable needs reliable ones",
        choices=("best_effort", "reliable"),
    ),
    "frame_id": ParamSpec("odom", "frame_id of road/profile", live=True),
    "fix_gap_s": ParamSpec(
        3.0,
        "fixes further apart than this are a GPS outage: no segment coordinates across it, "
        "and /diagnostics WARNs when the newest fix is this much older than the input, s",
        low=0.0,
        low_open=True,
    ),
    "route": ParamSpec(
        "",
        "route driven, for road/profile's route_m and snapping the position onto it: 'default' "
        "(the packaged route) or a GeoJSON LineString file; '' = no route",
    ),
    "position_method": ParamSpec(
        "auto",
        "how fixes and odometry place the road: 'raw' (between two fixes), 'local' (local fit "
        "over position_window_m: the fixes' white error removed), 'route' (snapped onto the "
        "route), 'auto' (route with a route, else local)",
        choices=("auto", "raw", "local", "route"),
    ),
    "position_window_m": ParamSpec(
        DEFAULT_WINDOW_M,
        "half-width of the 'local' fit of position against odometry distance, m",
        low=0.0,
        low_open=True,
    ),
    # Online calibration (docs/calibration.md section 7); read at start-up.
    "calibrate": ParamSpec(
        False,
        "re-estimate the car (mass, dampers, tyres) while identifying and switch to the fitted "
        "car once converged (kalman, grnn-smoother)",
    ),
    "calibration_window_m": ParamSpec(
        4000.0, "road the online calibration fits on (sliding window), m", low=1000.0
    ),
    "calibration_refit_m": ParamSpec(
        250.0, "new road between two refits of the online calibration, m", low=0.0, low_open=True
    ),
    "calibration_standstill_s": ParamSpec(
        60.0,
        "a standstill this long restarts the calibration (the load may have changed); the car "
        "in use is kept until a new fit converges, s",
        low=0.0,
        low_open=True,
    ),
}


# Read-only overrides of the vehicle YAML's IMU pose; not set (the default) = the YAML's.
POSE_SPECS: dict[str, ParamSpec] = {
    "imu_position_m": ParamSpec(
        [], "IMU position [x, y, z] from the body centroid (REP 103 body axes), m; unset = YAML"
    ),
    "imu_orientation_rpy_rad": ParamSpec(
        [], "IMU mounting rotation [roll, pitch, yaw] relative to the body, rad; unset = YAML"
    ),
}


def check_combination(p: dict[str, object]) -> str | None:
    """Return why the (individually valid) parameters do not fit together, or None."""
    band = p["iso_fit_band_m"]
    if len(band) != 2 or not band[0] < band[1]:
        return "iso_fit_band_m must be [shortest, longest] wavelength in m, 0 < shortest < longest"
    if p["position_method"] == "route" and not p["route"]:
        return "position_method 'route' needs a route"
    if p["calibrate"] and not p["model_file"] and p["method"] not in FOLLOW_THE_CAR:
        methods = ", ".join(FOLLOW_THE_CAR)
        return (
            f"calibrate:=true needs a method with a model of the car ({methods}); "
            f"{p['method']} is learned end to end and cannot follow the car"
        )
    return None
