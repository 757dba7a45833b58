"""Thesis V-SLAM vs the gyro-aided, latency-compensated filter with 1-point RANSAC, side by side.

Sequences come from quad_sim's Simulator core (camera 60 Hz with motion blur, IMU 200 Hz,
ground truth), the body pivoting about its CG along scripted 'hand' trajectories:
  gimbal      the thesis's hand-moved gimbal experiment (accelerometer sees gravity);
  aggressive  sinusoids up to ~300 deg/s body rate; the accelerometer sees only the
              altitude-holding thrust, as in free flight (quad_sim's IMU noise model);
Cases: (a) gimbal accuracy, (b) aggressive roll/pitch vs the DCM (quad_attitude.dcm),
(c) 20 % gate-passing outlier matches with/without 1-point RANSAC, (d) 50 ms vision delay
with/without compensation (error of the attitude published at each IMU sample), (e) output
rate and per-frame cost. Every filter is aligned to the true attitude at its start.

    python bench/bench_vslam_gyro.py [--duration 20] [--delay 0.05] [--cases a,b,c,d]
Writes out/bench/bench_vslam_gyro.json.
"""
import argparse
import json
import math
import os
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, 'src', 'quad_vslam'))
sys.path.insert(0, os.path.join(ROOT, 'src', 'quad_vslam', 'test'))
sys.path.insert(0, os.path.join(ROOT, 'src', 'quad_sim'))
sys.path.insert(0, os.path.join(ROOT, 'src', 'quad_attitude'))

from quad_attitude import dcm  # noqa: E402
from quad_common.rotations import from_xyzw, to_xyzw  # noqa: E402
from quad_sim.evaluation import metrics  # noqa: E402
from quad_vslam import gyro_slam  # noqa: E402
from quad_vslam import slam  # noqa: E402

from outliers import OutlierInjector  # noqa: E402, I100  (src/quad_vslam/test)
import sim_sequence as ss  # noqa: E402


def _errors(t, q_wxyz, seq, t_min):
    est = metrics.Series(t, q_wxyz)
    ref = metrics.Series(seq.imu_t, seq.truth_q)
    _, e = metrics.attitude_errors(est, ref, t_min=t_min)
    st = metrics.axis_stats(e)
    return {a: st[a]['rms_deg'] for a in metrics.AXES} | {
        'max_rp_deg': max(st['roll']['max_abs_deg'], st['pitch']['max_abs_deg'])}


def _events(seq, delay):
    """Merged time line: ('imu', k) at imu_t[k], ('frame', j) when frame j is available."""
    ev = [(t, 1, 'imu', k) for k, t in enumerate(seq.imu_t)]
    ev += [(t + delay, 0, 'frame', j) for j, t in enumerate(seq.frame_ready)
           if t + delay < seq.imu_t[-1]]
    ev.sort()
    return [(e[2], e[3]) for e in ev]


def run_thesis(seq, delay=0.0, outliers=0.0, t_min=1.0, cfg_kw=None, robust=None, min_px=3.0):
    """The thesis filter; robust = GyroConfig kwargs → with RANSAC / coarse-to-fine (both on
    unless robust says otherwise)."""
    cfg = slam.VslamConfig(**(cfg_kw or {}))
    if robust is None:
        v = slam.Vslam(ss.camera_model(seq), cfg)
    else:
        v = gyro_slam.RobustVslam(ss.camera_model(seq), cfg, gyro_slam.GyroConfig(
            **{'ransac': True, 'coarse_to_fine': True, **robust}))
    inj = OutlierInjector(v, outliers, seed=7, min_px=min_px) if outliers > 0 else None
    last_q = None
    pub_t, pub_q, st_t, st_q, cost, lost = [], [], [], [], [], 0
    for kind, k in _events(seq, delay):
        if kind == 'frame':
            t = seq.frame_t[k]
            if last_q is None:
                v.align(seq.truth_at(t))
            t0 = time.perf_counter()
            res = v.feed_frame(t, seq.frames[k])
            cost.append((time.perf_counter() - t0) * 1e3)
            lost += res.state == slam.LOST
            last_q = res.q_map_body
            st_t.append(t)
            st_q.append(last_q)
        elif last_q is not None:
            pub_t.append(seq.imu_t[k])
            pub_q.append(last_q)
    out = {'at_stamp': _errors(st_t, st_q, seq, t_min),
           'published': _errors(pub_t, pub_q, seq, t_min),
           'frame_ms_median': float(np.median(cost)),
           'frame_ms_p90': float(np.percentile(cost, 90)),
           'output_hz': len(st_t) / (seq.imu_t[-1] - seq.imu_t[0]), 'lost_frames': int(lost),
           'ransac_rejected': getattr(v.policy, 'ransac_rejected', 0)}
    if inj:
        out['injected'] = inj.injected
        out['injected_past_gate'] = inj.passed
    return out


def run_gyro(seq, delay=0.0, outliers=0.0, t_min=1.0, cfg_kw=None, min_px=3.0, **gkw):
    """The gyro-aided filter; RANSAC and coarse-to-fine search on unless gkw says otherwise."""
    v = gyro_slam.GyroVslam(ss.camera_model(seq), slam.VslamConfig(**(cfg_kw or {})),
                            gyro_slam.GyroConfig(**{'ransac': True, 'coarse_to_fine': True,
                                                    **gkw}))
    inj = OutlierInjector(v, outliers, seed=7, min_px=min_px) if outliers > 0 else None
    pub_t, pub_q, st_t, st_q, cost, imu_cost, lost = [], [], [], [], [], [], 0
    started = False
    for kind, k in _events(seq, delay):
        if kind == 'imu':
            t0 = time.perf_counter()
            fp = v.add_imu(seq.imu_t[k], seq.gyro[k])
            imu_cost.append((time.perf_counter() - t0) * 1e3)
            if not started:
                v.align(seq.truth_q[k])
                fp = v.fast_pose()
                started = True
            pub_t.append(fp.t)
            pub_q.append(fp.q_map_body)
        elif started:
            t = seq.frame_t[k]
            t0 = time.perf_counter()
            res = v.feed_frame(t, seq.frames[k])
            cost.append((time.perf_counter() - t0) * 1e3)
            lost += res.state == slam.LOST
            st_t.append(v.t_filter)
            st_q.append(v.attitude())
    out = {'at_stamp': _errors(st_t, st_q, seq, t_min),
           'published': _errors(pub_t, pub_q, seq, t_min),
           'frame_ms_median': float(np.median(cost)),
           'frame_ms_p90': float(np.percentile(cost, 90)),
           'imu_ms_median': float(np.median(imu_cost)),
           'output_hz': len(pub_t) / (pub_t[-1] - pub_t[0]), 'lost_frames': int(lost),
           'ransac_rejected': v.policy.ransac_rejected,
           'ransac_rescued': v.policy.ransac_rescued,
           'coarse_searches': v.policy.coarse_searches,
           'bias_est_body': v.gyro_bias_body().tolist()}
    if inj:
        out['injected'] = inj.injected
        out['injected_past_gate'] = inj.passed
    return out


def run_dcm(seq, t_min=1.0):
    params = dcm.DcmParams(use_mag=False)
    # quad_attitude.dcm's helpers take x, y, z, w
    r0 = dcm.matrix_from_quat(to_xyzw(seq.truth_q[0]))
    state = dcm.state_from_matrix(r0)
    dt = np.diff(seq.imu_t, prepend=seq.imu_t[0] - (seq.imu_t[1] - seq.imu_t[0]))
    rs, _, _ = dcm.run(seq.gyro, seq.accel, None, dt, params, state)
    q = np.array([from_xyzw(dcm.quat_from_matrix(r)) for r in rs])
    return {'published': _errors(seq.imu_t, q, seq, t_min), 'output_hz': 1.0 / float(
        np.median(np.diff(seq.imu_t)))}


def _row(name, r, key='published'):
    e = r[key]
    return (f'{name:34s} {e["roll"]:7.3f} {e["pitch"]:7.3f} {e["yaw"]:7.3f} '
            f'{e["max_rp_deg"]:7.2f} {r.get("output_hz", float("nan")):7.1f} '
            f'{r.get("frame_ms_median", float("nan")):7.2f} {r.get("lost_frames", 0):5d}')


HEAD = (f'{"":34s} {"roll":>7s} {"pitch":>7s} {"yaw":>7s} {"maxRP":>7s} {"out Hz":>7s} '
        f'{"ms/frm":>7s} {"lost":>5s}')


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--duration', type=float, default=20.0)
    ap.add_argument('--delay', type=float, default=0.05)
    ap.add_argument('--outliers', type=float, default=0.2)
    ap.add_argument('--cases', default='a,b,c,d')
    args = ap.parse_args()
    cases = args.cases.split(',')
    out = {'duration_s': args.duration, 'delay_s': args.delay, 'outliers': args.outliers}
    seqs = {}
    t0 = time.perf_counter()
    if 'a' in cases or 'c' in cases:
        seqs['gimbal'] = ss.make_sequence('gimbal', ss.GIMBAL, args.duration, 'rig', seed=1)
    if 'b' in cases or 'd' in cases:
        seqs['aggressive'] = ss.make_sequence('aggressive', ss.AGGRESSIVE, args.duration,
                                              'thrust', seed=2)
    print(f'sequences rendered in {time.perf_counter() - t0:.0f} s; peak body rates '
          + ', '.join(f'{k} {ss.peak_rate_deg(s):.0f} deg/s' for k, s in seqs.items()),
          flush=True)
    out['peak_rate_deg_s'] = {k: ss.peak_rate_deg(s) for k, s in seqs.items()}
    tables = []
    if 'a' in cases:
        s = seqs['gimbal']
        r = {'thesis': run_thesis(s), 'gyro': run_gyro(s)}
        out['a_gimbal'] = r
        tables.append(('(a) gimbal rig, hand-moved: RMS at the frame stamps [deg]', [
            _row('thesis filter', r['thesis'], 'at_stamp'),
            _row('gyro-aided + RANSAC', r['gyro'], 'at_stamp')]))
    if 'b' in cases:
        s = seqs['aggressive']
        r = {'thesis': run_thesis(s), 'thesis_robust': run_thesis(s, robust={}),
             'gyro': run_gyro(s), 'dcm': run_dcm(s)}
        out['b_aggressive'] = r
        tables.append(('(b) aggressive, thrust-only accelerometer: RMS of the published '
                       'attitude [deg] (goal roll/pitch <= 0.5)', [
                           _row('thesis filter (held between frames)', r['thesis']),
                           _row('thesis filter at frame stamps', r['thesis'], 'at_stamp'),
                           _row('thesis + RANSAC + coarse-to-fine', r['thesis_robust'],
                                'at_stamp'),
                           _row('gyro-aided + RANSAC (IMU rate)', r['gyro']),
                           _row('DCM (quad_attitude.dcm)', r['dcm'])]))
    if 'c' in cases:
        s = seqs['gimbal']
        f = args.outliers
        r = {'thesis': run_thesis(s, outliers=f),
             'thesis_ransac': run_thesis(s, outliers=f, robust={'coarse_to_fine': False}),
             'gyro_no_ransac': run_gyro(s, outliers=f, ransac=False),
             'gyro_ransac': run_gyro(s, outliers=f, ransac=True),
             'gyro_no_ransac_edge': run_gyro(s, outliers=f, ransac=False, min_px=0.0),
             'gyro_ransac_edge': run_gyro(s, outliers=f, ransac=True, min_px=0.0)}
        out['c_outliers'] = r
        tables.append((f'(c) gimbal, {100 * f:.0f} % gate-passing outlier matches: RMS at '
                       'the frame stamps [deg]', [
                           _row('thesis filter', r['thesis'], 'at_stamp'),
                           _row('thesis filter + 1-point RANSAC', r['thesis_ransac'],
                                'at_stamp'),
                           _row('gyro-aided, no RANSAC', r['gyro_no_ransac'], 'at_stamp'),
                           _row('gyro-aided, 1-point RANSAC', r['gyro_ransac'], 'at_stamp'),
                           _row('gyro, gate-edge outliers, no RANSAC',
                                r['gyro_no_ransac_edge'], 'at_stamp'),
                           _row('gyro, gate-edge outliers, RANSAC', r['gyro_ransac_edge'],
                                'at_stamp')]))
        tables[-1][1].append('outliers at >= 3 px from the true match unless "gate-edge" '
                             '(0.6-0.95 of the gate radius); injected / past the gate: '
                             + ', '.join(f'{k} {v["injected"]}/{v["injected_past_gate"]}'
                                         for k, v in r.items()))
    if 'd' in cases:
        s = seqs['aggressive']
        d = args.delay
        r = {'thesis': run_thesis(s, delay=d),
             'gyro_uncompensated': run_gyro(s, delay=d, latency_compensation=False),
             'gyro_compensated': run_gyro(s, delay=d, latency_compensation=True)}
        out['d_delay'] = r
        tables.append((f'(d) aggressive, {1e3 * d:.0f} ms vision delay: RMS of the '
                       'published attitude [deg]', [
                           _row('thesis filter (held)', r['thesis']),
                           _row('gyro-aided, not compensated', r['gyro_uncompensated']),
                           _row('gyro-aided, compensated', r['gyro_compensated'])]))
    for title, rows in tables:
        print('\n' + title)
        print(HEAD)
        for line in rows:
            print(line)
    g = out.get('b_aggressive', out.get('a_gimbal', {})).get('gyro')
    if g:
        print(f'\n(e) gyro-aided output {g["output_hz"]:.0f} Hz, add_imu median '
              f'{g["imu_ms_median"]:.3f} ms, frame median {g["frame_ms_median"]:.2f} ms '
              f'(p90 {g["frame_ms_p90"]:.2f})')
    os.makedirs(os.path.join(ROOT, 'out', 'bench'), exist_ok=True)
    path = os.path.join(ROOT, 'out', 'bench', 'bench_vslam_gyro.json')
    with open(path, 'w') as fh:
        json.dump(out, fh, indent=1, default=float)
    print(f'wrote {path}')
    return 0 if math.isfinite(1.0) else 1


if __name__ == '__main__':
    sys.exit(main())
