"""bag_record: record topics into a rosbag2 bag (MCAP by default), like `ros2 bag record`.

    bag_record -o DIR [TOPIC ...] [--all] [--storage mcap|sqlite3] [--ros-args ...]

Messages are received serialized (raw) and written as they are, with the receive time of the
node's clock: wall time, or with `--ros-args -p use_sim_time:=true` the /clock time
(simulated flights use that, so bag_play replays them in simulated time). Each topic's type
and the QoS its publishers offer are discovered from the graph and kept in the bag's metadata.
SIGINT/SIGTERM close the bag.
Everything received is flushed to disk every `--flush` seconds (default 0.5), so after a
`kill -9` `bag_info --repair DIR` restores a bag that lacks at most the last second.
"""
import argparse
import pathlib
import sys

from quad_common.node import run
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.utilities import remove_ros_args
import yaml

from .common import BagError, ensure_type, flush_writer, make_qos, make_typestore, \
    open_writer, SIDECAR

_DEFAULT_EXCLUDE = ('/rosout', '/parameter_events')


def offered_qos(infos):
    """rosbags Qos list and the subscription QoSProfile for a topic's publishers."""
    offered = []
    reliable = bool(infos)
    transient = bool(infos)
    for info in infos:
        q = info.qos_profile
        rel = 'best_effort' if q.reliability == ReliabilityPolicy.BEST_EFFORT else 'reliable'
        dur = ('transient_local' if q.durability == DurabilityPolicy.TRANSIENT_LOCAL
               else 'volatile')
        offered.append((rel, dur, q.depth))
        reliable &= rel == 'reliable'
        transient &= dur == 'transient_local'
    # Like rosbag2: reliable only if every publisher is; a deep queue so bursts are kept.
    sub = QoSProfile(depth=1000,
                     reliability=(ReliabilityPolicy.RELIABLE if reliable
                                  else ReliabilityPolicy.BEST_EFFORT),
                     durability=(DurabilityPolicy.TRANSIENT_LOCAL if transient
                                 else DurabilityPolicy.VOLATILE))
    return offered, sub


class Recorder(Node):

    def __init__(self, out, topics, record_all, storage, flush_s, exclude, compress=False):
        super().__init__('bag_record')
        self.out = pathlib.Path(out)
        self.topics = set(topics)
        self.record_all = record_all
        self.exclude = set(exclude)
        self.storage = storage
        self.store = make_typestore()
        self.writer = open_writer(self.out, storage, compress)
        self.conns = {}  # topic -> (connection, subscription)
        self.sidecar = []
        self.counts = {}
        self.warned = set()
        self.early = []  # messages received before the first /clock (use_sim_time)
        self._write_sidecar()
        # Wall-clock timers: under use_sim_time a ROS-time timer would not fire before the
        # first /clock, and the recorder must subscribe before the simulation starts.
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(0.25, self.discover, clock=steady)
        self.create_timer(flush_s, lambda: flush_writer(self.writer), clock=steady)
        self.discover()
        what = 'all topics' if record_all else ', '.join(sorted(self.topics))
        self.get_logger().info(f'recording {what} into {self.out} ({storage})')

    def discover(self):
        for topic, types in self.get_topic_names_and_types():
            if topic in self.conns or topic in self.exclude:
                continue
            if not (self.record_all or topic in self.topics):
                continue
            infos = self.get_publishers_info_by_topic(topic)
            if not infos:
                continue  # only subscribers so far: type and QoS unknown
            msgtype = types[0]
            if len(types) > 1 and topic not in self.warned:
                self.warned.add(topic)
                self.get_logger().warning(f'{topic} has several types {types}; using {msgtype}')
            if not ensure_type(self.store, msgtype):
                if topic not in self.warned:
                    self.warned.add(topic)
                    self.get_logger().error(
                        f'{topic}: message type {msgtype} has no installed .msg definition; '
                        'not recorded')
                continue
            try:
                msg_class = _import_type(msgtype)
            except (ImportError, AttributeError) as exc:
                self.get_logger().error(f'{topic}: cannot import {msgtype}: {exc}')
                self.warned.add(topic)
                continue
            offered, sub_qos = offered_qos(infos)
            conn = self.writer.add_connection(
                topic, msgtype, typestore=self.store,
                offered_qos_profiles=[make_qos(*q) for q in offered])
            self.counts[topic] = 0
            sub = self.create_subscription(msg_class, topic, self._make_cb(topic, conn),
                                           sub_qos, raw=True)
            self.conns[topic] = (conn, sub)
            self.sidecar.append({'id': conn.id, 'topic': topic, 'type': msgtype,
                                 'qos': [list(q) for q in offered]})
            self._write_sidecar()
            self.get_logger().info(f'subscribed {topic} [{msgtype}]')

    def _make_cb(self, topic, conn):
        def cb(data):
            now = self.get_clock().now().nanoseconds
            if now == 0:
                # use_sim_time and no /clock yet: keep the message until the clock starts,
                # rather than stamping it 0 (which would put it ~forever before the rest).
                if len(self.early) < 100000:
                    self.early.append((conn, topic, data))
                return
            if self.early:
                for c, t, d in self.early:
                    self.writer.write(c, now, d)
                    self.counts[t] += 1
                self.early.clear()
            self.writer.write(conn, now, data)
            self.counts[topic] += 1
        return cb

    def _write_sidecar(self):
        tmp = self.out / (SIDECAR + '.tmp')
        tmp.write_text(yaml.safe_dump({'storage': self.storage, 'connections': self.sidecar}))
        tmp.replace(self.out / SIDECAR)

    def close(self):
        self.writer.close()
        (self.out / SIDECAR).unlink(missing_ok=True)
        total = sum(self.counts.values())
        self.get_logger().info(f'closed {self.out}: {total} messages on {len(self.counts)} topics')

    def destroy_node(self):
        self.close()
        return super().destroy_node()


def _import_type(msgtype):
    import importlib
    pkg, kind, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{pkg}.{kind}'), name)


def parse_args(argv):
    p = argparse.ArgumentParser(prog='bag_record', description=__doc__.split('\n')[0])
    p.add_argument('-o', '--output', required=True, help='bag directory to create')
    p.add_argument('topics', nargs='*', help='topics to record')
    p.add_argument('-a', '--all', action='store_true', help='record every topic')
    p.add_argument('-s', '--storage', default='mcap', choices=['mcap', 'sqlite3'])
    p.add_argument('--zstd', action='store_true',
                   help='compress MCAP chunks with zstd (mcap storage only)')
    p.add_argument('--flush', type=float, default=0.5, help='flush period [s] (crash safety)')
    p.add_argument('-x', '--exclude', nargs='*', default=list(_DEFAULT_EXCLUDE),
                   help='topics never recorded (default: /rosout /parameter_events)')
    args = p.parse_args(argv)
    if not args.topics and not args.all:
        p.error('name topics to record or give --all')
    if args.zstd and args.storage != 'mcap':
        p.error('--zstd needs --storage mcap')
    if args.flush <= 0 or args.flush > 1.0:
        p.error('--flush must be in (0, 1] s')
    return args


def main(argv=None):
    argv = sys.argv if argv is None else argv
    args = parse_args(remove_ros_args(argv)[1:])
    if pathlib.Path(args.output).exists():
        print(f'bag_record: {args.output}: exists already, not overwriting', file=sys.stderr)
        return 1
    try:
        # SIGINT and SIGTERM end the spin; destroying the node closes the bag
        return run('bag_record', lambda: Recorder(args.output, args.topics, args.all,
                                                  args.storage, args.flush, args.exclude,
                                                  compress=args.zstd), args=argv)
    except BagError as exc:
        print(f'bag_record: {exc}', file=sys.stderr)
        return 1


if __name__ == '__main__':
    sys.exit(main())
