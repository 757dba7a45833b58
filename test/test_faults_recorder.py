"""bag_record SIGKILLed in the middle of a real-time flight: the repaired bag lacks <= 1 s.

sim_node (real time, camera on) + dcm_node + controller_node fly the vision_hold scenario on
the IMU attitude while bag_record records the sensor, truth and command topics. The recorder
is killed with SIGKILL; the flight goes on (the other nodes do not depend on it), a second
recorder is started, and `bag_info --repair` rebuilds the first bag. Every message the test
process received more than 1 s before the kill must be in the repaired bag.
"""
import os
import pathlib
import sys
import time

from harness import RosGraph, wait_until
from nav_msgs.msg import Odometry
import numpy as np
from quad_interfaces.msg import MotorCommand
from rosbags.highlevel import AnyReader
from rosbags.typesys import get_types_from_msg, get_typestore, Stores
from sensor_msgs.msg import Imu

sys.path.insert(0, os.path.join(os.path.dirname(__file__), 'fixtures'))
from fault_common import BEST_EFFORT, RELIABLE, t_of  # noqa: E402, I100

TOPICS = ['/sim/ground_truth', '/imu/data_raw', '/camera/image_raw', '/motors/command',
          '/imu/data']
MSG_DIR = pathlib.Path(__file__).parents[1] / 'src' / 'quad_interfaces' / 'msg'


def read_stamps(bag):
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(get_types_from_msg((MSG_DIR / 'MotorCommand.msg').read_text(),
                                      'quad_interfaces/msg/MotorCommand'))
    out = {t: [] for t in TOPICS}
    last_write = 0
    with AnyReader([pathlib.Path(bag)], default_typestore=store) as r:
        for conn, log_ns, raw in r.messages():
            out[conn.topic].append(round(t_of(r.deserialize(raw, conn.msgtype)), 6))
            last_write = max(last_write, log_ns)
    return out, last_write * 1e-9


def test_recorder_sigkill_mid_flight(tmp_path):
    bag = tmp_path / 'flight'
    with RosGraph(tmp_path) as g:
        cols = {
            '/sim/ground_truth': g.collect('/sim/ground_truth', Odometry, qos=RELIABLE),
            '/imu/data_raw': g.collect('/imu/data_raw', Imu, qos=BEST_EFFORT),
            '/motors/command': g.collect('/motors/command', MotorCommand, qos=RELIABLE),
        }
        rec = g.start('quad_sim', 'bag_record', '-o', bag, *TOPICS)
        g.start('quad_attitude', 'dcm_node')
        g.start('quad_attitude', 'controller_node', params={'attitude_source': 'imu'})
        # start_subscribers: the test's collector, the recorder, dcm_node and controller_node
        # listen to /imu/data_raw before the first sample (the recorder cannot hold what was
        # published before it subscribed).
        sim = g.start('quad_sim', 'sim_node', params={
            'time_mode': 'realtime', 'rig': 'gimbal', 'seed': 5, 'duration': 60.0,
            'scenario_file': 'scenario_vision_hold.yaml', 'start_subscribers': 4})
        gt = cols['/sim/ground_truth']
        assert gt.wait_for(200 * 6, timeout=60.0), sim.tail()   # 6 s into the flight
        g.kill(rec)            # returns once the process is gone
        killed, killed_wall = time.monotonic(), time.time()
        # the flight goes on without the recorder; a new recorder can join it
        rec2 = g.start('quad_sim', 'bag_record', '-o', tmp_path / 'second', *TOPICS[:2],
                       name='bag_record_2')
        others = [p for p in g.procs if p is not rec]

        def recorder_2_subscribed():
            return all(any(i.node_name == 'bag_record_2'
                           for i in g.node.get_subscriptions_info_by_topic(t))
                       for t in TOPICS[:2])
        assert wait_until(recorder_2_subscribed, timeout=30.0), rec2.tail()
        n = len(gt)
        assert gt.wait_for(n + 400, timeout=30.0)
        g.assert_running(*others)
        g.stop(rec2)
        g.stop(sim)
        broken = g.run('quad_sim', 'bag_info', bag)
        assert broken.returncode != 0 and '--repair' in broken.stderr
        assert 'Traceback' not in broken.stderr
        fixed = g.run('quad_sim', 'bag_info', '--repair', bag)
        assert fixed.returncode == 0, fixed.stderr
        second = g.run('quad_sim', 'bag_info', '--json', tmp_path / 'second')
        assert second.returncode == 0, second.stderr + rec2.output()
        got, last_write = read_stamps(bag)
        for topic, col in cols.items():
            before = [round(t_of(m), 6) for m, w in zip(col.msgs, col.times)
                      if w < killed - 1.0]
            assert len(before) > 100, topic
            missing = sorted(set(before) - set(got[topic]))
            if topic == '/imu/data_raw':      # best effort: the recorder may miss a few
                assert len(missing) <= 0.01 * len(before), (topic, len(missing))
            else:
                assert not missing, (topic, missing[:5], len(missing))
        # The repaired bag ends at most 1 s before the kill: the newest receive time it holds
        # (the recorder's system clock) against the wall time the recorder was gone.
        lost_s = killed_wall - last_write
        # images: contiguous at 60 Hz up to the end of the repaired bag
        img = np.array(sorted(got['/camera/image_raw']))
        gaps = np.diff(img)
        print(f'recorder SIGKILL: repaired bag ends {lost_s:.3f} s before the kill; '
              f'{sum(len(v) for v in got.values())} messages recovered; '
              f'images {len(img)}, largest gap {gaps.max() * 1e3:.1f} ms')
        assert 0.0 <= lost_s <= 1.0, lost_s
        assert len(img) > 60 * 4 and gaps.max() < 3.5 / 60.0
