"""V-SLAM speed: per-frame time at 640×480 and on the real 752×480 EuRoC frames, a cProfile
breakdown, the block-structured EKF vs filterpy's dense predict/update, the real monoslam_desk
sequence, and image-stamp → pose latency through DDS (camera_node → vslam_node → this process).

    python bench/bench_vslam.py [--sections frames,euroc752,profile,peer,desk,latency]
    taskset -c 0 python bench/bench_vslam.py --sections euroc752     # one core

Writes out/bench/vslam_speed.json.
"""
import argparse
import cProfile
import glob
import io
import json
import os
import pstats
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, 'src', 'quad_vslam'))
sys.path.insert(0, os.path.join(ROOT, 'src', 'quad_vslam', 'test'))
sys.path.insert(0, os.path.join(ROOT, 'src', 'quad_sim'))
sys.path.insert(0, os.path.join(ROOT, 'test'))
sys.path.insert(0, os.path.join(ROOT, 'bench'))

import quad_vslam  # noqa: E402,F401  (one BLAS thread, before numpy)
import cv2  # noqa: E402,I100
import numpy as np  # noqa: E402
from quad_vslam import motion_model as mm  # noqa: E402
from quad_vslam import quaternion as quat  # noqa: E402
from quad_vslam import slam  # noqa: E402
from quad_vslam.calibration import load_calibration  # noqa: E402
from quad_vslam.camera_model import CameraModel  # noqa: E402

DESK = '/work/shared/data/monoslam_desk'
# median per-frame goals at 640x480 [ms] by map size: the thesis's 15 features, the default
# (slam.VslamConfig().max_features, one core), 30 features within a 60 Hz frame
FRAME_GOALS = {15: 8.0, slam.VslamConfig().max_features: 5.0, 30: 16.7}


def render_sequence(n=300, rate=60.0):
    """640×480 frames of a hand-moved gimbal: quad_sim's room camera, else the test scene."""
    from bench_vslam_accuracy import body_quat
    try:
        from quad_sim.camera import Camera, CameraParams, Room
        params = CameraParams(rate_hz=rate, dist=(-0.12, 0.03, 0.0, 0.0, 0.0))
        cam = Camera(params, Room(seed=2), seed=2)
        info = cam.camera_info()
        model = CameraModel.from_camera_info(640, 480, info['k'], info['d'])

        def render(q):
            return cam.render([cam.camera_pose((0, 0, 1.2), q)])      # w-first
        source = 'quad_sim.camera'
    except ImportError:
        from scene import BoxScene, camera_pose
        model = CameraModel(640, 480, 500.0, 500.0, 319.5, 239.5, [-0.12, 0.03, 0, 0, 0])
        scene = BoxScene(model)

        def render(q):
            return scene.render(*camera_pose(q), 2.0)
        source = 'test scene (quad_sim not available)'
    qs = [body_quat('hand', k / rate) for k in range(n)]
    return model, [render(q) for q in qs], qs, source


def time_frames(model, frames, qs, rate, cfg_kw, profile=False):
    v = slam.Vslam(model, slam.VslamConfig(**cfg_kw))
    v.align(qs[0])
    times, matched, nmap = [], [], []
    prof = cProfile.Profile() if profile else None
    for k, img in enumerate(frames):
        if prof is not None and k == 20:
            prof.enable()
        t0 = time.perf_counter()
        res = v.feed_frame(k / rate, img)
        times.append((time.perf_counter() - t0) * 1e3)
        matched.append(res.features_matched)
        nmap.append(res.features_in_map)
    if prof is not None:
        prof.disable()
    t = np.asarray(times[20:])
    err = np.degrees(quat.angle_between(res.q_map_body, qs[-1]))
    return {'median_ms': float(np.median(t)), 'p90_ms': float(np.percentile(t, 90)),
            'max_ms': float(t.max()), 'matched_median': float(np.median(matched)),
            'map_median': float(np.median(nmap)), 'final_err_deg': float(err)}, prof


def euroc752(rounds=3):
    """Per-frame time on the 95 real 752x480 EuRoC V1_01 frames (bench_vslam_real's loader:
    lens, camera mount, real gyro): the node's default filter (constant velocity) and the
    gyro-aided one, 15 and 25 features, with the top-up back-off off (topup_retry_frames 0:
    a top-up every frame the map is not full, the filter before issue 17) and at its default.
    The rows run in lockstep frame by frame (bench_vslam_real.run_filters), `rounds` times;
    per frame the fastest round counts. Time = feed_frame (+ the gyro row's add_imu calls)."""
    import bench_vslam_real as bvr
    from quad_vslam import gyro_slam
    frames, camera, R_body_cam, _, imu = bvr.load_euroc()
    setups, rows = [], {}
    for nf in (15, 25):
        for retry in (0, slam.VslamConfig().topup_retry_frames):
            cfg = slam.VslamConfig(max_features=nf, topup_retry_frames=retry)
            for kind, cls, gcfg in (('default', slam.Vslam, None),
                                    ('gyro', gyro_slam.GyroVslam,
                                     gyro_slam.GyroConfig(init_bias_std=0.1))):
                name = f'{kind} {nf} retry {retry}'    # Setup.build copies the configs
                setups.append(bvr.Setup(name, '', '', cls, cfg, gcfg))
                rows[name] = {'filter': kind, 'features': nf, 'topup_retry_frames': retry}
    best, matched = {}, {}
    for _ in range(rounds):
        runs = bvr.run_filters(setups, camera, frames, imu,
                               q_body_cam=quat.from_rotation(R_body_cam))
        for name, run in runs.items():
            best[name] = run.ms if name not in best else np.minimum(best[name], run.ms)
            matched[name] = float(np.mean(run.matched))
    return [dict(rows[name], median_ms=float(np.median(ms)),
                 p90_ms=float(np.percentile(ms, 90)), matched_mean=matched[name])
            for name, ms in best.items()]


def profile_table(prof, n=14):
    s = io.StringIO()
    st = pstats.Stats(prof, stream=s)
    st.sort_stats('tottime').print_stats(n)
    rows = []
    total = sum(v[2] for v in st.stats.values())
    for (fn, line, name), (cc, nc, tt, ct, _) in sorted(st.stats.items(),
                                                        key=lambda kv: -kv[1][2])[:n]:
        rows.append({'function': f'{os.path.basename(fn)}:{name}', 'calls': nc,
                     'tottime_ms': tt * 1e3, 'share': tt / total})
    return rows


def _fake_state(nf, rng):
    n = 13 + 6 * nf
    A = rng.normal(size=(n, n)) * 0.05
    P = A @ A.T + 1e-3 * np.eye(n)
    x = rng.normal(size=n) * 0.1
    x[3:7] = quat.normalize(np.array([1.0, 0.05, -0.02, 0.01]))
    return x, P


def peer_filterpy(repeats=200):
    """Block prediction and sparse-H update of the core vs filterpy's dense versions."""
    from filterpy.kalman import KalmanFilter
    rng = np.random.default_rng(0)
    out = []
    for nf in (15, 30):
        n = 13 + 6 * nf
        x, P = _fake_state(nf, rng)
        dt, sa, sw = 1 / 60, 1.0, 12.0
        # -- prediction --------------------------------------------------------------------
        t0 = time.perf_counter()
        for _ in range(repeats):
            xx, PP = x.copy(), P.copy()
            mm.predict(xx, PP, dt, sa, sw)
        t_ours = (time.perf_counter() - t0) / repeats * 1e3
        F, G = mm.jacobians(x[:13], dt)
        Ff = np.eye(n)
        Ff[:13, :13] = F
        Qf = np.zeros((n, n))
        Qf[:13, :13] = mm.process_noise(G, dt, sa, sw)
        kf = KalmanFilter(dim_x=n, dim_z=2)
        t0 = time.perf_counter()
        for _ in range(repeats):
            kf.x, kf.P = x.copy(), P.copy()
            # a generic EKF also builds the dense n×n Jacobian and Q every step
            F, G = mm.jacobians(kf.x[:13], dt)
            Ff = np.eye(n)
            Ff[:13, :13] = F
            Qf = np.zeros((n, n))
            Qf[:13, :13] = mm.process_noise(G, dt, sa, sw)
            kf.predict(F=Ff, Q=Qf)
        t_peer = (time.perf_counter() - t0) / repeats * 1e3
        err_p = float(np.abs(kf.P - PP).max())
        out.append({'op': 'predict', 'features': nf, 'n': n, 'ours_ms': t_ours,
                    'filterpy_ms': t_peer, 'max_abs_diff': err_p})
        # -- update with 10 matched features ----------------------------------------------
        model = CameraModel(640, 480, 500.0, 500.0, 319.5, 239.5)
        v = slam.Vslam(model)
        v.x, v.P = x.copy(), P.copy()
        v.feats = [slam.Feature(k, 0, None, None, None, None) for k in range(nf)]
        v._reindex()
        m = 10
        sel = v.feats[:m]
        Hc = rng.normal(size=(m, 2, 13)) * 50
        Hf = [rng.normal(size=(2, 6)) * 50 for _ in range(m)]
        z = rng.normal(size=(m, 2))
        H = np.zeros((2 * m, n))
        for j, f in enumerate(sel):
            H[2 * j:2 * j + 2, :7] = Hc[j, :, :7]
            H[2 * j:2 * j + 2, f.offset:f.offset + 6] = Hf[j]
        h = (H @ x).reshape(m, 2)            # filterpy's linear prediction H x
        t0 = time.perf_counter()
        for _ in range(repeats):
            v.x, v.P = x.copy(), P.copy()
            v.ekf_update(sel, z, h, Hc, Hf)
        t_ours = (time.perf_counter() - t0) / repeats * 1e3
        kf = KalmanFilter(dim_x=n, dim_z=2 * m)
        kf.R = 0.25 * np.eye(2 * m)
        t0 = time.perf_counter()
        for _ in range(repeats):
            kf.x, kf.P = x.copy(), P.copy()
            kf.update(z.ravel(), H=H)
            # the core also renormalises the quaternion; do the same work for fairness
            q = kf.x[3:7]
            J = quat.normalize_jacobian(q)
            kf.x[3:7] = q / np.linalg.norm(q)
            kf.P[3:7, :] = J @ kf.P[3:7, :]
            kf.P[:, 3:7] = kf.P[:, 3:7] @ J.T
        t_peer = (time.perf_counter() - t0) / repeats * 1e3
        out.append({'op': 'update (10 features)', 'features': nf, 'n': n, 'ours_ms': t_ours,
                    'filterpy_ms': t_peer, 'max_abs_diff': float(np.abs(kf.P - v.P).max())})
    return out


def desk_run():
    cal = load_calibration(os.path.join(DESK, 'camera.yaml'))
    v = slam.Vslam(cal.model())
    files = sorted(glob.glob(os.path.join(DESK, 'frames', '*.png')))
    rows = []
    for k, fn in enumerate(files):
        res = v.feed_frame(k / 30.0, cv2.imread(fn, cv2.IMREAD_GRAYSCALE))
        rows.append((res.state, res.features_in_map, res.features_predicted,
                     res.features_matched, res.features_added, res.processing_time_ms))
    a = np.asarray(rows, dtype=float)
    lost = np.flatnonzero(a[:, 0] == slam.LOST)
    return {'frames': len(files), 'lost_frames': lost.tolist(),
            'tracking_frames': int(np.sum(a[:, 0] == slam.TRACKING)),
            'map_median': float(np.median(a[:, 1])),
            'predicted_median': float(np.median(a[:, 2])),
            'matched_median': float(np.median(a[:, 3])),
            'matched_min': int(a[5:, 3].min()),
            'match_ratio': float(a[:, 3].sum() / max(1.0, a[:, 2].sum())),
            'features_added_total': int(a[:, 4].sum()),
            'proc_ms_median': float(np.median(a[:, 5])),
            'proc_ms_p90': float(np.percentile(a[:, 5], 90)),
            'reset_count': v.reset_count}


def latency_run(frames, model, max_features, seconds=15.0, rate=30.0):
    """camera_node plays the frames into vslam_node; latency seen by vslam_node and by us."""
    from geometry_msgs.msg import PoseStamped
    from harness import RosGraph
    from quad_interfaces.msg import VslamStatus
    with tempfile.TemporaryDirectory() as tmp:
        folder = os.path.join(tmp, 'frames')
        os.makedirs(folder)
        for k, img in enumerate(frames):
            cv2.imwrite(os.path.join(folder, f'{k:04d}.png'), img)
        calib = os.path.join(tmp, 'camera.yaml')
        with open(calib, 'w') as f:
            K = [float(v) for v in (model.fx, 0.0, model.cx, 0.0, model.fy, model.cy, 0.0,
                                    0.0, 1.0)]
            dist = [float(v) for v in model.dist[:5]]
            f.write(f'image_width: {model.width}\nimage_height: {model.height}\n'
                    f'camera_matrix: {{rows: 3, cols: 3, data: {K}}}\n'
                    f'distortion_model: plumb_bob\ndistortion_coefficients: '
                    f'{{rows: 1, cols: 5, data: {dist}}}\n')
        with RosGraph(tmp) as g:
            recv = []
            status = g.collect('/vslam/status', VslamStatus)

            def on_pose(msg):
                now = g.node.get_clock().now().nanoseconds
                st = msg.header.stamp
                recv.append((now - (st.sec * 1_000_000_000 + st.nanosec)) * 1e-6)
            g.node.create_subscription(PoseStamped, '/vslam/pose', on_pose, 10)
            vs = g.start('quad_vslam', 'vslam_node', params={'max_features': max_features})
            time.sleep(1.5)
            cam = g.start('quad_vslam', 'camera_node', params={
                'source': folder, 'rate': rate, 'calibration_file': calib, 'loop': True})
            if not status.wait_for(int(seconds * rate), timeout=seconds + 20):
                raise RuntimeError(f'too few /vslam/status messages ({len(status)})\n'
                                   f'{cam.tail()}\n{vs.tail()}')
        st = status.msgs[10:]
        lat_node = np.array([s.latency_ms for s in st])
        proc = np.array([s.processing_time_ms for s in st])
        lat_rx = np.array(recv[10:])
        return {'max_features': max_features, 'frames': len(st),
                'node_latency_ms_median': float(np.median(lat_node)),
                'node_latency_ms_p90': float(np.percentile(lat_node, 90)),
                'node_processing_ms_median': float(np.median(proc)),
                'received_latency_ms_median': float(np.median(lat_rx)),
                'received_latency_ms_p90': float(np.percentile(lat_rx, 90)),
                'frames_dropped': int(status.msgs[-1].frames_dropped),
                'lost': int(sum(s.state == VslamStatus.LOST for s in st)),
                'matched_median': float(np.median([s.features_matched for s in st]))}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--sections', default='frames,euroc752,profile,peer,desk,latency')
    ap.add_argument('--frames', type=int, default=300)
    args = ap.parse_args()
    sections = args.sections.split(',')
    result = {}
    rate = 60.0
    model = frames = qs = None
    if {'frames', 'profile', 'latency'} & set(sections):
        model, frames, qs, source = render_sequence(args.frames, rate)
        result['image_source'] = source
        print(f'{len(frames)} frames 640x480 from {source}')
    if 'frames' in sections:
        result['frames'] = {}
        for nf in FRAME_GOALS:
            r, _ = time_frames(model, frames, qs, rate, {'max_features': nf})
            result['frames'][nf] = r
        print('\nper-frame processing (feed_frame), 640x480')
        print(f'{"features":>8s} {"median":>8s} {"p90":>8s} {"max":>8s} {"matched":>8s} '
              f'{"map":>5s} {"goal":>7s}')
        for nf, goal in FRAME_GOALS.items():
            r = result['frames'][nf]
            print(f'{nf:8d} {r["median_ms"]:8.2f} {r["p90_ms"]:8.2f} {r["max_ms"]:8.2f} '
                  f'{r["matched_median"]:8.1f} {r["map_median"]:5.0f} '
                  f'{"met" if r["median_ms"] <= goal else "MISSED":>7s}')
    if 'euroc752' in sections:
        result['euroc752'] = rows = euroc752()
        print('\nper-frame time, 95 real EuRoC frames 752x480, CPUs '
              f'{sorted(os.sched_getaffinity(0))} (goal: 25 features <= 4 ms median, one core)')
        print(f'{"filter":8s} {"features":>8s} {"retry":>5s} {"median":>7s} {"p90":>7s} '
              f'{"matched":>8s} {"x retry 0":>9s}')
        base = {(r['filter'], r['features']): r['median_ms'] for r in rows
                if r['topup_retry_frames'] == 0}
        for r in rows:
            print(f'{r["filter"]:8s} {r["features"]:8d} {r["topup_retry_frames"]:5d} '
                  f'{r["median_ms"]:7.2f} {r["p90_ms"]:7.2f} {r["matched_mean"]:8.1f} '
                  f'{r["median_ms"] / base[(r["filter"], r["features"])]:9.2f}')
    if 'profile' in sections:
        _, prof = time_frames(model, frames, qs, rate, {'max_features': 15}, profile=True)
        result['profile'] = profile_table(prof)
        print('\nwhere the time goes (15 features, cProfile tottime)')
        for row in result['profile']:
            print(f'  {row["function"]:45s} {row["calls"]:6d} calls {row["tottime_ms"]:8.1f} ms '
                  f'{100 * row["share"]:5.1f} %')
    if 'peer' in sections:
        result['peer'] = peer_filterpy()
        print('\nEKF steps: block-structured core vs filterpy dense (same results)')
        print(f'{"op":22s} {"feat":>4s} {"n":>4s} {"ours ms":>8s} {"filterpy":>9s} '
              f'{"ratio":>6s} {"max|dP|":>9s}')
        for r in result['peer']:
            print(f'{r["op"]:22s} {r["features"]:4d} {r["n"]:4d} {r["ours_ms"]:8.3f} '
                  f'{r["filterpy_ms"]:9.3f} {r["filterpy_ms"] / r["ours_ms"]:6.1f} '
                  f'{r["max_abs_diff"]:9.1e}')
    if 'desk' in sections and os.path.isdir(DESK):
        result['desk'] = d = desk_run()
        print(f'\nmonoslam_desk ({d["frames"]} real 320x240 frames): LOST frames '
              f'{d["lost_frames"]}, tracking {d["tracking_frames"]}, map median '
              f'{d["map_median"]:.0f}, predicted median {d["predicted_median"]:.0f}, matched '
              f'median {d["matched_median"]:.0f} (min {d["matched_min"]}), match ratio '
              f'{d["match_ratio"]:.3f}, features added {d["features_added_total"]}, '
              f'{d["proc_ms_median"]:.2f} ms median / {d["proc_ms_p90"]:.2f} ms p90')
    if 'latency' in sections:
        result['latency'] = [latency_run(frames, model, nf) for nf in (15, 30)]
        print('\nimage stamp -> pose latency through DDS (camera_node -> vslam_node -> bench)')
        for r in result['latency']:
            print(f'  {r["max_features"]:2d} features: '
                  f'in-node {r["node_latency_ms_median"]:.2f} ms median / '
                  f'{r["node_latency_ms_p90"]:.2f} p90 (processing '
                  f'{r["node_processing_ms_median"]:.2f}), received here '
                  f'{r["received_latency_ms_median"]:.2f} median / '
                  f'{r["received_latency_ms_p90"]:.2f} p90, {r["frames"]} frames, dropped '
                  f'{r["frames_dropped"]}, lost {r["lost"]}  goal 10 ms: '
                  f'{"met" if r["node_latency_ms_median"] <= 10 else "MISSED"}')
    os.makedirs(os.path.join(ROOT, 'out', 'bench'), exist_ok=True)
    path = os.path.join(ROOT, 'out', 'bench', 'vslam_speed.json')
    with open(path, 'w') as f:
        json.dump(result, f, indent=1, default=float)
    print(f'wrote {path}')


if __name__ == '__main__':
    main()
