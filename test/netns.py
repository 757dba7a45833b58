"""Two network namespaces joined by a veth pair ("two hosts"), and a topic probe.

Used by test/test_two_hosts.py and bench/bench_two_hosts.py. Needs root, `ip`, `unshare` and
`nsenter`. Each "host" is a network + mount namespace (its own tmpfs on /dev/shm, as
two hosts have) anchored by a `sleep` started with `unshare --net --mount`; the veth
pair is created inside the first one (the caller's own namespace is never touched) and
both ends go away with the anchors. Every process is stopped by its PID (process group).

    with HostPair(tmp_path) as hosts:
        p = hosts.start('vehicle', ['scripts/ros2run', 'quad_sim', 'sim_node'], env)
        ...
        hosts.link_bytes()      # {'tx': .., 'rx': ..} of the vehicle's veth end

The probe (``python test/netns.py probe --out f.json TOPIC:TYPE:QOS ...``) subscribes to
topics and records, per message, its header stamp and the wall time (CLOCK_REALTIME, which
network namespaces share) it arrived; it writes ``<out>.ready`` once every topic marked
``+`` has a matched publisher, ``<out>.counts`` (messages per topic) every 0.2 s, and the
JSON when SIGINT/SIGTERM stops it.
"""
import json
import os
import pathlib
import re
import shutil
import signal
import subprocess
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
ROS2RUN = str(ROOT / 'scripts' / 'ros2run')


def missing_requirements():
    """Why two namespaces cannot be built here ('' when they can)."""
    if os.geteuid() != 0:
        return 'needs root (network namespaces and a veth pair)'
    for tool in ('ip', 'unshare', 'nsenter', 'mount', 'hostname'):
        if shutil.which(tool) is None:
            return f'no `{tool}` on PATH'
    try:
        subprocess.run(['unshare', '--net', '--mount', '--', 'true'], check=True, timeout=10,
                       capture_output=True)
    except (subprocess.SubprocessError, OSError) as e:
        return f'`unshare --net --mount` fails here: {e}'
    return ''


def allocate_domain():
    """(domain id, open lock file) from the test harness's pool: ours while the lock is held."""
    from harness import _allocate_domain
    return _allocate_domain()


def kill_hung_group(pgid, wait=3.0):
    """SIGABRT, then SIGKILL, a process group that did not stop: with PYTHONFAULTHANDLER set
    (ros_env, harness.Graph) each Python process in it first writes every thread's traceback
    to its log, so the failure says where it hung."""
    for sig in (signal.SIGABRT, signal.SIGKILL):
        try:
            os.killpg(pgid, sig)
        except ProcessLookupError:
            return
        deadline = time.monotonic() + wait
        while time.monotonic() < deadline:
            try:
                os.killpg(pgid, 0)
            except ProcessLookupError:
                return
            time.sleep(0.05)


def ros_env(domain, log_dir, profile, peer=None, **extra):
    """Environment of a ROS process on one 'host': discovery through `profile` (a Fast DDS
    XML file) and, if given, the other host's address as a static peer."""
    env = dict(os.environ)
    env.pop('ROS_STATIC_PEERS', None)
    env.update({
        'ROS_DOMAIN_ID': str(domain),
        'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET',
        'ROS_LOG_DIR': str(log_dir),
        'FASTRTPS_DEFAULT_PROFILES_FILE': str(profile),
        'PYTHONUNBUFFERED': '1',
        'PYTHONFAULTHANDLER': '1',
        'RCUTILS_COLORIZED_OUTPUT': '0',
    })
    if peer:
        env['ROS_STATIC_PEERS'] = peer
    env.update({k: str(v) for k, v in extra.items()})
    return env


def _netns(pid):
    return os.readlink(f'/proc/{pid}/ns/net')


def wait_until(pred, timeout, period=0.05):
    from harness import wait_until as harness_wait_until
    return harness_wait_until(pred, timeout, period)


TEARDOWN_HUNG_EXIT = 1      # faulthandler's exit code (quad_common.node.run's watchdog)


def teardown_hung(code, output):
    """Whether a process ended through quad_common.node.run's teardown watchdog: rclpy's
    Node.destroy_node hung after a clean stop and faulthandler ended it (its 'Timeout' dump,
    with the stack in destroy_node). Anything else (another code, a hang elsewhere) is not."""
    dump = _teardown_dump(output)
    return code == TEARDOWN_HUNG_EXIT and dump is not None and 'in destroy_node' in dump


def _teardown_dump(output):
    m = re.search(r'^Timeout \(\d+:\d\d:\d\d(\.\d+)?\)!$', output, re.M)
    return None if m is None else output[m.end():]


def reported_teardown_hung(name, code, output):
    """If the process ended through the teardown watchdog (teardown_hung), a pytest warning
    with the hung stack (visible in the summary, not a failure) and True. `output` returns the
    process's output; it is read only for the watchdog's exit code."""
    if code != TEARDOWN_HUNG_EXIT:
        return False
    text = output()
    if not teardown_hung(code, text):
        return False
    import warnings
    warnings.warn(f'{name}: rclpy teardown (Node.destroy_node) hung after SIGINT; ended by '
                  f'its teardown watchdog:{_teardown_dump(text)[:3000]}', RuntimeWarning,
                  stacklevel=3)
    return True


class Proc:
    def __init__(self, name, popen, log):
        self.name, self.popen, self.log = name, popen, log

    @property
    def pid(self):
        return self.popen.pid

    def poll(self):
        return self.popen.poll()

    def tail(self, n=30):
        try:
            return '\n'.join(self.log.read_text(errors='replace').splitlines()[-n:])
        except FileNotFoundError:
            return ''


class HostPair:
    """Namespaces 'vehicle' (addr_v) and 'ground' (addr_g) on one /24 over a veth pair."""

    def __init__(self, log_dir, addr_v='10.77.0.1', addr_g='10.77.0.2',
                 dev_v='veth_veh', dev_g='veth_gnd'):
        self.log_dir = pathlib.Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.addr = {'vehicle': addr_v, 'ground': addr_g}
        self.dev = {'vehicle': dev_v, 'ground': dev_g}
        self.anchor = {}
        self.procs = []
        self.failures = []

    # -- namespaces -------------------------------------------------------------------------
    def __enter__(self):
        try:
            own = _netns(os.getpid())
            for side in ('vehicle', 'ground'):
                p = subprocess.Popen(['unshare', '--net', '--mount', '--uts',
                                      '--propagation', 'private', '--', 'sleep', '100000'],
                                     stdin=subprocess.DEVNULL, start_new_session=True)
                self.anchor[side] = p
                if not wait_until(lambda: _netns(p.pid) != own, 10.0, 0.01):
                    raise RuntimeError('unshare --net did not create a namespace')
            g = self.anchor['ground'].pid
            self.ns_run('vehicle', ['ip', 'link', 'add', self.dev['vehicle'], 'type', 'veth',
                                    'peer', 'name', self.dev['ground'], 'netns', str(g)])
            for side in ('vehicle', 'ground'):
                # a /dev/shm of its own: Fast DDS's shared-memory ports are named by
                # domain and participant id, which each namespace allocates by itself, so
                # two "hosts" on one /dev/shm collide (discovery then fails at random)
                if os.environ.get('QUAD_NETNS_SHARED_SHM') != '1':
                    self.ns_run(side, ['mount', '-t', 'tmpfs', '-o', 'size=1g,mode=1777',
                                       'tmpfs', '/dev/shm'])
                if os.environ.get('QUAD_NETNS_SHARED_UTS') != '1':
                    self.ns_run(side, ['hostname', f'quad-{side}'])
                self.ns_run(side, ['ip', 'link', 'set', 'lo', 'up'])
                self.ns_run(side, ['ip', 'addr', 'add', self.addr[side] + '/24',
                                   'dev', self.dev[side]])
                self.ns_run(side, ['ip', 'link', 'set', self.dev[side], 'up'])
            # Fast DDS lists the interfaces once, when a participant is created: one created
            # before its veth end is running advertises only 127.0.0.1 and shared memory,
            # and the other host can never answer it (discovery then works one way only)
            for side in ('vehicle', 'ground'):
                if not wait_until(lambda: self._link_up(side), 20.0):
                    raise RuntimeError(f'{self.dev[side]} did not come up:\n' + self.ns_run(
                        side, ['ip', 'addr', 'show', 'dev', self.dev[side]]).stdout)
        except BaseException:
            self._drop_anchors()
            raise
        return self

    def _link_up(self, side):
        out = self.ns_run(side, ['ip', '-o', 'link', 'show', 'dev', self.dev[side]]).stdout
        flags = out.split('<', 1)[-1].split('>', 1)[0].split(',')
        return 'LOWER_UP' in flags and 'state UP' in out

    def ns_prefix(self, side):
        pid = self.anchor[side].pid
        return ['nsenter', f'--net=/proc/{pid}/ns/net', f'--mount=/proc/{pid}/ns/mnt',
                f'--uts=/proc/{pid}/ns/uts', '--']

    def ns_run(self, side, cmd, timeout=20.0):
        return subprocess.run(self.ns_prefix(side) + cmd, check=True, capture_output=True,
                              text=True, timeout=timeout, stdin=subprocess.DEVNULL)

    def link_bytes(self, side='vehicle'):
        """{'rx': bytes, 'tx': bytes} of `side`'s veth end (from /proc/<anchor>/net/dev)."""
        dev = self.dev[side]
        for line in pathlib.Path(f'/proc/{self.anchor[side].pid}/net/dev').read_text() \
                .splitlines():
            name, _, rest = line.partition(':')
            if name.strip() == dev:
                f = rest.split()
                return {'rx': int(f[0]), 'tx': int(f[8]), 'rx_packets': int(f[1]),
                        'tx_packets': int(f[9])}
        raise KeyError(dev)

    def udp_stats(self, side):
        """{'InDatagrams', 'RcvbufErrors', 'InErrors', ...} of `side`'s UDP (/proc/net/snmp):
        RcvbufErrors counts datagrams dropped because a socket's receive buffer was full."""
        lines = [ln.split() for ln in pathlib.Path(f'/proc/{self.anchor[side].pid}/net/snmp')
                 .read_text().splitlines() if ln.startswith('Udp:')]
        return {k: int(v) for k, v in zip(lines[0][1:], lines[1][1:])}

    def netem(self, side, *args):
        """tc netem on `side`'s veth end (e.g. 'loss', '5%'); False without `tc`."""
        if shutil.which('tc') is None:
            return False
        self.ns_run(side, ['tc', 'qdisc', 'replace', 'dev', self.dev[side], 'root', 'netem',
                           *args])
        return True

    # -- processes --------------------------------------------------------------------------
    def start(self, side, name, cmd, env):
        log = self.log_dir / f'{len(self.procs):02d}_{side}_{name}.log'
        with open(log, 'w') as out:
            popen = subprocess.Popen(self.ns_prefix(side) + [str(c) for c in cmd],
                                     stdout=out, stderr=subprocess.STDOUT, env=env,
                                     stdin=subprocess.DEVNULL, start_new_session=True)
        proc = Proc(f'{side}/{name}', popen, log)
        self.procs.append(proc)
        return proc

    def stop(self, proc, timeout=10.0, expect_code=0):
        """SIGINT the process group, SIGKILL after `timeout`; failures are recorded."""
        if proc.poll() is None:
            try:
                os.killpg(proc.pid, signal.SIGINT)
            except ProcessLookupError:
                pass
        return self._reap(proc, timeout, expect_code)

    def _reap(self, proc, timeout, expect_code):
        try:
            proc.popen.wait(timeout)
        except subprocess.TimeoutExpired:
            kill_hung_group(proc.pid)
            proc.popen.wait(5.0)
            self.failures.append(f'{proc.name} ignored SIGINT for {timeout}s; killed\n'
                                 f'{proc.tail()}')
            return proc.popen.returncode
        code = proc.popen.returncode
        if expect_code is not None and code != expect_code and not (
                expect_code == 0 and reported_teardown_hung(proc.name, code,
                                                            lambda: proc.tail(400))):
            self.failures.append(f'{proc.name} exited with {code}\n{proc.tail()}')
        return code

    def stop_all(self):
        running = [p for p in self.procs if p.poll() is None]
        for p in running:
            try:
                os.killpg(p.pid, signal.SIGINT)
            except ProcessLookupError:
                pass
        for p in running:
            self._reap(p, 10.0, 0)

    def _drop_anchors(self):
        for p in self.anchor.values():
            if p.poll() is None:
                p.kill()
            p.wait(5.0)
        self.anchor = {}

    def __exit__(self, *exc):
        self.stop_all()
        self._drop_anchors()
        return False


# -- the probe --------------------------------------------------------------------------------
def probe_cmd(out, specs, python=sys.executable):
    """Command line of a probe writing `out` (JSON) for specs 'TOPIC:TYPE:QOS[+]'."""
    return [python, str(pathlib.Path(__file__).resolve()), 'probe', '--out', str(out),
            *specs]


def probe_counts(out):
    """{topic: messages so far} of a running probe ({} before its first report)."""
    try:
        return json.loads(pathlib.Path(str(out) + '.counts').read_text())
    except (FileNotFoundError, ValueError):
        return {}


def probe_ready(out):
    return pathlib.Path(str(out) + '.ready').exists()


def publish_times(imu_raw):
    """A function stamp_ns -> wall ns at which the sim published that sim time: from a
    vehicle-local probe's /imu/data_raw rows (over shared memory, sub-millisecond), the
    latest IMU sample at or before the stamp plus the sim time between them. Realtime sim
    time runs at wall rate but falls behind under load: this follows it."""
    import bisect
    rows = sorted(imu_raw)
    keys = [s for s, _ in rows]

    def at(stamp):
        i = bisect.bisect_right(keys, stamp) - 1
        if i < 0:
            return None
        s, r = rows[i]
        return r + (stamp - s)
    return at


def read_probe(out):
    """{topic: [(stamp_ns, recv_wall_ns), ...]} written by a stopped probe."""
    data = json.loads(pathlib.Path(out).read_text())
    return {t: [tuple(x) for x in v] for t, v in data.items()}


def _probe_main(argv):
    import argparse
    import importlib
    import threading

    import rclpy
    import rclpy.executors
    from rclpy.executors import ExternalShutdownException
    from rclpy.qos import QoSProfile, qos_profile_sensor_data, ReliabilityPolicy, \
        DurabilityPolicy

    ap = argparse.ArgumentParser(prog='netns.py probe')
    ap.add_argument('--out', required=True)
    ap.add_argument('specs', nargs='+', help='TOPIC:pkg/msg/Type:QOS, QOS one of sensor, '
                    "reliable, latched; a trailing '+' waits for a publisher before ready")
    args = ap.parse_args(argv)
    qos_of = {
        # best effort like the publishers, but a deep reader history: a probe that lags
        # behind a faster-than-real-time lockstep run (the Python probe at ~1500 samples/s)
        # must not drop what did cross the link (qos_profile_sensor_data keeps 5)
        'sensor': QoSProfile(depth=1000, reliability=qos_profile_sensor_data.reliability),
        'reliable': QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE),
        'latched': QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                              durability=DurabilityPolicy.TRANSIENT_LOCAL),
    }
    rclpy.init()
    node = rclpy.create_node(f'probe_{os.getpid()}')
    executor = rclpy.executors.SingleThreadedExecutor()
    executor.add_node(node)
    data, subs, needed = {}, {}, []
    lock = threading.Lock()
    for spec in args.specs:
        topic, typ, qos = spec.split(':')
        if qos.endswith('+'):
            qos = qos[:-1]
            needed.append(topic)
        pkg, _, name = typ.split('/')
        cls = getattr(importlib.import_module(f'{pkg}.msg'), name)
        data[topic] = []

        def cb(msg, topic=topic):
            now = time.time_ns()
            st = msg.header.stamp
            with lock:
                data[topic].append((st.sec * 1_000_000_000 + st.nanosec, now))
        subs[topic] = node.create_subscription(cls, topic, cb, qos_of[qos])
    ready = pathlib.Path(args.out + '.ready')
    counts, tmp = pathlib.Path(args.out + '.counts'), pathlib.Path(args.out + '.counts.tmp')
    wrote_ready, next_count = False, 0.0
    try:
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.05)
            if time.monotonic() >= next_count:
                next_count = time.monotonic() + 0.2
                with lock:
                    tmp.write_text(json.dumps({t: len(v) for t, v in data.items()}))
                tmp.replace(counts)
            if not wrote_ready and all(subs[t].get_publisher_count() > 0 for t in needed):
                ready.write_text('ready\n')
                wrote_ready = True
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    with lock:
        pathlib.Path(args.out).write_text(json.dumps(data))
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    if len(sys.argv) > 1 and sys.argv[1] == 'probe':
        sys.exit(_probe_main(sys.argv[2:]))
    print(__doc__)
    sys.exit(2)
