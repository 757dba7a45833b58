"""EKF monocular V-SLAM with inverse-depth features and active search (thesis ch. 4).

Frames:
- W, the filter's world, is the camera frame at (re)initialisation, as in MonoSLAM: the
  camera state starts at r = 0, q^WC = identity.
- 'map' (ENU) is related to W by a fixed rotation q_map_W chosen at (re)initialisation and
  by `align`: q_map_W = q_map_body ⊗ q_body_cam ⊗ (q^WC)⁻¹, so the reported base_link
  attitude q_map_body = q_map_W ⊗ q^WC ⊗ q_cam_body starts at the given attitude (level,
  zero yaw without an IMU; the IMU attitude after `align`).

Loop per frame (thesis): predict → active search → EKF update with the matched features →
map management → add features when too few are visible. `feed_frame` = `predict` (constant
velocity) + `correct` (everything after the prediction); a variant with another motion model
(gyro_slam.GyroVslam) predicts its own way and calls `correct`. The search and the update are
a `ThesisMatching` policy object, which variants replace (gyro_slam.RobustMatching: 1-point
RANSAC, coarse-to-fine search).
"""
import dataclasses
from dataclasses import dataclass, field
import itertools
import time

import cv2
import numpy as np
from quad_common import contract

from . import features as feat
from . import image_rotation as irot
from . import matching
from . import measurement as meas
from . import motion_model as mm
from . import quaternion as quat
from .params import FILTER_DEFAULTS as _D

INITIALIZING = 0
TRACKING = 1
LOST = 2

# camera_optical (z forward, x right, y down) looking along base_link +x (FLU).
R_BODY_CAM_FORWARD = np.array(contract.R_BODY_CAM_FORWARD)
Q_BODY_CAM_FORWARD = quat.from_rotation(R_BODY_CAM_FORWARD)


@dataclass
class VslamConfig:
    """The filter's options; defaults, units and ranges: params.FILTER (the node's
    parameters of the same names)."""
    max_features: int = _D['max_features']
    min_visible: int = _D['min_visible']
    max_new_per_frame: int = _D['max_new_per_frame']
    topup_retry_frames: int = _D['topup_retry_frames']
    rho0: float = _D['rho0']
    rho_var: float = _D['rho_var']
    pixel_var: float = _D['pixel_var']
    sigma_a: float = _D['sigma_a']
    sigma_alpha: float = _D['sigma_alpha']
    noise_dt_ref: float = _D['noise_dt_ref']
    init_v_std: float = _D['init_v_std']
    init_w_std: float = _D['init_w_std']
    init_pose_var: float = 1e-12    # initial variance of r and q ("tiny") [unit², -]
    patch_half: int = _D['patch_half']
    patch_warp: bool = _D['patch_warp']
    ncc_min: float = _D['ncc_min']
    unique_margin: float = _D['unique_margin']
    distinct_radius: float = _D['distinct_radius']
    chi2_search: float = _D['chi2_search']
    chi2_gate: float = _D['chi2_gate']
    max_search_half: float = _D['max_search_half']
    fail_score: float = _D['fail_score']
    delete_attempts: int = _D['delete_attempts']
    delete_ratio: float = _D['delete_ratio']
    delete_consecutive: int = _D['delete_consecutive']
    min_feature_distance: float = _D['min_feature_distance']
    detect_quality: float = _D['detect_quality']
    cartesian_conversion: bool = _D['cartesian_conversion']
    linearity_threshold: float = _D['linearity_threshold']
    lost_frames: int = _D['lost_frames']
    nis_lost: float = _D['nis_lost']
    nis_lost_frames: int = _D['nis_lost_frames']
    image_time_std: float = _D['image_time_std']
    image_rotation: bool = _D['image_rotation']
    image_rotation_std: float = _D['image_rotation_std']
    image_rotation_max_residual: float = _D['image_rotation_max_residual']
    # camera mounting: rotation of camera_optical in base_link, w-first [-]
    q_body_cam: np.ndarray = field(default_factory=lambda: Q_BODY_CAM_FORWARD.copy())


def _pose_rate(q, v, w):
    """[ṙ, q̇] (7) of a camera moving at v (world) and turning at ω (camera frame)."""
    out = np.empty(7)
    out[mm.R_SL] = v
    out[mm.Q_SL] = 0.5 * quat.mul(q, np.array([0.0, w[0], w[1], w[2]]))
    return out


@dataclass(eq=False)
class Feature:
    fid: int                    # unique id
    kind: int                   # 0 = inverse depth (6), 1 = Cartesian (3)
    patch: np.ndarray           # 21×21 template from the first image
    big: np.ndarray             # larger patch around it, for warping
    rays0: np.ndarray           # world-frame rays of the centre and two offsets (3×3)
    uv0: np.ndarray             # pixel when first seen [px]
    score: float = 0.0          # thesis map-management score [-]
    attempts: int = 0           # times predicted visible [count]
    matches: int = 0            # times matched [count]
    fails_in_row: int = 0       # consecutive failed searches [count]
    offset: int = 0             # index of the first state element

    @property
    def dim(self):
        return feat.XYZ_DIM if self.kind else feat.ID_DIM


@dataclass
class FrameDebug:
    fids: np.ndarray            # ids of the features predicted visible
    uv_pred: np.ndarray         # predicted pixels (K×2) [px]
    S: np.ndarray               # innovation covariances (K×2×2) [px²]
    matched: np.ndarray         # matched flags (K,)
    uv_meas: np.ndarray         # measured pixels (K×2), NaN when not matched [px]
    uv_new: np.ndarray          # pixels of newly added features (M×2) [px]


@dataclass
class FrameResult:
    t: float                    # image time [s]
    state: int                  # INITIALIZING / TRACKING / LOST
    q_map_body: np.ndarray      # base_link attitude in map, w-first [-]
    p_map: np.ndarray           # base_link (camera) position in map [filter units]
    cov6: np.ndarray            # covariance of x y z (map) and small-angle attitude (map)
    features_in_map: int = 0
    features_predicted: int = 0
    features_matched: int = 0
    features_added: int = 0
    features_removed: int = 0
    mean_nis: float = 0.0
    processing_time_ms: float = 0.0   # wall time inside feed_frame [ms]
    reset_count: int = 0
    update_failures: int = 0    # EKF updates skipped (S not positive definite), in total
    warp_failures: int = 0      # patch warps failed (unwarped patch searched), in total
    debug: FrameDebug = None

    def turned(self, c):
        """This result with the map frame turned by the rotation c (w-first), as `realign`
        turns the filter's: attitude c ⊗ q, position and covariance rotated."""
        R = quat.to_rotation(c)
        T = np.zeros((6, 6))
        T[:3, :3] = R
        T[3:, 3:] = R
        return dataclasses.replace(self, q_map_body=quat.normalize(quat.mul(c, self.q_map_body)),
                                   p_map=R @ self.p_map, cov6=T @ self.cov6 @ T.T)


@dataclass
class SearchResult:
    """The active search of one frame: the K features predicted visible and what was found."""
    feats: list                 # the features (K)
    uv_pred: np.ndarray         # predicted pixels (K×2) [px]
    S: np.ndarray               # innovation covariances (K×2×2) [px²]
    H_cam: np.ndarray           # measurement Jacobians w.r.t. the camera state (K×2×13)
    H_feat: list                # measurement Jacobians w.r.t. each feature (K of 2×dim)
    matched: np.ndarray         # found and inside the innovation gate (K,) [bool]
    uv_meas: np.ndarray         # measured pixels (K×2), NaN when not matched [px]
    nis: np.ndarray             # normalised innovation squared, 0 when not matched (K,) [-]

    @staticmethod
    def empty():
        z = np.zeros((0, 2))
        return SearchResult([], z, np.zeros((0, 2, 2)), np.zeros((0, 2, 13)), [],
                            np.zeros(0, bool), z, np.zeros(0))


class ThesisMatching:
    """The thesis's search and update: NCC peak in the χ² ellipse, every gated match to the EKF.

    The filter calls, per frame, `begin_frame`, `matcher` (the search function), `update`
    (with the gated matches) and `end_frame` (with the FrameResult, which it returns);
    gyro_slam.RobustMatching replaces them (RANSAC, coarse-to-fine search).
    """

    def begin_frame(self, filt):
        pass

    def matcher(self, filt, image):
        """match(template, uv, S) -> matching.Match or None, for this frame."""
        c = filt.cfg
        return lambda template, uv, S: matching.search(image, template, uv, S, c.chi2_search,
                                                       c.ncc_min, c.max_search_half,
                                                       c.unique_margin)

    def update(self, filt, feats, z, h, Hc, Hf):
        filt.ekf_update(feats, z, h, Hc, Hf)

    def end_frame(self, filt, res):
        return res


class Vslam:
    """The filter. `feed_frame(t, image)` per image; `align`, `reset` as operations.

    policy: the search and update of each frame (default ThesisMatching()).
    """

    def __init__(self, camera, config=None, policy=None):
        self.cfg = config or VslamConfig()
        self.camera = camera
        self.policy = policy or ThesisMatching()
        self.q_body_cam = quat.normalize(self.cfg.q_body_cam)
        self.q_map_body0 = quat.IDENTITY.copy()
        self.reset_count = -1
        self.update_failures = 0     # EKF updates skipped: S not positive definite [count]
        self.warp_failures = 0       # patch warps failed: searched unwarped [count]
        self._next_fid = 0
        self._cell_turn = 0          # round-robin over the detection grid's cells
        self._aligner = irot.ImageRotation(camera) if self.cfg.image_rotation else None
        self._small_prev = None      # the previous frame's small image (image_rotation)
        self.rate_measurements = 0   # image rotations applied [count]
        self._new_state(quat.IDENTITY)

    # -- operations ------------------------------------------------------------------------
    def reset(self, q_map_body=None):
        """Clean re-initialisation; the attitude is kept (or set from q_map_body, e.g. IMU)."""
        if q_map_body is None:
            try:
                q_map_body = self.attitude()
            except ValueError:       # corrupted state: fall back to the last good attitude
                q_map_body = self.last_good_q
        self._new_state(q_map_body)

    def _new_state(self, q_map_body):
        """A fresh state at the attitude q_map_body: no features, tiny pose covariance."""
        q_map_body = quat.normalize(q_map_body)
        self.last_good_q = q_map_body.copy()
        self.q_map_W = quat.mul(q_map_body, self.q_body_cam)
        self.x = np.zeros(mm.CAM_DIM)
        self.x[3] = 1.0
        self.x[7:] = 2.2e-16      # thesis: v = ω ≈ 0
        c = self.cfg
        self.P = np.diag(np.concatenate([
            np.full(7, c.init_pose_var), np.full(3, c.init_v_std ** 2),
            np.full(3, c.init_w_std ** 2)]))
        self.feats = []
        self.t_prev = None
        self.status = INITIALIZING
        self.no_match_frames = 0
        self.search_fail_frames = 0
        self.topup_wait = 0          # frames before the next top-up after one found nothing
        self.high_nis_frames = 0
        self.reset_count += 1

    def _anchor(self):
        """An empty map is anchored at this frame: W stays where it is, the camera pose keeps
        its value and gets the tiny initial covariance, uncorrelated with the rest (MonoSLAM:
        the world is the camera where the map starts), and the motion slots get their prior
        (`_motion_prior`). Without it, the pose covariance grown before the map existed (frames
        without a usable corner, a gyro integrated before the first frame) would let the first
        updates move the attitude by the error of their linearisation."""
        P = self.P
        P[:7, :] = 0.0
        P[:, :7] = 0.0
        P[:7, :7] = np.eye(7) * self.cfg.init_pose_var
        self._motion_prior()

    def _motion_prior(self):
        """Constant velocity: v and ω unknown, at zero with the initial stds."""
        c = self.cfg
        self.x[mm.MOTION_SL] = 2.2e-16
        self.P[mm.MOTION_SL, :] = 0.0
        self.P[:, mm.MOTION_SL] = 0.0
        self.P[mm.MOTION_SL, mm.MOTION_SL] = np.diag(np.concatenate(
            [np.full(3, c.init_v_std ** 2), np.full(3, c.init_w_std ** 2)]))

    def align(self, q_map_body):
        """Make the current base_link attitude equal q_map_body (the thesis's keyboard step)."""
        q_map_body = quat.normalize(q_map_body)
        self.q_map_W = quat.mul(quat.mul(q_map_body, self.q_body_cam),
                                quat.conj(self.x[mm.Q_SL]))

    def realign(self, q_then, q_map_body):
        """Rotate the map frame so that q_then, an attitude this filter reported earlier,
        becomes q_map_body: `align` for a past frame, applied late. Map points, positions and
        the attitude from now on turn with it. Returns the rotation applied (w-first)."""
        c = quat.mul(quat.normalize(q_map_body), quat.conj(quat.normalize(q_then)))
        self.q_map_W = quat.normalize(quat.mul(c, self.q_map_W))
        return c

    def attitude(self):
        """q_map_body (w-first) of the current state."""
        q_map_cam = quat.mul(self.q_map_W, self.x[mm.Q_SL])
        return quat.normalize(quat.mul(q_map_cam, quat.conj(self.q_body_cam)))

    def position(self):
        return quat.to_rotation(self.q_map_W) @ self.x[mm.R_SL]

    def pose_covariance(self):
        """6×6 covariance: position (map) and small-angle attitude error (map frame) [rad²]."""
        Rm = quat.to_rotation(self.q_map_W)
        q = self.x[mm.Q_SL]
        # δθ_W = 2 vec(q_true ⊗ q⁻¹) → ∂δθ_W/∂q = 2 · rows 1..3 of M_R(q*)
        Jq = 2.0 * quat.right_matrix(quat.conj(q))[1:]
        J = np.zeros((6, 7))
        J[:3, :3] = Rm
        J[3:, 3:7] = Rm @ Jq
        C = J @ self.P[:7, :7] @ J.T
        return 0.5 * (C + C.T)

    def map_points(self):
        """Feature points in map (K×3) [filter units]; inverse-depth points with ρ ≤ 0 skipped."""
        pts = []
        for f in self.feats:
            y = self.x[f.offset:f.offset + f.dim]
            if f.kind:
                pts.append(y.copy())
            elif y[5] > 1e-6:
                pts.append(y[:3] + feat.direction(y[3], y[4]) / y[5])
        if not pts:
            return np.zeros((0, 3))
        return np.asarray(pts) @ quat.to_rotation(self.q_map_W).T

    # -- the frame loop --------------------------------------------------------------------
    def feed_frame(self, t, image, debug=False):
        """Process one mono8 image taken at time t [s]; returns a FrameResult."""
        t0 = time.perf_counter()
        self.check_image(image)
        if self.t_prev is not None and not t > self.t_prev:
            raise ValueError(f'frame time {t} is not after the previous one {self.t_prev}')
        dt = t - self.t_prev if self.t_prev is not None else 0.0
        self.predict(t)
        self.measure_rotation(image, dt)
        res = self.correct(t, image, debug)
        self.t_prev = t              # also after a re-initialisation (LOST) inside correct
        res.processing_time_ms = (time.perf_counter() - t0) * 1e3
        return res

    def check_image(self, image):
        """ValueError unless image is a mono8 array of the camera model's size."""
        if image.ndim != 2 or image.dtype != np.uint8:
            raise ValueError('feed_frame needs a mono8 (2-D uint8) image')
        if image.shape != (self.camera.height, self.camera.width):
            raise ValueError(f'image size {image.shape[1]}x{image.shape[0]} does not match the '
                             f'camera model {self.camera.width}x{self.camera.height}')

    def predict(self, t):
        """Constant-velocity prediction (eq. 4.10–4.16) from the previous frame's time to t."""
        c = self.cfg
        if self.t_prev is not None:
            mm.predict(self.x, self.P, t - self.t_prev, c.sigma_a, c.sigma_alpha,
                       c.noise_dt_ref)
        self.t_prev = t

    def measure_rotation(self, image, dt):
        """The rotation since the previous frame, from the whole images (image_rotation),
        as a measurement of the predicted ω: in the constant-velocity model the rotation over
        the interval is q((ω + Ω)Δt) and the predicted ω' = ω + Ω (eq. 4.10), so
        ω' ≈ log(R)/Δt, with the std image_rotation_std/Δt; the prediction's correlation
        between ω' and q' moves the predicted attitude with it, before the active search."""
        if self._aligner is None:
            return
        small = self._aligner.small(image)
        prev, self._small_prev = self._small_prev, small
        if prev is None or small is None or not dt > 0.0:
            return
        w = mm.W_SL
        R0 = quat.to_rotation(quat.from_rotvec(self.x[w] * dt))
        est = self._aligner.estimate(prev, small, R0)
        if est is None or not est.residual <= self.cfg.image_rotation_max_residual:
            return
        z = quat.to_rotvec(quat.from_rotation(est.R)) / dt
        P = self.P
        S = P[w, w] + np.eye(3) * (self.cfg.image_rotation_std / dt) ** 2
        try:
            L = np.linalg.cholesky(S)
        except np.linalg.LinAlgError:
            self.update_failures += 1
            return
        PHt = P[:, w].copy()                            # n × 3
        Kt = np.linalg.solve(L.T, np.linalg.solve(L, PHt.T))
        K = Kt.T
        self.x += K @ (z - self.x[w])
        # Joseph form, expanded as in ekf_update
        KHP = K @ PHt.T
        P -= KHP
        P -= KHP.T
        P += (K @ S) @ Kt
        P += P.T
        P *= 0.5
        self._normalize_quaternion()
        self.rate_measurements += 1

    def correct(self, t, image, debug=False):
        """Everything after the prediction to time t: search, update, map management,
        divergence check, new features. Returns the FrameResult (no processing time)."""
        c = self.cfg
        res = FrameResult(t, self.status, None, None, None)
        self.policy.begin_frame(self)
        if not self.feats and self.status != TRACKING:
            self._anchor()

        # -- predict measurements and search ------------------------------------------------
        sr = self._search(image)
        vis, uvp, ok = sr.feats, sr.uv_pred, sr.matched
        n_vis = len(vis)
        n_match = int(np.count_nonzero(ok))
        res.features_predicted = n_vis
        res.features_matched = n_match
        rebuilt = 0
        if n_match:
            self.search_fail_frames = 0
        elif self.status == INITIALIZING and self.feats:
            # A map that has never matched (its first frame blurred, dark or covered, or the
            # motion beyond its first search regions) holds no attitude worth keeping: it is
            # rebuilt on this frame.
            rebuilt = len(self.feats)
            self._delete(list(self.feats))
            self._anchor()
            vis, uvp, ok, n_vis = [], np.zeros((0, 2)), np.zeros(0, bool), 0
        elif n_vis:
            self.search_fail_frames += 1
        if n_match:
            res.mean_nis = float(np.mean(sr.nis[ok]))
            ii = np.flatnonzero(ok)
            self.policy.update(self, [vis[i] for i in ii], sr.uv_meas[ok], uvp[ok],
                               sr.H_cam[ok], [sr.H_feat[i] for i in ii])

        # -- map management ----------------------------------------------------------------
        removed = rebuilt
        for k, f in enumerate(vis):
            f.attempts += 1
            if ok[k]:
                f.matches += 1
                f.fails_in_row = 0
            else:
                f.score += c.fail_score
                f.fails_in_row += 1
        bad = [f for f in self.feats
               if f.fails_in_row >= c.delete_consecutive
               or (f.attempts >= c.delete_attempts and f.matches < c.delete_ratio * f.attempts)]
        if bad:
            self._delete(bad)
            removed += len(bad)
        if c.cartesian_conversion:
            self._convert_linear_features()

        # -- divergence detection ----------------------------------------------------------
        lost_reason = self._check_divergence(n_vis, n_match, res.mean_nis)
        if lost_reason:
            res.state = LOST
            self.lost_reason = lost_reason
            removed += len(self.feats)
            self.reset()
            n_vis = 0
        elif n_match:
            self.status = TRACKING
            res.state = TRACKING

        # -- add features ------------------------------------------------------------------
        # Not while every feature searched since the last match has failed: the attitude is
        # then unverified (motion beyond the search regions), and features anchored to it
        # would carry its error into the map for good instead of ending in LOST.
        visible_left = n_vis - sum(1 for f in bad if f in vis)
        uv_new = np.zeros((0, 2))
        # A top-up of a map that is not full but has enough visible features waits
        # topup_retry_frames after one that found no usable corner: the same view gives the
        # same corners (in repeated texture most fail the distinctiveness test, each costing
        # a correlation over its neighbourhood), so retrying every frame only costs time.
        needed = visible_left < c.min_visible
        waiting = self.topup_wait > 0
        if waiting:
            self.topup_wait -= 1
        if self.search_fail_frames == 0 and (
                needed or (len(self.feats) < c.max_features and not waiting)):
            keep_uv = uvp[[k for k, f in enumerate(vis) if f in self.feats]] if n_vis else \
                np.zeros((0, 2))
            visible_now = {id(f) for f in vis}
            uv_new, n_replaced = self._add_features(image, keep_uv, visible_left, visible_now)
            removed += n_replaced
            if not needed and len(uv_new) == 0:
                self.topup_wait = c.topup_retry_frames
        res.features_added = len(uv_new)
        res.features_removed = removed
        res.features_in_map = len(self.feats)
        res.q_map_body = self.attitude()
        self.last_good_q = res.q_map_body
        res.p_map = self.position()
        res.cov6 = self.pose_covariance()
        res.reset_count = self.reset_count
        res.update_failures = self.update_failures
        res.warp_failures = self.warp_failures
        if debug:
            res.debug = FrameDebug(np.array([f.fid for f in sr.feats], dtype=int), sr.uv_pred,
                                   sr.S, sr.matched, sr.uv_meas, uv_new)
        return self.policy.end_frame(self, res)

    def count_as_failed(self, feats):
        """Book matches of this frame rejected after the update (e.g. RANSAC outliers) as
        failed searches for the map management (of those features still in the map)."""
        ids = {id(f) for f in feats}
        for f in self.feats:
            if id(f) in ids:
                f.matches -= 1
                f.score += self.cfg.fail_score
                f.fails_in_row += 1

    # -- internals -------------------------------------------------------------------------
    def predict_measurements(self):
        """Predictions for every feature: uv (N×2), valid, H_cam (N×2×13), list of H_feat."""
        r = self.x[mm.R_SL]
        q = self.x[mm.Q_SL]
        n = len(self.feats)
        uv = np.zeros((n, 2))
        valid = np.zeros(n, dtype=bool)
        Hc = np.zeros((n, 2, 13))
        Hf = [None] * n
        for kind in (0, 1):
            idx = [i for i, f in enumerate(self.feats) if f.kind == kind]
            if not idx:
                continue
            d = feat.XYZ_DIM if kind else feat.ID_DIM
            offs = np.array([self.feats[i].offset for i in idx])
            Y = self.x[offs[:, None] + np.arange(d)[None, :]]
            pr = meas.predict(self.camera, r, q, Y, cartesian=bool(kind))
            uv[idx] = pr.uv
            valid[idx] = pr.valid
            Hc[idx] = pr.H_cam
            for j, i in enumerate(idx):
                Hf[i] = pr.H_feat[j]
        return uv, valid, Hc, Hf

    def innovation_cov(self, feats, Hc, Hf):
        """S_i = H_i P H_iᵀ + R for each feature (K×2×2), using only the non-zero blocks."""
        k = len(feats)
        S = np.empty((k, 2, 2))
        P = self.P
        Pcc = P[:7, :7]
        Hc7 = Hc[:, :, :7]
        S[:] = Hc7 @ Pcc @ Hc7.transpose(0, 2, 1)
        for j, f in enumerate(feats):
            sl = slice(f.offset, f.offset + f.dim)
            cross = Hc7[j] @ P[:7, sl] @ Hf[j].T
            S[j] += cross + cross.T + Hf[j] @ P[sl, sl] @ Hf[j].T
        S += self.measurement_noise(Hc)
        return S

    def measurement_noise(self, Hc):
        """R_i (K×2×2) [px²]: pixel_var·I plus (image_time_std · u̇_i)(…)ᵀ, u̇_i the feature's
        predicted pixel velocity. A real frame is not one instant: exposure (motion blur),
        rolling-shutter readout and the jitter of its stamp each put a pixel where the feature
        was some milliseconds off the stamp, i.e. uncertain along the image motion in
        proportion to its speed; at rest R is the thesis's pixel_var·I."""
        k = Hc.shape[0]
        R = np.zeros((k, 2, 2))
        R[:, 0, 0] = self.cfg.pixel_var
        R[:, 1, 1] = self.cfg.pixel_var
        st = self.cfg.image_time_std
        if st > 0.0 and k:
            ud = Hc[:, :, :7] @ self.pose_rate()                 # K×2 [px/s]
            R += (st * st) * ud[:, :, None] * ud[:, None, :]
        return R

    def add_measurement_noise(self, S, Hc):
        """S (2K×2K, the K measurements stacked) += the blocks of measurement_noise(Hc)."""
        for j, R in enumerate(self.measurement_noise(Hc)):
            S[2 * j:2 * j + 2, 2 * j:2 * j + 2] += R

    def pose_rate(self):
        """d/dt of the pose slots [r, q] (7) under the motion model (constant velocity:
        ṙ = v, q̇ = ½ q ⊗ (0, ω))."""
        return _pose_rate(self.x[mm.Q_SL], self.x[mm.V_SL], self.x[mm.W_SL])

    def _templates(self, feats):
        """Search templates, warped by the predicted rotation since first sight if needed."""
        c = self.cfg
        if not c.patch_warp:
            return [f.patch for f in feats]
        Rcw = quat.to_rotation(self.x[mm.Q_SL]).T
        rays = np.stack([f.rays0 for f in feats]) @ Rcw.T        # (K, 3, 3) camera frame
        uv, _ = self.camera.project(rays.reshape(-1, 3))
        uv = uv.reshape(-1, 3, 2)
        out = []
        for j, f in enumerate(feats):
            A = np.column_stack([uv[j, 1] - uv[j, 0], uv[j, 2] - uv[j, 0]]) / 2.0
            if np.all(np.isfinite(A)) and np.abs(A - np.eye(2)).max() > 0.04:
                w = matching.warp_patch(f.big, A, c.patch_half)
                if w is None:
                    self.warp_failures += 1
                out.append(f.patch if w is None else w)
            else:
                out.append(f.patch)
        return out

    def _search(self, image):
        """Active search of every feature predicted visible, matches gated (SearchResult)."""
        c = self.cfg
        if not self.feats:
            return SearchResult.empty()
        uv, valid, Hc, Hf = self.predict_measurements()
        # keep a patch-half margin so the template fits
        m = c.patch_half
        valid &= ((uv[:, 0] >= m) & (uv[:, 0] <= self.camera.width - 1 - m)
                  & (uv[:, 1] >= m) & (uv[:, 1] <= self.camera.height - 1 - m))
        idx = np.flatnonzero(valid)
        vis = [self.feats[i] for i in idx]
        uvp = uv[idx]
        Hc = Hc[idx]
        Hf = [Hf[i] for i in idx]
        k = len(vis)
        S = self.innovation_cov(vis, Hc, Hf) if k else np.zeros((0, 2, 2))
        ok = np.zeros(k, dtype=bool)
        uvm = np.full((k, 2), np.nan)
        nis = np.zeros(k)
        if k:
            templates = self._templates(vis)
            Sinv = np.linalg.inv(S)
            match = self.policy.matcher(self, image)
            for j in range(k):
                mt = match(templates[j], uvp[j], S[j])
                if mt is None:
                    continue
                nu = mt.uv - uvp[j]
                d2 = float(nu @ Sinv[j] @ nu)
                if d2 <= c.chi2_gate:
                    ok[j] = True
                    uvm[j] = mt.uv
                    nis[j] = d2
        return SearchResult(vis, uvp, S, Hc, Hf, ok, uvm, nis)

    def ekf_update(self, feats, z, h, Hc, Hf):
        """EKF update (eq. 4.1–4.6) with the matched features, Joseph form (expanded).

        Returns False (state untouched, counted in update_failures) when the innovation
        covariance is not positive definite."""
        n = self.x.size
        m = len(feats)
        H = np.zeros((2 * m, n))
        for j, f in enumerate(feats):
            H[2 * j:2 * j + 2, :7] = Hc[j, :, :7]
            H[2 * j:2 * j + 2, f.offset:f.offset + f.dim] = Hf[j]
        nu = (z - h).ravel()
        P = self.P
        PHt = P @ H.T                                   # n × 2m
        S = H @ PHt
        self.add_measurement_noise(S, Hc)
        try:
            L = np.linalg.cholesky(S)
        except np.linalg.LinAlgError:
            self.update_failures += 1
            return False
        # K = P Hᵀ S⁻¹ via the Cholesky factor
        Kt = np.linalg.solve(L.T, np.linalg.solve(L, PHt.T))
        K = Kt.T
        self.x += K @ nu
        # Joseph form (I − KH) P (I − KH)ᵀ + K R Kᵀ, expanded: P − K HP − (K HP)ᵀ + K S Kᵀ,
        # which costs O(n² m) instead of O(n³).
        KHP = K @ PHt.T
        KSK = (K @ S) @ Kt
        P -= KHP
        P -= KHP.T
        P += KSK
        P += P.T
        P *= 0.5
        self._normalize_quaternion()
        return True

    def _normalize_quaternion(self):
        q = self.x[mm.Q_SL]
        J = quat.normalize_jacobian(q)
        self.x[mm.Q_SL] = q / np.linalg.norm(q)
        P = self.P
        P[mm.Q_SL, :] = J @ P[mm.Q_SL, :]
        P[:, mm.Q_SL] = P[:, mm.Q_SL] @ J.T

    def _reindex(self):
        off = mm.CAM_DIM
        for f in self.feats:
            f.offset = off
            off += f.dim

    def _delete(self, feats):
        drop = []
        for f in feats:
            drop.extend(range(f.offset, f.offset + f.dim))
        keep = np.setdiff1d(np.arange(self.x.size), np.array(drop, dtype=int))
        self.x = self.x[keep]
        self.P = self.P[np.ix_(keep, keep)]
        ids = {id(f) for f in feats}
        self.feats = [f for f in self.feats if id(f) not in ids]
        self._reindex()

    def _convert_linear_features(self):
        r = self.x[mm.R_SL]
        for f in list(self.feats):
            if f.kind:
                continue
            sl = slice(f.offset, f.offset + feat.ID_DIM)
            y = self.x[sl]
            if feat.linearity_index(y, self.P[sl, sl], r) >= self.cfg.linearity_threshold:
                continue
            p, J = feat.to_point(y)
            n = self.x.size
            # new state: replace the 6 rows/cols by 3 (Jacobian transform)
            T = np.zeros((n - 3, n))
            a = f.offset
            T[:a, :a] = np.eye(a)
            T[a:a + 3, a:a + 6] = J
            T[a + 3:, a + 6:] = np.eye(n - a - 6)
            x = np.concatenate([self.x[:a], p, self.x[a + 6:]])
            self.P = T @ self.P @ T.T
            self.x = x
            f.kind = 1
            self._reindex()

    def _check_divergence(self, n_vis, n_match, mean_nis):
        c = self.cfg
        if not (np.all(np.isfinite(self.x)) and np.all(np.isfinite(self.P))):
            return 'non-finite state or covariance'
        if np.any(np.diag(self.P) < 0):
            return 'covariance not positive semi-definite'
        try:
            eps = 1e-9 * max(1e-12, float(np.max(np.diag(self.P))))
            np.linalg.cholesky(self.P + eps * np.eye(self.P.shape[0]))
        except np.linalg.LinAlgError:
            return 'covariance not positive semi-definite'
        self.high_nis_frames = self.high_nis_frames + 1 if (n_match and mean_nis > c.nis_lost) \
            else 0
        if self.high_nis_frames >= c.nis_lost_frames:
            return 'innovation statistics run away (NIS)'
        if self.status == TRACKING:
            self.no_match_frames = self.no_match_frames + 1 if n_match == 0 else 0
            if self.no_match_frames >= c.lost_frames:
                return 'all features lost'
        return None

    def _add_features(self, image, keep_uv, visible, visible_now):
        """Shi-Tomasi corners away from the predicted features; returns (pixels, replaced)."""
        c = self.cfg
        free = c.max_features - len(self.feats)
        want = c.max_new_per_frame if visible < c.min_visible else min(free, 2)
        want = min(want, c.max_new_per_frame)
        if want <= 0:
            return np.zeros((0, 2)), 0
        big_half = 2 * c.patch_half
        h, w = image.shape
        mask = np.zeros((h, w), np.uint8)
        mask[big_half + 1:h - big_half - 1, big_half + 1:w - big_half - 1] = 255
        rad = int(round(c.min_feature_distance))
        for u, v in keep_uv:
            cv2.circle(mask, (int(round(u)), int(round(v))), rad, 0, -1)
        # Shi-Tomasi corners on the half-resolution image (a quarter of the cost; a feature's
        # position only has to be good to a pixel, its patch is cut from the full image).
        # More candidates than needed: those without texture or with a repeat nearby are
        # skipped, strongest first.
        small = cv2.pyrDown(image)
        corners = cv2.goodFeaturesToTrack(small, 4 * want, c.detect_quality,
                                          c.min_feature_distance / 2.0,
                                          mask=cv2.resize(mask, small.shape[::-1],
                                                          interpolation=cv2.INTER_NEAREST),
                                          blockSize=3)
        if corners is None:
            return np.zeros((0, 2)), 0
        good = (uv for uv in np.round(2.0 * corners.reshape(-1, 2) + 0.5)
                if self._good_candidate(image, uv))
        corners = list(itertools.islice(good, want))    # tested only until `want` are found
        n_need = len(corners) - max(0, c.max_features - len(self.feats))
        replaced = 0
        if n_need > 0:
            replaced = self._free_slots(n_need, visible_now)
        room = c.max_features - len(self.feats)
        added = []
        for uv in corners[:room]:
            if self._init_feature(image, uv):
                added.append(uv)
        return np.array(added).reshape(-1, 2), replaced

    def _emptiest_cell(self, w, h, uv, n=3):
        """(x0, y0, x1, y1) of the grid cell holding the fewest of the pixels uv; ties go
        round in turn, so that repeated top-ups look everywhere."""
        counts = np.zeros(n * n, int)
        if len(uv):
            i = np.clip((np.asarray(uv)[:, 0] * n / w).astype(int), 0, n - 1)
            j = np.clip((np.asarray(uv)[:, 1] * n / h).astype(int), 0, n - 1)
            np.add.at(counts, j * n + i, 1)
        order = np.roll(np.arange(n * n), -(self._cell_turn % (n * n)))
        self._cell_turn += 1
        k = int(order[np.argmin(counts[order])])
        j, i = divmod(k, n)
        return i * w // n, j * h // n, (i + 1) * w // n, (j + 1) * h // n

    def _good_candidate(self, image, uv):
        """A corner worth a state slot: textured (patch std ≥ 4) and distinctive (no repeat
        of its patch within `distinct_radius`, which the active search could lock onto)."""
        c = self.cfg
        patch = matching.extract_patch(image, uv, c.patch_half)
        if patch is None or float(patch.std()) < 4.0:
            return False
        return c.distinct_radius <= 0 or matching.distinctive(image, uv, patch,
                                                              c.distinct_radius, c.ncc_min)

    def _free_slots(self, n, visible_now):
        """Drop the n worst features: highest score (thesis), then not visible, fewest matches.

        Features predicted visible in this frame are kept in a tie, so that features just
        added are not replaced again and well-matched features survive leaving the view.
        """
        if not self.feats or n <= 0:
            return 0
        order = sorted(self.feats, key=lambda f: (f.score, id(f) not in visible_now,
                                                  -f.matches), reverse=True)
        drop = order[:n]
        self._delete(drop)
        return len(drop)

    def _init_feature(self, image, uv):
        c = self.cfg
        patch = matching.extract_patch(image, uv, c.patch_half)
        big = matching.extract_patch(image, uv, 2 * c.patch_half)
        if patch is None or big is None:
            return False
        # rays through the centre and ±2 px offsets, for the warp prediction
        pix = np.array([uv, uv + [2.0, 0.0], uv + [0.0, 2.0]])
        hs, Jh = self.camera.ray(pix, jacobian=True)
        r = self.x[mm.R_SL].copy()
        q = self.x[mm.Q_SL].copy()
        y, dy_dr, dy_dq, dy_dh = feat.init_from_ray(r, q, hs[0], c.rho0)
        J_cam = np.zeros((6, mm.CAM_DIM))
        J_cam[:, 0:3] = dy_dr
        J_cam[:, 3:7] = dy_dq
        J_pix = dy_dh @ Jh[0]                           # eq. 4.31–4.33
        self.P = feat.augment_covariance(self.P, J_cam, J_pix, c.pixel_var, c.rho_var)
        self.x = np.concatenate([self.x, y])
        Rwc = quat.to_rotation(q)
        f = Feature(self._next_fid, 0, patch, big, hs @ Rwc.T, np.array(uv, dtype=float),
                    offset=self.x.size - feat.ID_DIM)
        self._next_fid += 1
        self.feats.append(f)
        return True
