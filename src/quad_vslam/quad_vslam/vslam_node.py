"""vslam_node: camera images → EKF V-SLAM pose of base_link in map (docs/CONTRACT.md).

Processing happens inside the image callback on a depth-1 sensor-data subscription, so the
newest frame is always the one processed; frames that were replaced while the node was
busy are counted as dropped from the gaps between consecutive image stamps.
"""
import collections
import math
import re
import sys
import time

from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
import numpy as np
from quad_interfaces.msg import VslamStatus
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, Image, Imu, PointCloud2
from std_srvs.srv import Trigger

from . import conversions as conv
from . import debug_draw
from . import gyro_slam
from . import quaternion as quat
from . import slam

# name: (default, description, (min, max) or None)
_FILTER_PARAMS = {
    'max_features': (15, 'features in the state at most', (1, 200)),
    'min_visible': (5, 'add features when fewer are predicted visible', (1, 100)),
    'max_new_per_frame': (4, 'features initialised per frame at most', (1, 50)),
    'rho0': (0.1, 'initial inverse depth [1/unit]', (1e-4, 10.0)),
    'rho_var': (0.5, 'initial inverse-depth variance [1/unit^2]', (1e-6, 100.0)),
    'pixel_var': (0.25, 'measurement noise R [px^2]', (1e-4, 100.0)),
    'sigma_a': (1.0, 'linear acceleration noise [unit/s^2]', (1e-6, 1000.0)),
    'sigma_alpha': (12.0, 'angular acceleration noise [rad/s^2]', (1e-6, 1000.0)),
    'noise_dt_ref': (1.0 / 30.0, 'the noise sigmas hold at this frame interval, scaled as '
                     'continuous noise at other rates; 0 = the thesis per-frame form [s]',
                     (0.0, 10.0)),
    'init_v_std': (0.05, 'initial velocity std [unit/s]', (0.0, 100.0)),
    'init_w_std': (0.05, 'initial angular-rate std [rad/s]', (0.0, 100.0)),
    'patch_half': (10, 'patch half size (10 -> 21x21) [px]', (3, 40)),
    'patch_warp': (True, 'warp patches by the predicted rotation', None),
    'ncc_min': (0.80, 'accept NCC peaks at or above [-]', (0.0, 1.0)),
    'unique_margin': (0.1, 'reject a match when another correlation peak in the search '
                      'ellipse scores within this of the best (repeated texture); 0 = off [-]',
                      (0.0, 1.0)),
    'distinct_radius': (30.0, 'new features need no repeat of their patch this near; '
                        '0 = off [px]', (0.0, 500.0)),
    'chi2_search': (5.991, 'search ellipse chi^2 (2 dof; 5.991 = 95 %) [-]', (0.1, 100.0)),
    'chi2_gate': (9.21, 'innovation gate chi^2 (2 dof) [-]', (0.1, 1000.0)),
    'max_search_half': (50.0, 'search box half size limit [px]', (2.0, 1000.0)),
    'fail_score': (10.0, 'score added when visible but not found [-]', (0.0, 1000.0)),
    'delete_attempts': (10, 'searches before the match-ratio test', (1, 10000)),
    'delete_ratio': (0.5, 'delete below this match ratio [-]', (0.0, 1.0)),
    'delete_consecutive': (6, 'delete after this many failures in a row', (1, 10000)),
    'min_feature_distance': (25.0, 'new features this far from others [px]', (1.0, 500.0)),
    'detect_quality': (0.02, 'goodFeaturesToTrack quality level [-]', (1e-4, 1.0)),
    'cartesian_conversion': (False, 'convert low-linearity features to XYZ', None),
    'linearity_threshold': (0.1, 'linearity index threshold [-]', (0.0, 10.0)),
    'lost_frames': (8, 'frames with nothing matched before LOST', (1, 10000)),
    'nis_lost': (40.0, 'mean NIS above this ... [-]', (1.0, 1e6)),
    'nis_lost_frames': (4, '... for this many frames in a row -> LOST', (1, 10000)),
}

# Options beyond the thesis (GyroConfig): name: (GyroConfig field, default, description, range)
_GYRO_PARAMS = {
    'gyro_noise': ('gyro_noise', 1.0e-3, 'gyro white-noise density in the filter '
                   '[rad/s/sqrt(Hz)]', (1e-7, 1.0)),
    'gyro_bias_walk': ('bias_walk', 1.0e-4, 'gyro bias random walk [rad/s^2/sqrt(Hz)]',
                       (0.0, 1.0)),
    'gyro_init_bias_std': ('init_bias_std', 0.1, 'initial gyro bias std; MEMS gyros start '
                           'several deg/s off [rad/s]', (0.0, 1.0)),
    'latency_compensation': ('latency_compensation', True, 'gyro model: apply each frame at '
                             'its capture stamp through the IMU buffer', None),
    'imu_buffer_s': ('imu_buffer_s', 1.0, 'IMU history kept for late frames [s]',
                     (0.05, 10.0)),
    'ransac': ('ransac', False, '1-point RANSAC on the matches', None),
    'ransac_threshold_px': ('ransac_threshold_px', 1.5, '1-point RANSAC inlier threshold [px]',
                            (0.1, 50.0)),
    'coarse_to_fine': ('coarse_to_fine', False, 'half-resolution search first when the '
                       'search box is large', None),
    'pyramid_min_half': ('pyramid_min_half', 16.0, 'search boxes larger than this go '
                         'coarse-to-fine [px]', (2.0, 1000.0)),
}


def _descriptor(desc, rng):
    d = ParameterDescriptor(description=desc)
    if rng is not None:
        lo, hi = rng
        if isinstance(lo, int) and isinstance(hi, int):
            d.integer_range = [IntegerRange(from_value=lo, to_value=hi, step=1)]
        else:
            d.floating_point_range = [FloatingPointRange(from_value=float(lo),
                                                         to_value=float(hi), step=0.0)]
    return d


class VslamNode(Node):
    IMU_STALL_S = 0.2     # gyro model: frames wait at most this much stamp time for the IMU
    EARLY_FRAMES = 30     # frames kept for the first camera info (its subscription may match
    EARLY_SPAN_S = 1.0    # after the image's): at most this many, within this of its stamp [s]

    def __init__(self):
        super().__init__('vslam_node')
        for name, (default, desc, rng) in _FILTER_PARAMS.items():
            self.declare_parameter(name, default, _descriptor(desc, rng))
        self.declare_parameter('camera_mount_rpy_deg', [0.0, 0.0, 0.0], ParameterDescriptor(
            description='camera mount rotation about body x y z applied to the forward-looking '
                        'camera_optical mount [deg]'))
        self.declare_parameter('align_on_start', False, ParameterDescriptor(
            description='align the attitude to the first /imu/data orientation'))
        self.declare_parameter('align_delay', 0.0, _descriptor(
            'align_on_start: align at the first frame this long (stamp time) after the first '
            'image, once /imu/data has started, so the IMU estimate has settled [s]',
            (0.0, 1e6)))
        self.declare_parameter('imu_max_age', 0.5, _descriptor(
            'IMU attitude older than this (vs the image stamp) is not used [s]', (0.0, 1e6)))
        self.declare_parameter('map_frame', 'map', ParameterDescriptor(description='map frame'))
        self.declare_parameter('map_publish_every', 5, _descriptor(
            'publish /vslam/map every n processed frames', (1, 10000)))
        self.declare_parameter('motion_model', 'constant_velocity', ParameterDescriptor(
            description="'constant_velocity' (the thesis) or 'gyro' (attitude propagated with "
                        'the bias-estimated /imu/data_raw gyro; /vslam/pose_fast at the IMU '
                        'rate)'))
        for name, (_, default, desc, rng) in _GYRO_PARAMS.items():
            self.declare_parameter(name, default, _descriptor(desc, rng))

        self.cfg = self._make_config()
        self.map_frame = self.get_parameter('map_frame').value
        self.align_on_start = bool(self.get_parameter('align_on_start').value)
        self.imu_max_age = float(self.get_parameter('imu_max_age').value)
        self.align_delay = float(self.get_parameter('align_delay').value)
        self.first_imu_stamp = None
        self.first_frame_stamp = None
        self.map_every = int(self.get_parameter('map_publish_every').value)
        self.motion_model = self.get_parameter('motion_model').value
        if self.motion_model not in ('constant_velocity', 'gyro'):
            raise ValueError(f"motion_model must be 'constant_velocity' or 'gyro', got "
                             f'{self.motion_model!r}')
        self.gcfg = gyro_slam.GyroConfig(**{
            field: self.get_parameter(name).value
            for name, (field, _, _, _) in _GYRO_PARAMS.items()})
        self.last_imu_raw = None
        self._deferred = None       # frame waiting for the gyro samples up to its stamp

        self.vslam = None
        self.cam_key = None
        self.camera_info = None
        self.imu_hist = collections.deque(maxlen=400)  # (stamp, q) of /imu/data, 2 s at 200 Hz
        self.aligned = False
        self._align_at = None       # (frame stamp, filter attitude then, log it): alignment
        #                             waiting for the /imu/data of that stamp
        self.last_stamp = None
        self.period = None
        self.last_seq = None
        self._early = collections.deque()   # (image, message info) before any camera info
        self.frames_dropped = 0
        self.frames = 0
        self.resets = 0
        self._warned = set()

        latest = QoSProfile(depth=1, reliability=qos_profile_sensor_data.reliability,
                            durability=qos_profile_sensor_data.durability,
                            history=qos_profile_sensor_data.history)
        self.create_subscription(Image, '/camera/image_raw', self._on_image, latest)
        self.create_subscription(CameraInfo, '/camera/camera_info', self._on_info,
                                 qos_profile_sensor_data)
        # deep queue: every estimate reaches the alignment history while a frame is processed
        imu_qos = QoSProfile(depth=100, reliability=qos_profile_sensor_data.reliability,
                             durability=qos_profile_sensor_data.durability,
                             history=qos_profile_sensor_data.history)
        self.create_subscription(Imu, '/imu/data', self._on_imu, imu_qos)
        if self.motion_model == 'gyro':
            # deep queue: samples wait while a frame is processed
            raw_qos = QoSProfile(depth=100, reliability=qos_profile_sensor_data.reliability,
                                 durability=qos_profile_sensor_data.durability,
                                 history=qos_profile_sensor_data.history)
            self.create_subscription(Imu, '/imu/data_raw', self._on_imu_raw, raw_qos)
            self.pub_fast = self.create_publisher(
                PoseStamped, '/vslam/pose_fast', QoSProfile(
                    depth=10, reliability=qos_profile_sensor_data.reliability))
        rel = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.pub_pose = self.create_publisher(PoseStamped, '/vslam/pose', rel)
        self.pub_pose_cov = self.create_publisher(PoseWithCovarianceStamped, '/vslam/pose_cov',
                                                  rel)
        self.pub_status = self.create_publisher(VslamStatus, '/vslam/status', rel)
        self.pub_debug = self.create_publisher(Image, '/vslam/debug_image',
                                               qos_profile_sensor_data)
        self.pub_map = self.create_publisher(PointCloud2, '/vslam/map',
                                             QoSProfile(depth=1,
                                                        reliability=ReliabilityPolicy.RELIABLE))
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
    def _make_config(self):
        kw = {name: self.get_parameter(name).value for name in _FILTER_PARAMS}
        rpy = [float(v) for v in self.get_parameter('camera_mount_rpy_deg').value]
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

    def _warn_once(self, key, text):
        if key not in self._warned:
            self._warned.add(key)
            self.get_logger().warning(text + ' (further occurrences are not logged)')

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
        if self.imu_q is not None and self.align_on_start and self.align_delay <= 0.0:
            self.vslam.reset(self.imu_q)
            self.aligned = True
        early, self._early = self._early, collections.deque()
        if first and early:
            # Frames that arrived before the first camera info: processed with it (the same
            # camera), so a late match of the camera info subscription loses no frame.
            t_info = _stamp_s(msg.header.stamp)
            use = [f for f in early if abs(_stamp_s(f[0].header.stamp) - t_info)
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
        self.imu_hist.append((_stamp_s(msg.header.stamp), q / n))
        if self.first_imu_stamp is None:
            self.first_imu_stamp = self.imu_stamp
        if (self.align_on_start and not self.aligned and self.vslam is not None
                and self.align_delay <= 0.0):
            self._align_on_start()
        self._resolve_alignment()

    def _on_imu_raw(self, msg):
        if self.vslam is None:
            return
        t = _stamp_s(msg.header.stamp)
        if self.last_imu_raw is not None and t == self.last_imu_raw:
            return                      # a re-published sample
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

    def _align_on_start(self):
        self.vslam.align(self.imu_q)
        self._aligned_to(self.imu_q)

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
        self.vslam.realign(q_then, q)
        if announce:
            self._aligned_to(q)
        return True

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
        t = _stamp_s(msg.header.stamp)
        try:
            img, converted = conv.image_to_mono8(msg)
        except ValueError as e:
            self._warn_once(('enc', msg.encoding), f'bad image skipped: {e}')
            return
        if converted:
            self._warn_once(('conv', converted), f'image encoding {converted} converted to '
                                                 'mono8 (the contract says mono8)')
        cam = self.vslam.camera
        if img.shape != (cam.height, cam.width):
            self._warn_once(('size', img.shape), f'image {img.shape[1]}x{img.shape[0]} does '
                            f'not match camera info {cam.width}x{cam.height}: skipped')
            return
        if self.last_stamp is not None and not t > self.last_stamp:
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
        want_debug = self.pub_debug.get_subscription_count() > 0
        try:
            res = self.vslam.feed_frame(t, img, debug=want_debug)
        except ValueError as e:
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
                and self.align_delay > 0.0 and self.first_imu_stamp is not None
                and self.first_imu_stamp <= t and t >= self.first_frame_stamp + self.align_delay):
            # Align this frame to the IMU attitude of its own time (consistent while the
            # vehicle moves), applied once dcm_node's estimate for that time is here: now or
            # with a later /imu/data. So the result does not depend on how far dcm_node lags.
            # Which frame is counted from the first image, not from the first /imu/data this
            # node happened to receive (its subscription may match late under load).
            self._align_at = (t, self.vslam.attitude(), True)
            if self._resolve_alignment():
                res.q_map_body = self.vslam.attitude()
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
        st.state = int(res.state)
        st.features_in_map = res.features_in_map
        st.features_predicted = res.features_predicted
        st.features_matched = res.features_matched
        st.features_added = res.features_added
        st.features_removed = res.features_removed
        st.mean_nis = float(res.mean_nis)
        st.processing_time_ms = float((time.perf_counter() - t_wall0) * 1e3)
        stamp_ns = header.stamp.sec * 1_000_000_000 + header.stamp.nanosec
        st.latency_ms = float((now_ns - stamp_ns) * 1e-6)
        st.frames_dropped = self.frames_dropped
        st.reset_count = self.vslam.reset_count + self.resets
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


def _stamp_s(stamp):
    return stamp.sec + stamp.nanosec * 1e-9


def main(args=None):
    try:
        rclpy.init(args=args)
    except RCLError as exc:   # malformed --ros-args or parameter file
        text = re.sub(r',? at \S+:\d+', '', ' '.join(str(exc).split()))
        print(f'vslam_node: cannot start: {text}', file=sys.stderr)
        return 2
    node = None
    try:
        try:
            node = VslamNode()
        except (ParameterException, ValueError, TypeError) as exc:
            # out-of-range / wrongly typed parameter: one line with the allowed range
            text = ' '.join(str(exc).split())
            if 'Reason: ' in text:
                text = text.split('Reason: ', 1)[1].rsplit(': ', 1)[0]
            print(f'vslam_node: bad parameter: {text}; not started', file=sys.stderr)
            return 2
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (RCLError, RuntimeError):
        # SIGINT can land between executor steps: the context is then already shut down, and
        # taking a message (with its info) can then fail inside rclpy
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            print(f'vslam_node: {node.summary()}', flush=True)
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    sys.exit(main())
