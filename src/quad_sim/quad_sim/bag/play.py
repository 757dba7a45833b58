"""bag_play: publish a recorded bag with its timing and QoS, like `ros2 bag play`.

    bag_play DIR [--rate R] [--start S] [--topics T ...] [--exclude T ...] [--loop]
             [--clock [HZ]] [--delay S] [--wait-for-subscribers] [--lockstep TRIGGER:ANSWER]
             [--reliable] [--ros-args ...]

Serialized messages are published as they are (no decoding) on publishers created with the
QoS recorded in the bag. With --clock, /clock carries the bag time (for use_sim_time).
With --reliable every topic is published reliable with a deep queue: best-effort subscribers
still match, and a reliable subscriber gets every message even when it is slow.
"""
import argparse
import importlib
import struct
import sys
import time

from quad_common.node import reliable, run
import rclpy
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.utilities import remove_ros_args
from rosgraph_msgs.msg import Clock

from .common import BagError, iter_messages, open_reader, qos_names


RELIABLE_DEPTH = 2000  # [messages] publisher queue with --reliable (10 s of 200 Hz IMU)
SUBSCRIBER_SETTLE_S = 0.3  # [s] after our publisher matched, for the subscriber to match it
FIRST_RESEND_S = 0.5  # [s] lockstep: the first trigger is sent again this often until answered
FIRST_WAIT_S = 10.0   # [s] lockstep: wait this long for the first answer


def publisher_qos(conn, reliable=False):
    """QoSProfile for replaying a connection: what its publishers offered when recorded, or
    reliable with a deep queue (`reliable`)."""
    offered = conn.ext.offered_qos_profiles
    rel, dur, depth = qos_names(offered[0]) if offered else ('reliable', 'volatile', 100)
    if reliable:
        rel, depth = 'reliable', RELIABLE_DEPTH
    return QoSProfile(
        depth=max(int(depth), 100),
        reliability=(ReliabilityPolicy.BEST_EFFORT if rel == 'best_effort'
                     else ReliabilityPolicy.RELIABLE),
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if dur == 'transient_local'
                    else DurabilityPolicy.VOLATILE))


def sleep_unless_shutdown(seconds):
    """time.sleep that ends early when SIGINT/SIGTERM shut rclpy down (rclpy's signal handler
    shuts the context down instead of raising KeyboardInterrupt). False if it did."""
    deadline = time.monotonic() + seconds
    while rclpy.ok():
        left = deadline - time.monotonic()
        if left <= 0:
            return True
        time.sleep(min(left, 0.05))
    return False


def header_stamp_ns(data):
    """Header stamp of a serialized message whose first field is std_msgs/Header [ns]."""
    # After the 4-byte CDR encapsulation header, whose second byte says the byte order.
    sec, nsec = struct.unpack_from('<iI' if data[1] & 1 else '>iI', data, 4)
    return sec * 1_000_000_000 + nsec


def import_type(msgtype):
    pkg, kind, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{pkg}.{kind}'), name)


def parse_args(argv):
    p = argparse.ArgumentParser(prog='bag_play', description=__doc__.split('\n')[0])
    p.add_argument('bag', help='bag directory')
    p.add_argument('-r', '--rate', type=float, default=1.0, help='playback rate factor')
    p.add_argument('--start', type=float, default=0.0, help='skip the first S seconds')
    p.add_argument('--topics', nargs='+', help='replay only these topics')
    p.add_argument('-x', '--exclude', nargs='+', default=[], help='do not replay these topics')
    p.add_argument('-l', '--loop', action='store_true', help='play again at the end')
    p.add_argument('--clock', nargs='?', type=float, const=100.0, default=None,
                   metavar='HZ', help='publish /clock at HZ (default 100) with the bag time')
    p.add_argument('-d', '--delay', type=float, default=0.0,
                   help='wait S wall seconds after creating publishers (discovery)')
    p.add_argument('-w', '--wait-for-subscribers', action='store_true',
                   help='before playing, wait until every replayed topic has a subscriber '
                        '(a message published before the match is lost to it)')
    p.add_argument('--quiet', action='store_true', help='no progress line')
    p.add_argument('--reliable', action='store_true',
                   help='publish every topic reliable with a deep queue, whatever was recorded')
    p.add_argument('--lockstep', metavar='TRIGGER:ANSWER',
                   help='after each TRIGGER message wait for an ANSWER message with the same '
                        'header stamp (e.g. /camera/image_raw:/vslam/status), so a replay '
                        'does not depend on how fast the machine is')
    p.add_argument('--lockstep-timeout', type=float, default=2.0,
                   help='wall seconds to wait for a lockstep answer')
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
                 if (not args.topics or c.topic in args.topics)
                 and c.topic not in args.exclude]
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
            self.pubs[c.id] = node.create_publisher(cls, c.topic, publisher_qos(c, args.reliable))
            self.conns.append(c)
        self.clock_pub = None
        if args.clock:
            self.clock_pub = node.create_publisher(Clock, '/clock', reliable(10))
        self.start_ns = reader.start_time + int(args.start * 1e9)
        self.end_ns = reader.end_time
        self.published = 0
        self.last_clock = 0
        self.trigger = self.answer = None
        self.answered = set()
        self.timeouts = 0
        self.answers = 0
        self.resent = 0     # first triggers sent again while no answer had come
        if args.lockstep:
            self._setup_lockstep(args.lockstep)

    def _setup_lockstep(self, spec):
        try:
            self.trigger, self.answer = spec.split(':')
        except ValueError:
            raise BagError(f'--lockstep takes TRIGGER:ANSWER topics, not {spec!r}') from None
        if self.trigger not in {c.topic for c in self.conns}:
            raise BagError(f'{self.reader.path}: lockstep trigger {self.trigger} not replayed')
        deadline = time.monotonic() + 10.0
        while True:
            types = dict(self.node.get_topic_names_and_types()).get(self.answer)
            if types:
                break
            if time.monotonic() > deadline:
                raise BagError(f'lockstep: nobody publishes {self.answer} (waited 10 s)')
            if not sleep_unless_shutdown(0.05):
                return
        self.node.create_subscription(import_type(types[0]), self.answer, self._on_answer,
                                      reliable(100), raw=True)
        # The answering node must receive the first messages too (a best-effort message
        # published before the match is simply gone): wait until it subscribes the trigger,
        # and until every replayed topic's publisher has matched the subscribers the graph
        # knows of (e.g. vslam_node's /camera/camera_info, without which a frame is skipped).
        pub = next(self.pubs[c.id] for c in self.conns if c.topic == self.trigger)
        while pub.get_subscription_count() == 0:
            if time.monotonic() > deadline:
                raise BagError(f'lockstep: nobody subscribes {self.trigger} (waited 10 s)')
            if not sleep_unless_shutdown(0.05):
                return
        while self._unmatched() and time.monotonic() < deadline:
            if not sleep_unless_shutdown(0.05):
                return
        sleep_unless_shutdown(SUBSCRIBER_SETTLE_S)

    def wait_for_subscribers(self):
        """Block until every replayed topic's publisher has matched a subscriber (--wait-for-
        subscribers); False if a shutdown signal came first."""
        t0 = time.monotonic()
        logged = False
        while True:
            waiting = [c.topic for c in self.conns
                       if self.pubs[c.id].get_subscription_count() == 0]
            if not waiting:
                break
            if not logged and time.monotonic() - t0 > 2.0:
                logged = True
                self.node.get_logger().info(f'waiting for subscribers on {" ".join(waiting)}')
            if not sleep_unless_shutdown(0.02):
                return False
        # Our publisher has matched; give the subscriber's side time to match us as well (a
        # best-effort reader drops samples of a writer it does not know yet).
        return sleep_unless_shutdown(SUBSCRIBER_SETTLE_S)

    def _unmatched(self):
        """Replayed topics whose publisher has matched fewer subscribers than the graph has."""
        return [c.topic for c in self.conns if self.pubs[c.id].get_subscription_count()
                < len(self.node.get_subscriptions_info_by_topic(c.topic))]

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
        last_progress = -1.0
        span = max(1, self.end_ns - self.start_ns)
        tty = sys.stderr.isatty()
        for conn, ts, data in iter_messages(self.reader, self.conns, self.start_ns):
            if not rclpy.ok():
                return False
            due = (ts - self.start_ns) / 1e9 / rate
            while True:
                now = time.monotonic() - t0_wall
                if clock_period is not None and now >= next_clock:
                    self._publish_clock(self.start_ns + int(now * rate * 1e9))
                    next_clock = now + clock_period
                wait = due - now
                if wait <= 0:
                    break
                if not sleep_unless_shutdown(min(wait, clock_period or wait, 0.05)):
                    return False
            if clock_period is not None:
                self._publish_clock(ts)
            self.pubs[conn.id].publish(data)
            self.published += 1
            if conn.topic == self.trigger:
                # Lockstep: the pacing clock stands still while the answer is awaited.
                waited = self._await_answer(header_stamp_ns(data), self.pubs[conn.id], data)
                t0_wall += waited
                next_clock += waited
            frac = (ts - self.start_ns) / span
            if not self.args.quiet and (frac - last_progress > (0.002 if tty else 0.1)):
                last_progress = frac
                line = (f'[bag_play] {frac * 100:5.1f} %  {(ts - self.start_ns) / 1e9:8.2f} s  '
                        f'{self.published} msgs')
                sys.stderr.write('\r' + line if tty else line + '\n')
                sys.stderr.flush()
        if not self.args.quiet:
            sys.stderr.write(f'{chr(13) if tty else ""}[bag_play] 100.0 %  '
                             f'{self.published} msgs published'
                             + (f', {self.timeouts} lockstep timeouts' if self.trigger else '')
                             + (f', first trigger sent {self.resent} more times' if self.resent
                                else '')
                             + '\n')
        return True

    def _await_answer(self, stamp_ns, pub, data):
        """Spin until the answer topic carries stamp_ns (or the timeout); returns wall s.

        Until the first answer has come, the trigger is sent again every FIRST_RESEND_S (up to
        FIRST_WAIT_S): the answering node's subscription may match ours only after the first
        one was published, and a best-effort message sent before that is lost to it."""
        t0 = t_sent = time.monotonic()
        first = self.answers == 0 and self.timeouts == 0
        timeout = max(self.args.lockstep_timeout, FIRST_WAIT_S) if first else \
            self.args.lockstep_timeout
        while stamp_ns not in self.answered:
            rclpy.spin_once(self.node, timeout_sec=0.002)
            now = time.monotonic()
            if first and now - t_sent > FIRST_RESEND_S and now - t0 < timeout:
                pub.publish(data)
                t_sent = now
                self.resent += 1
                continue
            if now - t0 > timeout:
                self.timeouts += 1
                if self.timeouts == 1:
                    self.node.get_logger().warning(
                        f'lockstep: no {self.answer} for {self.trigger} stamped '
                        f'{stamp_ns / 1e9:.6f} within {self.args.lockstep_timeout} s; '
                        'continuing (further occurrences are counted)')
                break
        self.answered.discard(stamp_ns)
        return time.monotonic() - t0

    def _on_answer(self, data):
        self.answers += 1
        self.answered.add(header_stamp_ns(data))


def main(argv=None):
    argv = sys.argv if argv is None else argv
    args = parse_args(remove_ros_args(argv)[1:])
    try:
        reader = open_reader(args.bag)
    except BagError as exc:
        print(f'bag_play: {exc}', file=sys.stderr)
        return 1

    def play(node):
        player = Player(node, reader, args)
        ready = player.wait_for_subscribers() if args.wait_for_subscribers else rclpy.ok()
        if ready and sleep_unless_shutdown(args.delay):
            while player.play_once() and args.loop:
                pass
            # Let reliable subscribers fetch the last samples before the publishers go away.
            sleep_unless_shutdown(0.3)

    try:
        return run('bag_play', lambda: rclpy.create_node('bag_play'), args=argv, spin=play)
    except BagError as exc:
        print(f'\nbag_play: {exc}', file=sys.stderr)
        return 1
    finally:
        reader.close()


if __name__ == '__main__':
    sys.exit(main())
