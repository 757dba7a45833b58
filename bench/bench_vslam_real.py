"""V-SLAM filter configurations side by side on every REAL image sequence, with references.

Every configuration (rows, see SETUPS) runs on the same frames, generated or read once:

  euroc     EuRoC MAV V1_01 cam0 (../shared/data/euroc_v101_micro): 95 real 752x480 frames
            at 20 Hz, plumb_bob lens and camera mount T_BS from mav0/cam0/sensor.yaml, Vicon
            truth (V101_gt_tum.txt, IMU pose in the Vicon world; IMU -> FLU body with
            R_FLU_IMU). Scored as rotations relative to the first frame (the filter starts
            level, the truth does not). References: 'no motion at all' (identity estimate:
            the truth's own motion) and an image-evidence oracle, a robust rotation-only fit
            of 300 KLT tracks from frame 0 (how far the images themselves agree with the
            truth). The gyro row gets the real ADIS16448 gyro (mav0/imu0) rotated to FLU.
  rotation  quad_sim.rotation_sequence: one real frame (EuRoC frame 0 at 752x480 and as a
            640x480 crop, MonoSLAM desk frame 0 scaled to 640x480) re-rendered under known
            pure rotations (exact truth, both filter and truth start level), profiles slow /
            hand / fast, 2 DN noise, lens kept, plus a 'fast' one with 10 ms motion blur.
            The gyro row gets the sequence's exact 200 Hz gyro.
  swing     faster than the 60 deg/s of 'fast': one yaw swing of 30 deg (pitch 0.3 x yaw) on
            EuRoC frame 0 at 752x480, peak yaw rate 60 / 120 / 200 deg/s, with a smooth or a
            step start: the largest error, the error at the end (recovered or not), LOST.
  desk      the MonoSLAM desk sequence (../shared/data/monoslam_desk): 1000 real hand-held
            320x240 frames at 30 Hz, rational_polynomial lens, no truth and no IMU: LOST
            count, mean features matched, frames with no match.
  tum       TUM RGB-D fr1_rpy, first 12 s (../shared/data/tum_fr1_rpy_first_half): 360 real
            hand-held 640x480 Kinect frames at ~30 Hz, fast rotation (up to ~180 deg/s, motion
            blur, rolling shutter), mocap truth of the camera. A fresh estimator per start
            (0 s and each whole second to 9 s) fed the frames from there to the end, scored from
            its first estimate as relative attitude (quad_common.relative_attitude: estimate
            and truth each relative to that frame, the fixed camera -> estimate rotation solved
            from the data): RMS / max per start, frames estimated, ms per frame, worst start.
            Our rows with q_body_cam = identity (body = camera); the gyro row gets
            quad_common.tum.synthesize_gyro (truth rate + MEMS noise / bias / clock offset,
            seed 0). Peers on the same frames, in lockstep with ours: OpenCV KLT visual
            odometry chained frame to frame, (a) essential matrix + recoverPose, (b) a
            rotation-only RANSAC of the bearings (KltVo); and pycolmap incremental SfM of
            every 2nd frame, intrinsics fixed, one reconstruction per window of
            --colmap-starts (an offline upper bound; cached in ~/.cache/quad_vslam_bench).
  timing    wall time per frame at 752x480 (EuRoC frames, and the 752x480 rotation sequences
            pooled): median, p90 and the ratio to 'no texture tests' measured in the same run.
            Per-frame time = the feed_frame call, plus for the gyro row the add_imu calls of
            the IMU samples up to that frame. All rows run in lockstep on each sequence (see
            run_filters), so load from other processes falls on every row alike.

Errors are the angle of the body-frame error rotation (estimate^-1 * truth) in degrees; RMS
and max from T_SKIP = 0.5 s on (tum: relative attitude from the first estimate, as above);
roll / pitch / yaw = RMS of its components about the body x / y / z axes. LOST = frames the
filter reported LOST (it then re-initialises its map and carries on from the attitude it had).

    python bench/bench_vslam_real.py [--quick] [--one-core] [--only NAME[,NAME...]]
                                     [--no-colmap] [--colmap-starts S,S,...|all] [--json FILE]

--only takes section names (euroc, rotation, swing, desk, tum) and/or configuration keys (thesis,
before+ransac+c2f, default, default+ransac, default+ransac+c2f, gyro); ratios to the thesis
filter need the thesis row in the run. Figures go to out/bench/vslam_real.json (or --json).
The sections before tum take ~3-4 min on one core, --quick ~1.5 min; tum (the same with
--quick) ~2-3 min once COLMAP's result is cached, and filling the cache ~8 min more (features
and matching ~1.5 min, mapping the 0 / 3 / 6 s windows ~4 / 2.5 / 1.5 min, one thread).
Generating the sequences costs ~20 ms per frame (~130 ms with motion blur), so each is
generated once for all rows.
"""
import argparse
import dataclasses
import gc
import glob
import hashlib
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time

import cv2
import numpy as np
from scipy.spatial.transform import Rotation, Slerp
import yaml

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, 'src', 'quad_vslam'))
sys.path.insert(0, os.path.join(ROOT, 'src', 'quad_sim'))
sys.path.insert(0, os.path.join(ROOT, 'src', 'quad_common'))

from quad_common import relative_attitude  # noqa: E402, I100
from quad_common import tum  # noqa: E402
from quad_sim import rotation_sequence as rs  # noqa: E402
from quad_vslam import calibration  # noqa: E402
from quad_vslam import gyro_slam  # noqa: E402
from quad_vslam import quaternion as quat  # noqa: E402
from quad_vslam import slam  # noqa: E402
from quad_vslam.camera_model import CameraModel  # noqa: E402

DATA = os.path.join(os.path.dirname(ROOT), 'shared', 'data')
EUROC = os.path.join(DATA, 'euroc_v101_micro')
DESK = os.path.join(DATA, 'monoslam_desk')
# EuRoC's IMU (= body) frame has +x up; FLU body = R_FLU_IMU @ IMU
R_FLU_IMU = np.array([[0.0, 0.0, 1.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]])
T_SKIP = 0.5          # errors are scored from this time on [s]
T_OFFSET = 1.0        # synthetic sequences are stamped t + 1 s (a clock not starting at 0) [s]
IMU_RATE = 200.0      # synthetic gyro rate [Hz]
PIN_ENV = 'BENCH_VSLAM_REAL_PINNED'
SECTIONS = ('euroc', 'rotation', 'swing', 'desk', 'tum')

# reference figures (quoted by the issue) and its targets
REFERENCES = (
    ('Civera et al., 1-point RANSAC EKF MonoSLAM (J. Field Robotics 2010), rotation '
     'sequence', '0.15 deg RMS'),
    ('thesis rig (gimbal, hand-moved): V-SLAM minus IMU attitude', 'std 1.5-2.4 deg'),
    ('EuRoC V1_01 micro, an estimate of no motion at all (measured below)', '0.12 deg RMS'),
)
TARGET_EUROC = 0.10   # RMS [deg]
TARGET_ROT = 0.15     # RMS [deg], every rotation sequence, no LOST
TARGET_MS = 8.0       # median per-frame time at 752x480 [ms]


# -- configurations -------------------------------------------------------------------------
@dataclasses.dataclass
class Setup:
    name: str                           # row label
    key: str                            # --only key
    col: str                            # short column label
    cls: type                           # filter class
    vcfg: slam.VslamConfig
    gcfg: gyro_slam.GyroConfig = None   # RobustVslam / GyroVslam options

    @property
    def needs_imu(self):
        return issubclass(self.cls, gyro_slam.GyroVslam)

    def build(self, camera, q_body_cam=None):
        """A fresh filter on copies of the configs (with the camera mount if given)."""
        kw = {} if q_body_cam is None else {'q_body_cam': np.asarray(q_body_cam, float)}
        cfg = dataclasses.replace(self.vcfg, **kw)
        if self.gcfg is None:
            return self.cls(camera, cfg)
        return self.cls(camera, cfg, dataclasses.replace(self.gcfg))

    def describe(self):
        g = self.gcfg
        return {'filter': self.cls.__name__, 'unique_margin': self.vcfg.unique_margin,
                'distinct_radius': self.vcfg.distinct_radius,
                'ransac': None if g is None else g.ransac,
                'coarse_to_fine': None if g is None else g.coarse_to_fine,
                'init_bias_std': g.init_bias_std if self.needs_imu else None}


SETUPS = (
    # the thesis filter without this project's repeated-texture tests (no ambiguity test on
    # matches, no distinctiveness test on new features); everything else as today
    Setup('no texture tests', 'thesis', 'thesis', slam.Vslam,
          slam.VslamConfig(unique_margin=0.0, distinct_radius=0.0)),
    Setup('no tests + ransac + c2f', 'before+ransac+c2f', 'bef+R+C', gyro_slam.RobustVslam,
          slam.VslamConfig(unique_margin=0.0, distinct_radius=0.0),
          gyro_slam.GyroConfig(ransac=True, coarse_to_fine=True)),
    # the new default: ambiguous matches and repeated-texture features rejected
    Setup('default', 'default', 'default', slam.Vslam, slam.VslamConfig()),
    Setup('default + ransac', 'default+ransac', 'def+R', gyro_slam.RobustVslam,
          slam.VslamConfig(), gyro_slam.GyroConfig(ransac=True, coarse_to_fine=False)),
    Setup('default + ransac + c2f', 'default+ransac+c2f', 'def+R+C', gyro_slam.RobustVslam,
          slam.VslamConfig(), gyro_slam.GyroConfig(ransac=True, coarse_to_fine=True)),
    # gyro-aided (GyroVslam): only where there is an IMU
    Setup('gyro', 'gyro', 'gyro', gyro_slam.GyroVslam, slam.VslamConfig(),
          gyro_slam.GyroConfig(ransac=False, coarse_to_fine=False, init_bias_std=0.1)),
)
THESIS = 'no texture tests'


# -- running a filter -----------------------------------------------------------------------
@dataclasses.dataclass
class Run:
    q: np.ndarray            # q_map_body per frame, w-first (N, 4)
    state: np.ndarray        # FrameResult.state (N,)
    matched: np.ndarray      # features matched (N,)
    ms: np.ndarray           # wall time per frame (feed_frame + add_imu before it) [ms]
    internal_ms: np.ndarray  # FrameResult.processing_time_ms [ms]

    @property
    def lost(self):
        return int(np.sum(self.state == slam.LOST))


def run_filters(setups, camera, frames, imu=None, q_body_cam=None):
    """Every setup on the same frames, in lockstep: {name: Run, or None when n/a}.

    frames: [(t, mono8 image)]; imu: (t (M,), gyro (M, 3) body FLU [rad/s]) or None (then a
    gyro-aided setup is n/a). Frame k goes to every filter before frame k + 1, in an order
    rotated by one each frame, so that load from other processes on a shared machine falls
    on all configurations alike and the time ratios stay fair.
    """
    live = [s for s in setups if imu is not None or not s.needs_imu]
    n = len(frames)
    filt = {s.name: s.build(camera, q_body_cam) for s in live}
    imu_next = {s.name: 0 for s in live}
    rec = {s.name: {'q': np.zeros((n, 4)), 'state': np.zeros(n, int),
                    'matched': np.zeros(n, int), 'ms': np.zeros(n), 'internal': np.zeros(n)}
           for s in live}
    gc.collect()
    for k, (t, image) in enumerate(frames):
        for s in live[k % len(live):] + live[:k % len(live)]:
            v, r = filt[s.name], rec[s.name]
            t0 = time.perf_counter()
            if s.needs_imu:
                ti, gyro = imu
                j = imu_next[s.name]
                while j < len(ti) and ti[j] <= t:
                    v.add_imu(ti[j], gyro[j])
                    j += 1
                imu_next[s.name] = j
            res = v.feed_frame(t, image)
            r['ms'][k] = (time.perf_counter() - t0) * 1e3
            r['q'][k] = res.q_map_body
            r['state'][k] = res.state
            r['matched'][k] = res.features_matched
            r['internal'][k] = res.processing_time_ms
    out = {s.name: None for s in setups}
    for name, r in rec.items():
        out[name] = Run(r['q'], r['state'], r['matched'], r['ms'], r['internal'])
    return out


def to_rot(q_wxyz):
    q = np.atleast_2d(q_wxyz)
    return Rotation.from_quat(np.c_[q[:, 1:], q[:, :1]])


def error_stats(err_deg, t, t_skip=T_SKIP):
    """err_deg: body-frame error rotation vectors (N, 3) [deg] at times t (N,)."""
    m = np.asarray(t) >= t_skip
    ang = np.linalg.norm(err_deg, axis=1)
    axes = np.sqrt(np.mean(err_deg[m] ** 2, axis=0))
    return {'rms': float(np.sqrt(np.mean(ang[m] ** 2))), 'max': float(ang[m].max()),
            'max_all': float(ang.max()), 'final': float(ang[-1]),
            'roll': float(axes[0]), 'pitch': float(axes[1]), 'yaw': float(axes[2])}


def run_stats(run):
    return {'lost': run.lost, 'matched_mean': float(np.mean(run.matched)),
            'zero_match': int(np.sum(run.matched == 0)),
            'ms_median': float(np.median(run.ms)), 'ms_p90': float(np.percentile(run.ms, 90)),
            'internal_ms_median': float(np.median(run.internal_ms))}


# -- EuRoC V1_01 ----------------------------------------------------------------------------
def _read_yaml(path):
    with open(path) as f:   # OpenCV's '%YAML:1.0' directive is not YAML 1.1
        return yaml.safe_load('\n'.join(x for x in f.read().splitlines()
                                        if not x.startswith('%')))


def load_euroc():
    """Frames (t from the first frame [s], image), camera, mount, truth R_map_body, gyro."""
    mav = os.path.join(EUROC, 'mav0')
    sensor = _read_yaml(os.path.join(mav, 'cam0', 'sensor.yaml'))
    fu, fv, cu, cv = (float(x) for x in sensor['intrinsics'])
    w, h = (int(x) for x in sensor['resolution'])
    camera = CameraModel(w, h, fu, fv, cu, cv, np.asarray(sensor['distortion_coefficients']))
    T_BS = np.asarray(sensor['T_BS']['data'], float).reshape(4, 4)   # camera -> IMU
    R_body_cam = R_FLU_IMU @ T_BS[:3, :3]
    files = sorted(glob.glob(os.path.join(mav, 'cam0', 'data', '*.png')))
    ns = np.array([int(os.path.basename(f)[:-4]) for f in files], dtype=np.int64)
    ns0 = int(ns[0])
    t = (ns - ns0) * 1e-9
    frames = [(float(tk), cv2.imread(f, cv2.IMREAD_GRAYSCALE)) for tk, f in zip(t, files)]
    gt = np.loadtxt(os.path.join(mav, 'state_groundtruth_estimate0', 'V101_gt_tum.txt'))
    gt_t = gt[:, 0] - ns0 * 1e-9
    slerp = Slerp(gt_t, Rotation.from_quat(gt[:, 4:8]))      # R_world_imu
    truth = slerp(np.clip(t, gt_t[0], gt_t[-1])) * Rotation.from_matrix(R_FLU_IMU.T)
    rows = []
    with open(os.path.join(mav, 'imu0', 'data.csv')) as f:
        for line in f:
            if line.strip() and not line.startswith('#'):
                p = line.split(',')
                if int(p[0]) <= ns[-1]:
                    rows.append((int(p[0]) - ns0, float(p[1]), float(p[2]), float(p[3])))
    imu = np.array(rows)
    imu_t = imu[:, 0] * 1e-9
    gyro = imu[:, 1:4] @ R_FLU_IMU.T
    return frames, camera, R_body_cam, truth, (imu_t, gyro)


def klt_oracle(frames, camera, R_body_cam, n_tracks=300):
    """Body rotations R_body0_bodyk from the images alone: KLT tracks from frame 0, a robust
    rotation-only (Kabsch) fit of the unit rays, 5 reweighting rounds (inliers below
    max(1 px, 2 x median residual))."""
    img0 = frames[0][1]
    p0 = cv2.goodFeaturesToTrack(img0, n_tracks, 0.01, 15)

    def rays(p):
        r = camera.ray(p.reshape(-1, 2))
        return r / np.linalg.norm(r, axis=1)[:, None]

    a_all = rays(p0)
    out = []
    for _, img in frames:
        p1, st, _ = cv2.calcOpticalFlowPyrLK(img0, img, p0, None, winSize=(21, 21),
                                             maxLevel=3)
        ok = st.ravel() == 1
        a, b = a_all[ok], rays(p1[ok])
        w = np.ones(len(a))
        for _ in range(5):
            u, _, vt = np.linalg.svd((b * w[:, None]).T @ a)
            R = u @ np.diag([1.0, 1.0, np.linalg.det(u @ vt)]) @ vt    # b = R a
            res = np.arccos(np.clip(np.sum(b * (a @ R.T), axis=1), -1, 1)) * camera.fx
            w = (res < max(1.0, 2.0 * np.median(res))).astype(float)
        out.append(R_body_cam @ R.T @ R_body_cam.T)
    return Rotation.from_matrix(np.array(out))


def euroc_section(setups, log):
    t0 = time.perf_counter()
    frames, camera, R_body_cam, truth, imu = load_euroc()
    q_mount = quat.from_rotation(R_body_cam)
    t = np.array([f[0] for f in frames])
    rel_truth = truth[0].inv() * truth
    oracle = klt_oracle(frames, camera, R_body_cam)
    log(f'euroc: {len(frames)} frames {camera.width}x{camera.height} loaded, oracle fitted in '
        f'{time.perf_counter() - t0:.1f} s')

    def score(rel_est):
        return error_stats(np.degrees((rel_est.inv() * rel_truth).as_rotvec()), t)

    out = {'frames': len(frames), 'duration_s': float(t[-1]),
           'reference': {'no motion at all': score(Rotation.identity(len(frames))),
                         'image oracle (300 KLT)': score(oracle)},
           'configs': {}}
    for name, run in run_filters(setups, camera, frames, imu, q_body_cam=q_mount).items():
        est = to_rot(run.q)
        out['configs'][name] = {**score(est[0].inv() * est), **run_stats(run),
                                '_ms': run.ms.tolist()}
    log(f'euroc: all configs in {time.perf_counter() - t0:.0f} s')
    return out


# -- rotation sequences ---------------------------------------------------------------------
@dataclasses.dataclass
class RotSpec:
    name: str
    source: str                    # 'euroc' | 'desk'
    profile: object                # built-in name or a callable f(t) -> (roll, pitch, yaw)
    size: tuple = None             # output (w, h); None = source size
    duration: float = 8.0          # [s]
    blur: float = 0.0              # exposure [s]
    seed: int = 0
    fps: float = 30.0
    noise: float = 2.0             # [DN]


_SOURCES = {}


def _source(name):
    if name not in _SOURCES:
        _SOURCES[name] = rs.load_euroc_cam0() if name == 'euroc' else rs.load_desk(index=0)
    return _SOURCES[name]


def make_sequence(spec):
    """Frames [(t + T_OFFSET, image)], truths R_map_body (N, 3, 3), camera, gyro, info."""
    img, K, D = _source(spec.source)
    seq = rs.RotationSequence(img, K, D, profile=spec.profile, duration=spec.duration,
                              fps=spec.fps, size=spec.size, distortion='keep',
                              noise_std=spec.noise, blur_exposure=spec.blur, seed=spec.seed)
    frames, truths = [], []
    for t, image, R in seq.frames():
        frames.append((t + T_OFFSET, image))
        truths.append(R)
    c = seq.camera
    camera = CameraModel.from_camera_info(c.width, c.height, np.asarray(c.K).ravel(), c.D)
    ti, gyro, _ = seq.imu(rate=IMU_RATE)
    rate = np.degrees(np.linalg.norm(seq.body_rate(np.arange(0, spec.duration, 1e-3)), axis=1))
    ang = np.degrees(Rotation.from_matrix(np.array(truths)).magnitude())
    t = np.array([f[0] for f in frames]) - T_OFFSET
    info = {'width': c.width, 'height': c.height, 'frames': len(frames),
            'duration_s': spec.duration, 'fps': spec.fps, 'noise_dn': spec.noise,
            'blur_exposure_s': spec.blur, 'seed': spec.seed,
            'peak_rate_dps': float(rate.max()),
            'no_motion_rms_deg': float(np.sqrt(np.mean(ang[t >= T_SKIP] ** 2)))}
    return frames, np.array(truths), camera, (ti + T_OFFSET, gyro), info


def score_sequence(setups, spec, log):
    t0 = time.perf_counter()
    frames, truths, camera, imu, info = make_sequence(spec)
    info['generate_ms_per_frame'] = (time.perf_counter() - t0) * 1e3 / len(frames)
    t = np.array([f[0] for f in frames]) - T_OFFSET
    R_true = Rotation.from_matrix(truths)
    out = {'info': info, 'configs': {}}
    for name, run in run_filters(setups, camera, frames, imu).items():
        err = np.degrees((to_rot(run.q).inv() * R_true).as_rotvec())
        out['configs'][name] = {**error_stats(err, t), **run_stats(run),
                                '_ms': run.ms.tolist()}
    log(f'{spec.name}: {info["frames"]} frames {info["width"]}x{info["height"]} generated at '
        f'{info["generate_ms_per_frame"]:.0f} ms/frame, all configs in '
        f'{time.perf_counter() - t0:.0f} s')
    return out


def rotation_specs(quick):
    d = 4.0 if quick else 8.0
    prof = ('hand', 'fast') if quick else ('slow', 'hand', 'fast')
    specs = [RotSpec(f'eu752/{p}', 'euroc', p, None, d) for p in prof]
    specs += [RotSpec(f'eu640/{p}', 'euroc', p, (640, 480), d)
              for p in (('hand',) if quick else prof)]
    specs.append(RotSpec('desk640/hand', 'desk', 'hand', (640, 480), d))
    specs.append(RotSpec('eu752/fast+blur', 'euroc', 'fast', None, d, blur=0.01))
    return specs


# -- swings faster than 60 deg/s --------------------------------------------------------------
SWING_AMPLITUDE_DEG = 30.0
SWING_START_S = 1.0


def swing_profile(peak_dps, smooth):
    """One yaw swing of SWING_AMPLITUDE_DEG (pitch = 0.3 x yaw, no roll) from SWING_START_S.

    smooth: yaw = A (1 - cos w s) / 2, 0 -> A -> 0, the rate rising from 0 to the peak
            (w = 2 peak / A);
    step:   yaw = A sin(w s), 0 -> A -> 0 -> -A -> 0, starting and stopping at the full peak
            rate (w = peak / A);
    s = t - SWING_START_S clipped to one period: still before and after.
    """
    A = np.radians(SWING_AMPLITUDE_DEG)
    w = (2.0 if smooth else 1.0) * np.radians(peak_dps) / A

    def f(t):
        s = min(max(t - SWING_START_S, 0.0), 2 * np.pi / w)
        yaw = A * (1 - np.cos(w * s)) / 2 if smooth else A * np.sin(w * s)
        return 0.0, 0.3 * yaw, yaw
    return f


def swing_specs(quick):
    peaks = (60, 200) if quick else (60, 120, 200)
    return [RotSpec(f'{"smooth" if sm else "step"}/{p}', 'euroc', swing_profile(p, sm), None,
                    5.0, seed=1) for sm in (True, False) for p in peaks]


# -- desk -----------------------------------------------------------------------------------
def desk_section(setups, quick, log):
    t0 = time.perf_counter()
    camera = calibration.load_calibration(os.path.join(DESK, 'camera.yaml')).model()
    files = sorted(glob.glob(os.path.join(DESK, 'frames', '*.png')))
    if quick:
        files = files[:300]
    frames = [(k / 30.0, cv2.imread(f, cv2.IMREAD_GRAYSCALE)) for k, f in enumerate(files)]
    out = {'frames': len(frames), 'width': camera.width, 'height': camera.height,
           'configs': {}}
    for name, run in run_filters(setups, camera, frames).items():
        out['configs'][name] = None if run is None else {
            **run_stats(run), 'lost_at': np.flatnonzero(run.state == slam.LOST).tolist()}
    log(f'desk: {len(frames)} frames, all configs in {time.perf_counter() - t0:.0f} s')
    return out


# -- TUM RGB-D fr1_rpy ----------------------------------------------------------------------
TUM = os.path.join(DATA, 'tum_fr1_rpy_first_half')
TUM_STARTS = tuple(float(s) for s in range(10))   # window starts after the first frame [s]
TUM_GYRO = tum.SyntheticGyro(seed=0)    # the gyro row's gyro: truth rate + MEMS errors
TUM_IMU_LEAD = 0.05    # a window's gyro samples start this long before its first frame [s]
NO_MOTION = 'no motion at all'


def load_tum():
    """Frames [(t from the first frame [s], mono8)], camera, truth (w-first attitude of the
    camera in the mocap world at each frame), synthetic gyro (t [s], rates (M, 3) in camera
    optical axes [rad/s]), its constant bias (3,) [rad/s], and the truth's rate per frame
    [deg/s]."""
    seq = tum.load(TUM)
    (fx, fy, cx, cy), dist = tum.FREIBURG['freiburg1']
    t0 = float(seq.frame_t[0])
    frames = [(float(t - t0), cv2.imread(p, cv2.IMREAD_GRAYSCALE))
              for t, p in zip(seq.frame_t, seq.frame_paths)]
    h, w = frames[0][1].shape
    camera = CameraModel(w, h, fx, fy, cx, cy, np.asarray(dist, float))
    truth = seq.truth_at(seq.frame_t)
    ti, gyro, bias = tum.synthesize_gyro(seq, TUM_GYRO)
    rate = np.degrees(np.linalg.norm(tum.truth_rates(seq.truth_t, seq.truth_q, seq.frame_t),
                                     axis=1))
    return seq, frames, camera, truth, (ti - t0, gyro), bias, rate


def kabsch(a, b, w=None):
    """The rotation R minimising sum w_i |b_i - R a_i|^2 over the rows of a, b (N, 3)."""
    w = np.ones(len(a)) if w is None else w
    u, _, vt = np.linalg.svd((b * w[:, None]).T @ a)
    return u @ np.diag([1.0, 1.0, np.linalg.det(u @ vt)]) @ vt


def rotation_ransac(a, b, threshold, rng, hypotheses=200, min_inliers=8):
    """A pure rotation R with b ~ R a between unit bearings a, b (N, 3): RANSAC over Kabsch
    fits of 2-point samples, inliers = angle(b, R a) < threshold [rad], then three rounds of
    Kabsch on the inliers. (R, inlier count), or (None, count) with fewer than min_inliers."""
    n = len(a)
    if n < max(2, min_inliers):
        return None, 0
    cos_thr = np.cos(threshold)
    ij = rng.integers(0, n, size=(hypotheses, 2))
    cos_pair = np.abs(np.sum(a[ij[:, 0]] * a[ij[:, 1]], axis=1))
    ij = ij[(ij[:, 0] != ij[:, 1]) & (cos_pair < 0.9999)]   # two distinct bearings a sample
    if not len(ij):
        return None, 0
    u, _, vt = np.linalg.svd(np.einsum('hki,hkj->hij', b[ij], a[ij]))   # sum b a^T
    d = np.linalg.det(u @ vt)
    u[:, :, 2] *= d[:, None]
    R = u @ vt                                        # (H, 3, 3), b = R a
    count = np.sum(np.einsum('hij,nj,ni->hn', R, a, b) > cos_thr, axis=1)
    best = int(np.argmax(count))
    if count[best] < min_inliers:
        return None, int(count[best])
    R = R[best]
    for _ in range(3):
        m = np.sum(b * (a @ R.T), axis=1) > cos_thr
        if m.sum() < min_inliers:
            return None, int(m.sum())
        R = kabsch(a[m], b[m])
    return R, int(m.sum())


@dataclasses.dataclass
class PeerResult:
    """What run_filters reads of a FrameResult."""
    q_map_body: np.ndarray       # camera attitude since the first frame, w-first; NaN: none
    state: int                   # slam.TRACKING, or slam.LOST when the step failed
    features_matched: int        # inliers of the step [count]
    processing_time_ms: float


class KltVo:
    """OpenCV frame-to-frame visual odometry, chained: KLT (calcOpticalFlowPyrLK, 21 px
    window, 4 levels) of goodFeaturesToTrack corners, new corners detected away from the
    tracked ones when fewer than MIN_TRACKS are left; points undistorted to normalised
    coordinates (cv2.undistortPoints); per frame pair the rotation from

      'essential'  cv2.findEssentialMat (RANSAC, THRESHOLD_PX) + cv2.recoverPose
                   (chirality over points up to DISTANCE baselines away), or
      'rotation'   rotation_ransac on the unit bearings (2-point Kabsch samples),

    chained: R_0k = R_0(k-1) R_(k-1)k. A step with fewer than MIN_INLIERS RANSAC inliers is not
    estimated (NaN for that frame); the chain goes on from the last estimate."""

    MAX_CORNERS = 300          # corners tracked at most [count]
    MIN_TRACKS = 150           # fewer tracks left: new corners detected [count]
    QUALITY = 0.01             # goodFeaturesToTrack qualityLevel [-]
    MIN_DISTANCE = 10          # between corners [px]
    THRESHOLD_PX = 1.0         # RANSAC inlier threshold (findEssentialMat's default) [px]
    MIN_INLIERS = 8            # [count]
    HYPOTHESES = 200           # rotation-only RANSAC samples [count]
    DISTANCE = 1000.0          # recoverPose distanceThresh [baselines]

    def __init__(self, camera, method, seed=0):
        if method not in ('essential', 'rotation'):
            raise ValueError(f'method: essential or rotation, got {method!r}')
        self.method = method
        self.K = np.array([[camera.fx, 0.0, camera.cx], [0.0, camera.fy, camera.cy],
                           [0.0, 0.0, 1.0]])
        self.D = np.asarray(camera.dist, float)
        self.threshold = self.THRESHOLD_PX / (0.5 * (camera.fx + camera.fy))   # normalised
        self.rng = np.random.default_rng(seed)
        self.R = np.eye(3)                              # R_0k of the newest frame
        self.prev = None
        self.pts = np.zeros((0, 1, 2), np.float32)

    def _normalised(self, p):
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 30, 1e-10)
        return cv2.undistortPoints(p.reshape(-1, 1, 2).astype(np.float64), self.K, self.D,
                                   criteria=crit).reshape(-1, 2)

    def _detect(self, image):
        n = self.MAX_CORNERS - len(self.pts)
        mask = np.full(image.shape, 255, np.uint8)
        for x, y in self.pts.reshape(-1, 2):
            cv2.circle(mask, (int(round(x)), int(round(y))), self.MIN_DISTANCE, 0, -1)
        new = cv2.goodFeaturesToTrack(image, n, self.QUALITY, self.MIN_DISTANCE, mask=mask)
        if new is not None:
            self.pts = np.concatenate([self.pts, new.astype(np.float32).reshape(-1, 1, 2)])

    def _step(self, a, b):
        """R_k(k-1) (b = R a) from normalised points a (frame k-1), b (frame k); inliers."""
        if len(a) < self.MIN_INLIERS:
            return None, len(a)
        if self.method == 'rotation':
            ra = np.c_[a, np.ones(len(a))]
            rb = np.c_[b, np.ones(len(b))]
            return rotation_ransac(ra / np.linalg.norm(ra, axis=1)[:, None],
                                   rb / np.linalg.norm(rb, axis=1)[:, None], self.threshold,
                                   self.rng, self.HYPOTHESES, self.MIN_INLIERS)
        E, mask = cv2.findEssentialMat(a, b, np.eye(3), cv2.RANSAC, 0.999, self.threshold)
        n = 0 if mask is None else int(mask.sum())
        if E is None or E.shape[0] < 3 or n < self.MIN_INLIERS:
            return None, n
        # chirality over points up to DISTANCE baselines away: the overload without it keeps
        # only those within 50, which under a rotation-dominant motion is almost none, and
        # then often returns the twisted rotation (180 deg off)
        out = cv2.recoverPose(E[:3], a, b, np.eye(3), distanceThresh=self.DISTANCE,
                              mask=mask)
        return out[1], n

    def feed_frame(self, t, image):
        t0 = time.perf_counter()
        ok, n = True, 0
        if self.prev is not None:
            R = None
            if len(self.pts):
                p1, st, _ = cv2.calcOpticalFlowPyrLK(self.prev, image, self.pts, None,
                                                     winSize=(21, 21), maxLevel=3)
                h, w = image.shape
                q = p1.reshape(-1, 2)
                good = ((st.ravel() == 1) & (q[:, 0] >= 0) & (q[:, 1] >= 0)
                        & (q[:, 0] <= w - 1) & (q[:, 1] <= h - 1))
                R, n = self._step(self._normalised(self.pts[good]), self._normalised(p1[good]))
                self.pts = p1[good]
            if R is None:
                ok = False
            else:
                self.R = self.R @ R.T
        if len(self.pts) < self.MIN_TRACKS:
            self._detect(image)
        self.prev = image
        q = quat.from_rotation(self.R) if ok else np.full(4, np.nan)
        return PeerResult(q, slam.TRACKING if ok else slam.LOST, n,
                          (time.perf_counter() - t0) * 1e3)


@dataclasses.dataclass
class PeerSetup:
    """A peer in run_filters' place of a Setup (KltVo)."""
    name: str
    key: str
    col: str
    method: str
    needs_imu = False

    def build(self, camera, q_body_cam=None):
        return KltVo(camera, self.method)

    def describe(self):
        return {'filter': 'KltVo', 'method': self.method, 'max_corners': KltVo.MAX_CORNERS,
                'min_tracks': KltVo.MIN_TRACKS, 'threshold_px': KltVo.THRESHOLD_PX,
                'recoverpose_distance': KltVo.DISTANCE}


TUM_PEERS = (PeerSetup('KLT + essential matrix', 'klt-e', 'KLT-E', 'essential'),
             PeerSetup('KLT + rotation only', 'klt-r', 'KLT-R', 'rotation'))


def score_relative(q_est, q_truth):
    """Relative attitude from the first estimated frame (rows of q_est NaN = not estimated):
    {'rms', 'max' [deg] (None with < 2 estimates), 'estimated' (fraction of the frames),
    'first' (index of the first estimate), 'scored'}."""
    q_est = np.asarray(q_est, float)
    ok = np.all(np.isfinite(q_est), axis=1)
    out = {'estimated': float(ok.mean()) if len(ok) else 0.0, 'frames': int(len(ok)),
           'rms': None, 'max': None, 'first': None, 'scored': int(ok.sum())}
    if ok.sum() < 2:
        return out
    k0 = int(np.argmax(ok))
    e = relative_attitude.error(q_est[k0:], np.asarray(q_truth, float)[k0:])
    out.update(rms=e.rms_deg, max=e.max_deg, first=k0, scored=e.n)
    return out


def window_start(t, start):
    """Index of the first frame at or after start [s] (t from the first frame)."""
    return int(np.searchsorted(np.asarray(t) + 1e-9, start))


def tum_section(setups, colmap, log):
    """Every configuration and the KLT peers, fresh from each start in TUM_STARTS to the end,
    in lockstep (run_filters); COLMAP on the windows of the starts in colmap (None: no COLMAP
    row), scored the same way."""
    t0 = time.perf_counter()
    seq, frames, camera, truth, (ti, gyro), bias, rate = load_tum()
    t = np.array([f[0] for f in frames])
    rows = list(setups) + list(TUM_PEERS)
    out = {'frames': len(frames), 'width': camera.width, 'height': camera.height,
           'duration_s': float(t[-1]), 'starts': list(TUM_STARTS),
           'rate_dps': {'median': float(np.median(rate)),
                        'p95': float(np.percentile(rate, 95)), 'max': float(rate.max())},
           'gyro': {**dataclasses.asdict(TUM_GYRO), 'bias_dps': float(np.degrees(
               np.linalg.norm(bias))), 'axes': 'camera optical = body (q_body_cam identity)'},
           'imu_lead_s': TUM_IMU_LEAD, 'configs': {NO_MOTION: {'starts': {}}}}
    out['configs'].update({r.name: {'starts': {}, '_ms': []} for r in rows})
    for start in TUM_STARTS:
        k0 = window_start(t, start)
        win = frames[k0:]
        m = ti >= win[0][0] - TUM_IMU_LEAD
        runs = run_filters(rows, camera, win, (ti[m], gyro[m]), q_body_cam=quat.IDENTITY)
        ident = np.tile(quat.IDENTITY, (len(win), 1))
        out['configs'][NO_MOTION]['starts'][start] = score_relative(ident, truth[k0:])
        for name, run in runs.items():
            q = run.q.copy()
            q[run.state == slam.LOST] = np.nan
            c = out['configs'][name]
            c['starts'][start] = {**score_relative(q, truth[k0:]), 'lost': run.lost}
            c['_ms'] += run.ms.tolist()
        log(f'tum: start {start:.0f} s ({len(win)} frames), all configs in '
            f'{time.perf_counter() - t0:.0f} s')
    for name, c in out['configs'].items():
        if '_ms' in c:
            c['ms_median'] = float(np.median(c['_ms']))
    if colmap is not None:
        try:
            res = colmap_tum(seq, truth, t, colmap, log)
        except ImportError as e:
            log(f'tum: no COLMAP row ({e}; scripts/setup.sh --bench installs pycolmap)')
        else:
            out['colmap'] = res['info']
            out['configs'][COLMAP_ROW] = res['row']
    log(f'tum: done in {time.perf_counter() - t0:.0f} s')
    return out


# -- COLMAP on TUM (offline structure from motion) ------------------------------------------
COLMAP_ROW = 'COLMAP (offline SfM)'
COLMAP_STARTS = (0.0, 3.0, 6.0)     # default windows [s]; --colmap-starts
COLMAP_SETTINGS = {
    'every': 2,                      # every 2nd frame (the even frames of the sequence)
    'camera_model': 'FULL_OPENCV',   # fx fy cx cy k1 k2 p1 p2 k3 k4 k5 k6, k4..k6 = 0
    'max_extra_param': 10.0,         # COLMAP's 1.0 is below k3 = 1.16: then no model at all
    'refine_intrinsics': False,      # focal length, principal point and distortion fixed
    'sift_max_features': 8192,
    'sequential_overlap': 10,        # each image matched to the next 10 (quadratic: + 2^k)
    'threads': 1,
    'seed': 0,
}


def _cache_dir():
    base = os.environ.get('XDG_CACHE_HOME') or os.path.join(os.path.expanduser('~'), '.cache')
    return os.path.join(base, 'quad_vslam_bench')


def colmap_key(names, paths, camera_params, settings, version):
    """Hex digest of everything a COLMAP result depends on: the images' names and bytes, the
    calibration, the settings and the pycolmap version."""
    h = hashlib.sha256(json.dumps({'camera': list(camera_params), 'settings': settings,
                                   'version': version}, sort_keys=True).encode())
    for name, path in zip(names, paths):
        h.update(name.encode())
        with open(path, 'rb') as f:
            h.update(hashlib.sha256(f.read()).digest())
    return h.hexdigest()


def _colmap_options(pycolmap, camera_params, cfg):
    reader = pycolmap.ImageReaderOptions()
    reader.camera_model = cfg['camera_model']
    reader.camera_params = ','.join(repr(float(v)) for v in camera_params)
    extract = pycolmap.FeatureExtractionOptions()
    extract.num_threads = cfg['threads']
    extract.sift.max_num_features = cfg['sift_max_features']
    match = pycolmap.FeatureMatchingOptions()
    match.num_threads = cfg['threads']
    pairing = pycolmap.SequentialPairingOptions()
    pairing.overlap = cfg['sequential_overlap']
    pairing.num_threads = cfg['threads']
    mapping = pycolmap.IncrementalPipelineOptions()
    mapping.num_threads = mapping.mapper.num_threads = cfg['threads']
    mapping.random_seed = mapping.mapper.random_seed = cfg['seed']
    mapping.triangulation.random_seed = cfg['seed']
    mapping.max_extra_param = cfg['max_extra_param']
    mapping.mapper.max_extra_param = cfg['max_extra_param']
    mapping.triangulation.max_extra_param = cfg['max_extra_param']
    refine = cfg['refine_intrinsics']
    mapping.ba_refine_focal_length = mapping.ba_refine_principal_point = refine
    mapping.ba_refine_extra_params = refine
    mapping.mapper.abs_pose_refine_focal_length = refine
    mapping.mapper.abs_pose_refine_extra_params = refine
    mapping.extract_colors = False
    return reader, extract, match, pairing, mapping


def colmap_tum(seq, truth, t, starts, log):
    """pycolmap on the TUM frames: SIFT features of every 2nd frame and sequential matching
    once (one database), then a fresh incremental reconstruction of each window (the even
    frames from the start to the end, intrinsics fixed), scored like the other rows from the
    window's first registered image; an image not registered (or in a smaller model than the
    largest) is not estimated. Cached under ~/.cache/quad_vslam_bench, keyed on the images,
    calibration, settings and pycolmap version."""
    import pycolmap   # only here: the rest of the bench runs without it
    cfg = COLMAP_SETTINGS
    idx = np.arange(0, len(seq.frame_paths), cfg['every'])
    paths = [seq.frame_paths[k] for k in idx]
    names = [os.path.basename(p) for p in paths]
    image_dir = os.path.dirname(paths[0])
    (fx, fy, cx, cy), (k1, k2, p1, p2, k3) = tum.FREIBURG['freiburg1']
    params = (fx, fy, cx, cy, k1, k2, p1, p2, k3, 0.0, 0.0, 0.0)
    key = colmap_key(names, paths, params, cfg, pycolmap.__version__)
    cache = os.path.join(_cache_dir(), f'colmap_tum_{key[:16]}')
    os.makedirs(cache, exist_ok=True)
    db = os.path.join(cache, 'database.db')
    prep_file = os.path.join(cache, 'prep.json')
    pycolmap.logging.minloglevel = 2      # errors only
    reader, extract, match, pairing, _ = _colmap_options(pycolmap, params, cfg)
    prep_cached = os.path.exists(prep_file)
    if prep_cached:
        with open(prep_file) as f:
            prep = json.load(f)
        log(f'colmap: features and matches cached ({cache})')
    else:
        if os.path.exists(db):
            os.remove(db)                 # left by an interrupted run
        t0 = time.perf_counter()
        pycolmap.extract_features(db, image_dir, image_names=names,
                                  camera_mode=pycolmap.CameraMode.SINGLE,
                                  reader_options=reader, extraction_options=extract,
                                  device=pycolmap.Device.cpu)
        t1 = time.perf_counter()
        log(f'colmap: SIFT features of {len(names)} images in {t1 - t0:.0f} s')
        pycolmap.match_sequential(db, matching_options=match, pairing_options=pairing,
                                  device=pycolmap.Device.cpu)
        t2 = time.perf_counter()
        log(f'colmap: sequential matching in {t2 - t1:.0f} s')
        prep = {'images': len(names), 'extract_s': t1 - t0, 'match_s': t2 - t1,
                'date': time.strftime('%Y-%m-%d %H:%M:%S')}
        with open(prep_file, 'w') as f:
            json.dump(prep, f, indent=1)
    prep_ms = 1e3 * (prep['extract_s'] + prep['match_s']) / prep['images']
    row = {'starts': {}, '_ms': []}
    cached = []
    for start in starts:
        win_file = os.path.join(cache, f'window_{start:g}.json')
        k0 = window_start(t, start)
        sel = np.flatnonzero(idx >= k0)
        wnames = [names[i] for i in sel]
        if os.path.exists(win_file):
            with open(win_file) as f:
                w = json.load(f)
            cached.append(start)
        else:
            t0 = time.perf_counter()
            opts = _colmap_options(pycolmap, params, cfg)[4]
            opts.image_names = wnames
            with tempfile.TemporaryDirectory() as tmp:
                recs = pycolmap.incremental_mapping(db, image_dir, tmp, options=opts)
            map_s = time.perf_counter() - t0
            models = sorted((r for r in recs.values()), key=lambda r: -r.num_reg_images())
            q = {}
            if models:
                for im in models[0].images.values():
                    if im.has_pose:
                        R = im.cam_from_world().rotation.inverse()   # world <- camera
                        xyzw = np.asarray(R.quat, float)
                        q[im.name] = [float(xyzw[3]), *map(float, xyzw[:3])]
            w = {'names': wnames, 'models': [int(r.num_reg_images()) for r in models],
                 'q': q, 'map_s': map_s, 'date': time.strftime('%Y-%m-%d %H:%M:%S')}
            with open(win_file, 'w') as f:
                json.dump(w, f, indent=1)
            log(f'colmap: window from {start:g} s, {len(wnames)} images: models '
                f'{w["models"]}, mapped in {map_s:.0f} s')
        q_est = np.array([w['q'].get(n, [np.nan] * 4) for n in wnames], float)
        row['starts'][start] = {**score_relative(q_est, truth[idx[sel]]),
                                'models': w['models'], 'map_s': w['map_s']}
        row['_ms'].append(prep_ms + 1e3 * w['map_s'] / len(wnames))
    row['ms_median'] = float(np.median(row['_ms']))
    info = {'settings': cfg, 'version': pycolmap.__version__, 'cache': cache, 'prep': prep,
            'prep_cached': prep_cached, 'cached_windows': cached, 'starts': list(starts),
            'prep_ms_per_image': prep_ms}
    return {'row': row, 'info': info}


# -- printing -------------------------------------------------------------------------------
W = 24   # width of the configuration column


def _f(x, fmt, width):
    return f'{"-":>{width}s}' if x is None else f'{x:{width}{fmt}}'


def _ratio(x, ref):
    return None if x is None or not ref else x / ref


def _met(ok):
    return 'met' if ok else 'MISSED'


def revision():
    """Commit of the tree, with the uncommitted files of the filter / sequence / scoring code
    if any."""
    def git(*cmd):   # porcelain lines start with a status column that may be a space
        return subprocess.run(['git', '-C', ROOT, *cmd], capture_output=True, text=True,
                              timeout=10).stdout.rstrip()
    try:
        head = git('rev-parse', '--short', 'HEAD').strip()
        dirty = [x[3:] for x in git('status', '--porcelain', '--', 'src/quad_vslam/quad_vslam',
                                    'src/quad_sim/quad_sim',
                                    'src/quad_common/quad_common').splitlines()]
    except (OSError, subprocess.SubprocessError):
        return 'unknown'
    if not head:
        return 'unknown'
    if not dirty:
        return head + ' (filter and sequence code committed)'
    more = f' and {len(dirty) - 3} more' if len(dirty) > 3 else ''
    return f'{head} + uncommitted {", ".join(dirty[:3])}{more}'


def print_header(args, setups, sections):
    aff = sorted(os.sched_getaffinity(0))
    pinned = os.environ.get(PIN_ENV) == '1' and aff == [0]
    print(__doc__.splitlines()[0])
    print(f'run {time.strftime("%Y-%m-%d %H:%M:%S")}, {"--quick" if args.quick else "full"}; '
          f'python {platform.python_version()}, numpy {np.__version__}, '
          f'opencv {cv2.__version__} ({cv2.getNumThreads()} threads)')
    if pinned:
        print('CPU: PINNED to core 0 (--one-core re-executed under taskset -c 0)')
    else:
        print(f'CPU: not pinned, may run on cores {aff} of {os.cpu_count()} '
              f'(--one-core pins to core 0)')
    print('load average at start: ' + ' '.join(f'{x:.2f}' for x in os.getloadavg())
          + ' (shared machine: times are indicative, ratios are within this run)')
    print(f'code: {revision()}; sections: {", ".join(sections)}')
    yn = {None: '-', True: 'yes', False: 'no'}
    print('\nconfigurations (all other VslamConfig / GyroConfig fields at their defaults)')
    print(f'{"config":{W}s} {"filter":12s} {"unique_margin":>13s} {"distinct_radius":>15s} '
          f'{"ransac":>6s} {"c2f":>5s} {"init_bias_std":>13s}')
    for s in setups:
        d = s.describe()
        bias = '-' if d['init_bias_std'] is None else f'{d["init_bias_std"]:.2f} rad/s'
        print(f'{s.name:{W}s} {d["filter"]:12s} {d["unique_margin"]:13.2f} '
              f'{d["distinct_radius"]:12.1f} px {yn[d["ransac"]]:>6s} '
              f'{yn[d["coarse_to_fine"]]:>5s} {bias:>13s}')
    print('\nreference figures (as quoted in the issue)')
    for what, fig in REFERENCES:
        print(f'  {fig:>15s}  {what}')
    print(f'targets: EuRoC <= {TARGET_EUROC:.2f} deg RMS; rotation sequences <= '
          f'{TARGET_ROT:.2f} deg RMS without LOST; desk without LOST; <= {TARGET_MS:.0f} ms '
          'per frame (median) at 752x480', flush=True)


ERR_HEAD = (f'{"config":{W}s} {"RMS":>6s} {"max":>6s} {"roll":>6s} {"pitch":>6s} {"yaw":>6s} '
            f'{"LOST":>4s} {"match":>5s} {"ms":>6s} {"p90":>6s} {"x thes":>6s}')


def _err_row(name, st, ms_ref=None, target=None):
    line = (f'{name:{W}s} {st["rms"]:6.3f} {st["max"]:6.3f} {st["roll"]:6.3f} '
            f'{st["pitch"]:6.3f} {st["yaw"]:6.3f}')
    if 'lost' not in st:
        return line
    line += (f' {st["lost"]:4d} {st["matched_mean"]:5.1f} {st["ms_median"]:6.2f} '
             f'{st["ms_p90"]:6.2f} {_f(_ratio(st["ms_median"], ms_ref), ".2f", 6)}')
    if target is not None:
        line += '  ' + _met(st['rms'] <= target and st['lost'] == 0)
    return line


def _thesis_ms(configs):
    r = configs.get(THESIS)
    return None if r is None else r['ms_median']


def print_euroc(res):
    print(f'\nEuRoC V1_01 cam0: {res["frames"]} real frames 752x480 at 20 Hz '
          f'({res["duration_s"]:.2f} s), rotation from the first frame vs the Vicon truth, '
          f'errors [deg] from {T_SKIP} s; ms = wall time per frame; target RMS <= '
          f'{TARGET_EUROC} deg; gyro row: the real ADIS16448 gyro rotated to FLU')
    print(ERR_HEAD + '  target')
    for name, st in res['reference'].items():
        print(_err_row(name, st))
    ref = _thesis_ms(res['configs'])
    for name, st in res['configs'].items():
        print(_err_row(name, st, ref, TARGET_EUROC))
    o = res['reference']['image oracle (300 KLT)']
    print('  no motion at all = identity estimate (scores the motion of the truth itself); image '
          'oracle = robust rotation-only fit')
    print(f'  of 300 KLT tracks from frame 0, the images alone: {o["rms"]:.3f} deg RMS from the '
          f'truth (pitch {o["pitch"]:.3f} deg), i.e. images and')
    print(f'  mocap truth disagree by about that much on this segment (target '
          f'{TARGET_EUROC:.2f} deg)', flush=True)


def print_rotation(name, res):
    i = res['info']
    blur = f', blur {1e3 * i["blur_exposure_s"]:.0f} ms' if i['blur_exposure_s'] else ''
    print(f'\nrotation sequence {name}: {i["frames"]} frames {i["width"]}x{i["height"]} at '
          f'{i["fps"]:.0f} Hz ({i["duration_s"]:.0f} s), noise {i["noise_dn"]:.0f} DN{blur}, '
          f'peak rate {i["peak_rate_dps"]:.0f} deg/s; errors [deg] from {T_SKIP} s vs exact '
          f'truth; no motion at all would score {i["no_motion_rms_deg"]:.2f} deg RMS; the gyro '
          'row gets the exact 200 Hz gyro (no noise, no bias)')
    print(ERR_HEAD + '  target')
    ref = _thesis_ms(res['configs'])
    for cname, st in res['configs'].items():
        print(_err_row(cname, st, ref, TARGET_ROT))
    sys.stdout.flush()


def print_rotation_summary(rot, setups):
    print(f'\nrotation sequences, RMS error [deg] (L n = n LOST frames); target <= '
          f'{TARGET_ROT} deg; columns: ' + ', '.join(f'{s.col} = {s.name}' for s in setups))
    print(f'{"sequence":16s}' + ''.join(f'{s.col:>11s}' for s in setups))
    for name, res in rot.items():
        cells = []
        for s in setups:
            st = res['configs'][s.name]
            cells.append(f'{st["rms"]:.3f}' + (f' L{st["lost"]}' if st['lost'] else ''))
        print(f'{name:16s}' + ''.join(f'{c:>11s}' for c in cells))
    print(f'{"Civera et al.":16s}{"0.15 deg RMS on a rotation sequence (reference)":>50s}',
          flush=True)


def print_swing(sw, setups):
    print(f'\nswings faster than 60 deg/s: one {SWING_AMPLITUDE_DEG:.0f} deg yaw swing (pitch '
          f'0.3 x yaw) from {SWING_START_S:.0f} s on EuRoC frame 0 at 752x480, 5 s at 30 Hz; '
          'max = largest error [deg] over the whole sequence, end = error at the last frame, '
          'LOST = frames; gyro row: exact 200 Hz gyro')
    for start in ('smooth', 'step'):
        names = [n for n in sw if n.startswith(start + '/')]
        if not names:
            continue
        print(f'{start + " start":{W}s}'
              + ''.join(f'{"peak " + n.split("/")[1] + " deg/s":>20s}' for n in names))
        print(f'{"config":{W}s}' + f'{"max":>8s}{"end":>7s}{"LOST":>5s}' * len(names))
        for s in setups:
            cells = ''
            for n in names:
                st = sw[n]['configs'][s.name]
                cells += f'{st["max_all"]:8.2f}{st["final"]:7.2f}{st["lost"]:5d}'
            print(f'{s.name:{W}s}{cells}')
    sys.stdout.flush()


def print_desk(res):
    print(f'\nMonoSLAM desk: {res["frames"]} real hand-held frames {res["width"]}x'
          f'{res["height"]} at 30 Hz, no truth, no IMU; target: no LOST')
    print(f'{"config":{W}s} {"LOST":>4s} {"match":>5s} {"0-match":>7s} {"ms":>6s} {"p90":>6s} '
          f'{"x thes":>6s}  target  first LOST frames')
    ref = _thesis_ms(res['configs'])
    for name, st in res['configs'].items():
        if st is None:
            print(f'{name:{W}s}  n/a (needs an IMU; the desk sequence has none)')
            continue
        print(f'{name:{W}s} {st["lost"]:4d} {st["matched_mean"]:5.1f} {st["zero_match"]:7d} '
              f'{st["ms_median"]:6.2f} {st["ms_p90"]:6.2f} '
              f'{_f(_ratio(st["ms_median"], ref), ".2f", 6)}  {_met(st["lost"] == 0):6s}  '
              f'{st["lost_at"][:8]}')
    sys.stdout.flush()


def _tum_starts(c):
    """{start (float): stats} of a TUM row (keys are strings after a JSON round trip)."""
    return {float(k): v for k, v in c['starts'].items()}


def _tum_worst(c):
    """(RMS, start) of a row's worst start (None RMS = too few estimates: worst of all)."""
    st = _tum_starts(c)
    return max(((np.inf if v['rms'] is None else v['rms'], s) for s, v in st.items()),
               default=(None, None))


def _tum_mean_ratio(c, peer):
    """Mean RMS of row c over the starts both rows scored / the peer's mean over them."""
    a, b = _tum_starts(c), _tum_starts(peer)
    common = [s for s in a if s in b and a[s]['rms'] is not None and b[s]['rms'] is not None]
    if not common:
        return None
    return _ratio(np.mean([a[s]['rms'] for s in common]),
                  np.mean([b[s]['rms'] for s in common]))


def print_tum(res):
    r, g = res['rate_dps'], res['gyro']
    starts = res['starts']
    print(f'\nTUM RGB-D fr1_rpy, first {res["duration_s"]:.1f} s: {res["frames"]} real hand-held '
          f'frames {res["width"]}x{res["height"]} at ~30 Hz (motion blur, rolling shutter), '
          f'truth rate median {r["median"]:.0f} / p95 {r["p95"]:.0f} / max {r["max"]:.0f} '
          'deg/s; mocap truth')
    print('  a fresh estimator from each start [s after the first frame] to the end, scored '
          'from its own first estimate as relative attitude (quad_common.relative_attitude: '
          'estimate')
    print('  and truth each relative to that frame, the fixed camera -> estimate rotation '
          'solved from the data) [deg]; frames LOST (ours), failed steps (KLT) and images not '
          'registered (COLMAP)')
    print('  are not estimated and left out; all our rows: VslamConfig(q_body_cam=identity), '
          'other fields as in the configuration table')
    print(f'  gyro row: synthetic gyro (quad_common.tum.synthesize_gyro, seed {g["seed"]}): '
          f'truth rate + {g["bias_dps"]:.2f} deg/s bias, walk {g["bias_walk"]:g}, noise '
          f'{g["noise_density"]:g} rad/s/sqrt(Hz), {1e3 * g["offset_s"]:.0f} ms clock offset, '
          f'{g["rate_hz"]:.0f} Hz, camera axes')
    if 'colmap' in res:
        c = res['colmap']
        print(f'  {COLMAP_ROW}: pycolmap {c["version"]}, every {c["settings"]["every"]}nd frame, '
              f'{c["settings"]["camera_model"]} calibration fixed, one fresh reconstruction '
              'per window (starts ' + ', '.join(f'{s:g}' for s in c['starts'])
              + ' s), largest model; ms = (features + matching) per image + mapping per '
              'window image')
        cached = ', '.join(f'{x:g}' for x in c['cached_windows'])
        print(f'  COLMAP times: features {c["prep"]["extract_s"]:.0f} s + matching '
              f'{c["prep"]["match_s"]:.0f} s for {c["prep"]["images"]} images (run of '
              f'{c["prep"]["date"]}), mapping per window ' + ', '.join(
                  f'{float(k):g} s: {v["map_s"]:.0f} s' for k, v in
                  res['configs'][COLMAP_ROW]['starts'].items())
              + f'; read from the cache {c["cache"]}: '
              + ('features and matches' if c['prep_cached'] else 'nothing')
              + (f', windows {cached}' if cached else ''))
    ref = res['configs'].get(THESIS, {}).get('ms_median')
    for what, label in (('rms', 'RMS'), ('max', 'max')):
        print(f'{label + " [deg] from start":{W}s}' + ''.join(f'{f"{s:g} s":>7s}' for s in starts)
              + (f'{"est %":>7s}{"LOST":>6s}{"ms":>8s}{"x thes":>7s}' if what == 'rms' else ''))
        for name, c in res['configs'].items():
            st = _tum_starts(c)
            line = f'{name:{W}s}' + ''.join(_f(st.get(s, {}).get(what), '.2f', 7) for s in starts)
            if what == 'rms' and 'ms_median' in c:
                est = 100.0 * np.mean([v['estimated'] for v in st.values()])
                lost = (str(sum(v['lost'] for v in st.values()))
                        if all('lost' in v for v in st.values()) else '-')
                line += (f'{est:7.1f}{lost:>6s}{c["ms_median"]:8.2f}'
                         f'{_f(_ratio(c["ms_median"], ref), ".2f", 7)}')
            print(line)
    print('  est % = frames estimated, mean over the starts; LOST = frames over all starts '
          '(ours; KLT: failed steps); ms = wall time per frame, median over all starts '
          '(gyro row: + its add_imu calls)')
    peers = [n for n in (TUM_PEERS[0].name, TUM_PEERS[1].name, COLMAP_ROW)
             if n in res['configs']]
    cols = {TUM_PEERS[0].name: 'x KLT-E', TUM_PEERS[1].name: 'x KLT-R', COLMAP_ROW: 'x COLMAP'}
    print('\nTUM worst start per row; x PEER = mean RMS over the starts both rows scored / '
          "the peer's mean RMS over them")
    print(f'{"config":{W}s} {"worst RMS":>9s} {"start":>5s} {"max":>6s} {"est %":>6s} '
          f'{"mean RMS":>8s}' + ''.join(f'{cols[p]:>9s}' for p in peers))
    for name, c in res['configs'].items():
        worst, s = _tum_worst(c)
        st = _tum_starts(c)
        v = st.get(s, {})
        rms = [x['rms'] for x in st.values() if x['rms'] is not None]
        wtxt = 'fail' if worst == np.inf else f'{worst:.2f}'
        print(f'{name:{W}s} {wtxt:>9s} {s:5g} {_f(v.get("max"), ".2f", 6)} '
              f'{100 * v.get("estimated", 0):6.1f} {_f(np.mean(rms) if rms else None, ".2f", 8)}'
              + ''.join(_f(_tum_mean_ratio(c, res['configs'][p]), '.2f', 9) for p in peers))
    sys.stdout.flush()


def timing(results, setups):
    """Per-frame wall time at 752x480: EuRoC, and the 752x480 rotation sequences pooled."""
    pools = {}
    if 'euroc' in results:
        pools['euroc'] = {s.name: results['euroc']['configs'][s.name]['_ms'] for s in setups}
    rot752 = [n for n, r in results.get('rotation', {}).items() if r['info']['width'] == 752]
    if rot752:
        pools['rotation752'] = {
            s.name: sum((results['rotation'][n]['configs'][s.name]['_ms'] for n in rot752), [])
            for s in setups}
    out = {'rotation752_sequences': rot752}
    for pool, per in pools.items():
        out[pool] = {name: {'median': float(np.median(ms)), 'p90': float(np.percentile(ms, 90)),
                            'frames': len(ms)} for name, ms in per.items()}
        ref = out[pool].get(THESIS)
        for v in out[pool].values():
            v['x_thesis'] = _ratio(v['median'], ref['median'] if ref else None)
    return out


def print_timing(tm, setups):
    pools = [p for p in ('euroc', 'rotation752') if p in tm]
    if not pools:
        return
    print(f'\nper-frame wall time at 752x480 [ms] (feed_frame; gyro row: + its add_imu calls), '
          f'x thes = median / thesis median in this run; target median <= {TARGET_MS:.0f} ms')
    if 'rotation752' in tm:
        print(f'  rotation752 = {", ".join(tm["rotation752_sequences"])} pooled')
    label = {'euroc': 'EuRoC', 'rotation752': 'rotation 752'}
    heads = [f'{label[p]} ({next(iter(tm[p].values()))["frames"]} fr)' for p in pools]
    print(f'{"":{W}s}' + ''.join(f'{h:>22s}' for h in heads))
    print(f'{"config":{W}s}' + f'{"median":>8s}{"p90":>7s}{"x thes":>7s}' * len(pools)
          + '  target')
    for s in setups:
        cells, ok = '', True
        for p in pools:
            v = tm[p][s.name]
            cells += f'{v["median"]:8.2f}{v["p90"]:7.2f}{_f(v["x_thesis"], ".2f", 7)}'
            ok &= v['median'] <= TARGET_MS
        print(f'{s.name:{W}s}{cells}  {_met(ok)}')
    sys.stdout.flush()


def print_verdict(results, tm, setups):
    print('\ntargets per configuration (worst rotation = the rotation sequence with the '
          'largest RMS; L = LOST frames over all rotation sequences)')
    print(f'{"config":{W}s} {"EuRoC RMS":>14s}   {"worst rotation RMS":37s} {"desk LOST":>11s} '
          f'{"ms at 752x480":>14s} {"TUM worst RMS":>14s}')
    for s in setups:
        cells = ['-', '-', '-', '-', '-']
        if 'euroc' in results:
            r = results['euroc']['configs'][s.name]['rms']
            cells[0] = f'{r:7.3f} {_met(r <= TARGET_EUROC)}'
        if 'rotation' in results:
            rows = [(res['configs'][s.name]['rms'], n, res['configs'][s.name]['lost'])
                    for n, res in results['rotation'].items()]
            worst = max(rows)
            lost = sum(x[2] for x in rows)
            cells[1] = (f'{worst[0]:6.3f} {_met(worst[0] <= TARGET_ROT and lost == 0):6s} '
                        f'L{lost:<3d} {worst[1]}')
        if 'desk' in results:
            d = results['desk']['configs'][s.name]
            cells[2] = 'n/a' if d is None else f'{d["lost"]:4d} {_met(d["lost"] == 0)}'
        meds = [tm[p][s.name]['median'] for p in ('euroc', 'rotation752') if p in tm]
        if meds:
            cells[3] = f'{max(meds):7.2f} {_met(max(meds) <= TARGET_MS)}'
        if 'tum' in results:
            worst, start = _tum_worst(results['tum']['configs'][s.name])
            cells[4] = 'fail' if worst == np.inf else f'{worst:.2f} ({start:g} s)'
        print(f'{s.name:{W}s} {cells[0]:>14s}   {cells[1]:37s} {cells[2]:>11s} {cells[3]:>14s} '
              f'{cells[4]:>14s}')
    print('  ms at 752x480 = the larger of the EuRoC and rotation 752 medians; TUM worst RMS = '
          'the largest RMS over the TUM starts [deg] (its start)')


# -- main -----------------------------------------------------------------------------------
def _norm(x):
    return x.lower().replace(' ', '')


def select(only):
    """(sections, setups) from the --only list (sections and/or configuration keys)."""
    if not only:
        return list(SECTIONS), list(SETUPS)
    keys = [_norm(x) for x in only.split(',') if x.strip()]
    secs = [k for k in keys if k in SECTIONS]
    confs = [s for s in SETUPS if _norm(s.key) in keys or _norm(s.name) in keys]
    unknown = [k for k in keys if k not in SECTIONS
               and not any(k in (_norm(s.key), _norm(s.name)) for s in SETUPS)]
    if unknown:
        sys.exit(f'--only: unknown {", ".join(unknown)} (sections: {", ".join(SECTIONS)}; '
                 f'configs: {", ".join(s.key for s in SETUPS)})')
    return secs or list(SECTIONS), confs or list(SETUPS)


def _strip(obj):
    """The results without the per-frame time lists (JSON)."""
    if isinstance(obj, dict):
        return {k: _strip(v) for k, v in obj.items() if k != '_ms'}
    return obj


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--quick', action='store_true',
                    help='4 s rotation sequences, fewer profiles and swings, 300 desk frames')
    ap.add_argument('--one-core', action='store_true',
                    help='re-run pinned to core 0 (taskset -c 0)')
    ap.add_argument('--only', default='',
                    help='comma-separated sections (' + ', '.join(SECTIONS)
                    + ') and/or configs (' + ', '.join(s.key for s in SETUPS) + ')')
    ap.add_argument('--no-colmap', action='store_true',
                    help='tum: without the COLMAP row (pycolmap, minutes unless cached)')
    ap.add_argument('--colmap-starts', default=','.join(f'{s:g}' for s in COLMAP_STARTS),
                    help='tum: the COLMAP windows, starts [s] among '
                    + ','.join(f'{s:g}' for s in TUM_STARTS) + ', or all')
    ap.add_argument('--json', default=os.path.join(ROOT, 'out', 'bench', 'vslam_real.json'),
                    help='write all figures here')
    args = ap.parse_args()
    if args.one_core and os.environ.get(PIN_ENV) != '1':
        taskset = shutil.which('taskset')
        if taskset is None:
            sys.exit('--one-core needs taskset (util-linux)')
        sys.stdout.flush()
        os.execve(taskset, [taskset, '-c', '0', sys.executable, os.path.abspath(__file__)]
                  + sys.argv[1:], dict(os.environ, **{PIN_ENV: '1'}))
    sections, setups = select(args.only)
    colmap_starts = (TUM_STARTS if args.colmap_starts == 'all'
                     else tuple(float(x) for x in args.colmap_starts.split(',') if x.strip()))
    if not set(colmap_starts) <= set(TUM_STARTS):
        sys.exit(f'--colmap-starts: starts among {", ".join(f"{s:g}" for s in TUM_STARTS)}')
    t_start = time.perf_counter()

    def log(msg):
        print(f'  [{time.perf_counter() - t_start:5.0f} s] {msg}', flush=True)

    print_header(args, setups, sections)
    results = {}
    if 'euroc' in sections:
        results['euroc'] = euroc_section(setups, log)
        print_euroc(results['euroc'])
    if 'rotation' in sections:
        results['rotation'] = {}
        for spec in rotation_specs(args.quick):
            results['rotation'][spec.name] = score_sequence(setups, spec, log)
            print_rotation(spec.name, results['rotation'][spec.name])
        print_rotation_summary(results['rotation'], setups)
    if 'swing' in sections:
        results['swing'] = {}
        for spec in swing_specs(args.quick):
            results['swing'][spec.name] = score_sequence(setups, spec, log)
        print_swing(results['swing'], setups)
    if 'desk' in sections:
        results['desk'] = desk_section(setups, args.quick, log)
        print_desk(results['desk'])
    if 'tum' in sections:
        results['tum'] = tum_section(setups, None if args.no_colmap else colmap_starts, log)
        print_tum(results['tum'])
    tm = timing(results, setups)
    print_timing(tm, setups)
    print_verdict(results, tm, setups)
    wall = time.perf_counter() - t_start
    out = {'meta': {'quick': args.quick, 'sections': sections, 'argv': sys.argv[1:],
                    'pinned_core0': os.environ.get(PIN_ENV) == '1'
                    and sorted(os.sched_getaffinity(0)) == [0],
                    'affinity': sorted(os.sched_getaffinity(0)), 'wall_s': wall,
                    'date': time.strftime('%Y-%m-%d %H:%M:%S'), 'revision': revision(),
                    't_skip_s': T_SKIP, 'references': dict((w, f) for w, f in REFERENCES),
                    'targets': {'euroc_rms_deg': TARGET_EUROC, 'rotation_rms_deg': TARGET_ROT,
                                'desk_lost': 0, 'ms_median_752x480': TARGET_MS}},
           'configs': {s.name: s.describe() for s in setups},
           'results': _strip(results), 'timing': tm}
    os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
    with open(args.json, 'w') as f:
        json.dump(out, f, indent=1, default=float)
    print(f'\nwrote {args.json}; total {wall:.0f} s')


if __name__ == '__main__':
    main()
