"""Node plumbing every quad-vision node shares (the only module here that imports rclpy).

- `run(name, node_class)`: main() of a node, with one-line start-up errors for bad
  parameters and malformed parameter files, exit code 0 on SIGINT/SIGTERM.
- `declare(node, table)`: declare a quad_common.params table, typed, with its ranges.
- QoS profiles of docs/CONTRACT.md; `WarnOnce`; message stamps ↔ seconds.
"""
import re
import sys

from builtin_interfaces.msg import Time
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, qos_profile_sensor_data, QoSProfile,
                       ReliabilityPolicy)

from .stamps import stamp_to_s  # noqa: F401  (the nodes' stamps → seconds)

# Exceptions that mean "the configuration is wrong" while a node is being built.
CONFIG_ERRORS = (ParameterException, ValueError, TypeError, RCLError)
EXIT_CODE = 2

# docs/CONTRACT.md: "sensor data" = best effort, keep last 5
SENSOR_DATA = qos_profile_sensor_data


def sensor_data(depth):
    """Best effort, keep last `depth` (a sensor-data subscription that must not drop)."""
    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.BEST_EFFORT,
                      history=HistoryPolicy.KEEP_LAST)


def reliable(depth, latched=False):
    """Reliable, keep last `depth`; `latched`: transient local (late joiners get the last)."""
    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                      history=HistoryPolicy.KEEP_LAST,
                      durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                                  else DurabilityPolicy.VOLATILE))


def descriptor(p):
    """ParameterDescriptor of a quad_common.params.Param (description with unit, range)."""
    d = ParameterDescriptor(description=p.description + (f' [{p.unit}]' if p.unit else ''))
    if p.range is not None:
        lo, hi = p.range
        if isinstance(p.default, int) and not isinstance(p.default, bool):
            d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
        else:
            d.floating_point_range = [FloatingPointRange(from_value=float(lo),
                                                         to_value=float(hi), step=0.0)]
    return d


def declare(node, table):
    """Declare every Param of the table on node; returns {name: value}."""
    for p in table:
        node.declare_parameter(p.name, p.default, descriptor(p))
    return {p.name: node.get_parameter(p.name).value for p in table}


class WarnOnce:
    """A warning logged the first time its key comes up, never again."""

    def __init__(self, logger):
        self.logger = logger
        self.seen = set()

    def __call__(self, key, text):
        if key in self.seen:
            return False
        self.seen.add(key)
        self.logger.warning(text + ' (further occurrences are not logged)')
        return True


def s_to_stamp(t):
    """Seconds → builtin_interfaces/Time (rounded to the nanosecond)."""
    ns = int(round(t * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def error_text(exc):
    """A single line describing a configuration error."""
    text = ' '.join(str(exc).split())
    if isinstance(exc, ParameterException):
        if 'Reason: ' in text:     # InvalidParameterValueException: '... Reason: R: name'
            text = text.split('Reason: ', 1)[1].rsplit(': ', 1)[0]
        return f'bad parameter: {text}; not started'
    if isinstance(exc, RCLError):
        text = re.sub(r',? at \S+:\d+', '', text)      # rcl's source locations
        return f'cannot start: {text}'
    return f'configuration error: {text}; not started'


def spin_events(node):
    """Spin `node` on rclpy's C++ events executor (rclpy.experimental.EventsExecutor) instead
    of the Python SingleThreadedExecutor, whose wait set and dispatch are two thirds of a
    simple node's CPU (bench/bench_graph.py, issue 17). Callbacks run in the order their
    messages arrived. Used by bag_record only: its subscriptions are raw (no message is
    converted to Python). In a fresh-clone test run, sim_node on this executor died once
    taking a message, so the typed nodes stay on the Python executor."""
    from rclpy.experimental import EventsExecutor
    executor = EventsExecutor(context=node.context)
    executor.add_node(node)
    while node.context.ok():
        executor.spin_once(timeout_sec=0.1)


def run(name, node_class, args=None, spin=None):
    """main() of a node: clean start-up errors, spin, exit code 0 on SIGINT/SIGTERM.

    spin(node) replaces rclpy.spin (e.g. a multi-threaded executor)."""
    try:
        rclpy.init(args=args)
    except CONFIG_ERRORS as exc:    # malformed --ros-args or parameter file
        print(f'{name}: {error_text(exc)}', file=sys.stderr)
        return EXIT_CODE
    node = None
    code = 0
    try:
        try:
            node = node_class()
        except CONFIG_ERRORS as exc:    # out-of-range / wrongly typed parameter
            print(f'{name}: {error_text(exc)}', file=sys.stderr)
            code = EXIT_CODE
        else:
            (spin or rclpy.spin)(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RCLError:
        if rclpy.ok():
            raise
        # SIGINT/SIGTERM shut the context down while spin() was building its wait set
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code
