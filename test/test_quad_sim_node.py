"""sim_node end to end: lockstep determinism with a scripted controller, contract topics.

What the sim did (lockstep timeouts, rejected commands by kind) is read from its /diagnostics
counters, not from its log.
"""
import math

from diagnostic_msgs.msg import DiagnosticArray
from harness import RosGraph
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from quad_interfaces.msg import MotorCommand, RcChannels
from rclpy.qos import DurabilityPolicy, qos_profile_sensor_data, QoSProfile
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, FluidPressure, Image, Imu, MagneticField

DURATION = 1.5        # simulated seconds per run
BAD_AT_NS = 1000 * 10 ** 9 + 500 * 10 ** 6     # this IMU sample gets an out-of-range answer


LATCHED = QoSProfile(depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def sim_stats(msg):
    """{counter: int, 'finished': bool} of sim_node's status in a DiagnosticArray, or None."""
    for st in msg.status:
        if st.name.startswith('sim_node'):
            out = {kv.key: int(kv.value) for kv in st.values if kv.key != 'finished'}
            out['finished'] = any(kv.key == 'finished' and kv.value == 'true'
                                  for kv in st.values)
            return out
    return None


def final_stats(diag, timeout=10.0):
    """The counters sim_node published when its duration was reached."""
    def done(m):
        st = sim_stats(m)
        return st is not None and st['finished']
    assert diag.wait_for(1, timeout=timeout, predicate=done), [sim_stats(m) for m in diag.msgs]
    return sim_stats([m for m in diag.msgs if done(m)][-1])


def command_for(imu):
    """Trivial controller: hover plus a pitch/roll wobble and gyro rate damping.

    Feeding the noisy gyro back makes the trajectory depend on the sensor noise, so identical
    ground truth needs both the seed and the lockstep to work.
    """
    t = imu.header.stamp.sec + imu.header.stamp.nanosec * 1e-9 - 1000.0
    d = 60 * math.sin(2 * math.pi * 1.3 * t)
    u_roll = -400.0 * imu.angular_velocity.x + 0.5 * d
    u_pitch = -400.0 * imu.angular_velocity.y + d
    return [int(round(1395 - u_pitch)), int(round(1395 - u_roll)),
            int(round(1395 + u_pitch)), int(round(1395 + u_roll))]


def run_sim(tmp_path, seed, camera=True):
    with RosGraph(tmp_path) as g:
        pub = g.publisher('/motors/command', MotorCommand)
        answered = []

        def on_imu(msg):
            cmd = MotorCommand()
            cmd.header.stamp = msg.header.stamp
            cmd.header.frame_id = 'base_link'
            ns = msg.header.stamp.sec * 10 ** 9 + msg.header.stamp.nanosec
            cmd.pwm_us = [2500, 1500, 1500, 1500] if ns == BAD_AT_NS else command_for(msg)
            cmd.armed = True
            answered.append(ns)
            pub.publish(cmd)

        g.node.create_subscription(Imu, '/imu/data_raw', on_imu, qos_profile_sensor_data)
        sd = qos_profile_sensor_data
        cols = {
            'gt': g.collect('/sim/ground_truth', Odometry, qos=QoSProfile(depth=200)),
            'imu': g.collect('/imu/data_raw', Imu, qos=sd),
            'mag': g.collect('/imu/mag', MagneticField, qos=sd),
            'baro': g.collect('/baro', FluidPressure, qos=sd),
            'rc': g.collect('/rc/in', RcChannels, qos=QoSProfile(depth=50)),
            'clock': g.collect('/clock', Clock, qos=QoSProfile(depth=50)),
        }
        diag = g.collect('/diagnostics', DiagnosticArray, qos=LATCHED)
        if camera:
            cols['img'] = g.collect('/camera/image_raw', Image, qos=sd)
            cols['info'] = g.collect('/camera/camera_info', CameraInfo, qos=sd)
        proc = g.start('quad_sim', 'sim_node', params={
            'time_mode': 'lockstep', 'rig': 'gimbal', 'seed': seed, 'duration': DURATION,
            'camera_enabled': camera, 'lockstep_timeout': 5.0,
            'scenario_file': 'scenario_imu_hold.yaml',
            # the two /imu/data_raw subscriptions above (and the ground truth one) matched
            # before the first tick: a reliable message published before that is lost
            'start_subscribers': 2})
        proc.popen.wait(90.0)
        out = proc.output()
        code = g.stop(proc)
        assert code == 0, out
        n_gt = int(DURATION * 200)
        assert cols['gt'].wait_for(n_gt, timeout=5.0), (len(cols['gt']), out[-2000:])
        return cols, final_stats(diag), answered


def gt_array(col):
    rows = []
    for m in col.msgs:
        p, o = m.pose.pose.position, m.pose.pose.orientation
        w = m.twist.twist.angular
        rows.append([m.header.stamp.sec, m.header.stamp.nanosec, p.x, p.y, p.z,
                     o.x, o.y, o.z, o.w, w.x, w.y, w.z])
    return np.array(rows)


def test_lockstep_is_deterministic_and_topics_follow_the_contract(tmp_path):
    a, stats_a, ans_a = run_sim(tmp_path / 'a', seed=7, camera=True)
    b, stats_b, _ = run_sim(tmp_path / 'b', seed=7, camera=False)
    c, _, _ = run_sim(tmp_path / 'c', seed=8, camera=False)
    ga, gb, gc = gt_array(a['gt']), gt_array(b['gt']), gt_array(c['gt'])
    assert ga.shape == gb.shape == gc.shape == (int(DURATION * 200), 12)
    assert np.array_equal(ga, gb)              # bit-identical ground truth, same seed
    assert not np.array_equal(ga[:, 2:], gc[:, 2:])   # another seed: another noise draw
    # the IMU samples (best effort, compare those both runs received) are identical too
    imu_a = {(m.header.stamp.sec, m.header.stamp.nanosec): m.angular_velocity.x
             for m in a['imu'].msgs}
    common = [(k, m.angular_velocity.x) for m in b['imu'].msgs
              for k in [(m.header.stamp.sec, m.header.stamp.nanosec)] if k in imu_a]
    assert len(common) > 0.9 * DURATION * 200
    assert all(imu_a[k] == v for k, v in common)
    # the controller's wobble really moved the vehicle, so identity is not trivial
    assert np.abs(ga[:, 5:7]).max() > 1e-3
    for st in (stats_a, stats_b):
        assert st['timeouts'] == 0, st
        # exactly the one out-of-range answer rejected, for being outside 1000..2000 us
        assert st['rejected'] == 1 and st['rejected_outside'] == 1, st
    assert BAD_AT_NS in ans_a

    # -- contract checks on run a ---------------------------------------------------------
    imu = a['imu'].msgs
    assert len(imu) >= 0.95 * DURATION * 200
    assert all(m.header.frame_id == 'base_link' for m in imu)
    assert imu[0].orientation_covariance[0] == -1.0
    acc = np.array([[m.linear_acceleration.x, m.linear_acceleration.y,
                     m.linear_acceleration.z] for m in imu[:50]])
    assert abs(acc[:, 2].mean() - 9.81) < 0.3          # +g up, level and still on the gimbal
    # (an unanswered sample is re-sent with its stamp: the spacing of distinct stamps)
    stamps = sorted({m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in imu})
    assert stamps[0] >= 1000.0 and np.allclose(np.diff(stamps)[:50], 0.005, atol=1e-6)
    assert a['mag'].msgs[0].header.frame_id == 'base_link'
    f = a['mag'].msgs[0].magnetic_field
    assert math.hypot(f.x, f.y, f.z) == pytest.approx(48e-6, rel=0.05)
    assert 95000 < a['baro'].msgs[0].fluid_pressure < 101325
    assert len(a['rc'].msgs[0].channels_us) == 6
    gt0 = a['gt'].msgs[0]
    assert gt0.header.frame_id == 'map' and gt0.child_frame_id == 'base_link'
    clocks = [m.clock.sec + m.clock.nanosec * 1e-9 for m in a['clock'].msgs]
    assert np.all(np.diff(clocks) > 0)
    imgs, infos = a['img'].msgs, a['info'].msgs
    assert len(imgs) >= 0.9 * DURATION * 60
    im = imgs[0]
    assert (im.encoding, im.width, im.height, im.step) == ('mono8', 640, 480, 640)
    assert im.header.frame_id == 'camera_optical'
    info_stamps = {(i.header.stamp.sec, i.header.stamp.nanosec) for i in infos}
    assert (im.header.stamp.sec, im.header.stamp.nanosec) in info_stamps
    info = infos[0]
    assert info.header.frame_id == 'camera_optical' and info.distortion_model == 'plumb_bob'
    assert list(info.k) == [500.0, 0.0, 319.5, 0.0, 500.0, 239.5, 0.0, 0.0, 1.0]
    assert np.frombuffer(bytes(im.data), np.uint8).std() > 20     # textured, not blank


def test_lockstep_vision_waits_for_each_frame_and_times_out_once(tmp_path):
    """Hand scenario, no controller: the sim waits for /vslam/status of every frame.

    One frame is deliberately never answered: the sim must stall for lockstep_timeout at
    t_frame + vision_delay, warn once, and go on.
    """
    from quad_interfaces.msg import VslamStatus
    delay, timeout, skip = 0.05, 1.0, 10
    with RosGraph(tmp_path) as g:
        pub = g.publisher('/vslam/status', VslamStatus)
        frames = []

        def on_image(msg):
            frames.append(msg.header.stamp)
            if len(frames) - 1 == skip:
                return
            st = VslamStatus()
            st.header.stamp = msg.header.stamp
            st.header.frame_id = 'map'
            pub.publish(st)

        g.node.create_subscription(Image, '/camera/image_raw', on_image, qos_profile_sensor_data)
        gt = g.collect('/sim/ground_truth', Odometry, qos=QoSProfile(depth=200))
        g.collect('/imu/data_raw', Imu, qos=qos_profile_sensor_data)
        diag = g.collect('/diagnostics', DiagnosticArray, qos=LATCHED)
        proc = g.start('quad_sim', 'sim_node', params={
            'time_mode': 'lockstep', 'lockstep_wait_command': False, 'lockstep_vision': True,
            'vision_delay': delay, 'lockstep_timeout': timeout, 'duration': 1.0, 'rig': 'gimbal',
            'scenario_file': 'scenario_hand_moved.yaml',
            'start_subscribers': 1})    # the IMU collector, and the ground truth's, matched
        proc.popen.wait(60.0)
        out = proc.output()
        assert g.stop(proc) == 0, out
        assert gt.wait_for(200, timeout=5.0)
        st = final_stats(diag)
    assert len(frames) >= 55
    assert st['timeouts'] == 1 and st['vision_timeouts'] == 1, st
    # the one timeout is for the skipped frame (the sim names its stamp), and the ground truth
    # really stalls for ~timeout right after t_skip + delay (this test's receive times can
    # only lengthen a stall, so the largest gap is that one)
    assert st['last_vision_timeout_ns'] == frames[skip].sec * 10 ** 9 + frames[skip].nanosec
    t_skip = frames[skip].sec + frames[skip].nanosec * 1e-9
    stamps = np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in gt.msgs])
    gaps = np.diff(np.array(gt.times))
    i = int(np.argmax(gaps))
    assert gaps[i] > 0.8 * timeout
    assert abs(stamps[i] - (t_skip + delay)) <= 0.006


def test_realtime_applies_commands_rejects_bad_ones_and_stops_on_sigterm(tmp_path):
    import signal
    with RosGraph(tmp_path) as g:
        pub = g.publisher('/motors/command', MotorCommand)
        n = [0]

        def on_imu(msg):
            n[0] += 1
            cmd = MotorCommand()
            cmd.header.stamp = msg.header.stamp
            cmd.armed = True
            cmd.pwm_us = [1500] * 4                     # above hover: the vehicle climbs
            if n[0] in (20, 21, 22):
                cmd.pwm_us = [1500, 2100, 1500, 1500]   # out of range
            elif n[0] in (30, 31):
                cmd.header.stamp.sec -= 2               # stale
            pub.publish(cmd)

        g.node.create_subscription(Imu, '/imu/data_raw', on_imu, qos_profile_sensor_data)
        gt = g.collect('/sim/ground_truth', Odometry, qos=QoSProfile(depth=200))
        diag = g.collect('/diagnostics', DiagnosticArray, qos=LATCHED)
        proc = g.start('quad_sim', 'sim_node', params={
            'time_mode': 'realtime', 'rig': 'free', 'camera_enabled': False,
            'initial_position': [0.0, 0.0, 1.0],
            # a lagging test process still commands in time; the 2 s old ones are stale
            'command_max_age': 1.0})
        assert gt.wait_for(1, timeout=20.0, predicate=lambda m: m.pose.pose.position.z > 1.5)
        g.assert_running(proc)

        def rejected(m):    # the three out-of-range and (at least) the two stale ones
            st = sim_stats(m)
            return (st is not None and st['rejected_outside'] == 3
                    and st['rejected_stale'] >= 2)
        assert diag.wait_for(1, timeout=10.0, predicate=rejected), \
            ([sim_stats(m) for m in diag.msgs][-3:], proc.tail())
        assert g.stop(proc, sig=signal.SIGTERM) == 0
