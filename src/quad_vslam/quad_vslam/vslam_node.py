"""vslam_node: camera images → EKF V-SLAM pose of base_link in map (docs/CONTRACT.md).

Converts messages and calls quad_vslam.estimator.VslamEstimator, which owns the V-SLAM's life
cycle (camera infos, alignment to /imu/data, frames waiting for the gyro, early frames, drop
counting, LOST recovery). Processing happens inside the image callback on a depth-1
sensor-data subscription, so the newest frame is always the one processed; frames that were
replaced while the node was busy are counted as dropped from the publication sequence numbers
(else from the gaps between consecutive image stamps). Parameters: quad_vslam.params.VSLAM_NODE.
"""
import sys
import time

from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
import numpy as np
from quad_common import events
from quad_common import node as qnode
from quad_interfaces.msg import VslamStatus
import rclpy
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image, Imu, PointCloud2
from std_srvs.srv import Trigger

from . import conversions as conv
from . import debug_draw
from . import gyro_slam
from . import params
from . import quaternion as quat
from . import slam
from .estimator import EstimatorConfig, VslamEstimator


def estimator_config(p):
    """EstimatorConfig from the node's parameter values (params.VSLAM_NODE)."""
    kw = {q.name: p[q.name] for q in params.FILTER}
    rpy = [float(v) for v in p['camera_mount_rpy_deg']]
    if len(rpy) != 3:
        raise ValueError('camera_mount_rpy_deg needs 3 values')
    q_mount = quat.from_euler_rpy(*np.radians(rpy))
    kw['q_body_cam'] = quat.mul(q_mount, slam.Q_BODY_CAM_FORWARD)
    gyro = gyro_slam.GyroConfig(**{params.GYRO_FIELDS[q.name]: p[q.name] for q in params.GYRO})
    return EstimatorConfig(slam.VslamConfig(**kw), gyro, p['motion_model'],
                           bool(p['align_on_start']), float(p['imu_max_age']),
                           float(p['align_delay']))


class VslamNode(Node):

    def __init__(self):
        super().__init__('vslam_node')
        p = qnode.declare(self, params.VSLAM_NODE)
        qnode.set_priority(self, p['rt_priority'], p['nice'])
        self.core = VslamEstimator(estimator_config(p))
        self.cfg = self.core.cfg.filter
        self.map_frame = p['map_frame']
        self.map_every = int(p['map_publish_every'])
        self._warn_once = qnode.WarnOnce(self.get_logger())

        # depth 1: the newest frame is the one processed
        self.create_subscription(Image, '/camera/image_raw', self._on_image,
                                 qnode.sensor_data(1))
        self.create_subscription(CameraInfo, '/camera/camera_info', self._on_info,
                                 qnode.SENSOR_DATA)
        # deep queue: every estimate reaches the alignment history while a frame is processed
        self.create_subscription(Imu, '/imu/data', self._on_imu, qnode.sensor_data(100))
        if self.core.cfg.motion_model == 'gyro':
            # deep queue: samples wait while a frame is processed
            self.create_subscription(Imu, '/imu/data_raw', self._on_imu_raw,
                                     qnode.sensor_data(100))
            self.pub_fast = self.create_publisher(PoseStamped, '/vslam/pose_fast',
                                                  qnode.sensor_data(10))
        rel = qnode.reliable(10)
        self.pub_pose = self.create_publisher(PoseStamped, '/vslam/pose', rel)
        self.pub_pose_cov = self.create_publisher(PoseWithCovarianceStamped, '/vslam/pose_cov',
                                                  rel)
        self.pub_status = self.create_publisher(VslamStatus, '/vslam/status', rel)
        self.pub_debug = self.create_publisher(Image, '/vslam/debug_image', qnode.SENSOR_DATA)
        self.pub_map = self.create_publisher(PointCloud2, '/vslam/map', qnode.reliable(1))
        self.create_service(Trigger, '~/reset', self._srv_reset)
        self.create_service(Trigger, '~/align_to_imu', self._srv_align)
        self.get_logger().info('vslam_node ready: waiting for /camera/camera_info and images')

    def _emit(self, outputs):
        """Log the core's events, publish its frames."""
        events.log(self.core.take_events(), self.get_logger(), self._warn_once)
        for out in outputs:
            self._publish(out)

    # -- inputs ----------------------------------------------------------------------------
    def _on_info(self, msg):
        key = (msg.width, msg.height, tuple(msg.k), tuple(msg.d), msg.distortion_model)
        if key == self.core.cam_key:
            return
        try:
            model = conv.camera_info_to_model(msg)
        except ValueError as e:
            self._warn_once(('info', key), f'camera info rejected: {e}')
            return
        if self.core.vslam is None:
            self.get_logger().info(f'camera {msg.width}x{msg.height} '
                                   f'({msg.distortion_model or "no distortion"})')
        self._emit(self.core.on_camera_info(qnode.stamp_to_s(msg.header.stamp), key, model))

    def _on_imu(self, msg):
        if msg.orientation_covariance[0] < 0:
            self._warn_once('imu_noori', '/imu/data has no orientation (covariance[0] = -1)')
            return
        self._emit(self.core.on_imu(qnode.stamp_to_s(msg.header.stamp),
                                    conv.quat_msg_to_wxyz(msg.orientation)))

    def _on_imu_raw(self, msg):
        if msg.angular_velocity_covariance[0] == -1.0:
            self._warn_once('imu_raw_nogyro', '/imu/data_raw carries no gyro (angular_velocity_'
                            'covariance[0] = -1): the gyro-aided model gets no samples from it')
            return
        try:
            fp, outputs = self.core.on_imu_raw(qnode.stamp_to_s(msg.header.stamp),
                                               conv.vector3_to_array(msg.angular_velocity),
                                               self._want_debug())
        except ValueError as e:
            self._warn_once(('imu_raw', str(e)[:30]), f'/imu/data_raw sample dropped: {e}')
            return
        self._emit(outputs)
        if fp is None:
            return
        pose = PoseStamped()
        pose.header.stamp = msg.header.stamp
        pose.header.frame_id = self.map_frame
        conv.fill_pose(fp, pose.pose)
        try:
            self.pub_fast.publish(pose)
        except Exception:
            if rclpy.ok():
                raise

    def _on_image(self, msg, info):
        t_wall0 = time.perf_counter()
        try:
            img, converted = conv.image_to_mono8(msg)
        except ValueError as e:
            self.core.frames_skipped += 1
            self._warn_once(('enc', msg.encoding), f'bad image skipped: {e}')
            return
        if converted:
            self._warn_once(('conv', converted), f'image encoding {converted} converted to '
                                                 'mono8 (the contract says mono8)')
        seq = int(info.get('publication_sequence_number', 0) or 0) if info else 0
        self._emit(self.core.on_image(qnode.stamp_to_s(msg.header.stamp), img, seq,
                                      (msg.header, t_wall0), self._want_debug()))

    def _want_debug(self):
        return self.pub_debug.get_subscription_count() > 0

    # -- outputs ---------------------------------------------------------------------------
    def _publish(self, out):
        try:
            self._publish_all(out)
        except Exception:
            if rclpy.ok():
                raise      # shutting down otherwise: the context is gone

    def _publish_all(self, out):
        # The pose before the status: a lockstep sim_node goes on past t_frame + vision_delay
        # once the status has come, and controller_node uses the pose from then on (so it
        # must already be on its way).
        (header, t_wall0), res, img = out
        pose = PoseStamped()
        pose.header.stamp = header.stamp
        pose.header.frame_id = self.map_frame
        conv.fill_pose(res, pose.pose)
        self.pub_pose.publish(pose)
        pc = PoseWithCovarianceStamped()
        pc.header = pose.header
        pc.pose.pose = pose.pose
        pc.pose.covariance = conv.covariance_rpy(res)
        self.pub_pose_cov.publish(pc)
        now_ns = self.get_clock().now().nanoseconds
        st = VslamStatus()
        st.header = pose.header
        core = self.core
        conv.fill_status(res, st, core.frames_dropped, core.frames_skipped, core.resets)
        st.processing_time_ms = float((time.perf_counter() - t_wall0) * 1e3)
        stamp_ns = header.stamp.sec * 1_000_000_000 + header.stamp.nanosec
        st.latency_ms = float((now_ns - stamp_ns) * 1e-6)
        self.pub_status.publish(st)
        if res.debug is not None:
            dbg = Image()
            dbg.header.stamp = header.stamp
            dbg.header.frame_id = header.frame_id
            conv.bgr8_to_image(debug_draw.draw(img, res.debug, self.cfg.chi2_search), dbg)
            self.pub_debug.publish(dbg)
        if core.frames % self.map_every == 0 and self.pub_map.get_subscription_count() > 0:
            cloud = PointCloud2()
            cloud.header = pose.header
            conv.points_to_cloud(core.vslam.map_points(), cloud)
            self.pub_map.publish(cloud)

    # -- services --------------------------------------------------------------------------
    def _srv_reset(self, request, response):
        response.success, response.message, outputs = self.core.reset()
        self._emit(outputs)
        return response

    def _srv_align(self, request, response):
        response.success, response.message = self.core.align_to_imu()
        return response


def _spin(node):
    """qnode.spin_node, then the one-line summary; SIGINT between executor steps can make taking
    a message fail inside rclpy once the context is shut down (not an error then)."""
    try:
        qnode.spin_node(node)
    except RuntimeError:
        if rclpy.ok():
            raise
    finally:
        print(f'vslam_node: {node.core.summary()}', flush=True)


def main(args=None):
    return qnode.run('vslam_node', VslamNode, args, spin=_spin)


if __name__ == '__main__':
    sys.exit(main())
