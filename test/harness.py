"""Integration-test harness: start real executables, talk to them over topics, stop them.

Usage (in a pytest test)::

    from harness import RosGraph

    def test_something(tmp_path):
        with RosGraph(tmp_path) as g:
            sim = g.start('quad_sim', 'sim_node', params={'rig': 'gimbal'})
            imu = g.collect('/imu/data_raw', Imu, qos=qos_profile_sensor_data)
            assert imu.wait_for(100, timeout=10.0)
            g.stop(sim)            # SIGINT, then SIGKILL; records a non-zero exit
        # leaving the block stops everything still running and fails the test if a process
        # exited non-zero, had to be killed, or left a child process behind.

Every graph gets its own ROS_DOMAIN_ID (allocated with a lock file, so concurrent test runs
on one machine never share one; QUAD_DOMAIN_ID first, if set),
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and a private ROS_LOG_DIR. Executables are resolved
the way `ros2 run` resolves them (ament index prefix, then lib/<pkg>/<exe>).
"""
import fcntl
import os
import pathlib
import signal
import subprocess
import threading
import time

import netns

# Must be in the environment before rclpy creates a context.
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

import rclpy  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import QoSProfile  # noqa: E402

# Domain ids that are valid for every RMW with the default port mapping.
_DOMAIN_IDS = list(range(1, 102)) + list(range(215, 233))
_LOCK_DIR = pathlib.Path('/tmp/quad_test_domains')


def _allocate_domain():
    """Return (domain_id, open lock file); the id is ours while the file stays locked.

    QUAD_DOMAIN_ID, if set (a domain of the caller's own), is tried first."""
    _LOCK_DIR.mkdir(exist_ok=True)
    start = os.getpid() % len(_DOMAIN_IDS)
    own = os.environ.get('QUAD_DOMAIN_ID', '')
    if own.isdigit() and int(own) in _DOMAIN_IDS:
        start = _DOMAIN_IDS.index(int(own))
    for i in range(len(_DOMAIN_IDS)):
        dom = _DOMAIN_IDS[(start + i) % len(_DOMAIN_IDS)]
        f = open(_LOCK_DIR / f'{dom}.lock', 'w')
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return dom, f
        except BlockingIOError:
            f.close()
    raise RuntimeError('no free ROS_DOMAIN_ID for the test graph')


def run_script(args, cwd, timeout):
    """Run a project script or CLI (a replay, an import) in a test domain of its own
    (QUAD_DOMAIN_ID, ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST); asserts exit code 0 and returns
    the CompletedProcess (output captured)."""
    dom, lock = _allocate_domain()
    env = dict(os.environ, QUAD_DOMAIN_ID=str(dom), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    try:
        res = subprocess.run([str(a) for a in args], cwd=cwd, env=env, capture_output=True,
                             text=True, timeout=timeout, stdin=subprocess.DEVNULL)
    finally:
        lock.close()
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    return res


def resolve_executable(pkg, exe):
    from ament_index_python.packages import get_package_prefix
    path = os.path.join(get_package_prefix(pkg), 'lib', pkg, exe)
    if not os.access(path, os.X_OK):
        raise FileNotFoundError(f'no executable {exe!r} in package {pkg!r} ({path})')
    return path


class Process:
    """One started executable; its output goes to files under the graph's log dir."""

    def __init__(self, name, popen, out_path, err_path):
        self.name = name
        self.popen = popen
        self.out_path = out_path
        self.err_path = err_path
        self.killed = False

    @property
    def pid(self):
        return self.popen.pid

    def poll(self):
        return self.popen.poll()

    def output(self):
        """stdout + stderr so far, as text."""
        text = ''
        for p in (self.out_path, self.err_path):
            try:
                text += pathlib.Path(p).read_text(errors='replace')
            except FileNotFoundError:
                pass
        return text

    def tail(self, n=40):
        return '\n'.join(self.output().splitlines()[-n:])


class Collector:
    """Messages received on one topic, with their receive times (monotonic seconds)."""

    def __init__(self):
        self.msgs = []
        self.times = []
        self._cond = threading.Condition()

    def _cb(self, msg):
        with self._cond:
            self.msgs.append(msg)
            self.times.append(time.monotonic())
            self._cond.notify_all()

    def __len__(self):
        with self._cond:
            return len(self.msgs)

    def wait_for(self, count=1, timeout=10.0, predicate=None):
        """Wait until `count` messages (satisfying `predicate`, if given) were received."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                got = self.msgs if predicate is None else [m for m in self.msgs if predicate(m)]
                if len(got) >= count:
                    return True
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._cond.wait(min(left, 0.1))

    def wait_matched(self, count=1, timeout=60.0):
        """Wait until this subscription has matched `count` publishers: what a publisher
        sends before the match is lost to it (reliable, volatile), so a flight that must be
        seen from its start starts after this."""
        return wait_until(lambda: self.sub.get_publisher_count() >= count, timeout)

    def clear(self):
        with self._cond:
            self.msgs.clear()
            self.times.clear()


class RosGraph:
    """A private ROS graph for one test: processes plus an in-process rclpy node."""

    def __init__(self, tmp_path, name='harness'):
        self.tmp = pathlib.Path(tmp_path)
        self.log_dir = self.tmp / 'ros_log'
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.domain_id, self._lock = _allocate_domain()
        self.env = dict(os.environ)
        self.env.update({
            'ROS_DOMAIN_ID': str(self.domain_id),
            'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
            'ROS_LOG_DIR': str(self.log_dir),
            'PYTHONUNBUFFERED': '1',
            'PYTHONFAULTHANDLER': '1',      # tracebacks on SIGABRT (netns.kill_hung_group)
            'RCUTILS_COLORIZED_OUTPUT': '0',
        })
        self.procs = []
        self.failures = []
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=self.domain_id)
        self.node = rclpy.create_node(f'{name}_{os.getpid()}', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._spin = threading.Thread(target=self._spin_loop, daemon=True)
        self._spin.start()

    def _spin_loop(self):
        while self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:  # context shut down while spinning
                if not self.context.ok():
                    return
                raise

    # -- processes ------------------------------------------------------------------------
    def start(self, pkg, exe, *args, params=None, params_file=None, remap=None, name=None,
              ros_args=True, env=None):
        """Start `exe` of `pkg`; `params` become `-p k:=v`, `remap` becomes `-r a:=b`."""
        cmd = [resolve_executable(pkg, exe)] + [str(a) for a in args]
        extra = []
        if params_file:
            extra += ['--params-file', str(params_file)]
        for k, v in (params or {}).items():
            if isinstance(v, bool):
                v = 'true' if v else 'false'
            elif isinstance(v, (list, tuple)):
                v = '[' + ','.join(repr(x) if isinstance(x, str) else str(x) for x in v) + ']'
            extra += ['-p', f'{k}:={v}']
        for a, b in (remap or {}).items():
            extra += ['-r', f'{a}:={b}']
        if name:
            extra += ['-r', f'__node:={name}']
        if ros_args and extra:
            cmd += ['--ros-args'] + extra
        return self.start_cmd(cmd, name or exe, env=env)

    def start_cmd(self, cmd, name, env=None):
        """Start an arbitrary command (e.g. a test fixture script) in the graph's env."""
        label = name
        idx = len(self.procs)
        out_path = self.log_dir / f'{idx:02d}_{label}.out'
        err_path = self.log_dir / f'{idx:02d}_{label}.err'
        penv = dict(self.env)
        penv.update(env or {})
        with open(out_path, 'w') as out, open(err_path, 'w') as err:
            popen = subprocess.Popen(cmd, stdout=out, stderr=err, env=penv,
                                     start_new_session=True, stdin=subprocess.DEVNULL)
        proc = Process(label, popen, out_path, err_path)
        self.procs.append(proc)
        return proc

    def run(self, pkg, exe, *args, timeout=60.0, env=None):
        """Run a command-line executable to completion; returns CompletedProcess."""
        penv = dict(self.env)
        penv.update(env or {})
        return subprocess.run([resolve_executable(pkg, exe)] + [str(a) for a in args],
                              env=penv, capture_output=True, text=True, timeout=timeout,
                              stdin=subprocess.DEVNULL)

    def stop(self, proc, timeout=10.0, expect_code=0, sig=signal.SIGINT):
        """Stop `proc` with `sig` (SIGINT), SIGKILL after `timeout`; returns the exit code.

        A process that needs SIGKILL, or exits with a code other than `expect_code`
        (None = any), is recorded as a failure of the test.
        """
        self._signal(proc, sig)
        return self._reap(proc, timeout, expect_code, sig)

    def _signal(self, proc, sig):
        if proc.poll() is None:
            try:
                os.killpg(proc.pid, sig)
            except ProcessLookupError:
                pass

    def _reap(self, proc, timeout, expect_code, sig):
        """The rest of stop() once `sig` has been sent."""
        if proc.poll() is None:
            try:
                proc.popen.wait(timeout)
            except subprocess.TimeoutExpired:
                proc.killed = True
                netns.kill_hung_group(proc.pid)
                proc.popen.wait(5.0)
                self.failures.append(f'{proc.name} did not exit within {timeout}s of '
                                     f'{signal.Signals(sig).name}; killed\n{proc.tail()}')
        code = proc.popen.returncode
        if not proc.killed and expect_code is not None and code != expect_code and not (
                expect_code == 0 and netns.reported_teardown_hung(proc.name, code, proc.output)):
            self.failures.append(f'{proc.name} exited with {code}\n{proc.tail()}')
        self._check_group_gone(proc)
        return code

    def kill(self, proc):
        """SIGKILL a process on purpose (fault injection): not recorded as a failure."""
        self._kill_group(proc)
        proc.popen.wait(5.0)
        proc.killed = True

    def _kill_group(self, proc):
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass

    def _check_group_gone(self, proc):
        for _ in range(20):
            try:
                os.killpg(proc.pid, 0)
            except ProcessLookupError:
                return
            time.sleep(0.1)
        self._kill_group(proc)
        self.failures.append(f'{proc.name} left processes behind in its group')

    def assert_running(self, *procs):
        for p in procs or self.procs:
            code = p.poll()
            assert code is None, f'{p.name} exited early with {code}\n{p.tail()}'

    # -- topics ---------------------------------------------------------------------------
    def collect(self, topic, msg_type, qos=10, raw=False):
        """Subscribe in the harness node; returns a Collector filled in the background."""
        col = Collector()
        col.sub = self.node.create_subscription(msg_type, topic, col._cb, qos, raw=raw)
        return col

    def publisher(self, topic, msg_type, qos=10):
        return self.node.create_publisher(msg_type, topic, qos)

    def wait_for_topic(self, topic, timeout=10.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            names = [n for n, _ in self.node.get_topic_names_and_types()]
            if topic in names:
                return True
            time.sleep(0.05)
        return False

    def wait_for_subscriber(self, publisher, count=1, timeout=10.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if publisher.get_subscription_count() >= count:
                return True
            time.sleep(0.02)
        return False

    def wait_for_service(self, srv_type, name, timeout=10.0):
        client = self.node.create_client(srv_type, name)
        if not client.wait_for_service(timeout_sec=timeout):
            return None
        return client

    def call(self, client, request, timeout=10.0):
        fut = client.call_async(request)
        deadline = time.monotonic() + timeout
        while not fut.done() and time.monotonic() < deadline:
            time.sleep(0.01)
        return fut.result() if fut.done() else None

    # -- lifetime -------------------------------------------------------------------------
    def close(self):
        # every process still running is stopped as by stop(), all signalled at once (their
        # shutdowns overlap: a graph of five nodes does not take five shutdowns)
        running = [p for p in self.procs if p.poll() is None]
        for p in running:
            self._signal(p, signal.SIGINT)
        for p in running:
            self._reap(p, 10.0, 0, signal.SIGINT)
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
        self._spin.join(2.0)
        self._lock.close()

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        self.close()
        if exc_type is None and self.failures:
            raise AssertionError('process failures:\n' + '\n---\n'.join(self.failures))
        return False


def default_qos(depth=10):
    return QoSProfile(depth=depth)


def wait_until(pred, timeout=10.0, period=0.05):
    """Poll `pred` until it is true or `timeout` s have passed; its last value."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(period)
    return bool(pred())


def wait_exit(proc, timeout=30.0):
    """Wait for a Process to exit; its return code, None if still running."""
    wait_until(lambda: proc.poll() is not None, timeout)
    return proc.poll()
