#!/usr/bin/env python3
"""dcm_node end to end: IMU messages in, estimates out, over DDS, fed as fast as it takes them.

The real EuRoC V1_01 IMU (../shared/data/euroc_v101_micro, 200 Hz ADIS16448, FLU body) is
published on /imu/data_raw (reliable, depth 100, the `reliable: true` of replays and
lockstep); a window of at most --window samples is outstanding (sent, not yet answered on
/imu/data). Per target, a fresh process each round:

  start-up   process start -> its /imu/data_raw subscription matched, and process start -> the
             first /imu/data (the estimate's own start-up, init_average 0.25 s and
             init_mag_wait 1 s of stamps, fed as fast as the node answers nothing: 1 ms apart);
  throughput estimates received per second over --samples samples after the first estimate.

Targets, interleaved round by round: dcm_node, and `relay`, a node that republishes each
/imu/data_raw message on /imu/data unchanged on the same spin loop (quad_common.node.run): the
ceiling of DDS + rclpy on this machine. The ratio dcm_node / relay is the figure to compare
between runs (the machine is shared). `--also PREFIX` adds the dcm_node of another install of
quad_attitude (e.g. an older commit built with colcon into PREFIX), measured in the same rounds.

    source scripts/env.sh
    python bench/bench_dcm_node.py --netns [--rounds 3] [--samples 20000] [--window 80]
                                   [--also PREFIX]

Every process it starts it stops by PID.
"""
import argparse
import glob
import json
import os
import pathlib
import shlex
import signal
import statistics
import subprocess
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
EUROC = ROOT / '..' / 'shared' / 'data' / 'euroc_v101_micro'


def relay_main(topic_in, topic_out):
    from quad_common.node import reliable, run
    from rclpy.node import Node
    from sensor_msgs.msg import Imu

    class Relay(Node):
        def __init__(self):
            super().__init__('relay')
            pub = self.create_publisher(Imu, topic_out, reliable(100))
            self.create_subscription(Imu, topic_in, pub.publish, reliable(100))
    return run('relay', Relay, [])


def start_target(name, ns):
    """Start a target: 'relay', 'dcm_node' or 'dcm_node@PREFIX' (that install's node), its
    topics under the namespace ns (a run's own: a process stopped before cannot match)."""
    env = dict(os.environ)
    if name == 'relay':
        cmd = [sys.executable, __file__, '--relay', f'{ns}/imu/data_raw', f'{ns}/imu/data']
    else:
        from ament_index_python.packages import get_package_prefix
        prefix = name.partition('@')[2] or get_package_prefix('quad_attitude')
        exe = os.path.join(prefix, 'lib', 'quad_attitude', 'dcm_node')
        site = glob.glob(os.path.join(prefix, 'lib', 'python3*', 'site-packages'))
        env['PYTHONPATH'] = os.pathsep.join(site + [env.get('PYTHONPATH', '')])
        cmd = [exe, '--ros-args', '-p', 'reliable:=true', '--log-level', 'warn',
               '-r', f'/imu/data_raw:={ns}/imu/data_raw', '-r', f'/imu/data:={ns}/imu/data',
               '-r', f'/imu/mag:={ns}/imu/mag']
    t0 = time.monotonic()
    return t0, subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                env=env, start_new_session=True)


def stop(proc):
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(15)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


class Feeder:
    """Publishes pre-serialised samples and counts the answers without deserialising them,
    so that the feeder costs the node under test as little of the machine as it can."""

    def __init__(self, log):
        import rclpy
        from quad_common.node import reliable
        from rclpy.serialization import serialize_message
        from sensor_msgs.msg import Imu
        self.rclpy = rclpy
        self.node = rclpy.create_node('bench_dcm_feeder')
        self.Imu, self.reliable = Imu, reliable
        self.pub = self.sub = None
        self.runs = 0
        self.msgs = []
        for t, g, a in zip(log.t.tolist(), log.gyro.tolist(), log.accel.tolist()):
            m = Imu()
            ts = 1_000_000 + t
            m.header.stamp.sec = int(ts)
            m.header.stamp.nanosec = int((ts - int(ts)) * 1e9)
            m.header.frame_id = 'base_link'
            m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z = g
            m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z = a
            m.orientation_covariance[0] = -1.0
            self.msgs.append(m)
        self.serialize = serialize_message
        self.k = 0
        self.got = 0
        self.t_got = None
        self.run_sec = 0            # stamps of this run's samples start here [s]

    def _on(self, raw):
        # CDR: 4-byte encapsulation header, then header.stamp.sec (int32, little endian)
        if int.from_bytes(raw[4:8], 'little', signed=True) >= self.run_sec:
            self.got += 1
            self.t_got = time.monotonic()

    def prepare(self, n):
        """Serialise n samples with stamps after every earlier run's (a late answer of the
        previous target is then not counted)."""
        self.run_sec += 10_000_000
        out = []
        for k in range(n):
            m = self.msgs[k % len(self.msgs)]
            lap = k // len(self.msgs)
            sec, nsec = m.header.stamp.sec, m.header.stamp.nanosec
            m.header.stamp.sec = self.run_sec + lap * 1000 + (sec - 1_000_000)
            out.append(self.serialize(m))
            m.header.stamp.sec, m.header.stamp.nanosec = sec, nsec
        self.data = out

    def publish(self):
        self.pub.publish(self.data[self.k])
        self.k += 1

    def spin(self, timeout):
        self.rclpy.spin_once(self.node, timeout_sec=timeout)

    def measure(self, name, samples, window, deadline_s=120.0):
        """(matched [s], first estimate [s], estimates/s) of a freshly started target."""
        self.prepare(samples + 2000)
        self.k, self.got = 0, 0
        self.runs += 1
        ns = f'/bench{self.runs}'
        self.pub = self.node.create_publisher(self.Imu, f'{ns}/imu/data_raw', self.reliable(100))
        self.sub = self.node.create_subscription(self.Imu, f'{ns}/imu/data', self._on,
                                                 self.reliable(100), raw=True)
        t0, proc = start_target(name, ns)
        try:
            end = t0 + deadline_s
            while self.pub.get_subscription_count() == 0:
                if time.monotonic() > end or proc.poll() is not None:
                    raise RuntimeError(f'{name}: no subscriber on /imu/data_raw')
                self.spin(0.005)
            t_match = time.monotonic() - t0
            while self.got == 0:
                if time.monotonic() > end or proc.poll() is not None:
                    raise RuntimeError(f'{name}: no estimate')
                self.publish()
                self.spin(0.001)
            t_first = self.t_got - t0
            sent0, got0, ta = self.k, self.got, time.monotonic()
            while self.got - got0 < samples:
                if time.monotonic() > end:
                    raise RuntimeError(f'{name}: {self.got - got0} of {samples} answered')
                while self.k - sent0 < samples and (self.k - sent0) - (self.got - got0) < window:
                    self.publish()
                self.spin(0.05)
            rate = (self.got - got0) / (self.t_got - ta)
            return t_match, t_first, rate
        finally:
            stop(proc)
            self.node.destroy_publisher(self.pub)
            self.node.destroy_subscription(self.sub)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--netns', action='store_true', help='re-run inside unshare -n (root)')
    ap.add_argument('--relay', nargs=2, help=argparse.SUPPRESS)
    ap.add_argument('--rounds', type=int, default=3)
    ap.add_argument('--samples', type=int, default=20000)
    ap.add_argument('--window', type=int, default=80)
    ap.add_argument('--also', action='append', default=[], metavar='PREFIX',
                    help='another install of quad_attitude whose dcm_node is measured too')
    ap.add_argument('--json', default=str(ROOT / 'out' / 'bench' / 'dcm_node.json'))
    args = ap.parse_args()
    if args.relay:
        return relay_main(*args.relay)
    if args.netns and not os.environ.get('BENCH_DCM_NETNS'):
        argv = ' '.join(shlex.quote(a) for a in [sys.executable, __file__] + sys.argv[1:])
        os.environ['BENCH_DCM_NETNS'] = '1'
        os.execvp('unshare', ['unshare', '-n', 'bash', '-c', f'ip link set lo up && {argv}'])
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ.setdefault('ROS_DOMAIN_ID', '57')
    import rclpy
    from quad_attitude import imu_log
    log = imu_log.read_euroc(str(EUROC))
    rclpy.init()
    feeder = Feeder(log)
    runs = {'dcm_node': [], 'relay': []}
    runs.update({'dcm_node@' + os.path.abspath(p): [] for p in args.also})
    try:
        for r in range(args.rounds):
            for name in runs:
                m, f, rate = feeder.measure(name, args.samples, args.window)
                runs[name].append({'matched_s': m, 'first_estimate_s': f, 'per_s': rate})
                print(f'round {r + 1} {name} matched {m:5.2f} s  first estimate {f:5.2f} s'
                      f'  {rate:7.0f} /s', flush=True)
    finally:
        feeder.node.destroy_node()
        rclpy.shutdown()
    med = {n: {k: statistics.median(x[k] for x in v) for k in v[0]} for n, v in runs.items()}
    print(f'\nmedian of {args.rounds} rounds, {args.samples} samples, window {args.window}:')
    for n, v in med.items():
        print(f'  {n} matched {v["matched_s"]:.2f} s, first estimate '
              f'{v["first_estimate_s"]:.2f} s, {v["per_s"]:.0f} estimates/s')
    ratio = {n: v['per_s'] / med['relay']['per_s'] for n, v in med.items() if n != 'relay'}
    for n, v in ratio.items():
        print(f'  {n} / relay throughput: {v:.3f}')
    os.makedirs(os.path.dirname(args.json), exist_ok=True)
    with open(args.json, 'w') as fh:
        json.dump({'runs': runs, 'median': med, 'ratio': ratio, 'samples': args.samples,
                   'window': args.window}, fh, indent=1)
    return 0


if __name__ == '__main__':
    sys.exit(main())
