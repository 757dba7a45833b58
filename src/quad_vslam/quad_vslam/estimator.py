"""The V-SLAM with its life cycle (pure Python, no ROS): what vslam_node runs on its messages.

`VslamEstimator(config)` is fed inputs with their stamps [s] and returns the frames to
publish (`Output`: the caller's tag of the frame, its `slam.FrameResult`, its image):

* `on_camera_info(t, key, model)`: a camera (`key` identifies its calibration); the first,
  or a changed one, makes a new filter (`make_filter`). Frames that came before the first
  camera info (at most EARLY_FRAMES, within EARLY_SPAN_S of its stamp) are processed with it.
* `on_imu(t, q_map_body)`: an IMU attitude (w-first). The map is aligned to it once, on the
  first frame at least `align_delay` after the first image, with the IMU attitude *of that
  frame's stamp*: the alignment waits for it, and so do that frame's outputs (they carry the
  aligned pose). After a LOST the filter restarts from the IMU attitude (refined to the
  frame's own when it comes).
* `on_imu_raw(t, gyro)` (motion_model gyro): a gyro sample; returns the IMU-rate pose
  (`gyro_slam.FastPose`) and any frame that waited for the samples up to its capture stamp
  (at most IMU_STALL_S of stamp time: an IMU that lags more does not hold the images).
* `on_image(t, image, seq, tag)`: a mono8 frame; `seq` the publication sequence number (0 if
  unknown: drops are then counted from stamp gaps). Frames of the wrong size, with a stamp
  not after the previous one, or refused by the filter are skipped and counted; a filter
  exception re-initialises it (from the IMU attitude if there is one); the frame is lost.
* `reset()`, `align_to_imu()`: the node's services.

Log lines are returned as quad_common.events.Event (`take_events`).
"""
import collections
from dataclasses import dataclass, field
import math
from typing import NamedTuple

import numpy as np
from quad_common.events import Event

from . import gyro_slam
from . import quaternion as quat
from . import slam
from .params import MOTION_MODELS, NODE_DEFAULTS as _N


class Output(NamedTuple):
    tag: object                 # what the caller passed with the frame (e.g. its header)
    result: slam.FrameResult
    image: np.ndarray


@dataclass(frozen=True)
class EstimatorConfig:
    """The filter's and the life cycle's settings; defaults, units and ranges of the node
    parameters: params.VSLAM_NODE."""
    filter: slam.VslamConfig = field(default_factory=slam.VslamConfig)
    gyro: gyro_slam.GyroConfig = field(default_factory=gyro_slam.GyroConfig)
    motion_model: str = _N['motion_model']
    align_on_start: bool = _N['align_on_start']
    imu_max_age: float = _N['imu_max_age']
    align_delay: float = _N['align_delay']

    def __post_init__(self):
        if self.motion_model not in MOTION_MODELS:
            raise ValueError(f"motion_model must be 'constant_velocity' or 'gyro', got "
                             f'{self.motion_model!r}')


class VslamEstimator:
    IMU_STALL_S = 0.2     # gyro model: frames wait at most this much stamp time for the IMU
    EARLY_FRAMES = 30     # frames kept for the first camera info (its subscription may match
    EARLY_SPAN_S = 1.0    # after the image's): at most this many, within this of its stamp [s]
    IMU_HISTORY = 400     # /imu/data attitudes kept for the alignment (2 s at 200 Hz)

    def __init__(self, config: EstimatorConfig = EstimatorConfig()):
        self.cfg = config
        self.vslam = None           # the filter, once a camera info came
        self.cam_key = None
        self.imu_hist = collections.deque(maxlen=self.IMU_HISTORY)   # (stamp, q)
        self.first_imu_stamp = None
        self.first_frame_stamp = None
        self.last_imu_raw = None
        self.aligned = False
        self._align_at = None       # (frame stamp, filter attitude then, announce it):
        #                             the alignment waiting for the IMU attitude of that stamp
        self._held = None           # the aligned frame's Output, returned once it is aligned
        self._deferred = None       # frame waiting for the gyro samples up to its stamp
        self._early = collections.deque()   # (t, image, seq, tag) before any camera info
        self.last_stamp = None
        self.period = None
        self.last_seq = None
        self.frames = 0
        self.frames_dropped = 0
        self.frames_skipped = 0     # received, not processed (bad, or refused by the filter)
        self.resets = 0             # filters made again (a changed calibration)
        self._events = []

    def take_events(self):
        ev, self._events = self._events, []
        return ev

    def _log(self, level, text, once=None):
        self._events.append(Event(level, text, once))

    @property
    def imu_q(self):
        """Latest IMU attitude (w-first), None before the first."""
        return self.imu_hist[-1][1] if self.imu_hist else None

    def make_filter(self, model):
        g = self.cfg.gyro
        if self.cfg.motion_model == 'gyro':
            return gyro_slam.GyroVslam(model, self.cfg.filter, g)
        if g.ransac or g.coarse_to_fine:
            return gyro_slam.RobustVslam(model, self.cfg.filter, g)
        return slam.Vslam(model, self.cfg.filter)

    # -- inputs ----------------------------------------------------------------------------
    def on_camera_info(self, t, key, model):
        if key == self.cam_key:
            return []
        first = self.vslam is None
        out = self._flush_held()
        self.cam_key = key
        self.vslam = self.make_filter(model)
        self.last_stamp = None
        self._align_at = None
        if not first:
            self.resets += 1
            self._log('warning', 'camera calibration changed: filter re-initialised')
        early, self._early = self._early, collections.deque()
        if first and early:
            # processed with it (the same camera): a late camera info loses no frame
            use = [f for f in early if abs(f[0] - t) <= self.EARLY_SPAN_S]
            dropped = len(early) - len(use)
            self.frames_dropped += dropped
            self._log('info', f'{len(use)} frame(s) received before the camera info '
                      'processed with it' + (f', {dropped} older dropped' if dropped else ''))
            for frame in use:
                out += self.on_image(*frame)
        return out

    def on_imu(self, t, q_map_body):
        q = np.asarray(q_map_body, dtype=float)
        n = float(np.linalg.norm(q))
        if not math.isfinite(n) or abs(n - 1.0) > 0.1:
            self._log('warning', f'/imu/data orientation is not a unit quaternion ({n})',
                      'imu_bad')
            return []
        self.imu_hist.append((t, q / n))
        if self.first_imu_stamp is None:
            self.first_imu_stamp = t
        return self._resolve_alignment()

    def on_imu_raw(self, t, gyro, debug=False):
        """(FastPose or None, [Output]); raises ValueError for a sample the filter refuses."""
        if self.vslam is None or (self.last_imu_raw is not None and t == self.last_imu_raw):
            return None, []             # no filter yet, or a re-published sample
        fp = self.vslam.add_imu(t, gyro)
        self.last_imu_raw = t
        out = []
        if self._deferred is not None and t >= self._deferred[0]:
            deferred, self._deferred = self._deferred, None
            out = self._process(*deferred, debug=debug)
            fp = self.vslam.fast_pose()
        return fp, out

    def on_image(self, t, image, seq, tag, debug=False):
        if self.vslam is None:
            # kept for the first camera info (the newest EARLY_FRAMES; a frame sent again
            # only once)
            if self._early and self._early[-1][0] == t:
                return []
            if len(self._early) == self.EARLY_FRAMES:
                self._early.popleft()
                self.frames_dropped += 1
            self._early.append((t, image, seq, tag))
            self._log('warning', 'image received before a valid /camera/camera_info: kept (up '
                      f'to {self.EARLY_FRAMES} frames) for it', 'noinfo')
            return []
        cam = self.vslam.camera
        if image.shape != (cam.height, cam.width):
            self.frames_skipped += 1
            self._log('warning', f'image {image.shape[1]}x{image.shape[0]} does not match '
                      f'camera info {cam.width}x{cam.height}: skipped', ('size', image.shape))
            return []
        if self.last_stamp is not None and not t > self.last_stamp:
            self.frames_skipped += 1
            self._log('warning', f'image stamp {t:.6f} not after the previous '
                      f'{self.last_stamp:.6f}: skipped', 'stamp')
            return []
        self._count_dropped(t, seq)
        self.last_stamp = t
        if self.cfg.motion_model == 'gyro':
            if self.last_imu_raw is None:
                self._log('warning', 'motion_model gyro but no /imu/data_raw yet: the attitude '
                          'is predicted without rotation', 'no_raw')
            elif t - self.last_imu_raw > self.IMU_STALL_S:
                self._log('warning', '/imu/data_raw lags the images by more than '
                          f'{self.IMU_STALL_S} s: frames processed without waiting', 'raw_stall')
                self._deferred = None
            elif t > self.last_imu_raw:
                # the gyro samples up to the capture time are still on their way: wait for
                # them (a frame already waiting is replaced: the newest frame is processed)
                if self._deferred is not None:
                    self.frames_dropped += 1
                self._deferred = (t, image, tag)
                return []
        return self._process(t, image, tag, debug=debug)

    # -- services --------------------------------------------------------------------------
    def reset(self):
        """(success, message, [Output]): the filter re-initialised (from the IMU attitude)."""
        if self.vslam is None:
            return False, 'no camera info yet', []
        imu = self._imu_attitude()
        out = self._flush_held()
        self.vslam.reset(imu)
        self.last_stamp = None
        self._align_at = None
        return True, 'filter re-initialised' + (' with the IMU attitude' if imu is not None
                                                else ' keeping the attitude'), out

    def align_to_imu(self):
        """(success, message): the map aligned to the latest IMU attitude now."""
        if self.vslam is None:
            return False, 'no camera info yet'
        if self.imu_q is None:
            return False, 'no /imu/data orientation received'
        self.vslam.align(self.imu_q)
        self.aligned = True
        return True, 'aligned to IMU attitude roll {:.1f} pitch {:.1f} yaw {:.1f} deg'.format(
            *np.degrees(quat.to_euler_rpy(self.imu_q)))

    def summary(self):
        resets = self.resets + (self.vslam.reset_count if self.vslam else 0)
        return (f'processed {self.frames} frames, dropped {self.frames_dropped}, last image '
                f'sequence number {self.last_seq}, resets {resets}')

    # -- internals -------------------------------------------------------------------------
    def _imu_attitude(self, t_img=None):
        if self.imu_q is None:
            return None
        if t_img is not None and self.cfg.imu_max_age > 0 and \
                abs(t_img - self.imu_hist[-1][0]) > self.cfg.imu_max_age:
            return None
        return self.imu_q

    def _count_dropped(self, t, seq):
        """Frames lost before this one: publication sequence gaps, else stamp gaps."""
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

    def _resolve_alignment(self):
        """Apply a pending frame alignment once the IMU attitude has reached its stamp."""
        if self._align_at is None or not self.imu_hist or self.imu_hist[-1][0] < self._align_at[0]:
            return []
        t_a, q_then, announce = self._align_at
        self._align_at = None
        _, q = min(self.imu_hist, key=lambda s: abs(s[0] - t_a))    # nearest to the frame
        c = self.vslam.realign(q_then, q)
        if announce:
            self.aligned = True
            self._log('info', 'attitude aligned to /imu/data: roll {:.2f} pitch {:.2f} yaw '
                      '{:.2f} deg'.format(*np.degrees(quat.to_euler_rpy(q))))
        if self._held is None:
            return []
        held, self._held = self._held, None      # the aligned frame, with its aligned pose
        return [held._replace(result=held.result.turned(c))]

    def _flush_held(self):
        """The held frame as it is (its alignment did not come before the next frame)."""
        held, self._held = self._held, None
        return [held] if held is not None else []

    def _process(self, t, image, tag, debug=False):
        out = self._flush_held()
        try:
            res = self.vslam.feed_frame(t, image, debug=debug)
        except ValueError as e:
            self.frames_skipped += 1
            self._log('warning', f'frame skipped: {e}', ('feed', str(e)[:40]))
            return out
        except Exception as e:  # a filter bug must not take the node down
            self._log('error', f'filter failed on this frame ({e!r}); re-initialised')
            self.vslam.reset(self._imu_attitude(t))
            self._align_at = None
            return out
        self.frames += 1
        if self.first_frame_stamp is None:
            self.first_frame_stamp = t
        if (self.cfg.align_on_start and not self.aligned and self._align_at is None
                and res.state != slam.LOST
                and self.first_imu_stamp is not None and self.first_imu_stamp <= t
                and t >= self.first_frame_stamp + self.cfg.align_delay):
            # Align this frame to the IMU attitude of its own time (consistent while the
            # vehicle moves), applied once the estimate for that time is here: now or with a
            # later IMU attitude. So the result does not depend on how far the IMU estimator
            # lags. Which frame is counted from the first image, not from the first IMU
            # attitude received (its subscription may match late under load). Its own outputs
            # wait for that estimate too, so that they carry the aligned pose (evaluations
            # would otherwise see one frame at the unaligned attitude).
            self._align_at = (t, self.vslam.attitude(), True)
            self._held = Output(tag, res, image)
            return out + self._resolve_alignment()
        if res.state == slam.LOST:
            reason = getattr(self.vslam, 'lost_reason', '')
            imu = self._imu_attitude(t)
            self._align_at = None
            if imu is not None:
                # the latest estimate at once, refined to this frame's own when it is here
                self.vslam.align(imu)
                self._align_at = (t, self.vslam.attitude(), False)
                out += self._resolve_alignment()
            self._log('warning', f'V-SLAM lost ({reason}); re-initialised'
                      + (' with the IMU attitude' if imu is not None else ''))
            res.q_map_body = self.vslam.attitude()
        return out + [Output(tag, res, image)]
