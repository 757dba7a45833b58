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
