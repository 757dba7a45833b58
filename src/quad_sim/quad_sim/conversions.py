"""numpy <-> ROS message conversions for quad_sim (the only module that knows both).

Conventions (docs/CONTRACT.md): ENU 'map', FLU 'base_link', 'camera_optical' z forward x right
y down; quaternions are x, y, z, w in messages and w, x, y, z (quad_common.rotations) in the
core: this module is where the order changes. Stamps are integer nanoseconds in the core.
"""
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from nav_msgs.msg import Odometry
import numpy as np
from quad_common.rotations import from_xyzw, to_xyzw
from quad_interfaces.msg import MotorCommand, RcChannels
from quad_sim.runner import STATS
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, FluidPressure, Image, Imu, MagneticField

MAP_FRAME = 'map'
BODY_FRAME = 'base_link'
CAMERA_FRAME = 'camera_optical'


def time_from_ns(ns):
    ns = int(ns)
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def ns_from_time(stamp):
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _diag(var):
    return [float(var), 0.0, 0.0, 0.0, float(var), 0.0, 0.0, 0.0, float(var)]


def imu_msg(gyro, accel, ns, gyro_var=0.0, accel_var=0.0):
    """sensor_msgs/Imu without orientation (orientation_covariance[0] = -1)."""
    m = Imu()
    m.header.stamp = time_from_ns(ns)
    m.header.frame_id = BODY_FRAME
    m.orientation_covariance[0] = -1.0
    m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z = (float(v) for v in gyro)
    a = m.linear_acceleration
    a.x, a.y, a.z = (float(v) for v in accel)
    m.angular_velocity_covariance = _diag(gyro_var)
    m.linear_acceleration_covariance = _diag(accel_var)
    return m


def mag_msg(field_t, ns, var=0.0):
    m = MagneticField()
    m.header.stamp = time_from_ns(ns)
    m.header.frame_id = BODY_FRAME
    f = m.magnetic_field
    f.x, f.y, f.z = (float(v) for v in field_t)
    m.magnetic_field_covariance = _diag(var)
    return m


def baro_msg(pressure_pa, ns, var=0.0):
    m = FluidPressure()
    m.header.stamp = time_from_ns(ns)
    m.header.frame_id = BODY_FRAME
    m.fluid_pressure = float(pressure_pa)
    m.variance = float(var)
    return m


def image_msg(img, ns):
    """mono8 sensor_msgs/Image from a (H, W) uint8 array."""
    if img.dtype != np.uint8 or img.ndim != 2:
        raise ValueError(f'expected a 2-D uint8 image, got {img.dtype} {img.shape}')
    m = Image()
    m.header.stamp = time_from_ns(ns)
    m.header.frame_id = CAMERA_FRAME
    m.height, m.width = (int(x) for x in img.shape)
    m.encoding = 'mono8'
    m.is_bigendian = 0
    m.step = int(img.shape[1])
    m.data = np.ascontiguousarray(img).tobytes()
    return m


def image_to_numpy(msg):
    if msg.encoding != 'mono8':
        raise ValueError(f'expected mono8, got {msg.encoding!r}')
    buf = np.frombuffer(bytes(msg.data), np.uint8)
    return buf.reshape(msg.height, msg.step)[:, :msg.width]


def camera_info_msg(info, ns):
    """sensor_msgs/CameraInfo from Camera.camera_info()."""
    m = CameraInfo()
    m.header.stamp = time_from_ns(ns)
    m.header.frame_id = CAMERA_FRAME
    m.width, m.height = int(info['width']), int(info['height'])
    m.distortion_model = info['distortion_model']
    m.d = [float(x) for x in info['d']]
    m.k = [float(x) for x in info['k']]
    m.r = [float(x) for x in info['r']]
    m.p = [float(x) for x in info['p']]
    return m


def rc_msg(channels_us, ns, rssi=255):
    m = RcChannels()
    m.header.stamp = time_from_ns(ns)
    m.channels_us = [int(c) for c in channels_us]
    m.rssi = int(rssi)
    return m


def odometry_msg(p, q, v_body, w_body, ns):
    """nav_msgs/Odometry: pose of base_link in map (q w x y z), twist in base_link."""
    m = Odometry()
    m.header.stamp = time_from_ns(ns)
    m.header.frame_id = MAP_FRAME
    m.child_frame_id = BODY_FRAME
    pos, ori = m.pose.pose.position, m.pose.pose.orientation
    pos.x, pos.y, pos.z = (float(v) for v in p)
    ori.x, ori.y, ori.z, ori.w = (float(v) for v in to_xyzw(q))
    lin, ang = m.twist.twist.linear, m.twist.twist.angular
    lin.x, lin.y, lin.z = (float(v) for v in v_body)
    ang.x, ang.y, ang.z = (float(v) for v in w_body)
    return m


def odometry_to_numpy(m):
    """(p, q w x y z, v_body, w_body) arrays from nav_msgs/Odometry."""
    pp, o = m.pose.pose.position, m.pose.pose.orientation
    lin, ang = m.twist.twist.linear, m.twist.twist.angular
    return (np.array([pp.x, pp.y, pp.z]), from_xyzw((o.x, o.y, o.z, o.w)),
            np.array([lin.x, lin.y, lin.z]), np.array([ang.x, ang.y, ang.z]))


def clock_msg(ns):
    return Clock(clock=time_from_ns(ns))


def motor_command_from_msg(m):
    """(stamp ns, pwm [us] float array of the received length, armed)."""
    return ns_from_time(m.header.stamp), np.asarray(m.pwm_us, dtype=float), bool(m.armed)


def motor_command_msg(pwm_us, ns, armed=True):
    m = MotorCommand()
    m.header.stamp = time_from_ns(ns)
    m.header.frame_id = BODY_FRAME
    m.pwm_us = [int(p) for p in pwm_us]
    m.armed = bool(armed)
    return m


def diagnostics_msg(node_name, stats, ns, finished=False):
    """diagnostic_msgs/DiagnosticArray with one status: sim_node's counters as key/values
    (quad_sim.runner.STATS, in that order).

    Level WARN once a lockstep answer timed out or a command was rejected, else OK;
    `finished` (the duration was reached) is the key/value 'finished' = 'true'."""
    warn = stats['timeouts'] > 0 or stats['rejected'] > 0
    st = DiagnosticStatus(
        level=DiagnosticStatus.WARN if warn else DiagnosticStatus.OK,
        name=f'{node_name}: simulation', hardware_id='quad_sim',
        message=(f'timeouts={stats["timeouts"]} rejected={stats["rejected"]}'
                 + (' finished' if finished else '')))
    st.values = [KeyValue(key=k, value=str(int(stats[k]))) for k in STATS]
    st.values.append(KeyValue(key='finished', value='true' if finished else 'false'))
    m = DiagnosticArray(status=[st])
    m.header.stamp = time_from_ns(ns)
    return m
