"""Print the demo's short comparison table: this run against the thesis's figures."""
import json
import sys


def f(x, fmt='{:6.2f}'):
    return '   n/a' if x is None else fmt.format(x)


def main(path):
    exps = json.load(open(path))['experiments']
    print('\n== Results against the thesis ==')
    if 'hand_moved' in exps:
        hand_moved(exps['hand_moved'].get('estimators', {}))
    for name in ('vision_hold', 'imu_hold', 'single_axis'):
        if exps.get(name, {}).get('control'):
            control(name, exps[name]['control'])
    for name, what in REAL:
        if name in exps:
            real(name, what, exps[name].get('estimators', {}))


REAL = (('euroc_v101', 'EuRoC V1_01 micro, a real MAV before take-off (camera ~0.2 deg turned)'),
        ('tum_fr1_rpy', 'TUM fr1_rpy, a real hand-held camera turning at up to 180 deg/s'))


def real(name, what, est):
    """A real recording replayed: each estimator's relative attitude (motion since the start
    against the motion capture's, the mount solved) and its absolute roll/pitch."""
    print(f'{name} ({what}):')
    if not est:
        print('  no estimator output')
    for key, label in (('vslam', 'V-SLAM'), ('dcm', 'DCM')):
        e = est.get(key)
        if not e:
            continue
        r = e.get('relative_attitude') or {}
        vt = e.get('vs_truth', {})
        tr = e.get('tracking') or {}
        track = (f', TRACKING {100 * tr["tracking_fraction"]:.0f} % of {tr["frames"]} frames, '
                 f'{tr["lost_frames"]} LOST') if tr else ''
        # roll / pitch against the truth mean something only with a gravity reference: the
        # DCM's, which V-SLAM is aligned to; without it V-SLAM's world is its first frame
        absolute = (f'; roll / pitch rms vs truth {f(vt.get("roll", {}).get("rms_deg"))} / '
                    f'{f(vt.get("pitch", {}).get("rms_deg"))} deg') if 'dcm' in est else ''
        print(f'  {label:6s} relative attitude rms / max {f(r.get("rms_deg"))} / '
              f'{f(r.get("max_deg"))} deg{absolute}{track}')
    if 'dcm' not in est:
        print('  (no gyro in this recording: dcm_node publishes nothing; bag_import '
              '--synthetic-gyro adds one made from the truth)')


def hand_moved(hm):
    v = hm.get('vslam', {})
    vd, vt = v.get('vs_dcm', {}), v.get('vs_truth', {})
    dt = hm.get('dcm', {}).get('vs_truth', {})
    lat = v.get('latency_ms', {})
    print('hand_moved (gimbal rig moved by hand):')
    print('                                   thesis        this run')
    for axis, thesis in (('pitch', (0.80, 1.53)), ('roll', (0.44, 2.36))):
        a = vd.get(axis, {})
        print(f'  {axis:5s} V-SLAM - IMU mean/std   {thesis[0]:4.2f} / {thesis[1]:4.2f}   '
              f'{f(a.get("mean_deg"))} / {f(a.get("std_deg"))} deg')
    va = v.get('vs_truth_aligned', {})
    for axis in ('roll', 'pitch', 'yaw'):
        print(f'  {axis:5s} rms vs ground truth     n/a           V-SLAM '
              f'{f(vt.get(axis, {}).get("rms_deg"))}  '
              f'(alignment removed {f(va.get(axis, {}).get("rms_deg"))})  '
              f'DCM {f(dt.get(axis, {}).get("rms_deg"))} deg')
    # (sim time the vision node took: it depends on the machine, unlike the attitude figures,
    # which a lockstep run repeats exactly)
    print(f'  latency (image -> pose)        ~1000 ms      {f(lat.get("median"), "{:6.1f}")} ms '
          f'median, p99 {f(lat.get("p99"), "{:6.1f}")} ms (varies with the machine)')
    print(f'  estimate rate                  10 Hz         {f(v.get("rate_hz"), "{:6.1f}")} Hz')


def control(name, c):
    s = c['settled']
    steps = c['steps']
    print(f'{name}: roll/pitch/yaw rms vs reference (settled) '
          f'{f(s["roll"]["rms_deg"])} / {f(s["pitch"]["rms_deg"])} / '
          f'{f(s["yaw"]["rms_deg"])} deg; vision source '
          f'{100 * c["vision_source_fraction"]:.0f} % of the time')
    for st in steps:
        print(f'    {st["axis"]} step {st["from_deg"]:+6.1f} -> {st["to_deg"]:+6.1f} deg at '
              f'{st["t"]:5.1f} s: overshoot {f(st["overshoot_pct"], "{:5.1f}")} %, '
              f'final error {f(st["final_error_deg"])} deg')


if __name__ == '__main__':
    main(sys.argv[1])
