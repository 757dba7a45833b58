"""Gyro-aided, multi-rate V-SLAM with latency compensation and 1-point RANSAC.

Options on top of the thesis's filter (`slam.Vslam`), which is reused for everything but the
prediction (GyroVslam replaces `predict` and calls the thesis's `correct`), the search and the
outlier handling (the RobustMatching policy, also usable with the thesis's prediction:
RobustVslam):

- Gyro-aided prediction (`gyro_motion`): between frames the camera attitude is propagated with
  the bias-corrected gyro at the IMU rate instead of the constant-velocity guess; the gyro
  bias (camera axes) occupies the ω slots of the state, so the state size is unchanged.
- Multi-rate output: `add_imu` propagates a copy of the camera state (attitude and its 13×13
  covariance block) to every IMU sample and returns the current base_link attitude.
- Latency compensation: the full filter is kept at the time of the last applied frame; a
  frame stamped t_f (capture time) is applied at t_f — the filter is propagated there
  through the buffered IMU samples, updated, and the output state is re-propagated through
  the buffered samples up to the newest one. Without it (`latency_compensation=False`) a
  frame is applied at the newest IMU time, i.e. as if it had been captured on arrival.
- 1-point RANSAC (`ransac`) on the matches before the EKF update, with rescue of
  high-innovation inliers.
- Coarse-to-fine search (`pyramid`) when the search ellipse is large; patches are warped by
  the predicted rotation as in the thesis filter (`patch_warp`).

Gyro samples are body (FLU, base_link) rates [rad/s]; the camera-to-body mounting is the
filter's q_body_cam. The accelerometer is not used.
"""
from collections import deque
from dataclasses import dataclass
import time

import numpy as np

from . import gyro_motion as gm
from . import pyramid
from . import quaternion as quat
from . import ransac
from . import slam
from .params import GYRO_DEFAULTS as _D


@dataclass
class GyroConfig:
    """Options beyond the thesis; defaults, units and ranges of the node parameters:
    params.GYRO (names there: gyro_bias_walk = bias_walk, gyro_init_bias_std = init_bias_std,
    gyro_scale_noise = scale_noise)."""
    gyro_noise: float = _D['gyro_noise']
    scale_noise: float = _D['scale_noise']
    bias_walk: float = _D['bias_walk']
    init_bias_std: float = _D['init_bias_std']
    latency_compensation: bool = _D['latency_compensation']
    imu_buffer_s: float = _D['imu_buffer_s']
    ransac: bool = _D['ransac']
    ransac_threshold_px: float = _D['ransac_threshold_px']
    ransac_max_hypotheses: int = 30     # [count]
    ransac_min_matches: int = 4     # fewer matches: plain update [count]
    ransac_min_consensus: float = 0.5   # smaller consensus (fraction of matches): plain update
    coarse_to_fine: bool = _D['coarse_to_fine']
    pyramid_min_half: float = _D['pyramid_min_half']
    seed: int = 0                   # RANSAC sampling seed


@dataclass
class FastPose:
    t: float                        # sample time [s]
    q_map_body: np.ndarray          # base_link attitude in map, w-first [-]
    omega_body: np.ndarray          # bias-corrected body rate [rad/s]
    cov_att: np.ndarray             # small-angle attitude covariance (map frame) [rad²]
    bias_body: np.ndarray           # gyro bias estimate, body axes [rad/s]
    p_map: np.ndarray               # base_link (camera) position in map [filter units]


class RobustMatching(slam.ThesisMatching):
    """1-point RANSAC and coarse-to-fine search: the search and update policy of a slam.Vslam
    (`slam.Vslam(camera, config, RobustMatching(gyro_config))`). RANSAC outliers count as
    failed searches for the map management. With `ransac` and `coarse_to_fine` off it is the
    thesis's policy."""

    def __init__(self, gyro_config=None):
        self.gcfg = gyro_config or GyroConfig()
        self.rng = np.random.default_rng(self.gcfg.seed)
        self.inlier_ratio = 0.5
        self.ransac_rejected = 0
        self.ransac_rescued = 0
        self.coarse_searches = 0
        self.ransac_no_consensus = 0
        self.rejected = []          # this frame's matches rejected by RANSAC

    def begin_frame(self, filt):
        self.rejected = []

    def end_frame(self, filt, res):
        if self.rejected:
            filt.count_as_failed(self.rejected)
            res.features_matched -= len(self.rejected)
        self.rejected = []
        return res

    def matcher(self, filt, image):
        if not self.gcfg.coarse_to_fine:
            return super().matcher(filt, image)
        c = filt.cfg
        ps = pyramid.PyramidSearch(image, c.chi2_search, c.ncc_min, c.max_search_half,
                                   self.gcfg.pyramid_min_half, unique_margin=c.unique_margin)

        def match(template, uv, S):
            n0 = ps.coarse_searches
            mt = ps.search(template, uv, S)
            self.coarse_searches += ps.coarse_searches - n0
            return mt
        return match

    def update(self, filt, feats, z, h, Hc, Hf):
        g = self.gcfg
        m = len(feats)
        if not g.ransac or m < g.ransac_min_matches:
            return filt.ekf_update(feats, z, h, Hc, Hf)
        n = filt.x.size
        H = np.zeros((2 * m, n))
        for j, f in enumerate(feats):
            H[2 * j:2 * j + 2, :7] = Hc[j, :, :7]
            H[2 * j:2 * j + 2, f.offset:f.offset + f.dim] = Hf[j]
        nu = (z - h).ravel()
        PHt = filt.P @ H.T
        S = H @ PHt
        filt.add_measurement_noise(S, Hc)
        sel = ransac.select(nu, H, PHt, S, g.ransac_threshold_px, g.ransac_max_hypotheses,
                            self.rng)
        inl = sel.inliers
        n_in = int(np.count_nonzero(inl))
        self.inlier_ratio = 0.9 * self.inlier_ratio + 0.1 * n_in / m
        if n_in < g.ransac_min_consensus * m:
            self.ransac_no_consensus += 1
            return filt.ekf_update(feats, z, h, Hc, Hf)
        ii = np.flatnonzero(inl)
        filt.ekf_update([feats[i] for i in ii], z[ii], h[ii], Hc[ii], [Hf[i] for i in ii])
        # rescue: the high-innovation matches against the updated state, χ² gate
        rest = np.flatnonzero(~inl)
        if not len(rest):
            return
        uv_all, valid, Hc_all, Hf_all = filt.predict_measurements()
        pos = {id(f): k for k, f in enumerate(filt.feats)}
        fr = [feats[i] for i in rest]
        kk = [pos[id(f)] for f in fr]
        Hc_r = Hc_all[kk]
        Hf_r = [Hf_all[k] for k in kk]
        S_r = filt.innovation_cov(fr, Hc_r, Hf_r)
        nu_r = z[rest] - uv_all[kk]
        d2 = np.einsum('ki,kij,kj->k', nu_r, np.linalg.inv(S_r), nu_r)
        good = valid[kk] & (d2 <= filt.cfg.chi2_gate)
        for j, f in enumerate(fr):
            if not good[j]:
                self.rejected.append(f)
        self.ransac_rejected += int(np.count_nonzero(~good))
        gi = np.flatnonzero(good)
        if len(gi):
            self.ransac_rescued += len(gi)
            filt.ekf_update([fr[i] for i in gi], z[rest][gi], uv_all[kk][gi], Hc_r[gi],
                            [Hf_r[i] for i in gi])


class GyroVslam(slam.Vslam):
    """`add_imu(t, gyro)` per IMU sample, `feed_frame(t_capture, image)` per frame.

    The thesis filter with the gyro motion model in place of its `predict`, and the
    RobustMatching policy (RANSAC / coarse-to-fine as gyro_config says)."""

    def __init__(self, camera, config=None, gyro_config=None):
        self.gcfg = gyro_config or GyroConfig()
        self.imu_t = deque()
        self.imu_w = deque()
        self.t_filter = None        # time of the full filter state [s]
        self._fast = None           # (t, x_c, P_cc) of the output state
        self._bias_keep = None      # (b, P_bb) carried over a reset
        self.frames_late_dropped = 0
        super().__init__(camera, config, RobustMatching(self.gcfg))
        self._aligner = None        # the gyro measures the rotation between frames
        self.R_cam_body = quat.to_rotation(self.q_body_cam).T

    # -- operations ------------------------------------------------------------------------
    def reset(self, q_map_body=None):
        """As the thesis filter; the gyro bias estimate and its variance survive a reset.

        Without q_map_body the attitude of the filter time is kept; a given q_map_body (e.g.
        the IMU attitude) is taken as the attitude at the newest IMU sample.
        """
        if np.all(np.isfinite(self.x)) and np.all(np.isfinite(self.P[gm.B_SL, gm.B_SL])):
            self._bias_keep = (self.x[gm.B_SL].copy(), self.P[gm.B_SL, gm.B_SL].copy())
        super().reset(q_map_body)
        if q_map_body is not None and self.imu_t:
            self.t_filter = self.imu_t[-1]
        self._fast = None
        if self.imu_t:
            self._refresh_fast()

    def _new_state(self, q_map_body):
        """The thesis's fresh state, with the bias (the ω slots) kept from before the reset,
        or at zero with the prior init_bias_std."""
        super()._new_state(q_map_body)
        if self._bias_keep is not None:
            self.x[gm.B_SL] = self._bias_keep[0]
            self.P[gm.B_SL, gm.B_SL] = self._bias_keep[1]
        else:
            self.x[gm.B_SL] = 0.0
            self.P[gm.B_SL, gm.B_SL] = np.eye(3) * self.gcfg.init_bias_std ** 2

    def _motion_prior(self):
        """Gyro model: v unknown (zero, initial std); the bias and its covariance are kept."""
        self.x[gm.V_SL] = 2.2e-16
        self.P[gm.V_SL, :] = 0.0
        self.P[:, gm.V_SL] = 0.0
        self.P[gm.V_SL, gm.V_SL] = np.eye(3) * self.cfg.init_v_std ** 2

    def align(self, q_map_body):
        """Make the current (newest IMU time) base_link attitude equal q_map_body."""
        q_map_body = quat.normalize(q_map_body)
        q_cam = self._fast[1][gm.Q_SL] if self._fast is not None else self.x[gm.Q_SL]
        self.q_map_W = quat.mul(quat.mul(q_map_body, self.q_body_cam), quat.conj(q_cam))

    def pose_rate(self):
        """[ṙ, q̇] with the newest bias-corrected gyro rate (the ω slots hold the bias)."""
        w = (self.imu_w[-1] - self.x[gm.B_SL]) if self.imu_w else -self.x[gm.B_SL]
        return slam._pose_rate(self.x[gm.Q_SL], self.x[gm.V_SL], w)

    def gyro_bias_body(self):
        return self.R_cam_body.T @ self.x[gm.B_SL]

    # -- IMU -------------------------------------------------------------------------------
    def add_imu(self, t, gyro):
        """Add one gyro sample (body axes, [rad/s]) taken at t [s]; returns the FastPose at t.

        Raises ValueError for non-finite or wrongly sized samples and for stamps that do not
        increase (the filter is left untouched).
        """
        w = np.asarray(gyro, dtype=float).ravel()
        if w.size != 3 or not np.all(np.isfinite(w)) or not np.isfinite(t):
            raise ValueError('gyro sample needs 3 finite values and a finite time')
        if self.imu_t and not t > self.imu_t[-1]:
            raise ValueError(f'IMU time {t} is not after the previous one {self.imu_t[-1]}')
        w_cam = self.R_cam_body @ w
        self.imu_t.append(float(t))
        self.imu_w.append(w_cam)
        # keep a buffer reaching back beyond the filter time
        while len(self.imu_t) > 2 and self.imu_t[1] < min(
                t - self.gcfg.imu_buffer_s,
                self.t_filter if self.t_filter is not None else t):
            self.imu_t.popleft()
            self.imu_w.popleft()
        if self.t_filter is None:
            self.t_filter = float(t)
        if self._fast is None:
            self._refresh_fast()
        elif t > self._fast[0]:
            tf, xc, Pcc = self._fast
            last = range(-min(2, len(self.imu_t)), 0)     # the newest two, without a copy
            segs = gm.segments_between([self.imu_t[k] for k in last],
                                       [self.imu_w[k] for k in last], tf, t)
            xc, Pcc, _ = self._propagate(xc, Pcc, segs)
            self._fast = (float(t), xc, Pcc)
        return self.fast_pose()

    def fast_pose(self):
        """FastPose of the output state (None before the first IMU sample)."""
        if self._fast is None:
            return None
        t, xc, Pcc = self._fast
        q = self._attitude_of(xc)
        Rm = quat.to_rotation(self.q_map_W)
        Jq = 2.0 * quat.right_matrix(quat.conj(xc[gm.Q_SL]))[1:]
        C = Rm @ Jq @ Pcc[3:7, 3:7] @ Jq.T @ Rm.T
        b = self.R_cam_body.T @ xc[gm.B_SL]
        w_body = self.R_cam_body.T @ self.imu_w[-1] - b if self.imu_w else -b
        return FastPose(t, q, w_body, 0.5 * (C + C.T), b, Rm @ xc[gm.R_SL])

    # -- frames ----------------------------------------------------------------------------
    def feed_frame(self, t, image, debug=False):
        """Process one mono8 image captured at t [s] (see the module docstring).

        The FrameResult describes the filter at the time the frame was applied (its capture
        time with latency compensation); `fast_pose()` is the attitude at the newest IMU
        sample.
        """
        t0 = time.perf_counter()
        self.check_image(image)
        t_apply = float(t)
        if not self.gcfg.latency_compensation and self.imu_t:
            t_apply = max(t_apply, self.imu_t[-1])
        if self.t_filter is not None and not t_apply > self.t_filter:
            if self.status == slam.INITIALIZING and not self.feats:
                self.t_filter = t_apply - 1e-9     # nothing to lose before the first frame
            else:
                self.frames_late_dropped += 1
                raise ValueError(f'frame time {t_apply} is not after the filter time '
                                 f'{self.t_filter}')
        self.predict(t_apply)
        res = self.correct(t_apply, image, debug)
        self.t_filter = t_apply
        self._refresh_fast()
        res.processing_time_ms = (time.perf_counter() - t0) * 1e3
        return res

    def predict(self, t):
        """Gyro-driven prediction from the filter time to t through the buffered samples."""
        if self.t_filter is not None:
            segs = self._segments(self.t_filter, t)
            gm.predict(self.x, self.P, segs, self.cfg.sigma_a, self.gcfg.gyro_noise,
                       self.gcfg.bias_walk, self.cfg.noise_dt_ref, self.gcfg.scale_noise)

    # -- internals -------------------------------------------------------------------------
    def _attitude_of(self, xc):
        q_map_cam = quat.mul(self.q_map_W, xc[gm.Q_SL])
        return quat.normalize(quat.mul(q_map_cam, quat.conj(self.q_body_cam)))

    def _segments(self, ta, tb):
        return gm.segments_between(self.imu_t, self.imu_w, ta, tb)

    def _propagate(self, xc, Pcc, segs):
        return gm.propagate_camera(xc, Pcc, segs, self.cfg.sigma_a, self.gcfg.gyro_noise,
                                   self.gcfg.bias_walk, self.cfg.noise_dt_ref,
                                   self.gcfg.scale_noise)

    def _refresh_fast(self):
        """Output state = filter state propagated from t_filter to the newest IMU sample."""
        xc = self.x[:gm.CAM_DIM].copy()
        Pcc = self.P[:gm.CAM_DIM, :gm.CAM_DIM].copy()
        t = self.t_filter
        if self.imu_t and t is not None and self.imu_t[-1] > t:
            xc, Pcc, _ = self._propagate(xc, Pcc, self._segments(t, self.imu_t[-1]))
            t = self.imu_t[-1]
        self._fast = (t if t is not None else 0.0, xc, Pcc)


class RobustVslam(slam.Vslam):
    """The thesis filter (constant velocity) with 1-point RANSAC and coarse-to-fine search."""

    def __init__(self, camera, config=None, gyro_config=None):
        self.gcfg = gyro_config or GyroConfig()
        super().__init__(camera, config, RobustMatching(self.gcfg))
