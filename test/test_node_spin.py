"""quad_common.node.spin_node, the single-node spin loop every quad-vision node runs on:
subscriptions (typed, raw, with message info), timers, services and `until`, against a peer
spun by rclpy's own executor (the harness node), over DDS in one process."""
import signal
import subprocess
import sys
import threading
import time

from harness import RosGraph, wait_until
import netns
import pytest
from quad_common import node as qnode
import rclpy
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import Imu
from std_srvs.srv import Trigger

RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)


class Spun:
    """A node spun by spin_node in a thread until stop is set."""

    def __init__(self, graph):
        self.node = rclpy.create_node('spun', context=graph.context)
        self.stop = threading.Event()
        self.error = []
        self.thread = threading.Thread(target=self._spin, daemon=True)

    def _spin(self):
        try:
            qnode.spin_node(self.node, until=self.stop.is_set, timeout_sec=0.05)
        except Exception as exc:    # noqa: B902  (reported by the test)
            self.error.append(exc)

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.stop.set()
        self.thread.join(5.0)
        self.node.destroy_node()
        return False


def _imu(k):
    m = Imu()
    m.header.stamp.sec = k
    m.linear_acceleration.z = float(k)
    return m


def test_spin_node_dispatches_messages_timers_and_services(tmp_path):
    with RosGraph(tmp_path) as g, Spun(g) as s:
        typed, raw, infos, ticks = [], [], [], []
        s.node.create_subscription(Imu, 'spin_a', typed.append, RELIABLE)
        s.node.create_subscription(Imu, 'spin_a', raw.append, RELIABLE, raw=True)
        s.node.create_subscription(Imu, 'spin_b', lambda m, info: infos.append((m, info)),
                                   RELIABLE)
        s.node.create_timer(0.02, lambda: ticks.append(time.monotonic()))

        def trigger(request, response):
            response.success = True
            response.message = f'{len(typed)} messages'
            return response
        s.node.create_service(Trigger, 'spin_trigger', trigger)

        pub_a = g.node.create_publisher(Imu, 'spin_a', RELIABLE)
        pub_b = g.node.create_publisher(Imu, 'spin_b', RELIABLE)
        assert g.wait_for_subscriber(pub_a, count=2, timeout=10.0)
        assert g.wait_for_subscriber(pub_b, timeout=10.0)
        for k in range(50):
            pub_a.publish(_imu(k))
        pub_b.publish(_imu(7))
        assert wait_until(lambda: len(typed) == 50 and len(raw) == 50 and infos, 10.0), \
            (len(typed), len(raw), len(infos))
        assert [m.header.stamp.sec for m in typed] == list(range(50))       # in order
        assert [m.linear_acceleration.z for m in typed] == [float(k) for k in range(50)]
        assert all(isinstance(r, bytes) for r in raw)
        assert [deserialize_message(r, Imu).header.stamp.sec for r in raw] == list(range(50))
        msg, info = infos[0]
        assert msg.header.stamp.sec == 7
        assert info['source_timestamp'] > 0 and info['received_timestamp'] > 0

        client = g.wait_for_service(Trigger, 'spin_trigger', timeout=10.0)
        assert client is not None
        response = g.call(client, Trigger.Request(), timeout=10.0)
        assert response is not None and response.success
        assert response.message == '50 messages'

        assert wait_until(lambda: len(ticks) >= 5, 10.0)
        assert not s.error
        s.stop.set()
        s.thread.join(5.0)
        assert not s.thread.is_alive()          # `until` ended the spin
        assert not s.error


def test_spin_node_takes_queued_messages_in_the_order_rclpy_does(tmp_path):
    """The nodes' determinism rests on the order in which ready messages are taken: one per
    ready subscription per wait, in the order the subscriptions were made (dcm_node makes
    /imu/mag before /imu/data_raw for that). The same stream of a flight's three rates
    (IMU every sample, magnetometer every 4th, camera every 6th), queued at two nodes with the
    same subscriptions, is taken in exactly the same order by spin_node and by rclpy's
    SingleThreadedExecutor."""
    deep = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    with RosGraph(tmp_path) as g:
        orders, nodes = {}, {}
        for name in ('spin_node', 'rclpy'):
            node = rclpy.create_node(f'order_{name}', context=g.context)
            order = orders[name] = []
            for topic in ('ord_mag', 'ord_raw', 'ord_cam'):     # as a node makes them
                node.create_subscription(
                    Imu, topic, lambda m, topic=topic, order=order:
                    order.append((topic, m.header.stamp.sec)), deep)
            nodes[name] = node
        topics = ('ord_raw', 'ord_mag', 'ord_cam')
        pubs = {t: g.node.create_publisher(Imu, t, deep) for t in topics}
        for pub in pubs.values():
            assert g.wait_for_subscriber(pub, count=2, timeout=10.0)
        sent = []
        for k in range(120):       # a flight's publication order: IMU, then what is due
            for topic, every in (('ord_raw', 1), ('ord_mag', 4), ('ord_cam', 6)):
                if k % every == 0:
                    pubs[topic].publish(_imu(k))
                    sent.append((topic, k))
        for pub in pubs.values():   # every sample is in both nodes' queues before they spin
            assert pub.wait_for_all_acked(Duration(seconds=10))
        qnode.spin_node(nodes['spin_node'], until=lambda: len(orders['spin_node']) == len(sent),
                        timeout_sec=0.05)
        ex = SingleThreadedExecutor(context=g.context)
        ex.add_node(nodes['rclpy'])
        deadline = time.monotonic() + 10.0
        while len(orders['rclpy']) < len(sent) and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        ex.shutdown()
        for node in nodes.values():
            node.destroy_node()
    assert sorted(orders['rclpy']) == sorted(sent)
    assert orders['spin_node'] == orders['rclpy']
    # one of each ready subscription per wait, in the order they were made: interleaved
    assert orders['rclpy'][:3] == [('ord_mag', 0), ('ord_raw', 0), ('ord_cam', 0)]


def test_spin_node_retries_a_failed_conversion_and_logs_it(tmp_path, monkeypatch):
    """A conversion that fails (rclpy's typed take then loses the message and ends the node)
    is tried again: the message arrives, in order, and the failure is logged once."""
    real = qnode.deserialize_message
    failures = []

    def flaky(data, msg_type):
        if msg_type is Imu and real(data, msg_type).header.stamp.sec == 3 and not failures:
            failures.append(1)
            raise MemoryError('injected')
        return real(data, msg_type)
    monkeypatch.setattr(qnode, 'deserialize_message', flaky)
    logged = []
    with RosGraph(tmp_path) as g, Spun(g) as s:
        monkeypatch.setattr(qnode.WarnOnce, '__call__',
                            lambda self, key, text: logged.append(text))
        got = []
        s.node.create_subscription(Imu, 'spin_c', got.append, RELIABLE)
        pub = g.node.create_publisher(Imu, 'spin_c', RELIABLE)
        assert g.wait_for_subscriber(pub, timeout=10.0)
        for k in range(6):
            pub.publish(_imu(k))
        assert wait_until(lambda: len(got) == 6, 10.0), len(got)
        assert [m.header.stamp.sec for m in got] == list(range(6))
        assert failures == [1]
        assert logged == ["converting a Imu message failed: MemoryError('injected'); "
                          'tried again']
        assert not s.error


def test_spin_node_propagates_a_callback_exception(tmp_path):
    """As rclpy.spin: an exception raised by a callback ends the spin with that exception."""
    with RosGraph(tmp_path) as g, Spun(g) as s:
        def boom(msg):
            raise ValueError(f'callback failed at {msg.header.stamp.sec}')
        s.node.create_subscription(Imu, 'spin_d', boom, RELIABLE)
        pub = g.node.create_publisher(Imu, 'spin_d', RELIABLE)
        assert g.wait_for_subscriber(pub, timeout=10.0)
        pub.publish(_imu(4))
        assert wait_until(lambda: s.error, 10.0)
        s.thread.join(5.0)
        assert not s.thread.is_alive()
        assert [str(e) for e in s.error] == ['callback failed at 4']


HANGING_NODE = """
import ctypes, sys
from quad_common import node as qnode
from rclpy.node import Node


class Hanging(Node):
    def __init__(self):
        super().__init__('hanging')
        self.up = self.create_timer(0.01, self.spinning)

    def spinning(self):            # 'up' once spinning: a SIGINT before run() holds the node
        self.destroy_timer(self.up)  # would end the constructor, and no teardown would run
        print('up', flush=True)

    def destroy_node(self):        # a teardown that never ends, in C code holding the GIL
        ctypes.PyDLL(None).sleep(120)  # (as rclpy's destroy_when_not_in_use did)


sys.exit(qnode.run('hanging', Hanging))
"""


def test_run_ends_a_hung_teardown(tmp_path):
    """A node whose teardown hangs after SIGINT in C code that holds the GIL (rclpy's
    Node.destroy_node has, in test runs) still exits TEARDOWN_S after the teardown began, with
    exit code 1 and the stacks on stderr, which the harness recognises (netns.teardown_hung)."""
    with RosGraph(tmp_path) as g:      # its domain, log folder and environment
        proc = subprocess.Popen([sys.executable, '-c', HANGING_NODE], env=g.env, text=True,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        try:
            assert proc.stdout.readline().strip() == 'up'
            t0 = time.monotonic()
            proc.send_signal(signal.SIGINT)
            _, err = proc.communicate(timeout=qnode.TEARDOWN_S + 30.0)
            took = time.monotonic() - t0
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    assert proc.returncode == netns.TEARDOWN_HUNG_EXIT, err
    assert 'Timeout (0:00:05)!' in err and 'in destroy_node' in err, err
    assert netns.teardown_hung(proc.returncode, err)
    assert not netns.teardown_hung(0, err) and not netns.teardown_hung(1, 'Traceback ...')
    with pytest.warns(RuntimeWarning, match='ended by its teardown watchdog'):
        assert netns.reported_teardown_hung('hanging', proc.returncode, lambda: err)
    assert not netns.reported_teardown_hung('hanging', 0, lambda: 1 / 0)   # output not read
    assert qnode.TEARDOWN_S <= took < qnode.TEARDOWN_S + 25.0, took
