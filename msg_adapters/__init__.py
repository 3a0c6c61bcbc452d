"""ROS 2 messages <-> numpy for road_id, and nothing else.

Pure conversions between rclpy-generated message classes and numpy arrays or small
frozen dataclasses; serialization stays rclpy's job. Importing this package needs no
ROS context (no ``rclpy.init``). Stamps are int nanoseconds, units SI, frames REP 103/105.

Modules: :mod:`~msg_adapters.time`, :mod:`~msg_adapters.clock`, :mod:`~msg_adapters.imu`,
:mod:`~msg_adapters.accel`, :mod:`~msg_adapters.odometry`, :mod:`~msg_adapters.profile_cloud`,
:mod:`~msg_adapters.diagnostics`, :mod:`~msg_adapters.roughness`.
"""

from msg_adapters.accel import (
    DEFAULT_BODY_FRAME,
    AccelSample,
    accel_batch_from_msgs,
    accel_from_msg,
    accel_to_msg,
    body_accel_from_msg,
    body_accel_msg,
)
from msg_adapters.clock import clock_msg, clock_to_ns
from msg_adapters.diagnostics import (
    LEVELS,
    StatusSpec,
    diagnostic_array,
    diagnostic_statuses,
    diagnostic_values,
    format_value,
    level_byte,
    level_name,
    status_msg,
)
from msg_adapters.imu import (
    DEFAULT_IMU_FRAME,
    NO_ESTIMATE,
    STANDARD_GRAVITY_MPS2,
    ImuSample,
    diagonal_covariance,
    imu_batch_from_msgs,
    imu_from_msg,
    imu_to_msg,
    make_imu_msg,
)
from msg_adapters.odometry import (
    DEFAULT_CHILD_FRAME,
    DEFAULT_ODOM_FRAME,
    OdometrySample,
    odometry_from_msg,
    odometry_to_msg,
    speed_from_odometry,
)
from msg_adapters.profile_cloud import (
    DEFAULT_PROFILE_FRAME,
    FIELD_NAMES,
    POINT_STEP,
    PROFILE_DTYPE,
    ProfileSegment,
    cloud_to_profile,
    profile_fields,
    profile_to_cloud,
    segment_to_cloud,
)
from msg_adapters.roughness import (
    ISO_CLASSES,
    ROUGHNESS_PREFIX,
    TRACKS,
    RoughnessSegment,
    roughness_from_msg,
    roughness_to_msg,
)
from msg_adapters.time import (
    NS_PER_S,
    duration_from_ns,
    from_ns,
    from_sec,
    header_stamp_ns,
    make_header,
    to_ns,
    to_sec,
)

__all__ = [
    # time / clock
    "NS_PER_S",
    "to_ns",
    "from_ns",
    "to_sec",
    "from_sec",
    "duration_from_ns",
    "make_header",
    "header_stamp_ns",
    "clock_msg",
    "clock_to_ns",
    # imu
    "DEFAULT_IMU_FRAME",
    "NO_ESTIMATE",
    "STANDARD_GRAVITY_MPS2",
    "ImuSample",
    "diagonal_covariance",
    "make_imu_msg",
    "imu_to_msg",
    "imu_from_msg",
    "imu_batch_from_msgs",
    # accel
    "DEFAULT_BODY_FRAME",
    "AccelSample",
    "accel_to_msg",
    "accel_from_msg",
    "body_accel_msg",
    "body_accel_from_msg",
    "accel_batch_from_msgs",
    # odometry
    "DEFAULT_ODOM_FRAME",
    "DEFAULT_CHILD_FRAME",
    "OdometrySample",
    "odometry_to_msg",
    "odometry_from_msg",
    "speed_from_odometry",
    # profile cloud
    "DEFAULT_PROFILE_FRAME",
    "FIELD_NAMES",
    "POINT_STEP",
    "PROFILE_DTYPE",
    "ProfileSegment",
    "profile_fields",
    "profile_to_cloud",
    "segment_to_cloud",
    "cloud_to_profile",
    # diagnostics / roughness
    "LEVELS",
    "StatusSpec",
    "format_value",
    "level_byte",
    "level_name",
    "status_msg",
    "diagnostic_array",
    "diagnostic_values",
    "diagnostic_statuses",
    "ROUGHNESS_PREFIX",
    "TRACKS",
    "ISO_CLASSES",
    "RoughnessSegment",
    "roughness_to_msg",
    "roughness_from_msg",
]
