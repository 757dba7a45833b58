"""V-SLAM attitude accuracy on quad_sim camera images of the gimbal rig (60 s sequences).

The body pivots about its centre of gravity (the thesis's three-axis gimbal: roll and pitch
within ±20°, yaw free); quad_sim's textured-room camera renders each frame with motion blur
and noise; the filter is aligned to the true initial attitude (the IMU alignment) and then
runs on images alone. Reports roll/pitch/yaw RMS error, attitude NEES and timing, and
writes out/bench/vslam_accuracy.json.

    python bench/bench_vslam_accuracy.py [--duration 60] [--rate 60] [--scenarios a,b]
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
sys.path.insert(0, os.path.join(ROOT, 'src', 'quad_sim'))

from quad_vslam import quaternion as quat  # noqa: E402
from quad_vslam import slam  # noqa: E402
from quad_vslam.camera_model import CameraModel  # noqa: E402

D = math.radians


def _sines(t, terms):
    return sum(D(a) * math.sin(2 * math.pi * f * t + ph) for a, f, ph in terms)


SCENARIOS = {
    # roll/pitch up to the ±20° stops, a little yaw
    'rollpitch': lambda t: (_sines(t, [(12, 0.20, 0), (7, 0.53, 1.0)]),
                            _sines(t, [(12, 0.17, 0.5), (7, 0.41, 0)]),
                            _sines(t, [(5, 0.05, 0)])),
    # ±90° yaw sweeps with moderate roll/pitch
    'yaw_sweep': lambda t: (_sines(t, [(8, 0.23, 0)]), _sines(t, [(8, 0.19, 1.0)]),
                            _sines(t, [(90, 1 / 30, 0)])),
    # the hand-moved experiment: everything at once, faster
    'hand': lambda t: (_sines(t, [(10, 0.31, 0), (6, 0.9, 2.0), (3, 1.7, 0)]),
                       _sines(t, [(10, 0.27, 1.0), (6, 0.75, 0), (3, 1.9, 1.0)]),
                       _sines(t, [(45, 0.07, 0), (10, 0.4, 0.3)])),
}


def body_quat(scn, t):
    r, p, y = SCENARIOS[scn](t)
    return quat.from_euler_rpy(r, p, y)


def run(scn, duration, rate, cfg_kw, seed=1, verbose=True):
    from quad_sim.camera import Camera, CameraParams, Room
    params = CameraParams(rate_hz=rate, dist=(-0.12, 0.03, 0.0, 0.0, 0.0))
    cam = Camera(params, Room(seed=seed), seed=seed)
    info = cam.camera_info()
    model = CameraModel.from_camera_info(info['width'], info['height'], info['k'], info['d'])
    v = slam.Vslam(model, slam.VslamConfig(**cfg_kw))
    n = int(duration * rate)
    p_body = (0.0, 0.0, 1.2)
    errs, nees, proc, matched, pred, states = [], [], [], [], [], []
    t_render = 0.0
    for k in range(n):
        t = k / rate
        q_true = body_quat(scn, t)
        # exposure window for motion blur: poses at the start, middle and end of exposure
        poses = []
        for s in np.linspace(-0.5, 0.5, 5) * params.exposure_s:
            qb = body_quat(scn, t + s)
            poses.append(cam.camera_pose(p_body, qb))
        t0 = time.perf_counter()
        img = cam.render(poses)
        t_render += time.perf_counter() - t0
        if k == 0:
            v.align(q_true)
        res = v.feed_frame(t, img)
        e_rpy = np.degrees(quat.to_euler_rpy(res.q_map_body) - quat.to_euler_rpy(q_true))
        errs.append((e_rpy + 180.0) % 360.0 - 180.0)
        e = quat.to_rotvec(quat.mul(q_true, quat.conj(res.q_map_body)))
        C = res.cov6[3:, 3:]
        nees.append(float(e @ np.linalg.solve(C + 1e-15 * np.eye(3), e)))
        proc.append(res.processing_time_ms)
        matched.append(res.features_matched)
        pred.append(res.features_predicted)
        states.append(res.state)
        if verbose and k % int(10 * rate) == 0:
            print(f'  {scn} t={t:5.1f}s err rpy {np.round(errs[-1], 2)} deg, '
                  f'matched {res.features_matched}/{res.features_predicted}', flush=True)
    errs = np.asarray(errs)
    nees = np.asarray(nees)
    rms = np.sqrt(np.mean(errs ** 2, axis=0))
    return {
        'scenario': scn, 'duration_s': duration, 'rate_hz': rate, 'config': cfg_kw,
        'rms_deg': {'roll': rms[0], 'pitch': rms[1], 'yaw': rms[2]},
        'max_abs_deg': dict(zip(('roll', 'pitch', 'yaw'), np.abs(errs).max(axis=0))),
        'final_err_deg': dict(zip(('roll', 'pitch', 'yaw'), errs[-1])),
        'nees_mean': float(nees.mean()), 'nees_median': float(np.median(nees)),
        'nees_in_95pct': float(np.mean(nees < 7.815)),
        'lost_frames': int(np.sum(np.asarray(states) == slam.LOST)),
        'matched_median': float(np.median(matched)),
        'match_ratio': float(np.sum(matched) / max(1, np.sum(pred))),
        'proc_ms_median': float(np.median(proc)), 'proc_ms_p90': float(np.percentile(proc, 90)),
        'render_ms_mean': 1e3 * t_render / n,
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--duration', type=float, default=60.0)
    ap.add_argument('--rate', type=float, default=60.0)
    ap.add_argument('--scenarios', default=','.join(SCENARIOS))
    ap.add_argument('--pixel-var', type=float, nargs='*', default=[0.25, 1.0])
    ap.add_argument('--max-features', type=int, default=15)
    args = ap.parse_args()
    rows = []
    for scn in args.scenarios.split(','):
        for pv in args.pixel_var:
            kw = {'pixel_var': pv, 'max_features': args.max_features}
            r = run(scn, args.duration, args.rate, kw)
            rows.append(r)
            print(json.dumps({k: r[k] for k in ('scenario', 'config', 'rms_deg', 'nees_mean')},
                             default=float), flush=True)
    goal = {'roll': 0.3, 'pitch': 0.3, 'yaw': 0.5}
    print('\nattitude error vs ground truth (goal roll/pitch <= 0.3 deg, yaw <= 0.5 deg RMS)')
    print(f'{"scenario":10s} {"R px2":>6s} {"roll":>6s} {"pitch":>6s} {"yaw":>6s} '
          f'{"max":>6s} {"NEES":>6s} {"in95":>5s} {"lost":>4s} {"match":>6s} {"ms":>5s}  goal')
    for r in rows:
        rm = r['rms_deg']
        ok = all(rm[a] <= goal[a] for a in goal)
        print(f'{r["scenario"]:10s} {r["config"]["pixel_var"]:6.2f} {rm["roll"]:6.3f} '
              f'{rm["pitch"]:6.3f} {rm["yaw"]:6.3f} {max(r["max_abs_deg"].values()):6.2f} '
              f'{r["nees_mean"]:6.2f} {r["nees_in_95pct"]:5.2f} {r["lost_frames"]:4d} '
              f'{r["match_ratio"]:6.2f} {r["proc_ms_median"]:5.2f}  '
              f'{"met" if ok else "MISSED"}')
    os.makedirs(os.path.join(ROOT, 'out', 'bench'), exist_ok=True)
    path = os.path.join(ROOT, 'out', 'bench', 'vslam_accuracy.json')
    with open(path, 'w') as f:
        json.dump(rows, f, indent=1, default=float)
    print(f'wrote {path}')


if __name__ == '__main__':
    main()
