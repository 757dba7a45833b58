"""Frame, quaternion and unit conversions between MAVLink (ArduPilot) and the ROS contract.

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

This is the only module of the package that knows both numpy and ROS messages: the message
builders at the end take plain numbers and fill message objects.
"""
import math

import numpy as np

STANDARD_GRAVITY = 9.80665  # [m/s^2] per g (MAVLink milli-g is based on it)
MILLIG_TO_MPS2 = STANDARD_GRAVITY * 1e-3  # [m/s^2 per mG]
MRAD_TO_RAD = 1e-3  # [rad/s per mrad/s]
MGAUSS_TO_TESLA = 1e-7  # [T per mgauss]: 1 gauss = 1e-4 T
HPA_TO_PA = 100.0  # [Pa per hPa]

# Rotation matrices of the frame changes (both symmetric and their own inverse).
R_ENU_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
R_FLU_FRD = np.diag([1.0, -1.0, -1.0])

_S = math.sqrt(0.5)
# Same rotations as quaternions, w-first.
Q_ENU_NED_WXYZ = np.array([0.0, _S, _S, 0.0])
Q_FRD_FLU_WXYZ = np.array([0.0, 1.0, 0.0, 0.0])

# ArduCopter '+' frame (AP_MotorsMatrix, FRAME_TYPE plus): motor 1 right (90 deg), motor 2 left
# (-90 deg), motor 3 front (0 deg), motor 4 back (180 deg); servo output n drives motor n.
# Contract rotor order is 1 front, 2 right, 3 rear, 4 left, so rotor i is ArduCopter motor
# ARDUCOPTER_PLUS_MOTOR_FOR_ROTOR[i - 1].
ARDUCOPTER_PLUS_MOTOR_FOR_ROTOR = (3, 1, 4, 2)

UINT16_MAX = 65535


# -- vectors -------------------------------------------------------------------------------
def ned_to_enu(v):
    """World vector NED -> ENU (also ENU -> NED: the map is its own inverse)."""
    x, y, z = v
    return np.array([y, x, -z], dtype=float)


enu_to_ned = ned_to_enu


def frd_to_flu(v):
    """Body vector FRD -> FLU (also FLU -> FRD)."""
    x, y, z = v
    return np.array([x, -y, -z], dtype=float)


flu_to_frd = frd_to_flu


# -- quaternions (w-first internally) ------------------------------------------------------
def quat_multiply(a, b):
    """Hamilton product a * b of w-first quaternions."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ])


def quat_normalize(q):
    q = np.asarray(q, dtype=float)
    n = float(np.linalg.norm(q))
    if not np.isfinite(n) or n < 1e-9:
        raise ValueError(f'quaternion {q} has no usable norm')
    q = q / n
    # Canonical sign (w >= 0) so tests and downstream comparisons are unambiguous.
    return -q if q[0] < 0 else q


def quat_to_matrix(q_wxyz):
    """Rotation matrix of a unit w-first quaternion (rotates body vectors into world)."""
    w, x, y, z = quat_normalize(q_wxyz)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def euler_zyx_to_quat(roll, pitch, yaw):
    """Z-Y-X Euler angles [rad] (as MAVLink ATTITUDE gives them) -> w-first quaternion."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return np.array([
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ])


def quat_to_euler_zyx(q_wxyz):
    """w-first quaternion -> (roll, pitch, yaw) [rad], Z-Y-X convention."""
    w, x, y, z = quat_normalize(q_wxyz)
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def quat_ned_frd_to_enu_flu(q_ned_frd_wxyz):
    """Attitude of FRD body in NED (w-first) -> attitude of FLU base_link in ENU (x, y, z, w)."""
    q = quat_multiply(quat_multiply(Q_ENU_NED_WXYZ, q_ned_frd_wxyz), Q_FRD_FLU_WXYZ)
    w, x, y, z = quat_normalize(q)
    return np.array([x, y, z, w])


def quat_enu_flu_to_ned_frd(q_enu_flu_xyzw):
    """Attitude of FLU base_link in ENU (x, y, z, w) -> attitude of FRD body in NED (w-first)."""
    x, y, z, w = q_enu_flu_xyzw
    # Both frame-change quaternions are their own inverse up to sign.
    q = quat_multiply(quat_multiply(Q_ENU_NED_WXYZ, [w, x, y, z]), Q_FRD_FLU_WXYZ)
    return quat_normalize(q)


def attitude_euler_to_enu_flu(roll, pitch, yaw):
    """ATTITUDE roll/pitch/yaw of FRD in NED [rad] -> quaternion of base_link in map (x,y,z,w)."""
    return quat_ned_frd_to_enu_flu(euler_zyx_to_quat(roll, pitch, yaw))


def enu_flu_to_attitude_euler(q_enu_flu_xyzw):
    """Quaternion of base_link in map (x, y, z, w) -> NED/FRD roll, pitch, yaw [rad]."""
    return quat_to_euler_zyx(quat_enu_flu_to_ned_frd(q_enu_flu_xyzw))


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
    return [int(servo_us[m - 1]) for m in motor_for_rotor]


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


def pose_to_vision(position_enu, q_enu_flu_xyzw, cov6x6_enu_flu=None):
    """Pose of base_link in map -> (NED position, NED/FRD roll-pitch-yaw, w-first q, cov21)."""
    pos_ned = enu_to_ned(position_enu)
    q_ned = quat_enu_flu_to_ned_frd(q_enu_flu_xyzw)
    rpy = quat_to_euler_zyx(q_ned)
    if cov6x6_enu_flu is None:
        cov = unknown_covariance()
    else:
        cov = cov_upper_triangle(pose_cov_enu_flu_to_ned_frd(cov6x6_enu_flu))
    return pos_ned, rpy, q_ned, cov
