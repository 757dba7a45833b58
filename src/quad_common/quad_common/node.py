"""Node plumbing every quad-vision node shares (the only module here that imports rclpy).

- `run(name, node_class)`: main() of a node, with one-line start-up errors for bad
  parameters and malformed parameter files, exit code 0 on SIGINT/SIGTERM.
- `spin_node(node)`: the spin loop of every node: rclpy's single-threaded dispatch without most
  of its per-wait Python (bench/bench_spin.py).
- `declare(node, table)`: declare a quad_common.params table, typed, with its ranges.
- `set_priority(node, rt_priority, nice)`: the process's CPU priority (quad_common.sched),
  a refusal logged.
- QoS profiles of docs/CONTRACT.md; `WarnOnce`; message stamps ↔ seconds.
"""
import faulthandler
from inspect import iscoroutine
import re
import sys

from builtin_interfaces.msg import Time
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.exceptions import InvalidHandle, ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, qos_profile_sensor_data, QoSProfile,
                       ReliabilityPolicy)
from rclpy.serialization import deserialize_message
from rclpy.signals import SignalHandlerGuardCondition
from rclpy.subscription import Subscription

from . import sched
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


def set_priority(node, rt_priority, nice):
    """The CPU priority of the node's process (quad_common.sched): SCHED_FIFO at `rt_priority`
    (1..99), or with 0, or refused, nice value `nice`. A refusal (no CAP_SYS_NICE, RLIMIT_RTPRIO
    / RLIMIT_NICE too low) is one warning naming the remedy; the node goes on at the priority it
    has then. Returns what is in effect: ('fifo', priority), ('nice', value) or None."""
    log = node.get_logger()
    rt_priority, nice = int(rt_priority), int(nice)
    if rt_priority > 0:
        err = sched.fifo_threads(rt_priority)
        if err is None:
            log.info(f'running under SCHED_FIFO at priority {rt_priority}')
            return ('fifo', rt_priority)
        log.warning(f'SCHED_FIFO priority {rt_priority} refused ({err.strerror}): it needs '
                    f'CAP_SYS_NICE or an rtprio limit (/etc/security/limits.conf: "USER - '
                    f'rtprio {rt_priority}"); parameter rt_priority 0 uses nice alone without '
                    'this warning')
    err = sched.renice_threads(nice)
    if err is None:
        if nice:
            log.info(f'running at nice {nice}')
        return ('nice', nice)
    log.warning(
        f'nice {nice} refused ({err.strerror}): running at nice {sched.nice_of()}, so on a busy '
        'CPU its messages wait behind other processes. A priority above normal needs '
        f'CAP_SYS_NICE or a nice limit (/etc/security/limits.conf: "USER - nice {nice}"); '
        'parameter nice 0 keeps the normal priority without this warning')
    return None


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


def spin_node(node, until=None, timeout_sec=0.1):
    """Spin one node in this thread until its context shuts down or `until()` is true.

    The same work, in the same order, as rclpy's SingleThreadedExecutor on one node (per wait:
    waitables, timers, subscriptions, guard conditions, clients, services, each in the node's
    order; a message taken just before its callback; exceptions propagated), without most of
    its Python per wait: the wait set, the entities' handles and pointers are made again only
    when the node's entities change, no handle context is entered, no Task made per callback.
    That Python was two thirds of a simple node's CPU (bench/bench_graph.py).
    SIGINT/SIGTERM wake the wait (rclpy's signal guard condition); `until` is checked at least
    every `timeout_sec`. An entity destroyed by a callback is skipped for the rest of that
    wait. One thread only: no handle is held while waiting, so the node's entities must not be
    destroyed from another thread while it spins (rclpy's executors hold them; the test
    harness, which destroys a timer from the test's thread, stays on rclpy's)."""
    ctx = node.context
    sigint = _signal_guard(ctx)
    timeout_ns = int(timeout_sec * 1e9)
    message_only = Subscription.CallbackType.MessageOnly
    warn = WarnOnce(node.get_logger())
    entities = None
    try:
        while ctx.ok() and not (until is not None and until()):
            now = (list(node.waitables), list(node.timers), list(node.subscriptions),
                   list(node.guards), list(node.clients), list(node.services))
            if now != entities:
                entities = now
                wait_set = _wait_set(ctx, now)
                waitables = now[0]
                timers, subs, guards, clients, services = (
                    [(e.handle, e.handle.pointer, e) for e in kind] for kind in now[1:])
                subs = [(h, p, s.msg_type, s.raw, s.callback, s._callback_type is message_only)
                        for h, p, s in subs]
            wait_set.clear_entities()
            for w in waitables:
                w.add_to_wait_set(wait_set)
            for h, *_ in timers:
                wait_set.add_timer(h)
            for h, *_ in subs:
                wait_set.add_subscription(h)
            for h, *_ in guards:
                wait_set.add_guard_condition(h)
            wait_set.add_guard_condition(sigint.handle)
            for h, *_ in clients:
                wait_set.add_client(h)
            for h, *_ in services:
                wait_set.add_service(h)
            wait_set.wait(timeout_ns)
            if not ctx.ok():
                break
            for w in waitables:
                if w.is_ready(wait_set):
                    _run(w.execute(w.take_data()))
            ready = wait_set.get_ready_entities('timer')
            for h, p, t in timers if ready else ():
                if p in ready and _alive(h) and h.is_timer_ready():
                    h.call_timer()
                    _run(t.callback())
            ready = wait_set.get_ready_entities('subscription')
            for h, p, msg_type, raw, callback, only in subs if ready else ():
                if p in ready and _alive(h):
                    taken = _take(h, msg_type, raw, warn)
                    if taken is not None:
                        _run(callback(taken[0]) if only else callback(*taken))
            ready = wait_set.get_ready_entities('guard_condition')
            for h, p, g in guards if ready else ():
                if p in ready and g.callback is not None:
                    _run(g.callback())
            ready = wait_set.get_ready_entities('client')
            for h, p, c in clients if ready else ():
                if p in ready and _alive(h):
                    header, response = h.take_response(c.srv_type.Response)
                    if header is not None:
                        try:
                            future = c.get_pending_request(header.request_id.sequence_number)
                        except KeyError:    # the request was cancelled
                            continue
                        future.set_result(response)
            ready = wait_set.get_ready_entities('service')
            for h, p, s in services if ready else ():
                if p in ready and _alive(h):
                    request, header = h.service_take_request(s.srv_type.Request)
                    if header is not None:
                        s.send_response(s.callback(request, s.srv_type.Response()), header)
    except (InvalidHandle, RCLError):
        if ctx.ok():        # else: the context was shut down under the wait (SIGINT)
            raise


_SIGNAL_GUARDS = {}


def _signal_guard(ctx):
    """The guard condition rclpy's signal thread triggers on SIGINT/SIGTERM, one per context,
    destroyed when the context shuts down (as rclpy's executors destroy theirs), not when the
    spin ends: the spin ends on the signal while that thread may still be triggering it."""
    gc = _SIGNAL_GUARDS.get(id(ctx))
    if gc is None:
        gc = _SIGNAL_GUARDS[id(ctx)] = SignalHandlerGuardCondition(ctx)
        ctx.on_shutdown(lambda: _SIGNAL_GUARDS.pop(id(ctx)).destroy())
    return gc


def _alive(handle):
    """False once the entity was destroyed (by a callback of the same wait)."""
    try:
        with handle:
            return True
    except InvalidHandle:
        return False


def _take(handle, msg_type, raw, warn):
    """(message, info) of a ready subscription, or None. Typed messages are taken serialized
    and converted here: rclpy's typed take drops the Python error of a failed conversion and
    raises `RuntimeError: Unable to convert call argument '0'` (seen in sim_node, once in a
    test run), the message lost and the node ended; taken serialized, the error is logged
    (once per message type and error) and the conversion tried again, the message dropped
    only if it fails three times."""
    taken = handle.take_message(msg_type, True)
    if taken is None or raw:
        return taken
    data, info = taken
    for attempt in range(3):
        try:
            return deserialize_message(data, msg_type), info
        except Exception as exc:    # noqa: B902  (whatever the conversion raised)
            warn((msg_type, type(exc).__name__, attempt == 2),
                 f'converting a {msg_type.__name__} message failed: {exc!r}; '
                 + ('message dropped' if attempt == 2 else 'tried again'))
    return None


def _wait_set(ctx, entities):
    """An rcl wait set sized for the node's entities (and the signal guard condition)."""
    waitables, timers, subs, guards, clients, services = entities
    n = [len(subs), len(guards) + 1, len(timers), len(clients), len(services), 0]
    for w in waitables:
        e = w.get_num_entities()
        for i, k in enumerate(('num_subscriptions', 'num_guard_conditions', 'num_timers',
                               'num_clients', 'num_services', 'num_events')):
            n[i] += getattr(e, k)
    return _rclpy.WaitSet(*n, ctx.handle)


def _run(result):
    """Run a coroutine callback to its end (none of ours awaits anything else)."""
    if iscoroutine(result):
        try:
            result.send(None)
        except StopIteration:
            return
        raise RuntimeError('a callback awaited something: not supported by spin_node')


def run(name, node_class, args=None, spin=None):
    """main() of a node: clean start-up errors, spin, exit code 0 on SIGINT/SIGTERM.

    spin(node) replaces spin_node (e.g. a multi-threaded executor)."""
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
            (spin or spin_node)(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RCLError:
        if rclpy.ok():
            raise
        # SIGINT/SIGTERM shut the context down while spin() was building its wait set
    finally:
        # The node's work is done; what is left is rclpy's teardown. Its destruction of the node
        # (Node.destroy_node -> destroy_when_not_in_use, a C++ call that holds the GIL) has
        # hung for good in some test runs under load (a dcm_node and a controller_node after
        # SIGINT; their stacks from netns.kill_hung_group). faulthandler's watchdog is a C
        # thread that needs no GIL: TEARDOWN_S into a hung teardown it writes every thread's
        # stack to stderr and ends the process with exit code 1 (a Python timer thread
        # cannot run while the GIL is held, and did not).
        faulthandler.dump_traceback_later(TEARDOWN_S, exit=True)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        faulthandler.cancel_dump_traceback_later()
    return code


TEARDOWN_S = 5.0
