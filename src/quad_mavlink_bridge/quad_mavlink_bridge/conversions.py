"""Frame and unit conversions between MAVLink (ArduPilot) and the ROS contract.

MAVLink / ArduPilot conventions:
  * world frame NED (x north, y east, z down), body frame FRD (x forward, y right, z down);
  * attitude quaternions are w-first and rotate FRD body vectors into NED;
  * ATTITUDE gives Z-Y-X Euler angles (yaw, then pitch, then roll) of FRD in NED;
  * SCALED_IMU / RAW_IMU (ArduPilot fills both with scaled values) give specific force in
    milli-g, angular rate in mrad/s, magnetic field in milligauss, all in FRD;
  * SCALED_PRESSURE gives absolute pressure in hPa.

ROS contract (REP-103): world 'map' ENU, body 'base_link' FLU, quaternions x, y, z, w in
messages (this module returns them x, y, z, w too, so they go straight into a message).

The two frame changes are proper rotations (determinant +1):
  ENU <- NED:  (x, y, z) -> (y, x, -z)      180 deg about (1, 1, 0)/sqrt(2)
  FLU <- FRD:  (x, y, z) -> (x, -y, -z)     180 deg about x
so q_ENU_FLU = q_ENU_NED * q_NED_FRD * q_FRD_FLU.

The quaternion and Euler mathematics is quad_common.rotations (Hamilton, w-first, the same
Z-Y-X Euler set as ATTITUDE); this module only adds the two frame changes and turns
quaternions into x, y, z, w where they go into a message.

This is the only module of the package that knows both numpy and ROS messages: the message
builders at the end take plain numbers and fill message objects.
"""
import math

import numpy as np
from quad_common import contract
from quad_common import frames
from quad_common import rotations as rot

STANDARD_GRAVITY = contract.STANDARD_GRAVITY  # [m/s^2] per g (MAVLink's milli-g)
MILLIG_TO_MPS2 = STANDARD_GRAVITY * 1e-3  # [m/s^2 per mG]
MRAD_TO_RAD = 1e-3  # [rad/s per mrad/s]
MGAUSS_TO_TESLA = 1e-7  # [T per mgauss]: 1 gauss = 1e-4 T
HPA_TO_PA = 100.0  # [Pa per hPa]

# The frame changes and ArduCopter's '+' motor map: quad_common.frames, their one home.
R_ENU_NED, R_FLU_FRD = frames.R_ENU_NED, frames.R_FLU_FRD
ARDUCOPTER_PLUS_MOTOR_FOR_ROTOR = frames.ARDUCOPTER_PLUS_MOTOR_FOR_ROTOR
ned_to_enu = enu_to_ned = frames.ned_to_enu
frd_to_flu = flu_to_frd = frames.frd_to_flu

UINT16_MAX = 65535

# MAV_SEVERITY (MAVLink common.xml): 0 EMERGENCY, 1 ALERT, 2 CRITICAL, 3 ERROR, 4 WARNING,
# 5 NOTICE, 6 INFO, 7 DEBUG.
MAV_SEVERITY_ALERT = 1
MAV_SEVERITY_CRITICAL = 2
MAV_SEVERITY_ERROR = 3
MAV_SEVERITY_WARNING = 4
MAV_SEVERITY_INFO = 6


# -- attitude (w-first inside, quad_common.rotations; x, y, z, w only towards messages) -----
def quat_ned_frd_to_enu_flu(q_ned_frd_wxyz):
    """Attitude of FRD body in NED (w-first) -> attitude of FLU base_link in ENU (x, y, z, w)."""
    return rot.to_xyzw(frames.q_ned_frd_to_enu_flu(q_ned_frd_wxyz))


def quat_enu_flu_to_ned_frd(q_enu_flu_xyzw):
    """Attitude of FLU base_link in ENU (x, y, z, w) -> attitude of FRD body in NED (w-first)."""
    return frames.q_enu_flu_to_ned_frd(rot.from_xyzw(q_enu_flu_xyzw))


def attitude_euler_to_enu_flu(roll, pitch, yaw):
    """ATTITUDE roll/pitch/yaw of FRD in NED [rad] -> quaternion of base_link in map (x,y,z,w)."""
    return quat_ned_frd_to_enu_flu(rot.from_euler_rpy(roll, pitch, yaw))


def enu_flu_to_attitude_euler(q_enu_flu_xyzw):
    """Quaternion of base_link in map (x, y, z, w) -> NED/FRD roll, pitch, yaw [rad]."""
    return tuple(float(a) for a in rot.to_euler_rpy(quat_enu_flu_to_ned_frd(q_enu_flu_xyzw)))


# -- covariance ----------------------------------------------------------------------------
# Pose covariance 6x6 over (x, y, z, roll, pitch, yaw). Position errors change frame with
# R_ENU_NED; small attitude errors are rotations about the body axes, which change frame with
# R_FLU_FRD (the variances are kept, cross terms change sign accordingly).
_T_POSE = np.zeros((6, 6))
_T_POSE[:3, :3] = R_ENU_NED
_T_POSE[3:, 3:] = R_FLU_FRD


def pose_cov_enu_flu_to_ned_frd(cov6x6):
    c = np.asarray(cov6x6, dtype=float).reshape(6, 6)
    return _T_POSE @ c @ _T_POSE.T


def cov_upper_triangle(cov6x6):
    """Row-major upper triangle (21 values) of a 6x6 matrix, as MAVLink pose covariances."""
    c = np.asarray(cov6x6, dtype=float).reshape(6, 6)
    return [float(c[i, j]) for i in range(6) for j in range(i, 6)]


def unknown_covariance():
    """MAVLink convention for an unknown covariance: NaN in the first element."""
    return [float('nan')] + [0.0] * 20


# -- units and IMU -------------------------------------------------------------------------
def imu_scaled_to_flu(acc_mg, gyro_mrad, mag_mgauss):
    """SCALED_IMU / RAW_IMU (FRD, mG, mrad/s, mgauss) -> FLU (m/s^2, rad/s, T)."""
    acc = frd_to_flu(np.asarray(acc_mg, dtype=float) * MILLIG_TO_MPS2)
    gyro = frd_to_flu(np.asarray(gyro_mrad, dtype=float) * MRAD_TO_RAD)
    mag = frd_to_flu(np.asarray(mag_mgauss, dtype=float) * MGAUSS_TO_TESLA)
    return acc, gyro, mag


def hpa_to_pa(p_hpa):
    return float(p_hpa) * HPA_TO_PA


def servo_to_rotors(servo_us, motor_for_rotor=ARDUCOPTER_PLUS_MOTOR_FOR_ROTOR):
    """SERVO_OUTPUT_RAW servo1..servoN [us] -> contract rotor order (1 front .. 4 left) [us]."""
    return [int(v) for v in frames.servo_to_rotors(servo_us, motor_for_rotor)]


def rc_channels_list(raw, count):
    """RC_CHANNELS chan1..chan18 -> list of `count` pulse widths, 0 for unused (65535)."""
    n = max(0, min(int(count), len(raw)))
    return [0 if v == UINT16_MAX else int(v) for v in raw[:n]]


def rc_override_values(channels_us, n=18):
    """Contract RC list -> RC_CHANNELS_OVERRIDE values (0 in the list = leave alone = 65535)."""
    out = [UINT16_MAX] * n
    for i, v in enumerate(list(channels_us)[:n]):
        if v:
            out[i] = int(max(1, min(UINT16_MAX - 1, v)))
    return out


def statustext_log(severity, text):
    """STATUSTEXT -> (ROS log level 'fatal' | 'error' | 'warn' | 'info' | 'debug', log line)."""
    if isinstance(text, (bytes, bytearray)):
        text = text.decode('utf-8', 'replace')
    line = f'autopilot: {text.rstrip(chr(0))}'
    if severity <= MAV_SEVERITY_ALERT:
        return 'fatal', line
    if severity <= MAV_SEVERITY_ERROR:      # CRITICAL, ERROR
        return 'error', line
    if severity == MAV_SEVERITY_WARNING:
        return 'warn', line
    if severity <= MAV_SEVERITY_INFO:       # NOTICE, INFO
        return 'info', line
    return 'debug', line


def attitude_to_enu_flu(roll, pitch, yaw, rates_frd):
    """ATTITUDE (FRD in NED [rad], FRD body rates [rad/s]) -> (q x, y, z, w; FLU rate).

    ValueError for a non-finite field."""
    if not all(math.isfinite(v) for v in (roll, pitch, yaw, *rates_frd)):
        raise ValueError('non-finite ATTITUDE field')
    return attitude_euler_to_enu_flu(roll, pitch, yaw), frd_to_flu(rates_frd)


def pressure_to_pa(press_abs_hpa):
    """SCALED_PRESSURE.press_abs [hPa] -> [Pa]; ValueError unless finite and positive."""
    if not math.isfinite(press_abs_hpa) or press_abs_hpa <= 0.0:
        raise ValueError(f'press_abs {press_abs_hpa}')
    return hpa_to_pa(press_abs_hpa)


# -- message builders ----------------------------------------------------------------------
def fill_imu(msg, stamp, frame_id, acc, gyro, acc_var, gyro_var, orientation_xyzw=None):
    """Fill a sensor_msgs/Imu; orientation unknown (covariance[0] = -1) unless given."""
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    if acc is None:
        msg.linear_acceleration_covariance[0] = -1.0
    else:
        msg.linear_acceleration.x, msg.linear_acceleration.y, msg.linear_acceleration.z = (
            float(acc[0]), float(acc[1]), float(acc[2]))
        for i in range(3):
            msg.linear_acceleration_covariance[4 * i] = acc_var
    msg.angular_velocity.x, msg.angular_velocity.y, msg.angular_velocity.z = (
        float(gyro[0]), float(gyro[1]), float(gyro[2]))
    for i in range(3):
        msg.angular_velocity_covariance[4 * i] = gyro_var
    if orientation_xyzw is None:
        msg.orientation_covariance[0] = -1.0
    else:
        o = msg.orientation
        o.x, o.y, o.z, o.w = (float(v) for v in orientation_xyzw)
    return msg


def fill_vector3(vec, values):
    vec.x, vec.y, vec.z = (float(v) for v in values)
    return vec


def fill_magnetic_field(msg, stamp, frame_id, mag, variance):
    """Fill a sensor_msgs/MagneticField [T], diagonal covariance `variance` [T^2]."""
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    fill_vector3(msg.magnetic_field, mag)
    for i in range(3):
        msg.magnetic_field_covariance[4 * i] = variance
    return msg


def fill_link_status(msg, stamp, st, now):
    """Fill a quad_interfaces/LinkStatus from a link.LinkState (`now`: its monotonic clock)."""
    msg.header.stamp = stamp
    msg.connected = st.connected
    msg.system_id = st.system_id
    msg.component_id = st.component_id
    msg.autopilot = st.autopilot
    msg.vehicle_type = st.vehicle_type
    msg.armed = st.armed
    msg.mode = st.mode
    msg.seconds_since_heartbeat = float(min(st.seconds_since_heartbeat(now), 1e9))
    u32 = 0xFFFFFFFF  # the counters are uint32 in the message
    msg.packets_received = st.received & u32
    msg.packets_lost = st.lost & u32
    msg.packets_undecodable = st.undecodable & u32
    msg.packets_foreign = st.foreign & u32
    msg.packets_unknown = st.unknown & u32
    msg.packets_rejected_signature = st.rejected_signature & u32
    msg.ground_packets_undecodable = st.ground_undecodable & u32
    msg.reboots = st.reboots & u32
    msg.signing_enabled = st.signing_enabled
    return msg


def pose_to_vision(position_enu, q_enu_flu_xyzw, cov6x6_enu_flu=None):
    """Pose of base_link in map -> (NED position, NED/FRD roll-pitch-yaw, w-first q, cov21)."""
    pos_ned = enu_to_ned(position_enu)
    q_ned = quat_enu_flu_to_ned_frd(q_enu_flu_xyzw)
    rpy = tuple(float(a) for a in rot.to_euler_rpy(q_ned))
    if cov6x6_enu_flu is None:
        cov = unknown_covariance()
    else:
        cov = cov_upper_triangle(pose_cov_enu_flu_to_ned_frd(cov6x6_enu_flu))
    return pos_ned, rpy, q_ned, cov
