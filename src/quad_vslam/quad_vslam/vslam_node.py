"""vslam_node: camera images → EKF V-SLAM pose of base_link in map (docs/CONTRACT.md).

Processing happens inside the image callback on a depth-1 sensor-data subscription, so the
newest frame is always the one processed; frames that were replaced while the node was
busy are counted as dropped from the gaps between consecutive image stamps.
"""
import collections
import math
import sys
import time

from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
import numpy as np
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


class VslamNode(Node):
    IMU_STALL_S = 0.2     # gyro model: frames wait at most this much stamp time for the IMU
    EARLY_FRAMES = 30     # frames kept for the first camera info (its subscription may match
    EARLY_SPAN_S = 1.0    # after the image's): at most this many, within this of its stamp [s]

    def __init__(self):
        super().__init__('vslam_node')
        p = qnode.declare(self, params.VSLAM_NODE)
        qnode.set_priority(self, p['rt_priority'], p['nice'])
        self.cfg = self._make_config(p)
        self.map_frame = p['map_frame']
        self.align_on_start = bool(p['align_on_start'])
        self.imu_max_age = float(p['imu_max_age'])
        self.align_delay = float(p['align_delay'])
        self.first_imu_stamp = None
        self.first_frame_stamp = None
        self.map_every = int(p['map_publish_every'])
        self.motion_model = p['motion_model']
        if self.motion_model not in params.MOTION_MODELS:
            raise ValueError(f"motion_model must be 'constant_velocity' or 'gyro', got "
                             f'{self.motion_model!r}')
        self.gcfg = gyro_slam.GyroConfig(**{params.GYRO_FIELDS[q.name]: p[q.name]
                                            for q in params.GYRO})
        self.last_imu_raw = None
        self._deferred = None       # frame waiting for the gyro samples up to its stamp

        self.vslam = None
        self.cam_key = None
        self.camera_info = None
        self.imu_hist = collections.deque(maxlen=400)  # (stamp, q) of /imu/data, 2 s at 200 Hz
        self.aligned = False
        self._align_at = None       # (frame stamp, filter attitude then, log it): alignment
        #                             waiting for the /imu/data of that stamp
        self._held = None           # the aligned frame's outputs, published once it is aligned
        self.last_stamp = None
        self.period = None
        self.last_seq = None
        self._early = collections.deque()   # (image, message info) before any camera info
        self.frames_dropped = 0
        self.frames_skipped = 0     # received, not processed (bad, or refused by the filter)
        self.frames = 0
        self.resets = 0
        self._warn_once = qnode.WarnOnce(self.get_logger())

        # depth 1: the newest frame is the one processed
        self.create_subscription(Image, '/camera/image_raw', self._on_image,
                                 qnode.sensor_data(1))
        self.create_subscription(CameraInfo, '/camera/camera_info', self._on_info,
                                 qnode.SENSOR_DATA)
        # deep queue: every estimate reaches the alignment history while a frame is processed
        self.create_subscription(Imu, '/imu/data', self._on_imu, qnode.sensor_data(100))
        if self.motion_model == 'gyro':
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

    @property
    def imu_q(self):
        """Latest /imu/data attitude (w-first), None before the first."""
        return self.imu_hist[-1][1] if self.imu_hist else None

    @property
    def imu_stamp(self):
        return self.imu_hist[-1][0] if self.imu_hist else None

    # -- parameters ------------------------------------------------------------------------
    def _make_config(self, p):
        kw = {q.name: p[q.name] for q in params.FILTER}
        rpy = [float(v) for v in p['camera_mount_rpy_deg']]
        if len(rpy) != 3:
            raise ValueError('camera_mount_rpy_deg needs 3 values')
        q_mount = quat.from_euler_rpy(*np.radians(rpy))
        kw['q_body_cam'] = quat.mul(q_mount, slam.Q_BODY_CAM_FORWARD)
        return slam.VslamConfig(**kw)

    def _make_filter(self, model):
        if self.motion_model == 'gyro':
            return gyro_slam.GyroVslam(model, self.cfg, self.gcfg)
        if self.gcfg.ransac or self.gcfg.coarse_to_fine:
            return gyro_slam.RobustVslam(model, self.cfg, self.gcfg)
        return slam.Vslam(model, self.cfg)

    # -- inputs ----------------------------------------------------------------------------
    def _on_info(self, msg):
        key = (msg.width, msg.height, tuple(msg.k), tuple(msg.d), msg.distortion_model)
        if key == self.cam_key:
            return
        try:
            model = conv.camera_info_to_model(msg)
        except ValueError as e:
            self._warn_once(('info', key), f'camera info rejected: {e}')
            return
        first = self.vslam is None
        self._flush_held()
        self.cam_key = key
        self.camera_info = msg
        self.vslam = self._make_filter(model)
        self.last_stamp = None
        self._align_at = None
        if not first:
            self.resets += 1
            self.get_logger().warning('camera calibration changed: filter re-initialised')
        else:
            self.get_logger().info(f'camera {msg.width}x{msg.height} '
                                   f'({msg.distortion_model or "no distortion"})')
        early, self._early = self._early, collections.deque()
        if first and early:
            # Frames that arrived before the first camera info: processed with it (the same
            # camera), so a late match of the camera info subscription loses no frame.
            t_info = qnode.stamp_to_s(msg.header.stamp)
            use = [f for f in early if abs(qnode.stamp_to_s(f[0].header.stamp) - t_info)
                   <= self.EARLY_SPAN_S]
            dropped = len(early) - len(use)
            self.frames_dropped += dropped
            self.get_logger().info(f'{len(use)} frame(s) received before the camera info '
                                   'processed with it'
                                   + (f', {dropped} older dropped' if dropped else ''))
            for frame in use:
                self._on_image(*frame)

    def _on_imu(self, msg):
        if msg.orientation_covariance[0] < 0:
            self._warn_once('imu_noori', '/imu/data has no orientation (covariance[0] = -1)')
            return
        q = conv.quat_msg_to_wxyz(msg.orientation)
        n = float(np.linalg.norm(q))
        if not math.isfinite(n) or abs(n - 1.0) > 0.1:
            self._warn_once('imu_bad', f'/imu/data orientation is not a unit quaternion ({n})')
            return
        self.imu_hist.append((qnode.stamp_to_s(msg.header.stamp), q / n))
        if self.first_imu_stamp is None:
            self.first_imu_stamp = self.imu_stamp
        self._resolve_alignment()

    def _on_imu_raw(self, msg):
        if self.vslam is None:
            return
        t = qnode.stamp_to_s(msg.header.stamp)
        if self.last_imu_raw is not None and t == self.last_imu_raw:
            return                      # a re-published sample
        if msg.angular_velocity_covariance[0] == -1.0:
            self._warn_once('imu_raw_nogyro', '/imu/data_raw carries no gyro (angular_velocity_'
                            'covariance[0] = -1): the gyro-aided model gets no samples from it')
            return
        w = conv.vector3_to_array(msg.angular_velocity)
        try:
            fp = self.vslam.add_imu(t, w)
        except ValueError as e:
            self._warn_once(('imu_raw', str(e)[:30]), f'/imu/data_raw sample dropped: {e}')
            return
        self.last_imu_raw = t
        if self._deferred is not None and t >= self._deferred[2]:
            deferred, self._deferred = self._deferred, None
            self._process(*deferred)
            fp = self.vslam.fast_pose()
        pose = PoseStamped()
        pose.header.stamp = msg.header.stamp
        pose.header.frame_id = self.map_frame
        conv.fill_pose(fp, pose.pose)
        try:
            self.pub_fast.publish(pose)
        except Exception:
            if rclpy.ok():
                raise

    def _aligned_to(self, q):
        self.aligned = True
        rpy = conv.rpy_deg(q)
        self.get_logger().info(f'attitude aligned to /imu/data: roll {rpy[0]:.2f} pitch '
                               f'{rpy[1]:.2f} yaw {rpy[2]:.2f} deg')

    def _resolve_alignment(self):
        """Apply a pending frame alignment once /imu/data has reached that frame's stamp."""
        if self._align_at is None or not self.imu_hist or self.imu_hist[-1][0] < self._align_at[0]:
            return False
        t_a, q_then, announce = self._align_at
        self._align_at = None
        _, q = min(self.imu_hist, key=lambda s: abs(s[0] - t_a))    # nearest to the frame
        c = self.vslam.realign(q_then, q)
        if announce:
            self._aligned_to(q)
        if self._held is not None:
            # the frame that was aligned, published now with its aligned pose
            msg, res, img, t_wall0 = self._held
            self._held = None
            self._publish(msg, res.turned(c), img, t_wall0)
        return True

    def _flush_held(self):
        """Publish a held frame as it is (its alignment did not come before the next frame)."""
        if self._held is not None:
            held, self._held = self._held, None
            self._publish(*held)

    def _imu_attitude(self, t_img=None):
        if self.imu_q is None:
            return None
        if t_img is not None and self.imu_max_age > 0 and \
                abs(t_img - self.imu_stamp) > self.imu_max_age:
            return None
        return self.imu_q

    def _count_dropped(self, t, info):
        """Frames lost before this one: publication sequence gaps, else stamp gaps."""
        seq = int(info.get('publication_sequence_number', 0) or 0) if info else 0
        if 0 < seq < (1 << 62):
            if self.last_seq is not None and seq > self.last_seq:
                self.frames_dropped += seq - self.last_seq - 1
            self.last_seq = seq
            return
        if self.last_stamp is not None:
            dt = t - self.last_stamp
            if self.period is None or dt < self.period:
                self.period = dt if self.period is None else 0.9 * self.period + 0.1 * dt
            else:
                self.period = 0.99 * self.period + 0.01 * min(dt, 2 * self.period)
            self.frames_dropped += max(0, int(round(dt / self.period)) - 1)

    def _on_image(self, msg, info):
        t_wall0 = time.perf_counter()
        if self.vslam is None:
            # kept for the first camera info (the newest EARLY_FRAMES; a frame sent again
            # only once)
            if self._early and self._early[-1][0].header.stamp == msg.header.stamp:
                return
            if len(self._early) == self.EARLY_FRAMES:
                self._early.popleft()
                self.frames_dropped += 1
            self._early.append((msg, info))
            self._warn_once('noinfo', 'image received before a valid /camera/camera_info: '
                                      f'kept (up to {self.EARLY_FRAMES} frames) for it')
            return
        t = qnode.stamp_to_s(msg.header.stamp)
        try:
            img, converted = conv.image_to_mono8(msg)
        except ValueError as e:
            self.frames_skipped += 1
            self._warn_once(('enc', msg.encoding), f'bad image skipped: {e}')
            return
        if converted:
            self._warn_once(('conv', converted), f'image encoding {converted} converted to '
                                                 'mono8 (the contract says mono8)')
        cam = self.vslam.camera
        if img.shape != (cam.height, cam.width):
            self.frames_skipped += 1
            self._warn_once(('size', img.shape), f'image {img.shape[1]}x{img.shape[0]} does '
                            f'not match camera info {cam.width}x{cam.height}: skipped')
            return
        if self.last_stamp is not None and not t > self.last_stamp:
            self.frames_skipped += 1
            self._warn_once('stamp', f'image stamp {t:.6f} not after the previous '
                                     f'{self.last_stamp:.6f}: skipped')
            return
        self._count_dropped(t, info)
        self.last_stamp = t
        if self.motion_model == 'gyro':
            if self.last_imu_raw is None:
                self._warn_once('no_raw', 'motion_model gyro but no /imu/data_raw yet: the '
                                          'attitude is predicted without rotation')
            elif t - self.last_imu_raw > self.IMU_STALL_S:
                self._warn_once('raw_stall', f'/imu/data_raw lags the images by more than '
                                f'{self.IMU_STALL_S} s: frames processed without waiting')
                self._deferred = None
            elif t > self.last_imu_raw:
                # the gyro samples up to the capture time are still on their way: wait for
                # them (a frame already waiting is replaced: the newest frame is processed)
                if self._deferred is not None:
                    self.frames_dropped += 1
                self._deferred = (msg, img, t, t_wall0)
                return
        self._process(msg, img, t, t_wall0)

    def _process(self, msg, img, t, t_wall0):
        self._flush_held()
        want_debug = self.pub_debug.get_subscription_count() > 0
        try:
            res = self.vslam.feed_frame(t, img, debug=want_debug)
        except ValueError as e:
            self.frames_skipped += 1
            self._warn_once(('feed', str(e)[:40]), f'frame skipped: {e}')
            return
        except Exception as e:  # a filter bug must not take the node down
            self.get_logger().error(f'filter failed on this frame ({e!r}); re-initialised')
            self.vslam.reset(self._imu_attitude(t))
            self._align_at = None
            return
        self.frames += 1
        if self.first_frame_stamp is None:
            self.first_frame_stamp = t
        if (self.align_on_start and not self.aligned and self._align_at is None
                and res.state != slam.LOST
                and self.first_imu_stamp is not None and self.first_imu_stamp <= t
                and t >= self.first_frame_stamp + self.align_delay):
            # Align this frame to the IMU attitude of its own time (consistent while the
            # vehicle moves), applied once dcm_node's estimate for that time is here: now or
            # with a later /imu/data. So the result does not depend on how far dcm_node lags.
            # Which frame is counted from the first image, not from the first /imu/data this
            # node happened to receive (its subscription may match late under load).
            # Its own outputs wait for that estimate too, so that they carry the aligned pose
            # (evaluations would otherwise see one frame at the unaligned attitude).
            self._align_at = (t, self.vslam.attitude(), True)
            self._held = (msg, res, img, t_wall0)
            self._resolve_alignment()
            return
        if res.state == slam.LOST:
            reason = getattr(self.vslam, 'lost_reason', '')
            imu = self._imu_attitude(t)
            self._align_at = None
            if imu is not None:
                # the latest estimate at once, refined to this frame's own when it is here
                self.vslam.align(imu)
                self._align_at = (t, self.vslam.attitude(), False)
                self._resolve_alignment()
            self.get_logger().warning(f'V-SLAM lost ({reason}); re-initialised'
                                      + (' with the IMU attitude' if imu is not None else ''))
            res.q_map_body = self.vslam.attitude()
        self._publish(msg, res, img, t_wall0)

    # -- outputs ---------------------------------------------------------------------------
    def _publish(self, img_msg, res, img, t_wall0):
        try:
            self._publish_all(img_msg, res, img, t_wall0)
        except Exception:
            if rclpy.ok():
                raise      # shutting down otherwise: the context is gone

    def _publish_all(self, img_msg, res, img, t_wall0):
        # The pose before the status: a lockstep sim_node goes on past t_frame + vision_delay
        # once the status has come, and controller_node uses the pose from then on (so it
        # must already be on its way).
        header = img_msg.header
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
        conv.fill_status(res, st, self.frames_dropped, self.frames_skipped, self.resets)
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
        if self.frames % self.map_every == 0 and self.pub_map.get_subscription_count() > 0:
            cloud = PointCloud2()
            cloud.header = pose.header
            conv.points_to_cloud(self.vslam.map_points(), cloud)
            self.pub_map.publish(cloud)

    # -- services --------------------------------------------------------------------------
    def _srv_reset(self, request, response):
        if self.vslam is None:
            response.success = False
            response.message = 'no camera info yet'
            return response
        imu = self._imu_attitude()
        self._flush_held()
        self.vslam.reset(imu)
        self.last_stamp = None
        self._align_at = None
        response.success = True
        response.message = 'filter re-initialised' + (' with the IMU attitude' if imu is not None
                                                      else ' keeping the attitude')
        return response

    def _srv_align(self, request, response):
        if self.vslam is None:
            response.success = False
            response.message = 'no camera info yet'
        elif self.imu_q is None:
            response.success = False
            response.message = 'no /imu/data orientation received'
        else:
            self.vslam.align(self.imu_q)
            self.aligned = True
            rpy = conv.rpy_deg(self.imu_q)
            response.success = True
            response.message = (f'aligned to IMU attitude roll {rpy[0]:.1f} pitch {rpy[1]:.1f} '
                                f'yaw {rpy[2]:.1f} deg')
        return response

    def summary(self):
        resets = self.resets + (self.vslam.reset_count if self.vslam else 0)
        return (f'processed {self.frames} frames, dropped {self.frames_dropped}, last image '
                f'sequence number {self.last_seq}, resets {resets}')


def _spin(node):
    """qnode.spin_node, then the one-line summary; SIGINT between executor steps can make taking
    a message fail inside rclpy once the context is shut down (not an error then)."""
    try:
        qnode.spin_node(node)
    except RuntimeError:
        if rclpy.ok():
            raise
    finally:
        print(f'vslam_node: {node.summary()}', flush=True)


def main(args=None):
    return qnode.run('vslam_node', VslamNode, args, spin=_spin)


if __name__ == '__main__':
    sys.exit(main())
