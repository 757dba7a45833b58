#!/usr/bin/env python3
"""Vehicle + ground station over a link: bytes/s on the link and estimate latency.

A vision_hold-like graph split across two network namespaces joined by a veth pair
(test/netns.py): vehicle = sim_node (realtime, camera on) + dcm_node + vslam_node +
controller_node (+ image_compress for the "compressed" row); ground = bag_record and a probe.
Rows:
  estimates   the ground records everything but images: only estimates/sensors cross
  raw         the ground also records /camera/image_raw (640x480 mono8, 60 Hz)
  compressed  the vehicle runs quad_vslam image_compress; the ground records
              /camera/image_raw/compressed instead of the raw images
Link bytes/s are the vehicle veth's tx (and rx) counters over the sim's run; latency is the
ground probe's receive wall time minus the wall time the sim published the sample's stamp
(netns.publish_times: from a vehicle-local probe of /imu/data_raw over shared memory; the
realtime sim falls behind the wall clock on a loaded machine, this follows it): for
/vslam/pose it includes V-SLAM's processing, for /imu/data the DCM.
"vehicle->ground" is the link's own share: ground receive time minus vehicle-local receive
time of the same sample.

Run as root, inside a private network namespace:
    unshare -n bash -c 'ip link set lo up; .venv/bin/python bench/bench_two_hosts.py'
Options: --duration S (sim seconds per row, default 10), --rows estimates,raw,compressed,
--loss PCT (tc netem loss on both veth ends: a lossy WiFi link; needs `tc`).

--flight NAME (e.g. vision_hold): the experiment itself, flown as scripts/experiment.sh NAME
flies it (lockstep unless --realtime, the experiment's full duration unless --duration),
once on one host (experiment.sh, in this namespace) and once per row split across the two
namespaces with the launch-free scripts a user runs on each host: scripts/vehicle.sh in
the vehicle namespace, scripts/ground.sh (bag_record, then `evaluate`) in the ground one.
Prints the report figures (report.json: mean/rms/max per axis of every estimator and of
the control) one-host vs split and their largest difference (must be <= --tolerance,
default 0.05 deg), the link's bytes per flight second and per wall second for rows
  estimates   the ground records everything but camera frames
  raw         ... and /camera/image_raw
  compressed  ... and /camera/image_raw/compressed instead (vehicle.sh --compress)
  probe       as estimates, plus a ground probe of /vslam/pose and /imu/data: the estimate
              latency across the link (ground receive minus vehicle-local receive wall
              time of the same sample; its bytes minus the estimates row's = the probe's)
and the frames the ground's bag got, whether every vehicle message in it is byte-identical
to the one-host bag's (the same flight), and the UDP datagrams the ground dropped for a
full receive buffer. --onehost-report FILE reuses a one-host report.json (and the bag beside
it), --profile XML flies with another Fast DDS profile (QUAD_PEERS_PROFILE of the scripts),
--json FILE keeps the results.
"""
import argparse
import contextlib
import json
import os
import pathlib
import shutil
import signal
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / 'test'))
import netns  # noqa: E402

PROFILE = netns.ROOT / 'scripts' / 'fastdds_peers.xml'
PARAMS = netns.ROOT / 'experiments' / 'vision_hold.yaml'
IMAGE_TOPICS = ['/camera/image_raw', '/camera/image_raw/compressed', '/vslam/debug_image']
PROBE_GROUND = ['/vslam/pose:geometry_msgs/msg/PoseStamped:reliable',
                '/imu/data:sensor_msgs/msg/Imu:sensor+']
PROBE_VEHICLE = ['/imu/data_raw:sensor_msgs/msg/Imu:sensor',
                 '/vslam/pose:geometry_msgs/msg/PoseStamped:reliable',
                 '/imu/data:sensor_msgs/msg/Imu:sensor+']


def pct(values, q):
    v = sorted(values)
    return v[min(len(v) - 1, int(round(q * (len(v) - 1))))] if v else float('nan')


def run_row(row, duration, domain, work, loss):
    d = work / row
    d.mkdir(parents=True)
    with netns.HostPair(d / 'logs') as hosts:
        if loss:
            for side in ('vehicle', 'ground'):
                if not hosts.netem(side, 'loss', f'{loss}%'):
                    raise SystemExit('--loss needs `tc`')
        env = {side: netns.ros_env(domain, d / 'logs', PROFILE, peer=hosts.addr[other])
               for side, other in (('vehicle', 'ground'), ('ground', 'vehicle'))}
        run = [netns.ROS2RUN]
        pf = ['--ros-args', '--params-file', str(PARAMS)]
        hosts.start('vehicle', 'dcm_node', run + ['quad_attitude', 'dcm_node'] + pf,
                    env['vehicle'])
        hosts.start('vehicle', 'vslam_node', run + ['quad_vslam', 'vslam_node'] + pf,
                    env['vehicle'])
        hosts.start('vehicle', 'controller_node', run + ['quad_attitude', 'controller_node']
                    + pf, env['vehicle'])
        if row == 'compressed':
            hosts.start('vehicle', 'image_compress', run + ['quad_vslam', 'image_compress'],
                        env['vehicle'])
        exclude = ['/rosout', '/parameter_events'] + [
            t for t in IMAGE_TOPICS
            if not (row == 'raw' and t == '/camera/image_raw')
            and not (row == 'compressed' and t == '/camera/image_raw/compressed')]
        hosts.start('ground', 'bag_record', run + [
            'quad_sim', 'bag_record', '-o', str(d / 'bag'), '--all', '-x', *exclude,
            '--ros-args', '-p', 'use_sim_time:=true'], env['ground'])
        out = {'vehicle': d / 'vehicle.json', 'ground': d / 'ground.json'}
        specs = {'vehicle': PROBE_VEHICLE, 'ground': PROBE_GROUND}
        probes = [hosts.start(s, 'probe', netns.probe_cmd(out[s], specs[s]), env[s])
                  for s in out]
        if not netns.wait_until(lambda: all(netns.probe_ready(o) for o in out.values()),
                                90.0):
            raise SystemExit(f'{row}: no discovery across the link within 90 s')
        # the recorder subscribes what it sees once a second; give it the vehicle's topics
        rec_log = hosts.procs[-3].log
        want = ['/imu/data', '/controller/status'] + (
            ['/camera/image_raw'] if row == 'raw' else
            ['/camera/image_raw/compressed'] if row == 'compressed' else [])
        netns.wait_until(lambda: all(f'subscribed {t} ' in rec_log.read_text(errors='replace')
                                     for t in want), 60.0)
        sim = hosts.start('vehicle', 'sim_node', run + [
            'quad_sim', 'sim_node', '--ros-args', '--params-file', str(PARAMS),
            '-p', 'time_mode:=realtime', '-p', f'duration:={float(duration)}',
            '-p', 'start_subscribers:=4', '-p', 'lockstep_start_wait:=30.0'],
            env['vehicle'])
        # bytes counted from the first IMU sample on the vehicle to the sim's exit
        netns.wait_until(lambda: netns.probe_counts(out['vehicle']).get('/imu/data_raw', 0) > 0
                         or sim.poll() is not None, 90.0)
        b0, t0 = hosts.link_bytes(), time.monotonic()
        netns.wait_until(lambda: sim.poll() is not None, 60.0 + 10.0 * duration)
        b1, t1 = hosts.link_bytes(), time.monotonic()
        time.sleep(0.5)     # not synchronisation: the last reliable samples' repair window
        for p in probes:
            hosts.stop(p)
        sim_tail = sim.tail(3)
        hosts.stop_all()
        failures = list(hosts.failures)
    local, ground = netns.read_probe(out['vehicle']), netns.read_probe(out['ground'])
    pub = netns.publish_times(local['/imu/data_raw'])
    res = {'row': row, 'tx': (b1['tx'] - b0['tx']) / (t1 - t0),
           'rx': (b1['rx'] - b0['rx']) / (t1 - t0), 'failures': failures, 'sim': sim_tail}
    for topic in ('/vslam/pose', '/imu/data'):
        recv_v = {s: r for s, r in local[topic]}
        e2e = [(r - pub(s)) / 1e6 for s, r in ground[topic] if pub(s) is not None]
        link = [(r - recv_v[s]) / 1e6 for s, r in ground[topic] if s in recv_v]
        res[topic] = dict(n=len(ground[topic]), n_vehicle=len(local[topic]),
                          p50=pct(e2e, .5), p99=pct(e2e, .99),
                          l50=pct(link, .5), l99=pct(link, .99))
    return res


# -- --flight: the experiment itself, one host vs split ------------------------------------
SCRIPTS = netns.ROOT / 'scripts'
FLIGHT_ROWS = ('estimates', 'raw', 'compressed', 'probe')
# no /imu/data_raw here: the sim's start_subscribers counts that topic's subscribers
FLIGHT_PROBE = ['/vslam/pose:geometry_msgs/msg/PoseStamped:reliable+',
                '/imu/data:sensor_msgs/msg/Imu:sensor+']
AXES = ('roll', 'pitch', 'yaw')


def _run_script(cmd, env, log, timeout):
    """Run a script in its own process group; SIGINT (then SIGKILL) it at the deadline."""
    with open(log, 'w') as out:
        p = subprocess.Popen([str(c) for c in cmd], stdout=out, stderr=subprocess.STDOUT,
                             env=env, stdin=subprocess.DEVNULL, start_new_session=True)
    try:
        return p.wait(timeout)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGINT)
        try:
            return p.wait(30.0)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            return p.wait(5.0)


def _script_args(args):
    extra = ['--duration', str(args.duration)] if args.duration else []
    return extra + (['--realtime'] if args.realtime else [])


def _warnings(*logs):
    out = []
    for log in logs:
        try:
            out += [ln for ln in pathlib.Path(log).read_text(errors='replace').splitlines()
                    if 'warning' in ln.lower()]
        except FileNotFoundError:
            pass
    return out


def run_onehost(name, args, domain, work):
    """scripts/experiment.sh NAME in this (private) namespace: its report.json entry."""
    out = work / 'onehost'
    env = dict(os.environ, QUAD_DOMAIN_ID=str(domain), ROS_DOMAIN_ID=str(domain),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               FASTRTPS_DEFAULT_PROFILES_FILE=str(SCRIPTS / 'fastdds.xml'))
    env.pop('ROS_STATIC_PEERS', None)
    log = work / 'onehost.log'
    t0 = time.monotonic()
    rc = _run_script([SCRIPTS / 'experiment.sh', name, '--out', out] + _script_args(args),
                     env, log, 1200.0)
    wall = time.monotonic() - t0
    if rc != 0:
        raise SystemExit(f'one-host experiment.sh {name} failed ({rc}):\n'
                         + log.read_text(errors='replace')[-2000:])
    rep = json.loads((out / 'report.json').read_text())['experiments'][name]
    return {'report': rep, 'wall': wall, 'warnings': _warnings(log), 'bag': out / name / 'bag'}


def bag_counts(bag):
    from quad_sim.bag.info import summary
    info = summary(str(bag), verify=False)
    return {t['topic']: t['count'] for t in info['topics']}, info['duration_s']


def run_split(row, name, args, domain, work):
    """One split flight: vehicle.sh in 'vehicle', ground.sh (record + evaluate) in 'ground'."""
    d = work / row
    d.mkdir(parents=True)
    with netns.HostPair(d / 'logs') as hosts:
        if args.loss:
            for side in ('vehicle', 'ground'):
                if not hosts.netem(side, 'loss', f'{args.loss}%'):
                    raise SystemExit('--loss needs `tc`')
        profile = args.profile or PROFILE
        env = {side: netns.ros_env(domain, d / 'logs', profile, peer=hosts.addr[other],
                                   QUAD_PEERS_PROFILE=profile)
               for side, other in (('vehicle', 'ground'), ('ground', 'vehicle'))}
        out = {'vehicle': d / 'vehicle.json'}
        if row == 'probe':
            out['ground'] = d / 'ground.json'
        probes = [hosts.start(s, 'probe', netns.probe_cmd(out[s], FLIGHT_PROBE), env[s])
                  for s in out]
        images = {'raw': 'raw', 'compressed': 'compressed'}.get(row, 'none')
        ground = hosts.start('ground', 'ground.sh', [
            SCRIPTS / 'ground.sh', name, '--peer', hosts.addr['vehicle'], '--out',
            d / 'ground', '--images', images], env['ground'])
        vehicle = hosts.start('vehicle', 'vehicle.sh', [
            SCRIPTS / 'vehicle.sh', name, '--peer', hosts.addr['ground'], '--out',
            d / 'vehicle'] + (['--compress'] if row == 'compressed' else [])
            + _script_args(args), env['vehicle'])
        # link bytes from the vehicle's first estimate (the sim has started) to its end
        netns.wait_until(lambda: netns.probe_counts(out['vehicle']).get('/imu/data', 0) > 0
                         or vehicle.poll() is not None, 300.0)
        b0, t0 = hosts.link_bytes(), time.monotonic()
        u0 = {side: hosts.udp_stats(side) for side in ('vehicle', 'ground')}
        if not netns.wait_until(lambda: vehicle.poll() is not None, 1200.0):
            hosts.failures.append('vehicle.sh did not finish within 1200 s')
        b1, t1 = hosts.link_bytes(), time.monotonic()
        u1 = {side: hosts.udp_stats(side) for side in ('vehicle', 'ground')}
        if 'ground' in out:
            # the ground probe holds every reliable pose the vehicle-local one got (deadline)
            netns.wait_until(lambda: netns.probe_counts(out['ground']).get('/vslam/pose', 0)
                             >= netns.probe_counts(out['vehicle']).get('/vslam/pose', 0), 30.0)
        for p in probes:
            hosts.stop(p)
        if vehicle.poll() != 0:
            hosts.failures.append(f'vehicle.sh exited with {vehicle.poll()}\n{vehicle.tail()}')
        hosts.stop(ground, timeout=600.0)      # ends the recording, then evaluates
        hosts.stop_all()
        failures = list(hosts.failures)
        logs = [vehicle.log, ground.log]
    res = {'row': row, 'tx': b1['tx'] - b0['tx'], 'rx': b1['rx'] - b0['rx'], 'wall': t1 - t0,
           'failures': failures, 'warnings': _warnings(*logs),
           'udp': {side: {k: u1[side][k] - u0[side][k] for k in u1[side]} for side in u1},
           'bag_path': d / 'ground' / name / 'bag'}
    try:
        res['report'] = json.loads((d / 'ground' / 'report.json').read_text())[
            'experiments'][name]
    except (FileNotFoundError, KeyError, ValueError) as e:
        res['failures'].append(f'no ground report: {e}')
        res['report'] = None
    res['bag'], res['bag_s'] = bag_counts(d / 'ground' / name / 'bag')
    local = netns.read_probe(out['vehicle'])
    res['n_vehicle'] = {t: len(v) for t, v in local.items()}
    if 'ground' in out:
        ground_rows = netns.read_probe(out['ground'])
        for topic in ('/vslam/pose', '/imu/data'):
            recv_v = {s: r for s, r in local[topic]}
            link = [(r - recv_v[s]) / 1e6 for s, r in ground_rows[topic] if s in recv_v]
            res[topic] = dict(n=len(ground_rows[topic]), n_vehicle=len(local[topic]),
                              l50=pct(link, .5), l99=pct(link, .99))
    return res


COMPARE_TOPICS = ('/sim/ground_truth', '/vslam/pose', '/vslam/status', '/controller/status',
                  '/imu/data', '/motors/command')


def bag_payloads(bag, topics=COMPARE_TOPICS):
    """{topic: {header stamp ns: CDR payload}} of a bag's messages on `topics`."""
    from quad_sim.bag.common import ensure_type, iter_messages, make_typestore, open_reader
    reader, store, out = open_reader(str(bag)), make_typestore(), {t: {} for t in topics}
    try:
        conns = [c for c in reader.connections if c.topic in out]
        for conn, _, data in iter_messages(reader, conns):
            ensure_type(store, conn.msgtype)
            st = store.deserialize_cdr(data, conn.msgtype).header.stamp
            out[conn.topic][st.sec * 1_000_000_000 + st.nanosec] = bytes(data)
    finally:
        reader.close()
    return out


def compare_bags(one, split):
    """Per topic (split messages, one-host messages, of the common stamps how many have
    byte-identical payloads): the flight is the same if every common one is."""
    return {t: (len(split[t]), len(one[t]),
                sum(1 for k, v in split[t].items() if one[t].get(k) == v),
                len(set(split[t]) & set(one[t]))) for t in one}


def figures(rep):
    """{(group, what, axis, stat): degrees} of a report.json experiment entry."""
    out = {}
    for est, e in rep['estimators'].items():
        for vs, v in e.items():
            if vs.startswith('vs_') and isinstance(v, dict):
                for ax in AXES:
                    for stat in ('mean_deg', 'std_deg', 'rms_deg', 'max_abs_deg'):
                        if stat in v.get(ax, {}):
                            out[(est, vs, ax, stat)] = v[ax][stat]
    for part in ('settled', 'all'):
        for ax in AXES:
            for stat in ('mean_deg', 'std_deg', 'rms_deg', 'max_abs_deg'):
                if stat in rep['control'].get(part, {}).get(ax, {}):
                    out[('control', part, ax, stat)] = rep['control'][part][ax][stat]
    for i, step in enumerate(rep['control'].get('steps', [])):
        if step.get('final_error_deg') is not None:
            out[('control', f'step{i + 1}', step['axis'], 'final_error_deg')] = \
                step['final_error_deg']
    return out


def print_flight(name, args, one, split):
    mode = 'realtime' if args.realtime else 'lockstep'
    f1 = figures(one['report'])
    print(f'\n{name}: one host (experiment.sh, {one["wall"]:.0f} s wall) vs split across two '
          f'namespaces over veth (vehicle.sh + ground.sh), {mode}, netem loss {args.loss:g}%,'
          f' {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.2f}')
    rows = [r for r in split if r['report']]
    print('\nreport figures [deg]: rms / max per axis')
    head = f'{"estimator / vs":28s} {"axis":5s} {"one-host rms/max":>17s}'
    head += ''.join(f' {r["row"] + " rms/max":>19s}' for r in rows)
    print(head)
    keys = sorted({k[:3] for k in f1 if k[3] in ('rms_deg', 'max_abs_deg')},
                  key=lambda k: (k[0] == 'control', k))
    for k in keys:
        line = (f'{k[0] + " " + k[1]:28s} {k[2]:5s} {f1[k + ("rms_deg",)]:8.4f}/'
                f'{f1[k + ("max_abs_deg",)]:8.4f}')
        for r in rows:
            f2 = figures(r['report'])
            line += f'  {f2[k + ("rms_deg",)]:8.4f}/{f2[k + ("max_abs_deg",)]:8.4f}'
        print(line)
    ok = True
    for r in split:
        if not r['report']:
            print(f'split {r["row"]}: no report')
            ok = False
            continue
        f2 = figures(r['report'])
        common = set(f1) & set(f2)
        diffs = {k: abs(f1[k] - f2[k]) for k in common}
        worst = max(diffs, key=diffs.get)
        within = diffs[worst] <= args.tolerance and set(f1) == set(f2)
        ok &= within
        print(f'split {r["row"]:10s}: {len(common)} figures (mean/std/rms/max per axis, step '
              f'errors), max |diff| {diffs[worst]:.2e} deg ({" ".join(worst)}) '
              f'{"<=" if within else "NOT <="} {args.tolerance} deg'
              + ('' if set(f1) == set(f2) else f'; figure sets differ: '
                 f'{sorted(set(f1) ^ set(f2))[:4]}'))
    if one.get('bag'):
        ref = bag_payloads(one['bag'])
        print('\nthe ground bag vs the one-host bag: messages split/one-host, and of the '
              'stamps in both, how many are byte-identical (the same flight)')
        for r in split:
            cmp = compare_bags(ref, bag_payloads(r['bag_path']))
            print(f'  {r["row"]:10s} ' + '  '.join(
                f'{t} {n}/{m} ({same}/{common} identical)'
                for t, (n, m, same, common) in cmp.items()))
    print('\nlink (vehicle veth end), from the first estimate to the end of vehicle.sh')
    print(f'{"row":11s} {"tx kB/flight-s":>15s} {"rx kB/flight-s":>15s} {"tx kB/wall-s":>13s}'
          f' {"wall s":>7s}  ground bag: frames / vehicle estimates')
    for r in split:
        fs = r['bag_s'] or float('nan')
        frames = r['bag'].get('/camera/image_raw', 0) + r['bag'].get(
            '/camera/image_raw/compressed', 0)
        print(f'{r["row"]:11s} {r["tx"] / 1e3 / fs:15.1f} {r["rx"] / 1e3 / fs:15.1f} '
              f'{r["tx"] / 1e3 / r["wall"]:13.1f} {r["wall"]:7.1f}  frames {frames}, '
              f'/vslam/pose {r["bag"].get("/vslam/pose", 0)}/'
              f'{r["n_vehicle"].get("/vslam/pose", 0)}, /imu/data '
              f'{r["bag"].get("/imu/data", 0)}/{r["n_vehicle"].get("/imu/data", 0)}; UDP '
              f'datagrams dropped for a full receive buffer: ground '
              f'{r["udp"]["ground"].get("RcvbufErrors", 0)} of '
              f'{r["udp"]["ground"].get("InDatagrams", 0)}, vehicle '
              f'{r["udp"]["vehicle"].get("RcvbufErrors", 0)}')
    for r in split:
        if '/vslam/pose' in r:
            print(f'\nestimate latency across the link (row {r["row"]}: ground receive - '
                  'vehicle-local receive of the same sample, wall clock)')
            for topic in ('/vslam/pose', '/imu/data'):
                t = r[topic]
                print(f'  {topic:11s} {t["n"]:5d}/{t["n_vehicle"]:<5d} received  '
                      f'median {t["l50"]:.2f} ms  p99 {t["l99"]:.2f} ms')
    for r in [one] + split:
        for w in r['warnings']:
            print(f'  {r.get("row", "one-host")}: {w}')
        for f in r.get('failures', []):
            print(f'  {r["row"]}: FAILED {f.splitlines()[0]}')
            ok = False
    return ok


def main_flight(args, domain, work):
    rows = args.rows.split(',') if args.rows else list(FLIGHT_ROWS)
    bad = [r for r in rows if r not in FLIGHT_ROWS]
    if bad:
        raise SystemExit(f'--flight rows are {",".join(FLIGHT_ROWS)}, not {bad}')
    if args.onehost_report:
        rep = pathlib.Path(args.onehost_report)
        bag = rep.parent / args.flight / 'bag'
        one = {'report': json.loads(rep.read_text())['experiments'][args.flight],
               'wall': float('nan'), 'warnings': [], 'bag': bag if bag.exists() else None}
    else:
        print(f'one host: scripts/experiment.sh {args.flight}', flush=True)
        one = run_onehost(args.flight, args, domain, work)
    split = []
    for row in rows:
        print(f'split: {row}', flush=True)
        split.append(run_split(row, args.flight, args, domain, work))
    if args.json:
        pathlib.Path(args.json).write_text(json.dumps(
            {'onehost': {k: one[k] for k in ('report', 'wall', 'bag')},
             'split': split}, indent=1, default=str))
    return 0 if print_flight(args.flight, args, one, split) else 1


@contextlib.contextmanager
def _workspace(keep):
    """(a DDS domain of our own, a work folder) for the runs; the folder goes unless `keep`."""
    domain, lock = netns.allocate_domain()
    work = pathlib.Path(tempfile.mkdtemp(prefix='bench_two_hosts_'))
    try:
        yield domain, work
    finally:
        lock.close()
        if not keep:
            shutil.rmtree(work, ignore_errors=True)
        else:
            print(f'logs and bags in {work}')


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--duration', type=float, default=None,
                    help="sim seconds per row (default 10; --flight: the experiment's)")
    ap.add_argument('--rows', help='default estimates,raw,compressed (--flight: '
                    + ','.join(FLIGHT_ROWS) + ')')
    ap.add_argument('--loss', type=float, default=0.0)
    ap.add_argument('--keep', action='store_true', help='keep the logs and bags')
    ap.add_argument('--flight', metavar='NAME', help='fly experiment NAME one-host vs split')
    ap.add_argument('--realtime', action='store_true', help='--flight: realtime, not lockstep')
    ap.add_argument('--tolerance', type=float, default=0.05,
                    help='--flight: largest report-figure difference allowed [deg]')
    ap.add_argument('--onehost-report', metavar='FILE',
                    help='--flight: the one-host report.json to compare with (no run)')
    ap.add_argument('--profile', metavar='XML', help='--flight: a Fast DDS profile instead of '
                    'scripts/fastdds_peers.xml (vehicle.sh/ground.sh: QUAD_PEERS_PROFILE)')
    ap.add_argument('--json', metavar='FILE', help='--flight: write the results here')
    args = ap.parse_args()
    why = netns.missing_requirements()
    if why:
        raise SystemExit(f'bench_two_hosts: {why}')
    if args.flight:
        with _workspace(args.keep) as (domain, work):
            return main_flight(args, domain, work)
    if args.duration is None:
        args.duration = 10.0
    rows = (args.rows or 'estimates,raw,compressed').split(',')
    with _workspace(args.keep) as (domain, work):
        results = [run_row(row, args.duration, domain, work, args.loss) for row in rows]
    print(f'\ntwo hosts over veth, realtime, {args.duration:.0f} s per row, netem loss '
          f'{args.loss:g}%, {os.cpu_count()} CPUs')
    print(f'{"row":11s} {"link tx kB/s":>12s} {"rx kB/s":>8s} | {"topic":11s} {"recv":>11s}'
          f' {"stamp->ground p50/p99 ms":>25s} {"vehicle->ground p50/p99 ms":>27s}')
    for r in results:
        for i, topic in enumerate(('/vslam/pose', '/imu/data')):
            t = r[topic]
            head = (f'{r["row"]:11s} {r["tx"] / 1e3:12.1f} {r["rx"] / 1e3:8.1f}' if i == 0
                    else ' ' * 33)
            print(f'{head} | {topic:11s} {t["n"]:5d}/{t["n_vehicle"]:<5d}'
                  f' {t["p50"]:12.1f} / {t["p99"]:7.1f}   {t["l50"]:12.2f} / {t["l99"]:7.2f}')
        for f in r['failures']:
            print(f'  {r["row"]}: {f.splitlines()[0]}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
