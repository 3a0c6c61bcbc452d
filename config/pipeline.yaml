# Parameters of the road_id pipeline (ros2 launch road_id pipeline.launch.py, or --params-file).
vehicle_simulator:
  ros__parameters:
    vehicle_file: ""          # '' = the paper's micro car (share/road_id/config/vehicles/micro_car.yaml)
    road_class: "C"           # ISO 8608 A-H (geometric-mean level)
    gd_n0_m3: 0.0             # > 0 overrides road_class (m^3)
    road_csv: ""              # a measured profile CSV instead of a generated road
    seed: 0
    speed_kmh: 80.0
    length_m: 2000.0          # 0 = drive until stopped
    imu_rate_hz: 1000.0
    noise: 0.05               # white noise, fraction of each channel's RMS
    time_scale: 1.0           # 1 = real time
    publish_clock: false      # true: publish /clock for use_sim_time consumers
    wait_for_subscribers: 2   # identifier + recorder
    qos_reliability: "reliable"  # 'best_effort' is plain sensor-data QoS; reliable lets the recorder keep every sample
    diagnostics_period_s: 1.0 # /diagnostics: WARN when publishing falls behind the schedule
    route: "default"          # the packaged 5 km route (or a GeoJSON file; "" = no GPS): publishes fix
    gps_rate_hz: 10.0
road_identifier:
  ros__parameters:
    input: "imu"              # 'imu' (imu/data_raw) or 'accel' (body/accel)
    method: "grnn-smoother"   # grnn-smoother (default) | grnn | grnn-lowlatency | ridge | kalman | grnn-window | grnn-paper
    model_file: ""            # '' = packaged default model (trained on first use)
    use_roll: false
    speed_kmh: 0.0            # > 0: fixed speed instead of odom
    input_rate_hz: 1000.0
    segment_m: 100.0
    odom_stale_s: 0.5         # odometry older than this (vs the IMU) is stale: no road on an old speed
    fix_gap_s: 3.0            # fixes further apart are a GPS outage: no segment coordinates across it
    route: "default"          # the route the simulator drives: positions snapped onto it, with route_m
    diagnostics_period_s: 1.0
    qos_reliability: "reliable"  # matches the simulator above; use best_effort for a sensor-data IMU driver
bag_recorder:
  ros__parameters:
    output: ""                # '' = bags/road_id_<UTC time>
    compression: "none"       # or zstd
    max_duration_s: 0.0
    max_size_mb: 0.0
