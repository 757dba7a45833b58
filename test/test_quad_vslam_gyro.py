"""vslam_node with motion_model gyro on sim_node's gimbal rig: /vslam/pose_fast at the IMU rate,
attitude vs ground truth, the thesis /vslam/pose contract kept."""
import sys

from geometry_msgs.msg import PoseStamped
from harness import RosGraph
from nav_msgs.msg import Odometry
import numpy as np
from quad_interfaces.msg import VslamStatus
from rclpy.qos import qos_profile_sensor_data, QoSProfile


def _stamp(s):
    return s.sec + s.nanosec * 1e-9


def _wxyz(q):
    return [q.w, q.x, q.y, q.z]


def test_gyro_model_publishes_fast_pose(tmp_path):
    from quad_sim.evaluation import metrics
    with RosGraph(tmp_path) as g:
        # deep queues: a lagging test process must not drop what it counts
        deep = QoSProfile(depth=2000, reliability=qos_profile_sensor_data.reliability)
        fast = g.collect('/vslam/pose_fast', PoseStamped, qos=deep)
        poses = g.collect('/vslam/pose', PoseStamped, qos=QoSProfile(depth=2000))
        status = g.collect('/vslam/status', VslamStatus, qos=QoSProfile(depth=2000))
        truth = g.collect('/sim/ground_truth', Odometry, qos=deep)
        vs = g.start('quad_vslam', 'vslam_node', params={
            'motion_model': 'gyro', 'ransac': True, 'coarse_to_fine': True})
        # lockstep with vision: the sim waits for the /vslam/status of each frame, so every
        # frame is processed however loaded the machine is; it starts once vslam_node
        # subscribes the IMU and this test the ground truth
        sim = g.start('quad_sim', 'sim_node', params={
            'rig': 'gimbal', 'time_mode': 'lockstep', 'lockstep_wait_command': False,
            'lockstep_vision': True, 'vision_delay': 0.02, 'start_subscribers': 1,
            'scenario_file': 'scenario_hand_moved.yaml', 'duration': 7.0,
            'on_duration': 'hold'})
        assert status.wait_for(200, timeout=60.0), vs.tail() + sim.tail()
        g.assert_running()
    ft = np.array([_stamp(m.header.stamp) for m in fast.msgs])
    assert len(ft) > 100, vs.output()[-2000:]
    assert np.all(np.diff(ft) > 0)
    # one fast pose per 200 Hz IMU sample (a few lost to best-effort delivery)
    rate = (len(ft) - 1) / (ft[-1] - ft[0])
    assert rate > 150.0, rate
    assert all(m.header.frame_id == 'map' for m in fast.msgs[:10])
    # /vslam/pose keeps its contract: one per frame, at image stamps (60 Hz grid)
    pt = np.array([_stamp(m.header.stamp) for m in poses.msgs])
    frame_idx = (pt - 1000.0) * 60.0
    assert np.max(np.abs(frame_idx - np.round(frame_idx))) < 1e-3
    # attitude vs ground truth (the filter starts level at zero yaw like the rig)
    # metrics.Series takes w, x, y, z (the messages carry x, y, z, w)
    tq = [(_stamp(m.header.stamp), _wxyz(m.pose.pose.orientation)) for m in truth.msgs]
    ref = metrics.Series([a for a, _ in tq], [b for _, b in tq])
    est = metrics.Series(ft, [_wxyz(m.pose.orientation) for m in fast.msgs])
    _, e = metrics.attitude_errors(est, ref)
    st = metrics.axis_stats(e)
    print(f'pose_fast {rate:.0f} Hz, RMS', {a: round(st[a]['rms_deg'], 3) for a in st},
          file=sys.stderr)
    assert st['roll']['rms_deg'] < 0.2 and st['pitch']['rms_deg'] < 0.2
