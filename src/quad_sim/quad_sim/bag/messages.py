"""The contract's sensor topics as rosbags messages, for writing bags without rclpy.

Used by the bag writers that make a bag from other data (bag_import, rotation_sequence) and
the bag readers (evaluation): topic names, types, QoS (docs/CONTRACT.md), message builders.
Quaternions are w, x, y, z (quad_common.rotations) on the numpy side and x, y, z, w in the
messages; `quat` and `quat_of` are where the order changes.
"""
import shutil

import numpy as np
from quad_common.rotations import from_xyzw, IDENTITY, to_xyzw

from .common import make_qos, make_typestore, open_writer

TOPIC_IMU = '/imu/data_raw'
TOPIC_IMAGE = '/camera/image_raw'
TOPIC_INFO = '/camera/camera_info'
TOPIC_TRUTH = '/sim/ground_truth'
MAP_FRAME, BODY_FRAME, CAMERA_FRAME = 'map', 'base_link', 'camera_optical'

# sensor data = best effort, keep last 5; the truth reliable, depth 200
QOS = {TOPIC_IMU: ('best_effort', 'volatile', 5), TOPIC_IMAGE: ('best_effort', 'volatile', 5),
       TOPIC_INFO: ('best_effort', 'volatile', 5), TOPIC_TRUTH: ('reliable', 'volatile', 200)}
TYPES = {TOPIC_IMU: 'sensor_msgs/msg/Imu', TOPIC_IMAGE: 'sensor_msgs/msg/Image',
         TOPIC_INFO: 'sensor_msgs/msg/CameraInfo', TOPIC_TRUTH: 'nav_msgs/msg/Odometry'}
# Order of messages with the same stamp: the IMU sample first (dcm_node's estimate for a
# frame's time can exist when the frame arrives), the camera info before its image (bag_play
# --lockstep waits for the answer to the image), the truth last.
ORDER = {TOPIC_IMU: 0, TOPIC_INFO: 1, TOPIC_IMAGE: 2, TOPIC_TRUTH: 3}


class Messages:
    """rosbags message objects of the contract's types, serialized to CDR."""

    def __init__(self, store):
        self.store = store
        self.t = store.types

    def header(self, ns, frame):
        ns = int(ns)
        stamp = self.t['builtin_interfaces/msg/Time'](sec=ns // 1_000_000_000,
                                                      nanosec=ns % 1_000_000_000)
        return self.t['std_msgs/msg/Header'](stamp=stamp, frame_id=frame)

    def vec(self, v):
        return self.t['geometry_msgs/msg/Vector3'](x=float(v[0]), y=float(v[1]), z=float(v[2]))

    def quat(self, q):
        """geometry_msgs/Quaternion (x, y, z, w) of a w-first quaternion."""
        x, y, z, w = to_xyzw(q)
        return self.t['geometry_msgs/msg/Quaternion'](x=float(x), y=float(y), z=float(z),
                                                      w=float(w))

    def imu(self, ns, gyro, accel, gyro_var=0.0, accel_var=0.0):
        """gyro None: no gyro (REP-145: angular_velocity zero, its covariance[0] = -1)."""
        ori_cov = np.zeros(9)
        ori_cov[0] = -1.0       # REP-145: no orientation
        if gyro is None:
            gyro, gyro_cov = (0.0, 0.0, 0.0), np.zeros(9)
            gyro_cov[0] = -1.0
        else:
            gyro_cov = np.diag([float(gyro_var)] * 3).ravel()
        return self.t['sensor_msgs/msg/Imu'](
            header=self.header(ns, BODY_FRAME), orientation=self.quat(IDENTITY),
            orientation_covariance=ori_cov, angular_velocity=self.vec(gyro),
            angular_velocity_covariance=gyro_cov,
            linear_acceleration=self.vec(accel),
            linear_acceleration_covariance=np.diag([float(accel_var)] * 3).ravel())

    def image(self, ns, img):
        h, w = img.shape
        return self.t['sensor_msgs/msg/Image'](
            header=self.header(ns, CAMERA_FRAME), height=int(h), width=int(w), encoding='mono8',
            is_bigendian=0, step=int(w), data=np.ascontiguousarray(img, np.uint8).reshape(-1))

    def camera_info(self, ns, info):
        """info: dict with width, height, distortion_model, d, k, r, p."""
        roi = self.t['sensor_msgs/msg/RegionOfInterest'](x_offset=0, y_offset=0, height=0,
                                                         width=0, do_rectify=False)
        return self.t['sensor_msgs/msg/CameraInfo'](
            header=self.header(ns, CAMERA_FRAME), height=info['height'], width=info['width'],
            distortion_model=info['distortion_model'], d=np.array(info['d'], float),
            k=np.array(info['k'], float), r=np.array(info['r'], float),
            p=np.array(info['p'], float), binning_x=0, binning_y=0, roi=roi)

    def odometry(self, ns, p, q, v_body, w_body):
        """Pose of base_link in map (position p, quaternion q w, x, y, z), twist in base_link."""
        t = self.t
        pose = t['geometry_msgs/msg/Pose'](
            position=t['geometry_msgs/msg/Point'](x=float(p[0]), y=float(p[1]), z=float(p[2])),
            orientation=self.quat(q))
        twist = t['geometry_msgs/msg/Twist'](linear=self.vec(v_body), angular=self.vec(w_body))
        return t['nav_msgs/msg/Odometry'](
            header=self.header(ns, MAP_FRAME), child_frame_id=BODY_FRAME,
            pose=t['geometry_msgs/msg/PoseWithCovariance'](pose=pose, covariance=np.zeros(36)),
            twist=t['geometry_msgs/msg/TwistWithCovariance'](twist=twist,
                                                             covariance=np.zeros(36)))

    def cdr(self, msg):
        return self.store.serialize_cdr(msg, msg.__msgtype__)


def bag_events(imu, images, truth):
    """(ns, topic, index) of every message of an imported recording, in bag order (stamp,
    then ORDER), from (ns, index) pairs of each stream; an image gives its camera_info and
    the image, both at its stamp."""
    ev = [(int(ns), ORDER[TOPIC_IMU], TOPIC_IMU, i) for ns, i in imu]
    for ns, i in images:
        ev.append((int(ns), ORDER[TOPIC_INFO], TOPIC_INFO, i))
        ev.append((int(ns), ORDER[TOPIC_IMAGE], TOPIC_IMAGE, i))
    ev += [(int(ns), ORDER[TOPIC_TRUTH], TOPIC_TRUTH, i) for ns, i in truth]
    ev.sort()
    return [(ns, topic, i) for ns, _, topic, i in ev]


def bag_topics(imu, images, truth):
    """The topics written for the streams that have messages."""
    return (([TOPIC_IMU] if imu else []) + ([TOPIC_INFO, TOPIC_IMAGE] if images else [])
            + ([TOPIC_TRUTH] if truth else []))


def quat_of(o):
    """w-first quaternion of a (rosbags or rclpy) geometry_msgs/Quaternion."""
    return from_xyzw((o.x, o.y, o.z, o.w))


def write_bag(out, topics, events, build, storage='mcap', compress=False, progress=None,
              custom=None):
    """Write a bag of the contract's topics at `out`; returns {topic: count}.

    events: (ns, topic, index) in bag order; build(msgs, ns, topic, index) -> message, with
    msgs a Messages. Header stamps are the builder's; bag time = ns. A failure removes the
    half-written bag. progress(k, n) is called after each message if given. custom: text
    entries for the metadata's custom_data.
    """
    store = make_typestore()
    msgs = Messages(store)
    writer = open_writer(out, storage, compress)
    ok = False
    try:
        for key, value in (custom or {}).items():
            writer.set_custom_data(key, str(value))
        conns = {t: writer.add_connection(t, TYPES[t], typestore=store,
                                          offered_qos_profiles=[make_qos(*QOS[t])])
                 for t in topics}
        counts = {t: 0 for t in conns}
        for k, (ns, topic, i) in enumerate(events):
            writer.write(conns[topic], ns, msgs.cdr(build(msgs, ns, topic, i)))
            counts[topic] += 1
            if progress is not None:
                progress(k, len(events))
        ok = True
    finally:
        writer.close()
        if not ok:
            shutil.rmtree(out, ignore_errors=True)
    return counts
