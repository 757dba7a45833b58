"""Vehicle and ground station on two "hosts": two network namespaces joined by a veth pair.

The vehicle namespace (10.77.0.1) runs sim_node + dcm_node + controller_node (camera off);
the ground namespace (10.77.0.2) runs a subscriber (netns.py's probe). Discovery crosses the
link with scripts/fastdds_peers.xml, ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET and
ROS_STATIC_PEERS=<the other address> (README, "Vehicle + ground station (two hosts)").
A second probe in the vehicle namespace is the reference: what it received (over shared
memory) must have crossed the link too, for the reliable topics. The last test runs the
launch-free scripts a user runs on each host: scripts/vehicle.sh and scripts/ground.sh.

Run (as root, in a private network namespace):
    unshare -n bash -c 'ip link set lo up; .venv/bin/python -m pytest -s test/test_two_hosts.py'
"""
import json
import re
import statistics

import netns
import pytest
from quad_sim.bag.info import summary

REASON = netns.missing_requirements()
pytestmark = pytest.mark.skipif(bool(REASON), reason=f'two-host test skipped: {REASON}')

PROFILE = netns.ROOT / 'scripts' / 'fastdds_peers.xml'
SIM_START_NS = 1000 * 1_000_000_000          # sim_node's default start_time
GT_PERIOD_NS = 5_000_000                     # /sim/ground_truth at 200 Hz
TOPICS = [
    '/imu/data_raw:sensor_msgs/msg/Imu:sensor',        # only so the sim counts us
    '/imu/data:sensor_msgs/msg/Imu:sensor+',
    '/controller/status:quad_interfaces/msg/ControllerStatus:latched+',
    '/sim/ground_truth:nav_msgs/msg/Odometry:reliable',
]
NODE_PARAMS = ['-p', 'use_sim_time:=true']
SIM_PARAMS = ['-p', 'camera_enabled:=false', '-p', 'rig:=gimbal',
              '-p', 'scenario_file:=scenario_vision_hold.yaml', '-p', 'seed:=1',
              '-p', 'lockstep_start_wait:=60.0', '-p', 'lockstep_timeout:=2.0',
              '-p', 'start_subscribers:=4']          # dcm, controller, two probes


@pytest.fixture(scope='module')
def domain():
    dom, lock = netns.allocate_domain()
    yield dom
    lock.close()


def run_split_graph(tmp_path, domain, time_mode, duration):
    """Run the vehicle graph for `duration` s of sim time with a probe on each side;
    returns (vehicle-local probe data, ground probe data, sim_node's log tail)."""
    with netns.HostPair(tmp_path / 'logs') as hosts:
        env = {side: netns.ros_env(domain, tmp_path / 'logs', PROFILE,
                                   peer=hosts.addr[other])
               for side, other in (('vehicle', 'ground'), ('ground', 'vehicle'))}
        ros2run = [netns.ROS2RUN]
        hosts.start('vehicle', 'dcm_node',
                    ros2run + ['quad_attitude', 'dcm_node', '--ros-args'] + NODE_PARAMS,
                    env['vehicle'])
        hosts.start('vehicle', 'controller_node',
                    ros2run + ['quad_attitude', 'controller_node', '--ros-args'] + NODE_PARAMS
                    + ['-p', 'attitude_source:=imu', '-p', 'imu_sync_timeout:=0.5'],
                    env['vehicle'])
        out = {'vehicle': tmp_path / 'vehicle.json', 'ground': tmp_path / 'ground.json'}
        probes = {side: hosts.start(side, 'probe', netns.probe_cmd(out[side], TOPICS),
                                    env[side]) for side in out}
        # both probes have matched dcm_node's and controller_node's publishers (the ground
        # one across the link): discovery works; the sim then waits for their /imu/data_raw
        # subscriptions (start_subscribers) before its first tick.
        ok = netns.wait_until(lambda: all(netns.probe_ready(o) for o in out.values()) or
                              any(p.poll() is not None for p in hosts.procs), 90.0)
        assert ok and all(netns.probe_ready(o) for o in out.values()), (
            'no discovery across the link within 90 s: ready '
            + str({side: netns.probe_ready(o) for side, o in out.items()}) + '\n'
            + '\n'.join(f'--- {p.name}\n{p.tail(10)}' for p in hosts.procs))
        sim = hosts.start('vehicle', 'sim_node', ros2run + [
            'quad_sim', 'sim_node', '--ros-args', '-p', f'time_mode:={time_mode}',
            '-p', f'duration:={float(duration)}'] + SIM_PARAMS, env['vehicle'])
        assert netns.wait_until(lambda: sim.poll() is not None, 60.0 + 30.0 * duration), \
            f'sim_node did not finish\n{sim.tail()}'
        assert sim.poll() == 0, sim.tail()
        # the reliable topics' last samples reach the ground within a deadline
        n_gt = int(duration * 1e9 / GT_PERIOD_NS)
        netns.wait_until(lambda: netns.probe_counts(out['ground']).get(
            '/sim/ground_truth', 0) >= n_gt, 30.0)
        for side in out:
            hosts.stop(probes[side])
        udp = hosts.udp_stats('ground')
        sim_log = sim.tail(5) + f'\nground UDP: {udp}'
        hosts.stop_all()
        assert not hosts.failures, '\n---\n'.join(hosts.failures)
    return netns.read_probe(out['vehicle']), netns.read_probe(out['ground']), sim_log


def stamps(rows, since=SIM_START_NS):
    return sorted({s for s, _ in rows if s >= since})


def pct(values, q):
    v = sorted(values)
    return v[min(len(v) - 1, int(round(q * (len(v) - 1))))] if v else float('nan')


def check_reliable(local, ground, duration):
    # /sim/ground_truth: every sample of the run, on the 5 ms grid, none lost on the link
    gt = stamps(ground['/sim/ground_truth'])
    n_gt = int(duration * 1e9 / GT_PERIOD_NS)
    assert len(gt) >= n_gt, f'/sim/ground_truth: {len(gt)} of {n_gt} samples on the ground'
    assert gt[0] == SIM_START_NS
    gaps = [(a, b) for a, b in zip(gt, gt[1:]) if b - a != GT_PERIOD_NS]
    assert not gaps, f'/sim/ground_truth gaps on the ground: {gaps[:5]}'
    # /controller/status (reliable, transient local, depth 1: the latest state): the ground
    # ends on the vehicle's last state; a state the next one replaced before it was
    # repaired on the link may be missing (depth 1), only a few
    st_v, st_g = stamps(local['/controller/status']), stamps(ground['/controller/status'])
    assert len(st_v) >= duration * 5, f'only {len(st_v)} /controller/status on the vehicle'
    assert st_g and st_g[-1] == st_v[-1], 'the ground missed the last /controller/status'
    lost = sorted(set(st_v) - set(st_g))
    assert len(lost) <= 0.05 * len(st_v), \
        f'{len(lost)} of {len(st_v)} /controller/status lost on the link: {lost[:5]}'
    return len(lost)


def test_lockstep_graph_across_link(tmp_path, domain):
    duration = 10.0
    local, ground, sim_log = run_split_graph(tmp_path, domain, 'lockstep', duration)
    lost_status = check_reliable(local, ground, duration)
    # /imu/data is best effort (sensor data): report its loss; nearly all must arrive
    v, g = stamps(local['/imu/data']), stamps(ground['/imu/data'])
    # (dcm_node publishes from its initialisation on, ~0.25 s in; a local best-effort
    # subscriber may miss a few when lockstep runs faster than real time)
    assert len(v) >= duration * 200 * 0.6, f'/imu/data: {len(v)} on the vehicle'
    got = len(set(v) & set(g))
    n_gt = len(stamps(ground['/sim/ground_truth']))
    print(f'\nlockstep {duration:.0f} s: /sim/ground_truth {n_gt}'
          f' /controller/status {len(stamps(ground["/controller/status"]))}'
          f' ({lost_status} superseded states lost)'
          f' /imu/data {got}/{len(v)} on the ground\n{sim_log}')
    assert got >= 0.9 * len(v), f'/imu/data: only {got} of {len(v)} crossed the link'


def test_realtime_latency_across_link(tmp_path, domain):
    """Realtime mode: latency from the sim's publishing of a stamp (netns.publish_times, from
    the vehicle probe's /imu/data_raw over shared memory) to the ground's receipt; the link's
    own share is the ground's receive time minus the vehicle probe's for the same sample."""
    duration = 6.0
    local, ground, _ = run_split_graph(tmp_path, domain, 'realtime', duration)
    check_reliable(local, ground, duration)
    pub = netns.publish_times(local['/imu/data_raw'])
    lines = []
    for topic in ('/imu/data', '/sim/ground_truth', '/controller/status'):
        recv_v = {s: r for s, r in local[topic]}
        e2e = [(r - pub(s)) / 1e6 for s, r in ground[topic] if pub(s) is not None]
        link = [(r - recv_v[s]) / 1e6 for s, r in ground[topic] if s in recv_v]
        assert e2e and link, topic
        lines.append(f'{topic:22s} n={len(e2e):5d}  stamp->ground p50 {pct(e2e, .5):6.2f}'
                     f' p99 {pct(e2e, .99):7.2f} ms   vehicle->ground p50 '
                     f'{pct(link, .5):6.2f} p99 {pct(link, .99):7.2f} ms')
        # generous: a loaded 2-core machine; a working link is a few ms
        assert statistics.median(link) < 100.0, lines[-1]
    print('\nrealtime latency across the veth link:\n' + '\n'.join(lines))


def test_vehicle_and_ground_scripts(tmp_path, domain):
    """scripts/vehicle.sh (vision_hold's nodes + sim, lockstep, --compress --debug-view) in the
    vehicle namespace and scripts/ground.sh (bag_record --images compressed, live_view,
    then evaluate) in the ground one: the vehicle waits for the ground's recorder, the flight
    runs, the ground's bag holds the estimates, the status and JPEG frames, evaluate reports
    the flight, and the ground's live view received the vehicle's topics."""
    duration = 4.0
    with netns.HostPair(tmp_path / 'logs') as hosts:
        env = {side: netns.ros_env(domain, tmp_path / 'logs', PROFILE, peer=hosts.addr[other])
               for side, other in (('vehicle', 'ground'), ('ground', 'vehicle'))}
        scripts = netns.ROOT / 'scripts'
        ground = hosts.start('ground', 'ground.sh', [
            scripts / 'ground.sh', 'vision_hold', '--peer', hosts.addr['vehicle'], '--out',
            tmp_path / 'ground', '--images', 'compressed', '--live-view', '0'], env['ground'])
        vehicle = hosts.start('vehicle', 'vehicle.sh', [
            scripts / 'vehicle.sh', 'vision_hold', '--peer', hosts.addr['ground'], '--out',
            tmp_path / 'vehicle', '--compress', '--debug-view', '--duration', str(duration)],
            env['vehicle'])
        assert netns.wait_until(lambda: vehicle.poll() is not None, 600.0), vehicle.tail()
        assert vehicle.poll() == 0, vehicle.tail()
        log = vehicle.log.read_text()
        assert 'starting anyway' not in log, log        # the recorder was seen in time
        assert hosts.stop(ground, timeout=300.0) == 0, ground.tail()
        assert not hosts.failures, '\n---\n'.join(hosts.failures)
    report = tmp_path / 'ground' / 'report.json'
    assert report.exists(), ground.tail()
    rep = json.loads(report.read_text())['experiments']['vision_hold']
    assert {'vslam', 'dcm'} <= set(rep['estimators'])
    assert abs(rep['duration_s'] - duration) < 0.1, rep['duration_s']
    counts = {t['topic']: t['count'] for t in
              summary(str(tmp_path / 'ground' / 'vision_hold' / 'bag'), verify=False)['topics']}
    for topic in ('/vslam/pose', '/vslam/status', '/controller/status', '/imu/data',
                  '/sim/ground_truth', '/camera/image_raw/compressed'):
        assert counts.get(topic, 0) > 0, (topic, counts)
    assert '/camera/image_raw' not in counts, counts     # raw frames did not cross
    lv = (tmp_path / 'ground' / 'vision_hold' / 'logs' / 'live_view.log').read_text()
    assert re.search(r'ws://0\.0\.0\.0:\d+', lv), lv
    for topic in ('/vslam/pose', '/camera/image_raw/compressed',
                  '/vslam/debug_image/compressed'):
        m = re.search(rf'^\s+{re.escape(topic)} \([^)]*\)\s+(\d+)\s*$', lv, re.M)
        assert m and int(m.group(1)) > 0, (topic, lv[-1500:])
    print(f'\nground bag of a {duration:.0f} s split vision_hold: {counts}')
