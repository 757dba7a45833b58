"""Where the time goes in the whole graph (issue 17): sim_node + dcm_node + vslam_node +
controller_node + bag_record, started by scripts/experiment.sh exactly as an experiment starts
them, in realtime and in lockstep mode, side by side.

Per node, over a steady-state window (sim time warmup .. duration - 0.5 s):
- CPU: utime + stime from /proc/PID/stat at the window's ends, per sim second, per message it
  handles (the unit is named: IMU sample, frame answered, command ...) and its share of the
  graph's CPU. CPU per message does not depend on the machine's load; wall figures do.
- V-SLAM: frames answered (/vslam/status stamps that are published frame stamps) of those
  published (camera rate x window), image -> /vslam/pose latency (the pose's DDS reception
  time at this process minus the image's DDS source time, i.e. its publish time: median, p99),
  the same to the pose's publish (its source time: without this observer's own scheduling
  delay) and the node's own processing_time_ms.
- lockstep: real-time factor (sim s / wall s of the window), wall ms per IMU sample, the
  answers the sim waits for per IMU sample (/motors/command, /vslam/status), and the hops of
  one IMU round trip (publish of /imu/data_raw -> /imu/data -> /motors/command -> next sample)
  from the DDS source timestamps.
The observer is this process: best-effort raw subscriptions (no deserialisation, it cannot
slow a reliable writer) to /camera/image_raw, /vslam/pose and /vslam/status (and with --hops
/clock, /imu/data, /motors/command); its own CPU is printed as `bench probe`.

--profile: py-spy (`pip install --target /tmp/pyspy py-spy`, or on PATH, or --py-spy PATH)
samples vslam_node and sim_node (--profile-nodes) over the window of a separate run (it costs
CPU) and prints where their CPU goes: top functions by own and by inclusive samples, and
buckets (feed_frame, rendering, (de)serialisation and publish, executor, ...).

Run it in a private network namespace (--netns does that: unshare -n, lo up):
    source scripts/env.sh
    python bench/bench_graph.py --netns [--mode realtime|lockstep|both] [--duration 20]
        [--load N] [--taskset CPUS] [--fastdds FILE] [--env KEY=VALUE] [--profile] [--eval]
Every process it starts (experiment.sh, which stops its nodes by PID, and the --load busy
loops) it stops by PID, also on Ctrl-C. Writes out/bench/bench_graph.json (--json).
"""
import argparse
import collections
import json
import os
import pathlib
import random
import shutil
import signal
import struct
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
CLK_TCK = os.sysconf('SC_CLK_TCK')
NODES = ('sim_node', 'dcm_node', 'vslam_node', 'controller_node', 'bag_record')
# the message each node's CPU is divided by (the probe's topic counting it)
# (V-SLAM: per /vslam/status; the others per IMU sample: every 1/IMU_HZ of sim time)
UNIT = {'sim_node': 'IMU sample', 'dcm_node': 'IMU sample', 'vslam_node': 'frame answered',
        'controller_node': 'IMU sample', 'bag_record': 'IMU sample'}
TOPICS = ('/camera/image_raw', '/vslam/pose', '/vslam/status')
HOP_TOPICS = ('/clock', '/imu/data', '/motors/command')
CAMERA_HZ = 60.0
IMU_HZ = 200.0


# -- processes --------------------------------------------------------------------------------
def children(pid):
    out = []
    try:
        for tid in os.listdir(f'/proc/{pid}/task'):
            with open(f'/proc/{pid}/task/{tid}/children') as f:
                out += [int(c) for c in f.read().split()]
    except OSError:
        pass
    return out


def descendants(pid):
    seen, todo = [], [pid]
    while todo:
        for c in children(todo.pop()):
            if c not in seen:
                seen.append(c)
                todo.append(c)
    return seen


def node_name(pid):
    try:
        with open(f'/proc/{pid}/cmdline', 'rb') as f:
            args = f.read().split(b'\0')
    except OSError:
        return None
    for a in args[:3]:
        base = os.path.basename(a.decode(errors='replace'))
        if base in NODES:
            return base
    return None


def cpu_s(pid):
    """utime + stime of a process [s], None once it has gone."""
    try:
        with open(f'/proc/{pid}/stat') as f:
            fields = f.read().rsplit(')', 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def stop_pid(proc, sig=signal.SIGINT, wait=15.0):
    """Stop one process we started, by its PID: sig, then SIGKILL after `wait` s."""
    if proc is None or proc.poll() is not None:
        return
    try:
        os.kill(proc.pid, sig)
        proc.wait(wait)
    except subprocess.TimeoutExpired:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(5)
    except ProcessLookupError:
        pass


def loadavg():
    with open('/proc/loadavg') as f:
        return ' '.join(f.read().split()[:3])


# -- the observer -----------------------------------------------------------------------------
class Probe:
    """Raw best-effort subscriptions; per topic: stamp ns -> (source ns, received ns)."""

    def __init__(self, domain, hops=False):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        self.rclpy = rclpy
        self.ctx = rclpy.context.Context()
        rclpy.init(context=self.ctx, domain_id=domain)
        self.node = rclpy.create_node('bench_graph_probe', context=self.ctx)
        qos = QoSProfile(depth=200, reliability=ReliabilityPolicy.BEST_EFFORT,
                         history=HistoryPolicy.KEEP_LAST)
        self.topics = TOPICS + (HOP_TOPICS if hops else ())
        self.seen = {t: {} for t in TOPICS + HOP_TOPICS}
        self.status_raw = []       # (stamp ns, raw) of /vslam/status, decoded afterwards
        self.last_image = None
        self.lock = threading.Lock()
        from builtin_interfaces.msg import Time  # noqa: F401  (only to load the types)
        from geometry_msgs.msg import PoseStamped
        from quad_interfaces.msg import MotorCommand, VslamStatus
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import Image, Imu
        types = {'/clock': Clock, '/imu/data': Imu, '/motors/command': MotorCommand,
                 '/camera/image_raw': Image, '/vslam/pose': PoseStamped,
                 '/vslam/status': VslamStatus}
        for topic in self.topics:
            self.node.create_subscription(types[topic], topic, self._cb(topic), qos, raw=True)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _cb(self, topic):
        table = self.seen[topic]

        def cb(raw, info):
            sec, nsec = struct.unpack_from('<iI', raw, 4)   # CDR LE: header.stamp first
            ns = sec * 1_000_000_000 + nsec
            with self.lock:
                if ns not in table:
                    table[ns] = (info['source_timestamp'], info['received_timestamp'])
                if topic == '/camera/image_raw':
                    self.last_image = ns
                elif topic == '/vslam/status':
                    self.status_raw.append((ns, bytes(raw)))
        return cb

    def _spin(self):
        while self.ctx.ok():
            try:
                self.executor.spin_once(timeout_sec=0.1)
            except Exception:
                if self.ctx.ok():
                    raise

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.ctx)
        self.thread.join(2.0)


# -- one run ----------------------------------------------------------------------------------
def start_load(n):
    return [subprocess.Popen([sys.executable, '-c', 'while True: pass'],
                             stdin=subprocess.DEVNULL) for _ in range(n)]


def run_graph(args, mode, domain, out_dir, profile=False):
    """One experiment.sh run with the observer; returns the figures (and the profile)."""
    args.mode_now = mode
    env = dict(os.environ, QUAD_DOMAIN_ID=str(domain), ROS_DOMAIN_ID=str(domain),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    for kv in args.env:
        k, _, v = kv.partition('=')
        env[k] = v
    if args.fastdds:
        env['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(pathlib.Path(args.fastdds).resolve())
    cmd = [str(ROOT / 'scripts' / 'experiment.sh'), args.experiment, '--out', str(out_dir),
           '--duration', str(args.duration)]
    if mode == 'realtime':
        cmd.append('--realtime')
    if not (args.eval and mode == 'lockstep'):
        cmd.append('--no-eval')
    if args.taskset:
        cmd = ['taskset', '-c', args.taskset] + cmd
    probe = Probe(domain, args.hops)
    loads, exp, spies = [], None, []
    res = {'mode': mode, 'profile_run': profile, 'load_before': loadavg(), 'env': args.env,
           'fastdds': env.get('FASTRTPS_DEFAULT_PROFILES_FILE'), 'taskset': args.taskset,
           'load_procs': args.load}
    try:
        loads = start_load(args.load)
        exp = subprocess.Popen(cmd, env=env, stdin=subprocess.DEVNULL,
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                               start_new_session=True, text=True)
        exp_out = []
        threading.Thread(target=lambda: exp_out.extend(exp.stdout), daemon=True).start()
        pids = {}
        start_ns = None
        a = b = None        # window snapshots: (wall ns, {node: cpu s}, os.times())
        last = None         # the newest snapshot with every node alive: the window's end if
        #                     the observer lags behind the end of the run
        deadline = time.monotonic() + 120 + 20 * args.duration
        while exp.poll() is None and time.monotonic() < deadline:
            for c in descendants(exp.pid):
                name = node_name(c)
                if name and name not in pids:
                    pids[name] = c
            with probe.lock:
                clk = probe.last_image
            if clk is not None and start_ns is None:
                # the sim starts on a whole second (start_time, default 1000 s): the window
                # is relative to it even if the first frames went by before we matched
                start_ns = clk // 1_000_000_000 * 1_000_000_000
            if a is not None and b is None:
                snap = (time.time_ns(), {n: cpu_s(p) for n, p in pids.items()}, os.times())
                if all(v is not None for v in snap[1].values()):
                    last = snap
            if clk is not None:
                t = (clk - start_ns) * 1e-9
                if a is None and t >= args.warmup:
                    a = (time.time_ns(), {n: cpu_s(p) for n, p in pids.items()}, os.times())
                    if profile:
                        spies = start_spies(args, pids, out_dir)
                elif a is not None and b is None and t >= args.duration - 0.5:
                    b = last
                    for s in spies:
                        stop_pid(s[1], signal.SIGINT, 20)
            time.sleep(0.02)
        if b is None and last is not None and last[0] > a[0] + 1e9:
            b = last        # the observer lagged: the last moment every node was alive
        if exp.poll() is None:
            raise RuntimeError('experiment.sh did not end in time')
        time.sleep(0.3)
        res['load_after'] = loadavg()
        res['experiment_rc'] = exp.returncode
        res['experiment_output'] = ''.join(exp_out)[-3000:]
        if a is None or b is None:
            raise RuntimeError('the window was not reached:\n' + res['experiment_output'])
        res.update(figures(args, probe, pids, start_ns, a, b, out_dir))
        if profile:
            res['profile'] = {name: parse_collapsed(path) for name, path in
                              ((s[0], s[2]) for s in spies) if os.path.exists(path)}
        return res
    finally:
        for s in spies:
            stop_pid(s[1], signal.SIGINT, 20)
        stop_pid(exp, signal.SIGINT, 30)    # experiment.sh's trap stops its nodes by PID
        for p in loads:
            stop_pid(p, signal.SIGKILL, 5)
        probe.close()


def figures(args, probe, pids, start_ns, a, b, out_dir):
    with probe.lock:
        seen = {t: dict(v) for t, v in probe.seen.items()}
        status_raw = list(probe.status_raw)
    # the window in sim time: the last frame published before each snapshot (by its DDS
    # source time: the observer's own lag does not count)
    clock = sorted((src, s) for s, (src, _) in seen['/camera/image_raw'].items())
    src = np.array([c[0] for c in clock])
    sim_a = clock[max(0, int(np.searchsorted(src, a[0], 'right')) - 1)][1]
    sim_b = clock[max(0, int(np.searchsorted(src, b[0], 'right')) - 1)][1]
    sim_s = (sim_b - sim_a) * 1e-9
    wall_s = (b[0] - a[0]) * 1e-9

    def in_window(topic):
        return {s: v for s, v in seen[topic].items() if sim_a < s <= sim_b}

    counts = {t: len(in_window(t)) for t in TOPICS + HOP_TOPICS}
    imu_samples = int(round(sim_s * IMU_HZ))
    nodes = {}
    for name in NODES:
        if name not in pids or a[1].get(name) is None or b[1].get(name) is None:
            continue
        cpu = b[1][name] - a[1][name]
        unit = UNIT[name]
        n = counts['/vslam/status'] if name == 'vslam_node' else imu_samples
        nodes[name] = {'pid': pids[name], 'cpu_s': cpu, 'cpu_ms_per_sim_s': 1e3 * cpu / sim_s,
                       'cpu_pct_of_wall': 100 * cpu / wall_s, 'unit': unit, 'msgs': n,
                       'cpu_ms_per_msg': 1e3 * cpu / n if n else None}
    pa, pb = a[2], b[2]
    probe_cpu = (pb.user - pa.user) + (pb.system - pa.system)
    total = sum(v['cpu_s'] for v in nodes.values())
    for v in nodes.values():
        v['share_pct'] = 100 * v['cpu_s'] / total if total else None
    # frames: published = the camera's grid in the window (stamps compared to 10 us: the sim's
    # tick clock floors to the ns)
    img = in_window('/camera/image_raw')
    stat = in_window('/vslam/status')
    pose = in_window('/vslam/pose')
    anchor = min(seen['/camera/image_raw'])
    key = round
    k0 = int(np.ceil((sim_a - anchor) * CAMERA_HZ / 1e9 + 1e-6))
    k1 = int(np.floor((sim_b - anchor) * CAMERA_HZ / 1e9 + 1e-6))
    published = {key((anchor + k * 1e9 / CAMERA_HZ) / 1e4) for k in range(k0, k1 + 1)}
    answered = published & {key(s / 1e4) for s in stat}
    lat = [(pose[s][1] - img[s][0]) * 1e-6 for s in pose if s in img]
    # the same to the pose's publish (its DDS source time, stamped in vslam_node): what the
    # graph takes, without this observer's own wait to be scheduled (a CPU-bound process
    # beside delays the observer as much as any other normal-priority subscriber)
    lat_src = [(pose[s][0] - img[s][0]) * 1e-6 for s in pose if s in img]
    lat_status = [(stat[s][0] - img[s][0]) * 1e-6 for s in stat if s in img]
    from quad_interfaces.msg import VslamStatus
    from rclpy.serialization import deserialize_message
    proc = [deserialize_message(r, VslamStatus).processing_time_ms
            for s, r in status_raw if sim_a < s <= sim_b]
    vs = {'published': len(published),
          'seen_by_probe': len(published & {key(s / 1e4) for s in img}),
          'answered': len(answered),
          'answered_pct': 100.0 * len(answered) / len(published) if published else None,
          'latency_ms_median': pct(lat, 50), 'latency_ms_p99': pct(lat, 99),
          'latency_n': len(lat), 'status_src_ms_median': pct(lat_status, 50),
          'pose_src_ms_median': pct(lat_src, 50), 'pose_src_ms_p99': pct(lat_src, 99),
          'processing_ms_median': pct(proc, 50), 'processing_ms_p99': pct(proc, 99)}
    # the IMU round trip, hop by hop (DDS source timestamps of the same stamp)
    clk, imu, cmd = in_window('/clock'), in_window('/imu/data'), in_window('/motors/command')
    step = int(round(1e9 / IMU_HZ))
    hop_dcm = [(imu[s][0] - clk[s][0]) * 1e-6 for s in imu if s in clk]
    hop_ctl = [(cmd[s][0] - imu[s][0]) * 1e-6 for s in cmd if s in imu]
    hop_sim = [(clk[s + step][0] - cmd[s][0]) * 1e-6 for s in cmd if s + step in clk]
    waits_cmd = None
    if args.mode_now == 'lockstep':
        import yaml
        cfg = yaml.safe_load(open(ROOT / 'experiments' / f'{args.experiment}.yaml'))
        sim_p = cfg.get('/sim_node', {}).get('ros__parameters', {})
        waits_cmd = 1.0 if sim_p.get('lockstep_wait_command', True) else 0.0
    rt = {'hops_measured': bool(args.hops), 'imu_samples': imu_samples,
          'wall_ms_per_imu': 1e3 * wall_s / imu_samples if imu_samples else None,
          'commands_per_imu': counts['/motors/command'] / imu_samples if args.hops else None,
          'status_per_imu': counts['/vslam/status'] / imu_samples if imu_samples else None,
          'lockstep_waits_per_imu': (waits_cmd + counts['/vslam/status'] / imu_samples
                                     if waits_cmd is not None and imu_samples else None),
          'hop_ms_median': {'sim->dcm': pct(hop_dcm, 50), 'dcm->controller': pct(hop_ctl, 50),
                            'controller->sim next sample': pct(hop_sim, 50)}}
    sim_log = ''
    log = out_dir / args.experiment / 'logs' / 'sim_node.log'
    if log.exists():
        sim_log = [ln for ln in log.read_text().splitlines() if 'duration' in ln][-1:]
    return {'window_sim_s': sim_s, 'window_wall_s': wall_s, 'rtf': sim_s / wall_s,
            'nodes': nodes, 'total_cpu_s': total, 'graph_cpu_ms_per_sim_s': 1e3 * total / sim_s,
            'probe_cpu_ms_per_sim_s': 1e3 * probe_cpu / sim_s, 'vslam': vs,
            'round_trip': rt, 'counts': counts, 'sim_log': sim_log}


def pct(xs, q):
    return float(np.percentile(xs, q)) if len(xs) else None


# -- profile (py-spy) -------------------------------------------------------------------------
def py_spy(args):
    for cand in (args.py_spy, shutil.which('py-spy'), '/tmp/pyspy/bin/py-spy'):
        if cand and os.access(cand, os.X_OK):
            return cand
    return None


def start_spies(args, pids, out_dir):
    exe = py_spy(args)
    if exe is None:
        print('bench_graph: py-spy not found (pip install --target /tmp/pyspy py-spy); '
              'no profile', file=sys.stderr)
        return []
    spies = []
    for name in args.profile_nodes.split(','):
        if name not in pids:
            continue
        path = str(out_dir / f'profile_{name}.txt')
        cmd = [exe, 'record', '--pid', str(pids[name]), '--format', 'raw', '--output', path,
               '--rate', '200', '--threads']
        # --native (C frames) needs the process paused per sample; else py-spy reads it live
        cmd.append('--native' if args.native else '--nonblocking')
        log = open(out_dir / f'py-spy_{name}.log', 'w')
        spies.append((name, subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT,
                                             stdin=subprocess.DEVNULL), path))
    return spies


BUCKETS = (   # first match from the leaf up names a sample's bucket
    ('feed_frame (V-SLAM core)', ('feed_frame',)),
    ('render_frame (camera)', ('render_frame',)),
    ('physics step', ('step (quad_sim/simulator', 'step (quad_sim/dynamics')),
    ('image -> numpy / msg build', ('image_to_mono8', 'image_msg', 'camera_info_msg')),
    ('publish (serialise + DDS write)', ('publish (rclpy',)),
    ('take (DDS read + deserialise)', ('_take', 'take_message', 'take (rclpy')),
    ('executor (wait set, dispatch)', ('rclpy/executors.py',)),
    ('other node code', ('quad_',)),
)


def parse_collapsed(path):
    """py-spy raw output ('frame;frame;... count' per line) -> top functions and buckets."""
    own, incl, buckets = collections.Counter(), collections.Counter(), collections.Counter()
    total = 0
    with open(path) as f:
        for line in f:
            stack, _, n = line.rstrip('\n').rpartition(' ')
            if not stack or not n.isdigit():
                continue
            n = int(n)
            frames = [fr for fr in stack.split(';') if not fr.startswith(('thread', 'process'))]
            if not frames:
                continue
            total += n
            own[short(frames[-1])] += n
            for fr in set(short(x) for x in frames):
                incl[fr] += n
            name = 'other'
            for bucket, keys in BUCKETS:
                if any(k in fr for fr in frames for k in keys):
                    name = bucket
                    break
            buckets[name] += n
    return {'samples': total, 'own': own.most_common(15), 'inclusive': incl.most_common(25),
            'buckets': buckets.most_common()}


def short(frame):
    """'func (path/to/pkg/mod.py:12)' -> 'func (pkg/mod.py)'."""
    if ' (' not in frame:
        return frame
    func, loc = frame.split(' (', 1)
    loc = loc.rstrip(')').rsplit(':', 1)[0]
    parts = loc.split('/')
    return f'{func} ({"/".join(parts[-2:])})'


# -- report -----------------------------------------------------------------------------------
def fmt(v, f='{:.2f}'):
    return '—' if v is None else f.format(v)


def print_table(runs):
    cols = [r['mode'] for r in runs]
    w = 26
    print('\n' + ' ' * 34 + ''.join(f'{c:>{w}}' for c in cols))

    def row(label, vals):
        print(f'{label:<34}' + ''.join(f'{v:>{w}}' for v in vals))

    row('load average before / after', [f"{r['load_before'].split()[0]} / "
                                        f"{r['load_after'].split()[0]}" for r in runs])
    row('window sim s / wall s', [f"{r['window_sim_s']:.1f} / {r['window_wall_s']:.1f}"
                                  for r in runs])
    row('real-time factor', [fmt(r['rtf']) for r in runs])
    print('CPU ms per message (unit) | share of the graph CPU')
    for name in NODES:
        vals = []
        for r in runs:
            v = r['nodes'].get(name)
            vals.append('—' if v is None else
                        f"{fmt(v['cpu_ms_per_msg'], '{:.3f}')} | {v['share_pct']:.0f} %")
        unit = next((r['nodes'][name]['unit'] for r in runs if name in r['nodes']), '')
        row(f'  {name} (/{unit})', vals)
    print('CPU ms per sim second')
    for name in NODES:
        row(f'  {name}', [fmt(r['nodes'].get(name, {}).get('cpu_ms_per_sim_s'), '{:.0f}')
                          for r in runs])
    row('  graph total', [f"{r['graph_cpu_ms_per_sim_s']:.0f}" for r in runs])
    row('  bench probe (observer)', [f"{r['probe_cpu_ms_per_sim_s']:.0f}" for r in runs])
    print('V-SLAM')
    row('  frames answered / published', [f"{r['vslam']['answered']} / "
                                          f"{r['vslam']['published']} "
                                          f"({fmt(r['vslam']['answered_pct'], '{:.1f}')} %)"
                                          for r in runs])
    row('  image -> pose ms median / p99', [f"{fmt(r['vslam']['latency_ms_median'])} / "
                                            f"{fmt(r['vslam']['latency_ms_p99'])}"
                                            for r in runs])
    row('  image -> pose published, median / p99', [
        f"{fmt(r['vslam'].get('pose_src_ms_median'))} / {fmt(r['vslam'].get('pose_src_ms_p99'))}"
        for r in runs])
    row('  processing ms median / p99', [f"{fmt(r['vslam']['processing_ms_median'])} / "
                                         f"{fmt(r['vslam']['processing_ms_p99'])}"
                                         for r in runs])
    print('IMU round trip')
    row('  wall ms per IMU sample', [fmt(r['round_trip']['wall_ms_per_imu'], '{:.2f}')
                                     for r in runs])
    row('  lockstep waits per IMU sample', [fmt(r['round_trip']['lockstep_waits_per_imu'])
                                            for r in runs])
    if any(r['round_trip']['hops_measured'] for r in runs):
        row('  commands per IMU sample', [fmt(r['round_trip']['commands_per_imu'])
                                          for r in runs])
        for hop in ('sim->dcm', 'dcm->controller', 'controller->sim next sample'):
            row(f'  hop ms median {hop}', [fmt(r['round_trip']['hop_ms_median'][hop])
                                           for r in runs])
    for r in runs:
        if r['sim_log']:
            print(f"{r['mode']}: {r['sim_log'][0].split(']: ')[-1]}")
        if r.get('experiment_rc'):
            print(f"{r['mode']}: experiment.sh exited {r['experiment_rc']}")


def print_profile(run):
    for name, p in run.get('profile', {}).items():
        n = p['samples'] or 1
        print(f"\nprofile of {name} ({p['samples']} samples at 200 Hz over the window, "
              f"{run['mode']}; % of the node's busy samples)")
        print('  buckets: ' + ', '.join(f'{b} {100 * c / n:.0f} %' for b, c in p['buckets']))
        print('  own time:')
        for fr, c in p['own'][:12]:
            print(f'    {100 * c / n:5.1f} %  {fr}')
        print('  inclusive:')
        for fr, c in p['inclusive'][:18]:
            print(f'    {100 * c / n:5.1f} %  {fr}')


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--experiment', default='vision_hold',
                    help='experiments/NAME (vision_hold: sim + dcm + vslam + controller)')
    ap.add_argument('--duration', type=float, default=20.0, help='sim seconds per run')
    ap.add_argument('--warmup', type=float, default=3.0, help='sim seconds before the window')
    ap.add_argument('--mode', choices=('realtime', 'lockstep', 'both'), default='both')
    ap.add_argument('--load', type=int, default=0, help='CPU-bound busy processes beside')
    ap.add_argument('--taskset', default='', help='run the graph under taskset -c CPUS')
    ap.add_argument('--fastdds', default='', help="Fast DDS profile (default: env.sh's)")
    ap.add_argument('--hops', action='store_true', help='also observe /clock, /imu/data and '
                    '/motors/command: the IMU round trip hop by hop (costs the probe CPU)')
    ap.add_argument('--env', action='append', default=[], metavar='KEY=VALUE',
                    help='extra environment of the graph (repeatable)')
    ap.add_argument('--profile', action='store_true', help='py-spy runs after the figures')
    ap.add_argument('--profile-only', action='store_true', help='only the py-spy runs')
    ap.add_argument('--profile-nodes', default='vslam_node,sim_node')
    ap.add_argument('--native', action='store_true', help='py-spy --native (C frames)')
    ap.add_argument('--py-spy', default='', help='path of the py-spy executable')
    ap.add_argument('--eval', action='store_true', help='evaluate the lockstep run (report.json)')
    ap.add_argument('--domain', type=int, default=0, help='ROS domain (default 80-99 random)')
    ap.add_argument('--netns', action='store_true', help='re-run inside unshare -n (root)')
    ap.add_argument('--out', default=str(ROOT / 'out' / 'bench' / 'graph'))
    ap.add_argument('--json', default=str(ROOT / 'out' / 'bench' / 'bench_graph.json'))
    args = ap.parse_args()
    if args.netns and not os.environ.get('BENCH_GRAPH_NETNS'):
        os.environ['BENCH_GRAPH_NETNS'] = '1'
        os.execvp('unshare', ['unshare', '-n', 'bash', '-c',
                              'ip link set lo up && exec "$0" "$@"', sys.executable,
                              *sys.argv])
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    modes = ('realtime', 'lockstep') if args.mode == 'both' else (args.mode,)
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    domain = args.domain or random.randint(80, 99)
    runs, profiles = [], []
    for i, mode in enumerate(modes):
        if not args.profile_only:
            d = out / mode
            print(f'bench_graph: {mode}, {args.experiment} {args.duration:g} s, domain {domain}, '
                  f'load {args.load}, taskset {args.taskset or "-"}, load average {loadavg()}',
                  flush=True)
            runs.append(run_graph(args, mode, domain, d))
        if args.profile or args.profile_only:
            d = pathlib.Path(tempfile.mkdtemp(prefix=f'profile_{mode}_', dir=out))
            print(f'bench_graph: {mode} with py-spy, load average {loadavg()}', flush=True)
            profiles.append(run_graph(args, mode, domain, d, profile=True))
    if runs:
        print_table(runs)
    for p in profiles:
        print_profile(p)
    if profiles and not runs:
        print_table(profiles)
    pathlib.Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    with open(args.json, 'w') as f:
        json.dump({'args': vars(args), 'runs': runs, 'profiles': profiles}, f, indent=1)
    print(f'\nwrote {args.json}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
