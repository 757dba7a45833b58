"""Soak test of the full graph: sim (60 Hz images, 200 Hz IMU), dcm, vslam, controller, recorder.

    python bench/soak.py [--minutes 10] [--out out/soak] [--realtime] [--record-images]

Flies a long vision-in-the-loop hover on the gimbal (experiments/vision_hold.yaml settings,
RC channel 5 high, yaw reference steps every 20 s) for --minutes simulated minutes, lockstep by
default (results independent of machine load). Reports:
- process exits (none allowed) and the RSS of every node (/proc/<pid>/status VmRSS) at the
  start (10 s simulated), every 30 s wall and at the end;
- the messages in the recorded bag per topic against the count the simulated duration implies
  (distinct header stamps; loss = expected - recorded);
- the estimates and the control at the end, from `evaluate` on the bag (whole flight and
  the last minute), against the thresholds of the experiment tests.
Raw images are not recorded unless --record-images (18 MB/s); /camera/camera_info carries the
same stamps, so frame loss is still counted. Writes out/bench/soak.json and OUT/soak.json.
Run on demand; not part of the test suite.
"""
import argparse
import json
import os
import pathlib
import shutil
import struct
import subprocess
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'test'))

from harness import resolve_executable, RosGraph  # noqa: E402

T0 = 1000.0
RATES = {'/imu/data_raw': 200, '/imu/data': 200, '/motors/command': 200,
         '/sim/ground_truth': 200, '/imu/mag': 50, '/baro': 10, '/rc/in': 50,
         '/camera/camera_info': 60, '/camera/image_raw': 60, '/vslam/status': 60,
         '/vslam/pose': 60, '/vslam/pose_cov': 60}
# the experiment tests' thresholds (test/test_experiments.py)
THRESHOLDS = {'vslam roll/pitch rms [deg]': 1.0, 'vslam yaw rms [deg]': 2.0,
              'dcm roll/pitch rms [deg]': 1.5, 'control settled roll/pitch rms [deg]': 1.5,
              'vision source fraction (min)': 0.8}


def scenario(duration):
    segs = [{'ch': 3, 'type': 'ramp', 't0': 2.0, 't1': 5.0, 'from': 1000, 'to': 1395}]
    t, k = 12.0, 0
    while t < duration:
        segs.append({'ch': 4, 'type': 'step', 't0': t, 'until': t + 10.0,
                     'value': 1600 if k % 2 == 0 else 1400})
        t += 20.0
        k += 1
    return {'duration': duration, 'rc': {
        'defaults': {1: 1500, 2: 1500, 3: 1000, 4: 1500, 5: 1900, 6: 1000}, 'segments': segs}}


def rss_kb(pid):
    try:
        for line in pathlib.Path(f'/proc/{pid}/status').read_text().splitlines():
            if line.startswith('VmRSS:'):
                return int(line.split()[1])
    except (FileNotFoundError, ProcessLookupError):
        return None
    return None


def header_stamp_ns(data):
    sec, nsec = struct.unpack_from('<iI' if data[1] & 1 else '>iI', data, 4)
    return sec * 1_000_000_000 + nsec


def bag_counts(bag):
    """Per topic: (messages, sorted distinct header stamps [s since start_time])."""
    from rosbags.rosbag2 import Reader
    out = {}
    with Reader(bag) as r:
        for conn, _, data in r.messages():
            n, stamps = out.setdefault(conn.topic, [0, set()])
            out[conn.topic][0] = n + 1
            if conn.topic != '/clock':
                stamps.add(header_stamp_ns(data))
    return {t: (n, sorted(x * 1e-9 - T0 for x in s)) for t, (n, s) in out.items()}


def split_loss(stamps, rate, duration):
    """Missing messages before the first, between (gaps), after the last recorded stamp."""
    p = 1.0 / rate
    if not stamps:
        return int(round(duration * rate)), 0, 0
    start = int(round(stamps[0] / p))
    mid = 0
    for a, b in zip(stamps, stamps[1:]):
        if b - a > 1.5 * p:
            mid += int(round((b - a) / p)) - 1
    end = max(0, int(round((duration - stamps[-1]) / p)) - 1)
    return start, mid, end


def disarm_blips(bag, after_s):
    """Armed -> disarmed transitions of /motors/command after after_s (RC throttle is high
    all flight, so each one is a stale-attitude stop of the motors)."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import get_types_from_msg, get_typestore, Stores
    store = get_typestore(Stores.ROS2_JAZZY)
    msg = ROOT / 'src' / 'quad_interfaces' / 'msg' / 'MotorCommand.msg'
    store.register(get_types_from_msg(msg.read_text(), 'quad_interfaces/msg/MotorCommand'))
    rows = []
    with Reader(bag) as r:
        conns = [c for c in r.connections if c.topic == '/motors/command']
        for conn, _, data in r.messages(connections=conns):
            m = store.deserialize_cdr(data, conn.msgtype)
            rows.append((m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 - T0, m.armed))
    rows.sort()
    return sum(1 for a, b in zip(rows, rows[1:]) if a[1] and not b[1] and b[0] > after_s)


def evaluate(bag, out, skip):
    exe = resolve_executable('quad_sim', 'evaluate')
    res = subprocess.run([exe, str(bag), '--out', str(out), '--no-plots', '--skip', str(skip),
                          '--name', 'soak'], capture_output=True, text=True, timeout=1800)
    if res.returncode != 0:
        return {'error': res.stderr.strip()[-500:]}
    return json.loads((out / 'report.json').read_text())['experiments']['soak']


def figures(rep):
    e = rep.get('estimators', {})
    c = rep.get('control', {})

    def rms(est, axes):
        vt = e.get(est, {}).get('vs_truth', {})
        vals = [vt.get(a, {}).get('rms_deg') for a in axes]
        return max((v if v is not None else float('nan')) for v in vals)
    return {
        'vslam roll/pitch rms [deg]': rms('vslam', ('roll', 'pitch')),
        'vslam yaw rms [deg]': rms('vslam', ('yaw',)),
        'dcm roll/pitch rms [deg]': rms('dcm', ('roll', 'pitch')),
        'control settled roll/pitch rms [deg]': max(
            c.get('settled', {}).get(a, {}).get('rms_deg') or float('nan')
            for a in ('roll', 'pitch')),
        'vision source fraction (min)': c.get('vision_source_fraction', float('nan')),
        'vslam tracking fraction': e.get('vslam', {}).get('tracking', {}).get(
            'tracking_fraction', float('nan')),
        'vslam lost frames': e.get('vslam', {}).get('tracking', {}).get('lost_frames'),
    }


def within(name, value):
    if name not in THRESHOLDS:
        return ''
    lim = THRESHOLDS[name]
    ok = value >= lim if 'min' in name else value < lim
    return 'ok' if ok else 'FAIL'


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--minutes', type=float, default=10.0, help='simulated minutes')
    p.add_argument('--out', default=str(ROOT / 'out' / 'soak'))
    p.add_argument('--realtime', action='store_true', help='pace the sim by the wall clock')
    p.add_argument('--record-images', action='store_true')
    args = p.parse_args(argv)
    duration = round(args.minutes * 60.0, 3)
    out = pathlib.Path(args.out).resolve()
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    import yaml
    scen = out / 'scenario_soak.yaml'
    scen.write_text(yaml.safe_dump(scenario(duration + 1.0)))
    params = ROOT / 'experiments' / 'vision_hold.yaml'
    bag = out / 'bag'
    exclude = ['/rosout', '/parameter_events', '/vslam/debug_image'] + (
        [] if args.record_images else ['/camera/image_raw'])
    result = {'minutes': args.minutes, 'mode': 'realtime' if args.realtime else 'lockstep',
              'exits': [], 'rss_kb': {}}
    wall0 = time.monotonic()
    with RosGraph(out / 'run', name='soak') as g:
        print(f'soak: {duration:.0f} s simulated, ROS_DOMAIN_ID {g.domain_id}, logs in '
              f'{g.log_dir}', flush=True)
        procs = {'bag_record': g.start('quad_sim', 'bag_record', '-o', bag, '--zstd', '--all',
                                       '-x', *exclude, '--ros-args', '-p',
                                       'use_sim_time:=true', ros_args=False)}
        time.sleep(1.0)
        for pkg, exe in (('quad_attitude', 'dcm_node'), ('quad_vslam', 'vslam_node'),
                         ('quad_attitude', 'controller_node')):
            procs[exe] = g.start(pkg, exe, params_file=params)
        time.sleep(2.0)
        sim_params = {'scenario_file': str(scen), 'duration': duration}
        if args.realtime:
            sim_params['time_mode'] = 'realtime'
        procs['sim_node'] = g.start('quad_sim', 'sim_node', params_file=params,
                                    params=sim_params)
        from nav_msgs.msg import Odometry
        from rclpy.qos import QoSProfile
        gt = g.collect('/sim/ground_truth', Odometry, qos=QoSProfile(depth=10))
        samples = {n: [] for n in procs}

        def sample(label):
            for n, pr in procs.items():
                samples[n].append((label, round(time.monotonic() - wall0, 1), rss_kb(pr.pid)))

        newest = [0.0]

        def sim_t():
            msgs = list(gt.msgs[-1:])
            if msgs:
                s = msgs[0].header.stamp
                newest[0] = max(newest[0], s.sec + s.nanosec * 1e-9 - T0)
            return newest[0]
        started = False
        next_sample = time.monotonic() + 30.0
        last_report = time.monotonic()
        sim = procs['sim_node']
        while sim.poll() is None:
            time.sleep(0.5)
            if not g.context.ok():      # Ctrl-C: rclpy's handler shut the context down
                print('soak: interrupted', flush=True)
                break
            if len(gt) > 2000:
                gt.clear()      # only the newest stamp is needed
            for n, pr in procs.items():
                if n != 'sim_node' and pr.poll() is not None and \
                        n not in [e['node'] for e in result['exits']]:
                    result['exits'].append({'node': n, 'code': pr.poll(), 'sim_t': sim_t()})
                    print(f'soak: {n} EXITED with {pr.poll()} at sim {sim_t():.1f} s', flush=True)
            if not started and sim_t() >= 10.0:
                started = True
                sample('start')
            if time.monotonic() >= next_sample:
                next_sample += 30.0
                if sim_t() < duration - 1.0:
                    sample('periodic')
            if time.monotonic() - last_report > 60.0:
                last_report = time.monotonic()
                print(f'soak: sim {sim_t():.0f} / {duration:.0f} s after '
                      f'{time.monotonic() - wall0:.0f} s wall', flush=True)
            if sim_t() >= duration - 0.5 and not any(lb == 'end' for lb, _, _ in
                                                     samples['dcm_node']):
                sample('end')
        wall_sim = time.monotonic() - wall0
        if sim.poll() is not None and sim_t() < duration - 1.0:
            result['exits'].append({'node': 'sim_node', 'code': sim.poll(), 'sim_t': sim_t()})
            print(f'soak: sim_node EXITED with {sim.poll()} at sim {sim_t():.1f} s\n'
                  f'{sim.tail(5)}', flush=True)
        if not any(lb == 'end' for lb, _, _ in samples['dcm_node']):
            sample('end')
        result['sim_exit_code'] = sim.poll()
        time.sleep(1.5)   # the recorder takes the last messages
        for n in ('bag_record', 'controller_node', 'vslam_node', 'dcm_node'):
            code = g.stop(procs[n], timeout=15.0)
            if code != 0:
                result['exits'].append({'node': n, 'code': code, 'at': 'stop'})
        g.failures.clear()     # reported below instead of raised
    result['wall_s'] = round(wall_sim, 1)
    for n, s in samples.items():
        result['rss_kb'][n] = s
    counts = bag_counts(bag)
    loss = {}
    for topic, rate in RATES.items():
        if topic not in counts:
            continue
        n, stamps = counts[topic]
        expected = int(round(duration * rate))
        start, mid, end = split_loss(stamps, rate, duration)
        loss[topic] = {'messages': n, 'distinct_stamps': len(stamps), 'expected': expected,
                       'lost': expected - len(stamps), 'lost_at_start': start,
                       'lost_in_flight': mid, 'lost_at_end': end}
    for topic, (n, stamps) in counts.items():
        loss.setdefault(topic, {'messages': n, 'distinct_stamps': len(stamps)})
    result['topics'] = loss
    result['disarm_blips'] = disarm_blips(bag, 6.0)
    result['bag_mb'] = round(sum(f.stat().st_size for f in bag.iterdir()) / 1e6, 1)
    whole = evaluate(bag, out / 'eval', 1.0)
    end = evaluate(bag, out / 'eval_end', max(1.0, duration - 60.0))
    result['eval_whole'] = figures(whole) if 'error' not in whole else whole
    result['eval_last_minute'] = figures(end) if 'error' not in end else end

    # -- report ----------------------------------------------------------------------------
    print(f'\nsoak: {duration:.0f} s simulated ({result["mode"]}) in {wall_sim:.0f} s wall '
          f'({duration / wall_sim:.2f}x real time); sim exit code {result["sim_exit_code"]}; '
          f'unexpected exits: {result["exits"] or "none"}')
    print(f'\n{"node":<16} {"RSS start [MB]":>15} {"RSS end [MB]":>13} {"growth [MB]":>12} '
          f'{"growth [%]":>11}')
    for n, s in samples.items():
        vals = {lb: v for lb, _, v in s if v is not None}
        a, b = vals.get('start'), vals.get('end')
        if a and b:
            print(f'{n:<16} {a / 1024:>15.1f} {b / 1024:>13.1f} {(b - a) / 1024:>12.1f} '
                  f'{100.0 * (b - a) / a:>11.1f}')
        else:
            print(f'{n:<16} {"-":>15} {"-":>13}')
    print(f'\n{"topic":<22} {"expected":>9} {"recorded":>9} {"distinct":>9} {"lost":>6} '
          f'{"loss [%]":>9} {"at start":>9} {"in flight":>10} {"at end":>7}')
    for topic, v in sorted(loss.items()):
        if 'expected' in v:
            print(f'{topic:<22} {v["expected"]:>9} {v["messages"]:>9} {v["distinct_stamps"]:>9} '
                  f'{v["lost"]:>6} {100.0 * v["lost"] / v["expected"]:>9.3f} '
                  f'{v["lost_at_start"]:>9} {v["lost_in_flight"]:>10} {v["lost_at_end"]:>7}')
        else:
            print(f'{topic:<22} {"-":>9} {v["messages"]:>9}')
    print(f'\nbag: {result["bag_mb"]} MB; motors stopped for a stale attitude (armed -> '
          f'disarmed after spin-up): {result["disarm_blips"]} times')
    print(f'\n{"figure":<38} {"whole":>8} {"last min":>9} {"limit":>7}  ok')
    for k in result['eval_whole'] if isinstance(result['eval_whole'], dict) else []:
        a = result['eval_whole'].get(k)
        b = result['eval_last_minute'].get(k) if isinstance(result['eval_last_minute'],
                                                            dict) else None
        lim = THRESHOLDS.get(k, '')
        fa = f'{a:.3f}' if isinstance(a, float) else str(a)
        fb = f'{b:.3f}' if isinstance(b, float) else str(b)
        print(f'{k:<38} {fa:>8} {fb:>9} {lim!s:>7}  '
              f'{within(k, b) if isinstance(b, (int, float)) else ""}')
    text = json.dumps(result, indent=2, default=str)
    (out / 'soak.json').write_text(text)
    bench = ROOT / 'out' / 'bench'
    bench.mkdir(parents=True, exist_ok=True)
    (bench / 'soak.json').write_text(text)
    ok = not result['exits'] and result['sim_exit_code'] == 0
    return 0 if ok else 1


if __name__ == '__main__':
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    sys.exit(main())
