"""The MJCF text of the car on a four-poster rig, built from a vehicle's physical parameters.

The model itself (bodies, joints, tyre tendons and the soft horizontal hold) is described in
:mod:`road_id.model.multibody`, which loads this text into MuJoCo and drives it.
"""

from __future__ import annotations

import math

import numpy as np

from road_id.model.simulation import GRAVITY_MPS2
from road_id.model.vehicle import Vehicle

TYRE_MODELS = ("point", "lift_off")
INTEGRATORS = ("RK4", "implicitfast")
CORNER_TAGS = ("fl", "fr", "rl", "rr")

TYRE_FREE_RADIUS_M = 0.30  # wheel-centre height above the road with the tyre unloaded
CENTROID_ABOVE_WHEELS_M = 0.25  # body centroid above the wheel centres with the springs unloaded
UNSPRUNG_INERTIA_KGM2 = 1e-6  # point-like unsprung masses, as in the 7-DOF model
RESTRAINT_HZ = 1.0  # soft x / y / yaw hold of the body
RESTRAINT_ARM_M = 1000.0  # anchor distance: the hold tendons stay horizontal to ~1e-4 rad
POST_DEPTH_M = 10.0  # tyre tendons end this far below the road, so their length never nears 0
DEFAULT_MAX_TIMESTEP_S = 5e-4


# --------------------------------------------------------------------------- model
def _corner_positions(vehicle: Vehicle) -> np.ndarray:
    """Wheel-centre (x, y) in the body frame (m), FL FR RL RR: front at +a, left at +L/2."""
    half = vehicle.track_m / 2.0
    return np.array(
        [[vehicle.a_m, half], [vehicle.a_m, -half], [-vehicle.b_m, half], [-vehicle.b_m, -half]]
    )


def build_mjcf(
    vehicle: Vehicle,
    *,
    tyre_model: str = "point",
    timestep_s: float = DEFAULT_MAX_TIMESTEP_S,
    integrator: str = "RK4",
    centroid_above_wheels_m: float = CENTROID_ABOVE_WHEELS_M,
) -> str:
    """Return the MJCF text of the car on its four-poster rig, from the vehicle's parameters.

    The reference pose (qpos0) is the unloaded one: posts at height 0, tyres just touching
    (wheel centres at ``TYRE_FREE_RADIUS_M``), suspension springs at their free length, the body
    centroid ``centroid_above_wheels_m`` above the wheel centres (it sinks by the spring sag at
    rest).
    """
    if tyre_model not in TYRE_MODELS:
        raise ValueError(f"unknown tyre_model {tyre_model!r}; use one of {', '.join(TYRE_MODELS)}")
    if integrator not in INTEGRATORS:
        raise ValueError(f"unknown integrator {integrator!r}; use one of {', '.join(INTEGRATORS)}")
    if not timestep_s > 0:
        raise ValueError(f"timestep must be > 0 s, got {timestep_s}")
    if not math.isfinite(centroid_above_wheels_m):
        raise ValueError(f"centroid_above_wheels_m must be finite, got {centroid_above_wheels_m}")
    g = GRAVITY_MPS2
    r0 = TYRE_FREE_RADIUS_M
    h = centroid_above_wheels_m
    z_body = r0 + h
    corners = _corner_positions(vehicle)
    total_mass = vehicle.mass_kg + sum(c.unsprung_mass_kg for c in vehicle.corners)
    omega = 2.0 * math.pi * RESTRAINT_HZ
    k_hold = total_mass * omega**2
    c_hold = 2.0 * total_mass * omega
    yaw_inertia = vehicle.roll_inertia_kgm2 + vehicle.pitch_inertia_kgm2
    half = vehicle.track_m / 2.0
    D = RESTRAINT_ARM_M
    P = POST_DEPTH_M

    def f(x: float) -> str:
        return repr(float(x))

    unsprung_inertia = " ".join([f(UNSPRUNG_INERTIA_KGM2)] * 3)
    body_inertia = (
        f"{f(vehicle.roll_inertia_kgm2)} {f(vehicle.pitch_inertia_kgm2)} {f(yaw_inertia)}"
    )

    wheels, posts, tyres, actuators, wheel_sensors = [], [], [], [], []
    for tag, (x, y), corner in zip(CORNER_TAGS, corners, vehicle.corners):
        k, c = corner.tyre_stiffness_n_per_m, corner.tyre_damping_ns_per_m
        wheels.append(
            f'      <body name="wheel_{tag}" pos="{f(x)} {f(y)} {f(-h)}">\n'
            f'        <joint name="susp_{tag}" type="slide" axis="0 0 1" springref="0"'
            f' stiffness="{f(corner.spring_stiffness_n_per_m)}"'
            f' damping="{f(corner.damper_ns_per_m)}"/>\n'
            f'        <inertial pos="0 0 0" mass="{f(corner.unsprung_mass_kg)}"'
            f' diaginertia="{unsprung_inertia}"/>\n'
            f'        <site name="wheel_{tag}"/>\n'
            f"      </body>"
        )
        posts.append(
            f'    <body name="post_{tag}" mocap="true" pos="{f(x)} {f(y)} 0">'
            f'<site name="post_{tag}" pos="0 0 {f(-P)}"/></body>'
        )
        tyres.append(
            f'    <spatial name="tyre_{tag}">'
            f'<site site="post_{tag}"/><site site="wheel_{tag}"/></spatial>'
        )
        # Tyre deflection r0 - (L - P) with L the tendon length from the post's deep end:
        # F = ctrl + k (r0 + P) - k L - c L'; ctrl carries c q' (the post's own rate).
        limit = ' forcelimited="true" forcerange="0 1e12"' if tyre_model == "lift_off" else ""
        actuators.append(
            f'    <general name="tyre_{tag}" tendon="tyre_{tag}" gainprm="1" biastype="affine"'
            f' biasprm="{f(k * (r0 + P))} {f(-k)} {f(-c)}"{limit}/>'
        )
        wheel_sensors.append(
            f'    <framepos name="wheel_pos_{tag}" objtype="site" objname="wheel_{tag}"/>\n'
            f'    <framelinvel name="wheel_vel_{tag}" objtype="site" objname="wheel_{tag}"/>'
        )
    imu = " ".join(f(v) for v in vehicle.imu_position_m)
    return f"""<mujoco model="road_id_{vehicle.name}_four_poster">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{f(timestep_s)}" integrator="{integrator}" gravity="0 0 {f(-g)}">
    <flag contact="disable"/>
  </option>
  <worldbody>
    <site name="anchor_x_left" pos="{f(-D)} {f(half)} {f(z_body)}"/>
    <site name="anchor_x_right" pos="{f(-D)} {f(-half)} {f(z_body)}"/>
    <site name="anchor_y" pos="0 {f(-D)} {f(z_body)}"/>
{chr(10).join(posts)}
    <body name="body" pos="0 0 {f(z_body)}">
      <freejoint name="body"/>
      <inertial pos="0 0 0" mass="{f(vehicle.mass_kg)}"
                diaginertia="{body_inertia}"/>
      <site name="centroid"/>
      <site name="imu" pos="{imu}"/>
      <site name="hold_left" pos="0 {f(half)} 0"/>
      <site name="hold_right" pos="0 {f(-half)} 0"/>
{chr(10).join(wheels)}
    </body>
  </worldbody>
  <tendon>
{chr(10).join(tyres)}
    <spatial name="hold_x_left" stiffness="{f(k_hold / 2)}" damping="{f(c_hold / 2)}">
      <site site="anchor_x_left"/><site site="hold_left"/></spatial>
    <spatial name="hold_x_right" stiffness="{f(k_hold / 2)}" damping="{f(c_hold / 2)}">
      <site site="anchor_x_right"/><site site="hold_right"/></spatial>
    <spatial name="hold_y" stiffness="{f(k_hold)}" damping="{f(c_hold)}">
      <site site="anchor_y"/><site site="centroid"/></spatial>
  </tendon>
  <actuator>
{chr(10).join(actuators)}
  </actuator>
  <sensor>
    <accelerometer name="imu_accel" site="imu"/>
    <gyro name="imu_gyro" site="imu"/>
{chr(10).join(wheel_sensors)}
  </sensor>
</mujoco>
"""
