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
"""
import argparse
import os
import pathlib
import shutil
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


def has_image_compress():
    try:
        import subprocess
        r = subprocess.run([netns.ROS2RUN, 'quad_vslam', 'image_compress', '--help'],
                           capture_output=True, timeout=1, text=True)
        return 'no executable' not in r.stderr and 'not found' not in r.stderr
    except subprocess.TimeoutExpired:
        return True            # it started (a node): the executable exists
    except OSError:
        return False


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


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--duration', type=float, default=10.0)
    ap.add_argument('--rows', default='estimates,raw,compressed')
    ap.add_argument('--loss', type=float, default=0.0)
    ap.add_argument('--keep', action='store_true', help='keep the logs and bags')
    args = ap.parse_args()
    why = netns.missing_requirements()
    if why:
        raise SystemExit(f'bench_two_hosts: {why}')
    rows = args.rows.split(',')
    if 'compressed' in rows and not has_image_compress():
        # TODO: the "compressed" row needs quad_vslam's image_compress executable
        print('no `quad_vslam image_compress` here: skipping the "compressed" row')
        rows.remove('compressed')
    domain, lock = netns.allocate_domain()
    work = pathlib.Path(tempfile.mkdtemp(prefix='bench_two_hosts_'))
    results = []
    try:
        for row in rows:
            results.append(run_row(row, args.duration, domain, work, args.loss))
    finally:
        lock.close()
        if not args.keep:
            shutil.rmtree(work, ignore_errors=True)
        else:
            print(f'logs and bags in {work}')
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
