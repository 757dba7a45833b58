"""bag_play: publish a recorded bag with its timing and QoS, like `ros2 bag play`.

    bag_play DIR [--rate R] [--start S] [--topics T ...] [--loop] [--clock [HZ]]
             [--delay S] [--ros-args ...]

Serialized messages are published as they are (no decoding) on publishers created with the
QoS recorded in the bag. With --clock, /clock carries the bag time (for use_sim_time).
"""
import argparse
import importlib
import sys
import time

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.utilities import remove_ros_args
from rosgraph_msgs.msg import Clock

from .common import BagError, iter_messages, open_reader, qos_names


def publisher_qos(conn):
    """QoSProfile for replaying a connection: what its publishers offered when recorded."""
    offered = conn.ext.offered_qos_profiles
    if not offered:
        return QoSProfile(depth=100)
    rel, dur, depth = qos_names(offered[0])
    return QoSProfile(
        depth=max(int(depth), 100),
        reliability=(ReliabilityPolicy.BEST_EFFORT if rel == 'best_effort'
                     else ReliabilityPolicy.RELIABLE),
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if dur == 'transient_local'
                    else DurabilityPolicy.VOLATILE))


def import_type(msgtype):
    pkg, kind, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{pkg}.{kind}'), name)


def parse_args(argv):
    p = argparse.ArgumentParser(prog='bag_play', description=__doc__.split('\n')[0])
    p.add_argument('bag', help='bag directory')
    p.add_argument('-r', '--rate', type=float, default=1.0, help='playback rate factor')
    p.add_argument('--start', type=float, default=0.0, help='skip the first S seconds')
    p.add_argument('--topics', nargs='+', help='replay only these topics')
    p.add_argument('-l', '--loop', action='store_true', help='play again at the end')
    p.add_argument('--clock', nargs='?', type=float, const=100.0, default=None,
                   metavar='HZ', help='publish /clock at HZ (default 100) with the bag time')
    p.add_argument('-d', '--delay', type=float, default=0.0,
                   help='wait S wall seconds after creating publishers (discovery)')
    p.add_argument('--quiet', action='store_true', help='no progress line')
    args = p.parse_args(argv)
    if not args.rate > 0:
        p.error('--rate must be > 0')
    return args


class Player:

    def __init__(self, node, reader, args):
        self.node = node
        self.reader = reader
        self.args = args
        conns = [c for c in reader.connections
                 if not args.topics or c.topic in args.topics]
        missing = set(args.topics or []) - {c.topic for c in conns}
        if missing:
            raise BagError(f'{reader.path}: topics not in bag: {" ".join(sorted(missing))}')
        self.conns = []
        self.pubs = {}
        for c in conns:
            try:
                cls = import_type(c.msgtype)
            except (ImportError, AttributeError, ValueError):
                node.get_logger().error(
                    f'{c.topic}: message type {c.msgtype} is not installed; topic skipped')
                continue
            self.pubs[c.id] = node.create_publisher(cls, c.topic, publisher_qos(c))
            self.conns.append(c)
        self.clock_pub = None
        if args.clock:
            self.clock_pub = node.create_publisher(Clock, '/clock', 10)
        self.start_ns = reader.start_time + int(args.start * 1e9)
        self.end_ns = reader.end_time
        self.published = 0
        self.last_clock = 0

    def _publish_clock(self, bag_ns):
        # /clock never goes backwards, even when a late message's stamp is behind the pacing.
        bag_ns = max(int(bag_ns), self.last_clock)
        if bag_ns == self.last_clock:
            return
        self.last_clock = bag_ns
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(int(bag_ns), 1_000_000_000)
        self.clock_pub.publish(msg)

    def play_once(self):
        rate = self.args.rate
        clock_period = 1.0 / self.args.clock if self.args.clock else None
        t0_wall = time.monotonic()
        next_clock = 0.0
        last_progress = 0.0
        span = max(1, self.end_ns - self.start_ns)
        for conn, ts, data in iter_messages(self.reader, self.conns, self.start_ns):
            due = (ts - self.start_ns) / 1e9 / rate
            while True:
                now = time.monotonic() - t0_wall
                if clock_period is not None and now >= next_clock:
                    self._publish_clock(self.start_ns + int(now * rate * 1e9))
                    next_clock = now + clock_period
                wait = due - now
                if wait <= 0:
                    break
                time.sleep(min(wait, clock_period or wait, 0.05))
                if not rclpy.ok():
                    return False
            if clock_period is not None:
                self._publish_clock(ts)
            self.pubs[conn.id].publish(data)
            self.published += 1
            if not self.args.quiet and now - last_progress > 0.5:
                last_progress = now
                frac = (ts - self.start_ns) / span
                sys.stderr.write(f'\r[bag_play] {frac * 100:5.1f} %  '
                                 f'{(ts - self.start_ns) / 1e9:8.2f} s  '
                                 f'{self.published} msgs')
                sys.stderr.flush()
        if not self.args.quiet:
            sys.stderr.write(f'\r[bag_play] 100.0 %  {self.published} msgs published\n')
        return True


def main(argv=None):
    argv = sys.argv if argv is None else argv
    args = parse_args(remove_ros_args(argv)[1:])
    try:
        reader = open_reader(args.bag)
    except BagError as exc:
        print(f'bag_play: {exc}', file=sys.stderr)
        return 1
    rclpy.init(args=argv)
    node = rclpy.create_node('bag_play')
    code = 0
    try:
        player = Player(node, reader, args)
        if args.delay > 0:
            time.sleep(args.delay)
        while player.play_once() and args.loop:
            pass
        # Let reliable subscribers fetch the last samples before the publishers go away.
        time.sleep(0.3)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except BagError as exc:
        print(f'\nbag_play: {exc}', file=sys.stderr)
        code = 1
    finally:
        reader.close()
        node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
