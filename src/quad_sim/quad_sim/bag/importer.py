"""bag_import: turn an EuRoC/ASL or TUM RGB-D folder into a bag on the contract's topics.

    bag_import DATASET -o DIR [--storage mcap|sqlite3] [--zstd] [--start S] [--duration S]
               [--no-images] [--params-out FILE]
      EuRoC/ASL (mav0/):  [--truth FILE] [--imu-rotation euroc|identity|'9 numbers']
      TUM RGB-D (rgb.txt): [--calibration FILE | --intrinsics 'fx fy cx cy k1 k2 p1 p2 k3']
               [--mount-rpy 'r p y'] [--accel-rotation kinect|identity|'9 numbers']
               [--synthetic-gyro [--gyro-seed N] [--gyro-rate HZ] [--gyro-bias-dps D]
                [--gyro-noise N] [--gyro-bias-walk W] [--gyro-offset-ms MS]]

Writes /imu/data_raw (FLU base_link), /camera/image_raw (mono8, camera_optical),
/camera/camera_info (plumb_bob, same stamp) and /sim/ground_truth (nav_msgs/Odometry of
base_link in map), header stamps = the dataset's own stamps, bag time = header stamp, and
next to the bag a parameter file for scripts/replay.sh --params with the camera's mounting as
vslam_node's camera_mount_rpy_deg. No rclpy: the messages are built and serialized by rosbags.
A TUM folder's bad input (a corrupt line, a missing file, a calibration that does not fit)
exits with code 2 and one line naming the file.
"""
import argparse
import math
import pathlib
import sys

import numpy as np

from quad_common import camera_calibration, tum

from . import euroc
from . import messages
from . import tum_import
from .common import BagError
from .messages import bag_events, bag_topics, TOPIC_IMAGE, TOPIC_IMU, TOPIC_INFO

# experiments/replay.yaml, plus the mount (scripts/replay.sh --params FILE replaces it).
PARAMS_TEMPLATE = """\
# Estimators for scripts/replay.sh on the bag {bag}
# written by bag_import from {source}:
# experiments/replay.yaml plus cam0's mounting in base_link,
# R_flu_cam = R(camera_mount_rpy_deg) R_forward (see src/quad_sim/README.md).
/dcm_node:
  ros__parameters:
    use_sim_time: true
    use_mag: {use_mag}       # false: the dataset has no magnetometer (no 1 s wait for one)
/vslam_node:
  ros__parameters:
    use_sim_time: true
    align_on_start: true
    align_delay: 1.0
    camera_mount_rpy_deg: [{roll:.4f}, {pitch:.4f}, {yaw:.4f}]
"""

GRAVITY_CHECK_S = 1.0   # [s] accel averaged over the first second for the "up" check


class Conversion:
    """The dataset in the contract's frames, cropped: what bag_import writes."""

    def __init__(self, ds, R_flu_imu, start_s=0.0, duration_s=None, images=True):
        self.ds = ds
        self.R = euroc.check_rotation(R_flu_imu, 'IMU rotation')
        firsts = [ds.imu.ns[0]]
        if images and len(ds.image_ns):
            firsts.append(ds.image_ns[0])
        if ds.truth is not None:
            firsts.append(ds.truth.ns[0])
        self.first_ns = int(min(firsts))
        self.lo, self.hi = euroc.window(self.first_ns, start_s, duration_s)
        self.imu_idx = np.nonzero(euroc.in_window(ds.imu.ns, self.lo, self.hi))[0]
        self.image_idx = (np.nonzero(euroc.in_window(ds.image_ns, self.lo, self.hi))[0]
                          if images else np.zeros(0, int))
        self.gyro = euroc.rotate_vectors(self.R, ds.imu.gyro)
        self.accel = euroc.rotate_vectors(self.R, ds.imu.accel)
        self.truth_idx = np.zeros(0, int)
        if ds.truth is not None:
            tr = ds.truth
            self.truth_idx = np.nonzero(euroc.in_window(tr.ns, self.lo, self.hi))[0]
            self.truth_q = euroc.truth_to_base(tr.q, self.R)
            # twist from the whole truth (central differences also at the crop's edges)
            self.truth_v, self.truth_w = euroc.body_twist(tr.ns, tr.p, self.truth_q)
        if not len(self.imu_idx) and not len(self.image_idx):
            raise BagError(f'{ds.mav0}: no IMU sample and no image in the selected window')
        self.mount = None
        if ds.camera is not None:
            self.mount = euroc.camera_mount(self.R, ds.camera.T_BS)

    def gravity_flu(self):
        """Mean FLU accel over the first GRAVITY_CHECK_S of the window (None if empty)."""
        ns = self.ds.imu.ns[self.imu_idx]
        sel = self.imu_idx[ns <= ns[0] + int(GRAVITY_CHECK_S * 1e9)] if len(ns) else []
        return self.accel[sel].mean(axis=0) if len(sel) else None

    def events(self):
        """(ns, topic, index) of every message, in bag order."""
        truth = self.ds.truth
        return bag_events(((self.ds.imu.ns[i], i) for i in self.imu_idx),
                          ((self.ds.image_ns[i], i) for i in self.image_idx),
                          ((truth.ns[i], i) for i in self.truth_idx) if truth is not None
                          else ())

    def topics(self):
        return bag_topics(len(self.imu_idx), len(self.image_idx), len(self.truth_idx))


def write_bag(conv, out, storage='mcap', compress=False, progress=True):
    """Write conv into the bag directory `out`; returns {topic: count}."""
    info = conv.ds.camera.camera_info() if len(conv.image_idx) else None
    ds = conv.ds

    def build(msgs, ns, topic, i):
        if topic == TOPIC_IMU:
            return msgs.imu(ns, conv.gyro[i], conv.accel[i])
        if topic == TOPIC_INFO:
            return msgs.camera_info(ns, info)
        if topic == TOPIC_IMAGE:
            return msgs.image(ns, ds.image(i))
        return msgs.odometry(ns, ds.truth.p[i], conv.truth_q[i], conv.truth_v[i],
                             conv.truth_w[i])

    def report(k, n):
        if progress and k % 5000 == 4999:
            sys.stderr.write(f'[bag_import] {100 * (k + 1) / n:5.1f} %\n')

    return messages.write_bag(out, conv.topics(), conv.events(), build, storage, compress,
                              report)


def params_text(rpy_deg, source, bag, use_mag=False):
    roll, pitch, yaw = (float(v) for v in rpy_deg)
    return PARAMS_TEMPLATE.format(bag=bag, source=source, roll=roll, pitch=pitch, yaw=yaw,
                                  use_mag='true' if use_mag else 'false')


def _fmt_ns(ns):
    return f'{int(ns) // 1_000_000_000}.{int(ns) % 1_000_000_000:09d}'


def _fmt_matrix(R):
    return '[' + ', '.join('[' + ', '.join(f'{v:.6g}' for v in row) + ']' for row in R) + ']'


TUM_ONLY = ('calibration', 'intrinsics', 'mount_rpy', 'accel_rotation', 'gyro_seed',
            'gyro_rate', 'gyro_bias_dps', 'gyro_noise', 'gyro_bias_walk', 'gyro_offset_ms')
GYRO_OPTIONS = ('gyro_seed', 'gyro_rate', 'gyro_bias_dps', 'gyro_noise', 'gyro_bias_walk',
                'gyro_offset_ms')
EUROC_ONLY = ('truth', 'imu_rotation')
BAD_INPUT = 2       # exit code of a TUM folder's bad input


def _option(name):
    return '--' + name.replace('_', '-')


def parse_args(argv):
    p = argparse.ArgumentParser(prog='bag_import', description=__doc__.split('\n')[0])
    p.add_argument('dataset', help='EuRoC/ASL folder (holding mav0/) or TUM RGB-D folder '
                                   '(holding rgb.txt)')
    p.add_argument('-o', '--output', required=True, help='bag directory to create')
    p.add_argument('-s', '--storage', default='mcap', choices=['mcap', 'sqlite3'])
    p.add_argument('--zstd', action='store_true',
                   help='compress MCAP chunks with zstd (mcap storage only)')
    p.add_argument('--start', type=float, default=0.0,
                   help='skip the first S seconds (from the first sample; TUM: from the '
                        'first frame)')
    p.add_argument('--duration', type=float, default=None,
                   help='keep S seconds from --start (default: to the end)')
    p.add_argument('--no-images', action='store_true', help='leave out the camera topics')
    p.add_argument('--params-out', help='replay parameter file to write '
                                        '(default: DIR_replay.yaml next to the bag)')
    p.add_argument('--quiet', action='store_true', help='no progress lines')
    e = p.add_argument_group('EuRoC/ASL folders')
    e.add_argument('--truth', help='ground-truth file (TUM txt or ASL csv) instead of '
                                   'mav0/state_groundtruth_estimate0/{data.csv,*.txt}')
    e.add_argument('--imu-rotation', nargs='+', default=None, metavar='R',
                   help='R_flu_imu, v_flu = R v_imu: preset (euroc, identity) or 9 numbers '
                        'row-major, one quoted argument or nine (default euroc: F = z_imu, '
                        'L = -y_imu, U = x_imu)')
    t = p.add_argument_group('TUM RGB-D folders')
    cal = t.add_mutually_exclusive_group()
    cal.add_argument('--calibration', metavar='FILE',
                     help='camera_calibration YAML (plumb_bob) of the camera (default: the '
                          "benchmark's Freiburg values the folder name names)")
    cal.add_argument('--intrinsics', metavar="'fx fy cx cy k1 k2 p1 p2 k3'",
                     help='pinhole intrinsics [px] and plumb_bob distortion (4, 8 or 9 '
                          'numbers, one quoted argument)')
    t.add_argument('--mount-rpy', metavar="'r p y'",
                   help='camera mount [deg] on top of the forward mount, as the '
                        'camera_mount_rpy_deg of vslam_node (default 0 0 0)')
    t.add_argument('--accel-rotation', metavar='R',
                   help='R_cam_accel, v_cam = R v_accel: preset (kinect, identity) or 9 '
                        'numbers row-major (default kinect: the camera axes turned 180 deg '
                        'about z)')
    t.add_argument('--synthetic-gyro', action='store_true',
                   help='/imu/data_raw at --gyro-rate with a gyro synthesised from the truth '
                        '(and the accelerometer interpolated), instead of the accelerometer '
                        'alone with the gyro marked unknown')
    d = tum.SyntheticGyro()
    t.add_argument('--gyro-seed', type=int, help=f'noise and bias seed (default {d.seed})')
    t.add_argument('--gyro-rate', type=float, help=f'[Hz] (default {d.rate_hz:g})')
    t.add_argument('--gyro-bias-dps', type=float,
                   help=f'constant bias magnitude, random direction [deg/s] (default '
                        f'{d.bias_dps:g})')
    t.add_argument('--gyro-noise', type=float,
                   help=f'white noise density [rad/s/sqrt(Hz)] (default {d.noise_density:g})')
    t.add_argument('--gyro-bias-walk', type=float,
                   help=f'bias random walk [rad/s^2/sqrt(Hz)] (default {d.bias_walk:g})')
    t.add_argument('--gyro-offset-ms', type=float,
                   help=f'the gyro clock runs this much behind the truth [ms] (default '
                        f'{d.offset_s * 1e3:g})')
    args = p.parse_args(argv)
    if args.zstd and args.storage != 'mcap':
        p.error('--zstd needs --storage mcap')
    if args.start < 0:
        p.error('--start must be >= 0')
    if args.duration is not None and not args.duration > 0:
        p.error('--duration must be > 0')
    if tum_import.is_tum_folder(args.dataset):
        given = [_option(k) for k in EUROC_ONLY if getattr(args, k) is not None]
        if given:
            p.error(f'{given[0]}: EuRoC/ASL folders only ({args.dataset} is a TUM RGB-D '
                    'folder)')
        given = [_option(k) for k in GYRO_OPTIONS if getattr(args, k) is not None]
        if given and not args.synthetic_gyro:
            p.error(f'{given[0]} needs --synthetic-gyro')
        for k in GYRO_OPTIONS[1:]:
            v = getattr(args, k)
            if v is not None and not (math.isfinite(v) and v >= 0):
                p.error(f'{_option(k)} must be a finite number >= 0')
        if args.gyro_rate is not None and not args.gyro_rate > 0:
            p.error('--gyro-rate must be > 0')
    else:
        given = [_option(k) for k in TUM_ONLY if getattr(args, k) is not None]
        if args.synthetic_gyro:
            given.insert(0, '--synthetic-gyro')
        if given:
            p.error(f'{given[0]}: TUM RGB-D folders only (no rgb.txt in {args.dataset})')
    return args


def gyro_spec(args):
    """tum.SyntheticGyro of the --gyro-* options (None without --synthetic-gyro)."""
    if not args.synthetic_gyro:
        return None
    d = tum.SyntheticGyro()
    return tum.SyntheticGyro(
        rate_hz=d.rate_hz if args.gyro_rate is None else args.gyro_rate,
        noise_density=d.noise_density if args.gyro_noise is None else args.gyro_noise,
        bias_dps=d.bias_dps if args.gyro_bias_dps is None else args.gyro_bias_dps,
        bias_walk=d.bias_walk if args.gyro_bias_walk is None else args.gyro_bias_walk,
        offset_s=d.offset_s if args.gyro_offset_ms is None else args.gyro_offset_ms * 1e-3,
        seed=d.seed if args.gyro_seed is None else args.gyro_seed)


def _progress(quiet):
    def report(k, n):
        if not quiet and k % 5000 == 4999:
            sys.stderr.write(f'[bag_import] {100 * (k + 1) / n:5.1f} %\n')
    return report


def main_tum(args, out):
    """bag_import of a TUM RGB-D folder; the exit code."""
    try:
        mount = (tum_import.parse_mount_rpy(args.mount_rpy) if args.mount_rpy is not None
                 else (0.0, 0.0, 0.0))
        R_ca = (tum_import.parse_accel_rotation(args.accel_rotation)
                if args.accel_rotation is not None else tum.R_CAM_ACCEL_KINECT)
        conv = tum_import.TumConversion(
            args.dataset, calibration=args.calibration, intrinsics=args.intrinsics,
            mount_rpy=mount, R_cam_accel=R_ca, start_s=args.start, duration_s=args.duration,
            images=not args.no_images, gyro=gyro_spec(args))
        counts = tum_import.write_bag(conv, out, args.storage, args.zstd,
                                      progress=_progress(args.quiet))
    except (BagError, tum.TumError, camera_calibration.CalibrationError) as exc:
        print(f'bag_import: {exc}', file=sys.stderr)
        return BAD_INPUT
    except OSError as exc:
        print(f'bag_import: {getattr(exc, "filename", "") or out}: {exc.strerror or exc}',
              file=sys.stderr)
        return 1
    first, last = conv.span_ns()
    print(f'bag_import: TUM RGB-D folder {conv.folder}')
    print(f'bag_import: wrote {out} ({args.storage}{", zstd" if args.zstd else ""}): '
          + ', '.join(f'{t} {n}' for t, n in counts.items())
          + f'; {(last - first) / 1e9:.3f} s from {_fmt_ns(first)} s')
    if conv.camera is not None:
        c = conv.camera
        print(f'bag_import: camera {c.width}x{c.height} plumb_bob fx {c.K[0, 0]:g} fy '
              f'{c.K[1, 1]:g} cx {c.K[0, 2]:g} cy {c.K[1, 2]:g} d '
              f'[{", ".join(f"{v:g}" for v in c.D)}] from {conv.camera_source}')
    if not len(conv.truth_idx):
        print('bag_import: no ground truth in the window: /sim/ground_truth not written',
              file=sys.stderr)
    else:
        print('bag_import: truth from groundtruth.txt (the camera in the motion-capture world, '
              'z up = map): base_link = the camera with its mount; twist by finite differences')
    R_bc = conv.R_bc
    axis = R_bc[:, 2]
    print(f'bag_import: camera in base_link: R_flu_cam = {_fmt_matrix(R_bc)}; optical axis '
          f'({axis[0]:.3f}, {axis[1]:.3f}, {axis[2]:.3f}); vslam_node camera_mount_rpy_deg = '
          f'[{mount[0]:.4f}, {mount[1]:.4f}, {mount[2]:.4f}]')
    if len(conv.imu_ns):
        print(f'bag_import: accelerometer -> FLU rotation R_flu_accel = '
              f'{_fmt_matrix(R_bc @ conv.R_ca)}')
        up = conv.up_check()
        if up is not None:
            f, ang = up
            ok = ang < tum_import.UP_OK_DEG
            print(f'bag_import: specific force in map by the truth: mean ({f[0]:.2f}, '
                  f'{f[1]:.2f}, {f[2]:.2f}) m/s^2, median angle to up {ang:.1f} deg ('
                  + ('up = +z: ok' if ok else 'NOT up: check --accel-rotation') + ')',
                  file=sys.stdout if ok else sys.stderr)
        print('bag_import: ' + ' '.join(conv.imu_description()))
    else:
        print('bag_import: no accelerometer.txt in the window: /imu/data_raw not written',
              file=sys.stderr)
    return write_replay_params(args, out, tum_import.params_text(conv, out.resolve()))


def main(argv=None):
    args = parse_args(sys.argv[1:] if argv is None else argv)
    out = pathlib.Path(args.output)
    if out.exists():
        print(f'bag_import: {out}: exists already, not overwriting', file=sys.stderr)
        return 1
    if tum_import.is_tum_folder(args.dataset):
        return main_tum(args, out)
    if args.imu_rotation is None:
        args.imu_rotation = ['euroc']
    try:
        R = euroc.parse_rotation(' '.join(args.imu_rotation))
        ds = euroc.EurocDataset(args.dataset, truth=args.truth, images=not args.no_images)
        conv = Conversion(ds, R, args.start, args.duration, images=not args.no_images)
        counts = write_bag(conv, out, args.storage, args.zstd, progress=not args.quiet)
    except BagError as exc:
        text = str(exc)
        if text.endswith('not an EuRoC/ASL folder (no mav0/imu0 or mav0/cam0)'):
            text += ' and not a TUM RGB-D folder (no rgb.txt)'
        print(f'bag_import: {text}', file=sys.stderr)
        return 1
    except OSError as exc:
        print(f'bag_import: {getattr(exc, "filename", "") or out}: {exc.strerror or exc}',
              file=sys.stderr)
        return 1
    ends = [int(ds.imu.ns[conv.imu_idx[-1]])] if len(conv.imu_idx) else []
    starts = [int(ds.imu.ns[conv.imu_idx[0]])] if len(conv.imu_idx) else []
    if len(conv.image_idx):
        starts.append(int(ds.image_ns[conv.image_idx[0]]))
        ends.append(int(ds.image_ns[conv.image_idx[-1]]))
    span = (max(ends) - min(starts)) / 1e9
    print(f'bag_import: wrote {out} ({args.storage}{", zstd" if args.zstd else ""}): '
          + ', '.join(f'{t} {n}' for t, n in counts.items())
          + f'; {span:.3f} s from {_fmt_ns(min(starts))} s')
    if ds.truth is None:
        print('bag_import: no ground truth found: /sim/ground_truth not written',
              file=sys.stderr)
    else:
        print(f'bag_import: truth from {ds.truth.path} ({ds.truth.fmt}); twist by finite '
              'differences')
    print(f'bag_import: IMU -> FLU rotation R_flu_imu = {_fmt_matrix(R)}')
    g = conv.gravity_flu()
    if g is not None:
        up = g[2] / max(np.linalg.norm(g), 1e-9)
        verdict = 'up = +z: ok' if up > 0.7 else 'NOT up: check --imu-rotation'
        print(f'bag_import: accel over the first {GRAVITY_CHECK_S:g} s in FLU = '
              f'({g[0]:.2f}, {g[1]:.2f}, {g[2]:.2f}) m/s^2 ({verdict})',
              file=sys.stdout if up > 0.7 else sys.stderr)
    if conv.mount is not None:
        R_fc, rpy, xyz = conv.mount
        axis = R_fc[:, 2]
        verdict = 'forward = +x: ok' if axis[0] > 0.7 else 'NOT forward: check --imu-rotation'
        print(f'bag_import: cam0 in base_link: R_flu_cam = {_fmt_matrix(R_fc)}; optical axis '
              f'({axis[0]:.3f}, {axis[1]:.3f}, {axis[2]:.3f}) ({verdict}); position '
              f'({xyz[0]:.4f}, {xyz[1]:.4f}, {xyz[2]:.4f}) m')
        print(f'bag_import: vslam_node camera_mount_rpy_deg = [{rpy[0]:.4f}, {rpy[1]:.4f}, '
              f'{rpy[2]:.4f}]')
        return write_replay_params(args, out, params_text(rpy, ds.mav0.parent, out.resolve()))
    return 0


def write_replay_params(args, out, text):
    """The replay parameter file (--params-out, default DIR_replay.yaml beside the bag);
    the exit code: 0, or 1 when it cannot be written."""
    params = (pathlib.Path(args.params_out) if args.params_out
              else out.with_name(out.name + '_replay.yaml'))
    try:
        params.write_text(text)
    except OSError as exc:
        print(f'bag_import: {params}: cannot write: {exc.strerror}', file=sys.stderr)
        return 1
    print(f'bag_import: wrote {params}; replay with: scripts/replay.sh {out} --params '
          f'{params} --out DIR')
    return 0


if __name__ == '__main__':
    sys.exit(main())
