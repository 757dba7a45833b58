"""The only module of quad_attitude that knows both numpy/core types and ROS messages.

Messages carry quaternions as (x, y, z, w) of base_link (FLU) in map (ENU); the cores use
rotation matrices (body -> world), ZYX Euler angles and w-first quaternions
(quad_common.rotations) in the same frames, so no axis change happens here, only
representation changes.
"""
import math

from geometry_msgs.msg import Quaternion, Vector3
import numpy as np
from quad_common import rotations
from quad_interfaces.msg import ControllerStatus, MotorCommand
from sensor_msgs.msg import Imu

from . import dcm


def vec3(v: Vector3) -> tuple:
    return (v.x, v.y, v.z)


def gyro_known(msg: Imu) -> bool:
    """False when the sample carries no gyro (REP-145: angular_velocity_covariance[0] = -1)."""
    return msg.angular_velocity_covariance[0] != -1.0


def to_vector3(v) -> Vector3:
    return Vector3(x=float(v[0]), y=float(v[1]), z=float(v[2]))


def quat_wxyz(q: Quaternion) -> np.ndarray:
    """w-first quaternion of a message quaternion (not normalised)."""
    return rotations.from_xyzw((q.x, q.y, q.z, q.w))


def to_quaternion(q_wxyz) -> Quaternion:
    """Message quaternion of a w-first quaternion."""
    x, y, z, w = rotations.to_xyzw(q_wxyz)
    return Quaternion(x=float(x), y=float(y), z=float(z), w=float(w))


def quat_to_euler(q: Quaternion) -> tuple:
    """ZYX (roll, pitch, yaw) [rad] of a message quaternion; ValueError if not finite or of
    zero norm (it is normalised otherwise)."""
    q = quat_wxyz(q)
    n = float(np.linalg.norm(q))
    if not np.all(np.isfinite(q)) or n < 1e-6:
        raise ValueError('quaternion is not finite or has zero norm')
    return tuple(float(a) for a in rotations.to_euler_rpy(q / n))


def imu_estimate_msg(src: Imu, state: dcm.DcmState, orientation_cov) -> Imu:
    """/imu/data message for one processed /imu/data_raw sample (REP-145).

    Same header as the input; orientation from the DCM, angular velocity = drift-corrected
    gyro, linear acceleration and its covariance passed through.
    """
    out = Imu()
    out.header = src.header
    out.orientation = to_quaternion(rotations.from_rotation(dcm.matrix(state)))
    out.orientation_covariance = [float(c) for c in orientation_cov]
    out.angular_velocity = to_vector3(state.omega)
    out.angular_velocity_covariance = src.angular_velocity_covariance
    out.linear_acceleration = src.linear_acceleration
    out.linear_acceleration_covariance = src.linear_acceleration_covariance
    return out


def motor_command_msg(header, pwm_us, armed: bool) -> MotorCommand:
    msg = MotorCommand()
    msg.header.stamp = header.stamp
    msg.header.frame_id = 'base_link'
    msg.pwm_us = [int(p) for p in pwm_us]
    msg.armed = bool(armed)
    return msg


def controller_status_msg(stamp, requested: int, active: int, vision_stale: bool,
                          rc_failsafe: bool, armed: bool, reference, error) -> ControllerStatus:
    msg = ControllerStatus()
    msg.header.stamp = stamp
    msg.header.frame_id = 'base_link'
    msg.source_requested = int(requested)
    msg.source_active = int(active)
    msg.vision_stale = bool(vision_stale)
    msg.rc_failsafe = bool(rc_failsafe)
    msg.armed = bool(armed)
    msg.reference = to_vector3([0.0 if not math.isfinite(x) else x for x in reference])
    msg.error = to_vector3([0.0 if not math.isfinite(x) else x for x in error])
    return msg
