# The micro car of the paper (section 5): the default vehicle of road_id.
# SI units throughout. Frames REP 103: x forward, y left, z up; roll about +x
# (positive lifts the left side), pitch about +y (positive lowers the nose).
name: micro_car
body:
  mass_kg: 920.0               # m, sprung mass
  roll_inertia_kgm2: 239.0     # I_x, about the centroid's longitudinal axis
  pitch_inertia_kgm2: 948.0    # I_y, about the centroid's lateral axis
geometry:
  front_axle_to_centroid_m: 1.109  # a
  rear_axle_to_centroid_m: 1.09    # b
  track_width_m: 1.22              # L, left to right tyre
# Paper names per corner: tyre k1/c1 (FL), k3/c3 (FR), k5/c5 (RL), k7/c7 (RR);
# suspension k2/c2 (FL), k4/c4 (FR), k6/c6 (RL), k8/c8 (RR).
corners:
  front_left:
    unsprung_mass_kg: 25.0              # m1
    tyre_stiffness_n_per_m: 147000.0    # k1
    tyre_damping_ns_per_m: 40.0         # c1
    spring_stiffness_n_per_m: 16700.0   # k2
    damper_ns_per_m: 2845.0             # c2
  front_right:
    unsprung_mass_kg: 25.0              # m2
    tyre_stiffness_n_per_m: 147000.0    # k3
    tyre_damping_ns_per_m: 40.0         # c3
    spring_stiffness_n_per_m: 16700.0   # k4
    damper_ns_per_m: 2845.0             # c4
  rear_left:
    unsprung_mass_kg: 25.0              # m3
    tyre_stiffness_n_per_m: 147000.0    # k5
    tyre_damping_ns_per_m: 40.0         # c5
    spring_stiffness_n_per_m: 21100.0   # k6
    damper_ns_per_m: 3340.0             # c6
  rear_right:
    unsprung_mass_kg: 25.0              # m4
    tyre_stiffness_n_per_m: 147000.0    # k7
    tyre_damping_ns_per_m: 40.0         # c7
    spring_stiffness_n_per_m: 21100.0   # k8
    damper_ns_per_m: 3340.0             # c8
imu:
  # Accelerometer/gyro mounting point relative to the body centroid, body frame (m).
  position_m: [0.0, 0.0, 0.0]
  # Mounting rotation of the sensor frame relative to the body (roll, pitch, yaw about the
  # body's fixed x, y, z axes, rad; REP 103): v_body = Rz(yaw) Ry(pitch) Rx(roll) v_sensor.
  orientation_rpy_rad: [0.0, 0.0, 0.0]
  # Cut-off (Hz) of the IMU's own anti-alias low-pass, a 4th-order Butterworth (most MEMS parts
  # filter before they output; the kalman smoother models it). Leave it out for an IMU that
  # samples without one.
  # lowpass_hz: 40.0
