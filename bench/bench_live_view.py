#!/usr/bin/env python3
"""The live view serving a flight: per topic, the rate on DDS vs the rate a client receives.

Flies experiment NAME (default vision_hold) with scripts/experiment.sh (--realtime unless
--lockstep; --no-eval) and, in the same domain: quad_sim live_view (the Foxglove WebSocket
server, every default topic), two quad_vslam image_compress nodes (/camera/image_raw and
/vslam/debug_image -> .../compressed, the topics the layout shows), a DDS counter (an rclpy
node in this process, one raw subscription per topic, QoS chosen as live_view chooses it)
and a Foxglove WebSocket client (test/test_live_view.py's WsClient; it subscribes every
channel as soon as it is advertised). Rates are messages per wall second over one window,
the same for both: from 2 s after the first /clock on DDS (every channel subscribed by
then) to the last /clock. live_view's own per-topic receive counts (logged at its
shutdown) are the middle column: DDS -> live_view -> client.

Run inside a private network namespace (a domain of its own):
    unshare -n bash -c 'ip link set lo up; source scripts/env.sh;
        python bench/bench_live_view.py [--duration S] [--lockstep]'
"""
import argparse
import os
import pathlib
import re
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'test'))
ROS2RUN = str(ROOT / 'scripts' / 'ros2run')


def start(cmd, env, log):
    with open(log, 'w') as out:
        return subprocess.Popen([str(c) for c in cmd], stdout=out, stderr=subprocess.STDOUT,
                                env=env, stdin=subprocess.DEVNULL, start_new_session=True)


def stop(p, timeout=15.0):
    if p.poll() is None:
        try:
            os.killpg(p.pid, signal.SIGINT)
        except ProcessLookupError:
            pass
    try:
        return p.wait(timeout)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        return p.wait(5.0)


def wait_until(pred, timeout, period=0.05):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(period)
    return pred()


class DdsCounter:
    """Wall receive times of every message on `topics` (raw subscriptions, no decoding)."""

    def __init__(self, topics, domain):
        import rclpy
        from quad_common import node as qnode
        from quad_sim import foxglove_channels as fc
        from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
        self.rclpy, self.qnode, self.fc = rclpy, qnode, fc
        self.Rel, self.Dur = ReliabilityPolicy, DurabilityPolicy
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node('bench_live_view_counter', context=self.context)
        self.wanted = list(topics)
        self.times = {t: [] for t in topics}
        self.subs = {}
        self.stopping = threading.Event()
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self):
        from rclpy.executors import SingleThreadedExecutor
        ex = SingleThreadedExecutor(context=self.context)
        ex.add_node(self.node)
        next_check = 0.0
        while not self.stopping.is_set():
            if time.monotonic() >= next_check:
                next_check = time.monotonic() + 0.2
                self._discover()
            ex.spin_once(timeout_sec=0.05)

    def _discover(self):
        graph = dict(self.node.get_topic_names_and_types())
        for topic in self.wanted:
            if topic in self.subs or not graph.get(topic):
                continue
            infos = self.node.get_publishers_info_by_topic(topic)
            if not infos:
                continue
            reliable, latched = self.fc.choose_qos(
                (i.qos_profile.reliability == self.Rel.RELIABLE,
                 i.qos_profile.durability == self.Dur.TRANSIENT_LOCAL) for i in infos)
            qos = (self.qnode.reliable(1 if latched else 100, latched=latched) if reliable
                   else self.qnode.sensor_data(100))
            cls = self.fc.message_class(graph[topic][0])
            self.subs[topic] = self.node.create_subscription(
                cls, topic, lambda _d, t=topic: self.times[t].append(time.time()), qos,
                raw=True)

    def close(self):
        self.stopping.set()
        self.thread.join(5.0)
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)


class Client:
    """A Foxglove WebSocket client subscribing every advertised channel; receive times."""

    def __init__(self, port):
        from test_live_view import WsClient
        self.ws = WsClient('127.0.0.1', port)
        self.channels = {}          # channel id -> advertised channel
        self.sub_topic = {}
        self.events = []            # (wall time, op, details) of the server's text messages
        self.times = {}
        self.bytes = {}
        self.stopping = threading.Event()
        self.error = None
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self):
        import json
        from quad_sim.foxglove_channels import parse_message_data
        next_id = 1
        try:
            while not self.stopping.is_set():
                try:
                    # a long deadline: a timeout inside a frame would lose its header
                    op, payload = self.ws.recv(time.monotonic() + 5.0)
                except socket.timeout:
                    continue
                now = time.time()
                if op == 0x1:
                    msg = json.loads(payload)
                    self.events.append((now, msg['op'], [
                        (c['id'], c['topic']) for c in msg.get('channels', [])]
                        or msg.get('channelIds') or msg.get('status') or ''))
                    if msg['op'] == 'advertise':
                        subs = []
                        for ch in msg['channels']:
                            if ch['id'] in self.channels:
                                continue
                            self.channels[ch['id']] = ch
                            self.sub_topic[next_id] = ch['topic']
                            subs.append({'id': next_id, 'channelId': ch['id']})
                            next_id += 1
                        if subs:
                            self.ws.send_json({'op': 'subscribe', 'subscriptions': subs})
                elif op == 0x2 and payload and payload[0] == 0x01:
                    sub_id, _, data = parse_message_data(payload)
                    topic = self.sub_topic[sub_id]
                    self.times.setdefault(topic, []).append(now)
                    self.bytes[topic] = self.bytes.get(topic, 0) + len(data)
        except (OSError, ConnectionError, ValueError) as e:
            if not self.stopping.is_set():
                self.error = e

    def close(self):
        self.stopping.set()
        self.ws.close()             # the reading thread ends on the closed socket
        self.thread.join(10.0)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--flight', default='vision_hold')
    ap.add_argument('--duration', type=float, default=None, help='sim seconds (default: '
                    "the experiment's)")
    ap.add_argument('--lockstep', action='store_true', help='lockstep instead of realtime')
    ap.add_argument('--domain', type=int, default=int(os.environ.get('QUAD_DOMAIN_ID', 62)))
    ap.add_argument('--keep', action='store_true')
    args = ap.parse_args()
    from quad_sim.foxglove_channels import DEFAULT_TOPICS
    work = pathlib.Path(tempfile.mkdtemp(prefix='bench_live_view_'))
    env = dict(os.environ, ROS_DOMAIN_ID=str(args.domain), QUAD_DOMAIN_ID=str(args.domain),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', ROS_LOG_DIR=str(work / 'ros'),
               FASTRTPS_DEFAULT_PROFILES_FILE=str(ROOT / 'scripts' / 'fastdds.xml'),
               PYTHONUNBUFFERED='1')
    env.pop('ROS_STATIC_PEERS', None)
    os.environ.update({k: env[k] for k in ('ROS_AUTOMATIC_DISCOVERY_RANGE',
                                           'FASTRTPS_DEFAULT_PROFILES_FILE')})
    os.environ.pop('ROS_STATIC_PEERS', None)
    procs = []
    counter = client = None
    try:
        lv = start([ROS2RUN, 'quad_sim', 'live_view', '--ros-args', '-p', 'port:=0',
                    '-p', 'discovery_period:=0.2'], env, work / 'live_view.log')
        procs.append(lv)
        for topic in ('/camera/image_raw', '/vslam/debug_image'):
            procs.append(start([ROS2RUN, 'quad_vslam', 'image_compress', '--ros-args',
                                '-r', '__node:=compress_' + topic.split('/')[1],
                                '-p', f'topic:={topic}'], env,
                               work / f'compress{len(procs)}.log'))
        port = []

        def port_known():
            m = re.search(r'ws://[\d.]+:(\d+)', (work / 'live_view.log').read_text())
            if m:
                port.append(int(m.group(1)))
            return bool(port) or lv.poll() is not None
        if not wait_until(port_known, 30.0) or not port:
            raise SystemExit('live_view did not start:\n' + (work / 'live_view.log')
                             .read_text()[-2000:])
        counter = DdsCounter(DEFAULT_TOPICS, args.domain)
        client = Client(port[0])
        flight = [ROOT / 'scripts' / 'experiment.sh', args.flight, '--out', work / 'flight',
                  '--no-eval'] + ([] if args.lockstep else ['--realtime'])
        if args.duration:
            flight += ['--duration', str(args.duration)]
        load0 = os.getloadavg()
        exp = start(flight, env, work / 'experiment.log')
        procs.append(exp)
        if not wait_until(lambda: exp.poll() is not None, 1200.0, 0.2):
            raise SystemExit('the flight did not end within 1200 s')
        load1 = os.getloadavg()
        time.sleep(1.0)     # not synchronisation: the last messages still on their way
        client_error = client.error
        client.close()
        counter.close()
        for p in procs:
            stop(p)
        lv_log = (work / 'live_view.log').read_text(errors='replace')
    finally:
        for p in procs:
            if p.poll() is None:
                stop(p)
    if exp.returncode != 0:
        print((work / 'experiment.log').read_text()[-2000:])
        raise SystemExit(f'experiment.sh exited with {exp.returncode}')
    lv_counts = {m.group(1): int(m.group(2)) for m in
                 re.finditer(r'^\s+(/\S+) \([^)]*\)\s+(\d+)\s*$', lv_log, re.M)}
    clock = counter.times.get('/sim/ground_truth') or []
    if not clock:
        raise SystemExit('no /sim/ground_truth on DDS: the flight did not run')
    w0, w1 = clock[0] + 2.0, clock[-1]
    span = w1 - w0

    def rate(ts):
        return sum(1 for t in ts if w0 <= t <= w1) / span

    mode = 'lockstep' if args.lockstep else 'realtime'
    print(f'\nlive_view serving {args.flight} ({mode}), window {span:.1f} s wall, '
          f'{os.cpu_count()} CPUs, load avg {load0[0]:.2f} at start / {load1[0]:.2f} at end')
    if client_error:
        print(f'client error: {client_error!r}')
    print(f'{"topic":32s} {"DDS Hz":>8s} {"client Hz":>10s} {"client/DDS":>10s} '
          f'{"kB/s to client":>14s}  msgs: DDS / live_view / client (whole run)')
    for topic in DEFAULT_TOPICS:
        d, c = counter.times.get(topic, []), client.times.get(topic, [])
        if not d and not c:
            print(f'{topic:32s} (not in this flight)')
            continue
        rd, rc = rate(d), rate(c)
        kb = client.bytes.get(topic, 0) / max(1e-9, (c[-1] - c[0]) if len(c) > 1 else 1) / 1e3
        ratio = f'{rc / rd:10.3f}' if rd else f'{"-":>10s}'
        print(f'{topic:32s} {rd:8.1f} {rc:10.1f} {ratio} {kb:14.1f}  '
              f'{len(d)} / {lv_counts.get(topic, "?")} / {len(c)}')
    if args.keep:
        (work / 'client_events.txt').write_text(
            '\n'.join(f'{t:.3f} {op} {d}' for t, op, d in client.events) + '\n')
        print(f'logs in {work}')
    else:
        import shutil
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
