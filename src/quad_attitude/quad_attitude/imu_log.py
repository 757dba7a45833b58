"""IMU logs for offline scoring of the attitude estimator (no ROS): one format, importers.

The format (``ImuLog``; file: ``.npz`` or ``.csv``), body FLU, world ENU (REP-103):

=========  ===========================================================================
column     meaning
=========  ===========================================================================
t          sample time [s], increasing
gyro       N x 3 angular rate, body [rad/s]
accel      N x 3 specific force, body [m/s^2] (level and still: (0, 0, +9.81))
mag        optional N x 3 magnetic field, body [any unit]; NaN rows = no sample
q_true     optional N x 4 truth attitude of the body in the world, quaternion x, y, z, w
=========  ===========================================================================

csv: a header line ``t,gx,gy,gz,ax,ay,az[,mx,my,mz][,qx,qy,qz,qw]`` then one row per sample.
npz: arrays named as in the table.

Importers:

* ``read_euroc(folder)``: EuRoC / ASL (``mav0/imu0/data.csv``, truth from
  ``mav0/state_groundtruth_estimate0/*.txt`` TUM ``t tx ty tz qx qy qz qw`` or ASL
  ``data.csv``). The EuRoC IMU frame has +x up (accel x ~ +9.8 at rest), +z along the camera
  axis: ``R_FLU_IMU`` = [[0, 0, 1], [0, -1, 0], [1, 0, 0]] (F = z_imu, L = -y_imu,
  U = x_imu; det +1), so ``v_flu = R_FLU_IMU v_imu`` and the truth base_link attitude is
  ``R_world_base = R_vicon_imu R_FLU_IMU^T`` (the Vicon world is z-up; its heading is
  arbitrary, so score tilt, not yaw, against it). Truth is slerped to the IMU stamps.
* ``read_bag(path)``: rosbag2 with ``/imu/data_raw`` (sensor_msgs/Imu, REP-145 FLU) and
  optionally ``/imu/mag`` (held to the IMU stamps) and ``/sim/ground_truth``
  (nav_msgs/Odometry) or ``/ground_truth`` (Odometry or PoseStamped) as truth.
* ``read(path)``: by extension / layout.
* ``from_ned_frd(...)``: arrays of a NED-world / FRD-body source (PX4 and ArduPilot logs,
  aerospace simulators): ``v_flu = B v_frd`` with ``B = diag(1, -1, -1)`` and
  ``R_enu_flu = A R_ned_frd B`` with ``A`` = [[0, 1, 0], [1, 0, 0], [0, 0, -1]] (ENU from NED).

Scoring convention of the offline comparisons (bench/bench_attitude*.py, one for all logs and
filters): ``initial_state`` starts from the mean accelerometer and magnetometer of the first
``INIT_S`` = 0.25 s (dcm_node's ``init_average``; one sample can be off by degrees, and in
quad_sim's free flight the first one is taken in free fall), every filter then runs over all
samples from the first, and ``score`` rates the estimates from ``SKIP_S`` = 5 s on.
"""
from dataclasses import dataclass
import math
import pathlib
from typing import Optional

import numpy as np
from quad_common import rotations as rot
from quad_common.stamps import header_s

from . import dcm

INIT_S = 0.25   # initial attitude: mean of the samples of the first INIT_S [s]
SKIP_S = 5.0    # scores from SKIP_S after the first sample [s]

R_FLU_IMU = np.array([[0.0, 0.0, 1.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]])


@dataclass
class ImuLog:
    name: str
    t: np.ndarray
    gyro: np.ndarray
    accel: np.ndarray
    mag: Optional[np.ndarray] = None
    q_true: Optional[np.ndarray] = None

    def crop(self, t0, t1):
        """The samples with t0 <= t - t[0] < t1."""
        s = (self.t - self.t[0] >= t0) & (self.t - self.t[0] < t1)
        return ImuLog(f'{self.name}[{t0:g}:{t1:g}]', self.t[s], self.gyro[s], self.accel[s],
                      None if self.mag is None else self.mag[s],
                      None if self.q_true is None else self.q_true[s])


# The log format's quaternions are x, y, z, w (like TUM files): converted at this boundary,
# the rotations themselves are quad_common's.
def _rot_to_quat(m):
    """(N, 3, 3) rotation matrices -> (N, 4) quaternions x, y, z, w (w >= 0)."""
    return rot.many_to_xyzw(rot.from_rotation_many(m))


def quat_to_rot(q):
    """(N, 4) quaternions x, y, z, w -> (N, 3, 3) rotation matrices."""
    return rot.to_rotation_many(rot.many_from_xyzw(q))


def slerp(tq, q, t):
    """Quaternions (x, y, z, w) q at times tq, interpolated (slerp) at times t (clamped)."""
    return rot.many_to_xyzw(rot.slerp_many(tq, rot.many_from_xyzw(q), t))


ENU_FROM_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
FLU_FROM_FRD = np.diag([1.0, -1.0, -1.0])


def from_ned_frd(name, t, gyro, accel, mag=None, r_ned_frd=None) -> ImuLog:
    """An ImuLog from FRD-body samples and NED-world truth: gyro [rad/s], accel the specific
    force [m/s^2] (level and still: (0, 0, -9.81) in FRD), mag [any unit], r_ned_frd N x 3 x 3
    rotations body -> world (``v_ned = R v_frd``)."""
    b = FLU_FROM_FRD
    q = None
    if r_ned_frd is not None:
        q = _rot_to_quat(ENU_FROM_NED @ np.asarray(r_ned_frd, dtype=float) @ b)
    return ImuLog(name, np.asarray(t, dtype=float), np.asarray(gyro, dtype=float) @ b,
                  np.asarray(accel, dtype=float) @ b,
                  None if mag is None else np.asarray(mag, dtype=float) @ b, q)


def read_euroc(folder, name=None) -> ImuLog:
    """EuRoC / ASL folder (the one holding mav0/, or mav0/ itself) -> ImuLog in FLU."""
    folder = pathlib.Path(folder)
    mav = folder / 'mav0' if (folder / 'mav0').is_dir() else folder
    raw = np.loadtxt(mav / 'imu0' / 'data.csv', delimiter=',', comments='#')
    t = raw[:, 0] * 1e-9
    gyro = raw[:, 1:4] @ R_FLU_IMU.T
    accel = raw[:, 4:7] @ R_FLU_IMU.T
    q_true = None
    gt_dir = mav / 'state_groundtruth_estimate0'
    tum = sorted(gt_dir.glob('*.txt')) if gt_dir.is_dir() else []
    if tum:
        gt = np.loadtxt(tum[0], comments='#')
        tq, qv = gt[:, 0], gt[:, 4:8]                       # x, y, z, w
    elif (gt_dir / 'data.csv').is_file():                   # ASL: ns, p xyz, q w x y z, ...
        gt = np.loadtxt(gt_dir / 'data.csv', delimiter=',', comments='#')
        tq, qv = gt[:, 0] * 1e-9, gt[:, [5, 6, 7, 4]]
    else:
        tq = None
    if tq is not None:
        r_vicon_imu = quat_to_rot(slerp(tq, qv, t))
        q_true = _rot_to_quat(r_vicon_imu @ R_FLU_IMU.T)
    return ImuLog(name or folder.name, t, gyro, accel, None, q_true)


def read_bag(path, name=None, imu_topic='/imu/data_raw') -> ImuLog:
    """rosbag2 with /imu/data_raw (+ /imu/mag, + /sim/ground_truth or /ground_truth)."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import get_typestore, Stores
    path = pathlib.Path(path)
    rows = {'imu': [], 'mag': [], 'truth': []}
    topics = {imu_topic: 'imu', '/imu/mag': 'mag', '/sim/ground_truth': 'truth',
              '/ground_truth': 'truth'}
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        conns = [c for c in reader.connections if c.topic in topics]
        for conn, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            kind = topics[conn.topic]
            if kind == 'imu':
                w, a = msg.angular_velocity, msg.linear_acceleration
                rows['imu'].append((header_s(msg), w.x, w.y, w.z, a.x, a.y, a.z))
            elif kind == 'mag':
                m = msg.magnetic_field
                rows['mag'].append((header_s(msg), m.x, m.y, m.z))
            else:
                pose = msg.pose.pose if hasattr(msg.pose, 'pose') else msg.pose
                o = pose.orientation
                rows['truth'].append((header_s(msg), o.x, o.y, o.z, o.w))
    if not rows['imu']:
        raise ValueError(f'{path}: no {imu_topic} messages')
    imu = np.array(sorted(rows['imu']))
    keep = np.concatenate([[True], np.diff(imu[:, 0]) > 0])
    imu = imu[keep]
    t = imu[:, 0]
    mag = None
    if rows['mag']:
        m = np.array(sorted(rows['mag']))
        j = np.searchsorted(m[:, 0], t, side='left') - 1     # newest stamped before
        mag = np.where((j >= 0)[:, None], m[np.maximum(j, 0), 1:], np.nan)
    q_true = None
    if rows['truth']:
        tr = np.array(sorted(rows['truth']))
        q_true = slerp(tr[:, 0], tr[:, 1:], t)
    return ImuLog(name or path.name, t, imu[:, 1:4], imu[:, 4:7], mag, q_true)


def read_file(path, name=None) -> ImuLog:
    """The project's own format, .npz or .csv (see the module docstring)."""
    path = pathlib.Path(path)
    if path.suffix == '.npz':
        d = np.load(path)
        return ImuLog(name or path.stem, d['t'], d['gyro'], d['accel'],
                      d['mag'] if 'mag' in d else None, d['q_true'] if 'q_true' in d else None)
    with open(path) as f:
        head = f.readline().strip().lstrip('#').split(',')
    data = np.loadtxt(path, delimiter=',', skiprows=1, ndmin=2)
    col = {h.strip(): i for i, h in enumerate(head)}

    def cols(names):
        return data[:, [col[n] for n in names]] if all(n in col for n in names) else None
    return ImuLog(name or path.stem, data[:, col['t']], cols(['gx', 'gy', 'gz']),
                  cols(['ax', 'ay', 'az']), cols(['mx', 'my', 'mz']),
                  cols(['qx', 'qy', 'qz', 'qw']))


def write_file(log: ImuLog, path):
    """Write `log` in the project's format (.npz or .csv)."""
    path = pathlib.Path(path)
    if path.suffix == '.npz':
        extra = {k: v for k, v in (('mag', log.mag), ('q_true', log.q_true)) if v is not None}
        np.savez(path, t=log.t, gyro=log.gyro, accel=log.accel, **extra)
        return
    head = ['t', 'gx', 'gy', 'gz', 'ax', 'ay', 'az']
    parts = [log.t[:, None], log.gyro, log.accel]
    if log.mag is not None:
        head += ['mx', 'my', 'mz']
        parts.append(log.mag)
    if log.q_true is not None:
        head += ['qx', 'qy', 'qz', 'qw']
        parts.append(log.q_true)
    np.savetxt(path, np.hstack(parts), delimiter=',', header=','.join(head), comments='')


def read(path, name=None) -> ImuLog:
    """Any supported log: EuRoC folder, rosbag2 folder / .mcap / .db3, .npz, .csv."""
    path = pathlib.Path(path)
    if path.is_dir() and ((path / 'mav0').is_dir() or (path / 'imu0').is_dir()):
        return read_euroc(path, name)
    if path.is_dir() or path.suffix in ('.mcap', '.db3'):
        return read_bag(path, name)
    return read_file(path, name)


def tilt_error_deg(r_est, q_true):
    """Per-sample angle between the estimated and the true world-up in body [deg]."""
    r_true = quat_to_rot(q_true)
    c = np.clip(np.sum(np.asarray(r_est)[:, 2, :] * r_true[:, 2, :], axis=1), -1.0, 1.0)
    return np.degrees(np.arccos(c))


def initial_state(log: ImuLog, params: dcm.DcmParams = dcm.DcmParams(),
                  init_s: float = INIT_S) -> dcm.DcmState:
    """The common start: dcm.initial_state of the mean accelerometer and magnetometer (NaN
    rows ignored) of the samples with t - t[0] < init_s (at least the first one)."""
    k = max(1, int(np.sum(log.t - log.t[0] < init_s)))
    mag = None
    if log.mag is not None and np.any(np.isfinite(log.mag[:k, 0])):
        mag = np.nanmean(log.mag[:k], axis=0)
    return dcm.initial_state(log.accel[:k].mean(axis=0), mag, params)


def score(log: ImuLog, r_est, skip_s: float = SKIP_S) -> dict:
    """Errors of N x 3 x 3 estimates (body -> world) against ``log.q_true`` over
    t - t[0] >= skip_s [deg]: ``tilt_rms_deg`` / ``tilt_max_deg`` (angle between the
    estimated and the true world-up, yaw-free: valid against a motion-capture world of any
    heading) and, for a log with a magnetometer, the RMS ZYX Euler errors ``roll_deg``,
    ``pitch_deg``, ``yaw_deg`` and ``total_deg`` = sqrt(roll^2 + pitch^2 + yaw^2)."""
    sel = log.t >= log.t[0] + skip_s
    r_est = np.asarray(r_est)
    tilt = tilt_error_deg(r_est[sel], log.q_true[sel])
    res = {'tilt_rms_deg': float(np.sqrt(np.mean(tilt ** 2))), 'tilt_max_deg': float(tilt.max())}
    if log.mag is not None:
        te = np.array([dcm.euler_zyx(r) for r in quat_to_rot(log.q_true[sel])])
        ee = np.array([dcm.euler_zyx(r) for r in r_est[sel]])
        d = (ee - te + math.pi) % (2 * math.pi) - math.pi
        rms = np.degrees(np.sqrt(np.mean(d ** 2, axis=0)))
        res.update(roll_deg=float(rms[0]), pitch_deg=float(rms[1]), yaw_deg=float(rms[2]),
                   total_deg=float(np.sqrt(np.sum(rms ** 2))))
    return res
