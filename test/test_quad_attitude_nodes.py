"""Integration tests of dcm_node and controller_node: real executables, synthetic topics.

Everything is observed on messages with deadlines: the output topics, /controller/status and
the nodes' log as rcl_interfaces/Log on /rosout (in publication order, so a later record is
a marker: once it is in, every earlier one is too). An absence is proved by a later message
that went the same way.
"""
import math
import time

from geometry_msgs.msg import PoseStamped
from harness import RosGraph, wait_until
import numpy as np
from quad_attitude import conversions as cv
from quad_common import rotations
from quad_interfaces.msg import ControllerStatus, MotorCommand, RcChannels
from rcl_interfaces.msg import Log
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu, MagneticField

G = 9.80665
MAG_W = np.array([0.0, 2.2e-5, -4.1e-5])     # Earth field in ENU, north = +y [T]
RELIABLE = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)
STATUS_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)
BEST_EFFORT = QoSProfile(depth=500, reliability=ReliabilityPolicy.BEST_EFFORT)
# /rosout as rcl publishes it (reliable, transient local, keep last 1000)
ROSOUT_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)


def logged(rosout, node, text):
    """The /rosout records of `node` containing `text`, in order."""
    with rosout._cond:
        return [m for m in rosout.msgs if m.name == node and text in m.msg]


def matrix_from_euler(roll, pitch, yaw):
    return rotations.euler_to_rotation(roll, pitch, yaw)


def set_orientation(o, r):
    """Message quaternion o := rotation matrix r (x, y, z, w via quad_attitude.conversions)."""
    q = cv.to_quaternion(rotations.from_rotation(r))
    o.x, o.y, o.z, o.w = q.x, q.y, q.z, q.w


def _stamp(msg, t):
    msg.header.stamp.sec = int(math.floor(t))
    msg.header.stamp.nanosec = int(round((t - math.floor(t)) * 1e9))
    if msg.header.stamp.nanosec >= 1000000000:
        msg.header.stamp.sec += 1
        msg.header.stamp.nanosec -= 1000000000
    msg.header.frame_id = 'base_link'
    return msg


def _t(msg):
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def _raw(t, r, gyro=(0.0, 0.0, 0.0), accel=None):
    m = _stamp(Imu(), t)
    a = r.T @ [0.0, 0.0, G] if accel is None else accel
    m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z = (float(x) for x in gyro)
    m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z = \
        (float(x) for x in a)
    m.orientation_covariance[0] = -1.0
    return m


def _mag(t, r):
    m = _stamp(MagneticField(), t)
    b = r.T @ MAG_W
    m.magnetic_field.x, m.magnetic_field.y, m.magnetic_field.z = (float(x) for x in b)
    return m


def _rpy(msg):
    return np.degrees(cv.quat_to_euler(msg.orientation))


def _wait_sub(g, *pubs):
    for p in pubs:
        assert g.wait_for_subscriber(p, timeout=15.0), 'node did not subscribe'


def _prime(streams, t, timeout=15.0):
    """Publish still samples (5 ms stamps from t, a magnetometer sample every 4th) to each
    dcm_node of `streams` ((raw publisher, mag publisher, rotation, output collector)) until
    every one has answered, and return the next stamp. A publisher that sees the node's
    subscription (`_wait_sub`) does not mean the node's best-effort reader has matched the
    publisher yet: what comes before that is dropped, so a test counting its outputs starts
    after this. Stamps stay contiguous (no gap warning)."""
    deadline = time.monotonic() + timeout
    k = 0
    while not all(len(s[3]) for s in streams):
        assert time.monotonic() < deadline, 'dcm_node did not answer the priming samples'
        for raw, mag, r, _ in streams:
            if k % 4 == 0:
                mag.publish(_mag(t, r))
            raw.publish(_raw(t, r))
        t += 0.005
        k += 1
        time.sleep(0.002)
    for s in streams:
        s[3].clear()
    return t


def test_dcm_node_level_tilted_and_bad_input(tmp_path):
    with RosGraph(tmp_path) as g:
        a = g.start('quad_attitude', 'dcm_node', name='dcm_a')
        b = g.start('quad_attitude', 'dcm_node', name='dcm_b',
                    remap={'/imu/data_raw': '/b/imu/data_raw', '/imu/mag': '/b/imu/mag',
                           '/imu/data': '/b/imu/data'})
        rosout = g.collect('/rosout', Log, qos=ROSOUT_QOS)
        out_a = g.collect('/imu/data', Imu, qos=BEST_EFFORT)
        out_b = g.collect('/b/imu/data', Imu, qos=BEST_EFFORT)
        raw_a = g.publisher('/imu/data_raw', Imu, RELIABLE)
        mag_a = g.publisher('/imu/mag', MagneticField, RELIABLE)
        raw_b = g.publisher('/b/imu/data_raw', Imu, RELIABLE)
        mag_b = g.publisher('/b/imu/mag', MagneticField, RELIABLE)
        _wait_sub(g, raw_a, mag_a, raw_b, mag_b)

        r_level = matrix_from_euler(0.0, 0.0, math.pi / 2)    # level, facing north
        r_tilt = matrix_from_euler(math.radians(15), math.radians(-10), math.radians(30))
        t0 = _prime([(raw_a, mag_a, r_level, out_a), (raw_b, mag_b, r_tilt, out_b)], 90.0)
        good = []
        bad = set()
        t = t0
        for k in range(300):
            t = t0 + k * 0.005
            if k % 4 == 0:
                mag_a.publish(_mag(t, r_level))
                mag_b.publish(_mag(t, r_tilt))
            raw_a.publish(_raw(t, r_level))
            raw_b.publish(_raw(t, r_tilt))
            good.append(t)
            if k == 150:
                # bad samples between good ones: NaN, Inf, absurd, repeated, backwards
                for i, m in enumerate([
                        _raw(t + 0.001, r_level, gyro=(math.nan, 0, 0)),
                        _raw(t + 0.002, r_level, accel=(0, math.inf, G)),
                        _raw(t + 0.003, r_level, gyro=(500.0, 0, 0)),
                        _raw(t + 0.004, r_level, accel=(0, 0, 1e5))]):
                    raw_a.publish(m)
                    bad.add(round(_t(m), 6))
                    time.sleep(0.003)   # sensor-data QoS keeps 5: do not burst
                raw_a.publish(_raw(t, r_level, gyro=(1.0, 0, 0)))        # repeated stamp
                time.sleep(0.003)
                raw_a.publish(_raw(t - 0.0525, r_level, gyro=(1.0, 0, 0)))  # backwards
                bad.add(round(t - 0.0525, 6))
                bad_mag = _mag(t, r_level)
                bad_mag.magnetic_field.x = math.nan
                mag_a.publish(bad_mag)
            time.sleep(0.002)
        # gap of 0.5 s, then more level samples
        for k in range(100):
            tg = t + 0.5 + k * 0.005
            if k % 4 == 0:
                mag_a.publish(_mag(tg, r_level))
            raw_a.publish(_raw(tg, r_level))
            time.sleep(0.002)
        last = round(tg, 6)
        # (any of the last ten: best-effort delivery may drop the very last)
        assert out_a.wait_for(1, timeout=10.0, predicate=lambda m: _t(m) >= last - 0.05), \
            a.tail()
        assert out_b.wait_for(200, timeout=10.0), b.tail()
        g.assert_running(a, b)

        stamps = [round(_t(m), 6) for m in out_a.msgs]
        assert not bad & set(stamps), 'a bad sample produced an output'
        assert all(s2 > s1 for s1, s2 in zip(stamps, stamps[1:])), 'stamps not increasing'
        # Good samples come through before the bad ones, between them and the gap, and after
        # the gap (counted per stretch: best-effort delivery to this busy process may drop
        # some on a loaded machine).
        st = np.array(stamps)
        t_bad, t_gap = t0 + 150 * 0.005, t
        for lo, hi in ((t0 - 1e-6, t_bad), (t_bad, t_gap + 1e-6), (t_gap + 0.4, last + 1e-6)):
            n = int(np.sum((st > lo) & (st < hi)))
            assert n >= 20, f'{n} outputs in ({lo:.3f}, {hi:.3f}): {len(st)} in all'
        for m in out_a.msgs:
            rpy = _rpy(m)
            assert abs(rpy[0]) < 0.5 and abs(rpy[1]) < 0.5 and abs(rpy[2] - 90.0) < 0.5, rpy
            assert m.orientation_covariance[0] > 0 and m.header.frame_id == 'base_link'
        for m in out_b.msgs:
            np.testing.assert_allclose(_rpy(m), [15.0, -10.0, 30.0], atol=0.5)
        # linear acceleration passes through
        np.testing.assert_allclose([out_b.msgs[-1].linear_acceleration.x,
                                    out_b.msgs[-1].linear_acceleration.z],
                                   (r_tilt.T @ [0, 0, G])[[0, 2]], atol=1e-9)
        # A marker: a zero magnetic field (a new warning) after every sample above has been
        # handled; once its record is in, so is every earlier warning.
        zero = _mag(tg, r_level)
        zero.magnetic_field.x = zero.magnetic_field.y = zero.magnetic_field.z = 0.0
        mag_a.publish(zero)
        assert wait_until(lambda: logged(rosout, 'dcm_a', 'zero mag'), 10.0), a.tail()
        for text in ('non-finite gyro', 'non-finite accel', 'absurd gyro', 'absurd accel',
                     'repeated stamp', 'backwards stamp', 'gap of', 'non-finite mag'):
            n = len(logged(rosout, 'dcm_a', text))
            assert n == 1, f'{text!r} warned {n} times\n{a.tail()}'


SYNC_TIMEOUT = 2.0  # [s] wall: controller_node's wait for /imu/data (long: a busy machine)


class _Feeder:
    """Publishes /imu/data_raw, /imu/data, /rc/in and /vslam/pose with synthetic stamps."""

    def __init__(self, g):
        self.raw = g.publisher('/imu/data_raw', Imu, RELIABLE)
        self.imu = g.publisher('/imu/data', Imu, RELIABLE)
        self.rc = g.publisher('/rc/in', RcChannels, RELIABLE)
        self.pose = g.publisher('/vslam/pose', PoseStamped, RELIABLE)
        _wait_sub(g, self.raw, self.imu, self.rc, self.pose)
        self.t = 50.0
        self.stamps = []

    def estimate(self, t, rpy, gyro=(0, 0, 0)):
        """Publish a /imu/data sample (the DCM's output) at stamp t."""
        r = matrix_from_euler(*rpy)
        est = _raw(t, r, gyro=gyro)
        set_orientation(est.orientation, r)
        est.orientation_covariance[0] = 1e-4
        self.imu.publish(est)

    def run(self, n, ch=None, imu_rpy=(0, 0, 0), vision_rpy=None, gyro=(0, 0, 0)):
        r_imu = matrix_from_euler(*imu_rpy)
        for k in range(n):
            self.t += 0.005
            if ch is not None and k % 4 == 0:
                m = _stamp(RcChannels(), self.t)
                m.channels_us = [int(c) for c in ch]
                m.rssi = 255
                self.rc.publish(m)
            if vision_rpy is not None and k % 20 == 0:
                p = _stamp(PoseStamped(), self.t)
                p.header.frame_id = 'map'
                set_orientation(p.pose.orientation, matrix_from_euler(*vision_rpy))
                self.pose.publish(p)
            self.estimate(self.t, imu_rpy, gyro)
            time.sleep(0.001)
            self.raw.publish(_raw(self.t, r_imu, gyro=gyro))
            self.stamps.append(round(self.t, 6))
            time.sleep(0.002)
        return round(self.t, 6)


def test_controller_step_does_not_depend_on_the_arrival_order(tmp_path):
    """The raw sample and the DCM's /imu/data of one stamp come over two paths, in either
    order. Two controller_nodes get the same samples, one raw first, one /imu/data first:
    the same command for every stamp, with the DCM's gyro bias of that stamp. Armed at hover,
    first with raw and DCM roll rate 0.1 rad/s (no bias), then with raw 0.2 and DCM 0.1 (a bias
    of 0.1): the corrected rate, and so the command, stays that of the first phase. (The
    first samples are not compared: whether a node has an attitude for its very first raw
    sample depends on the order too.)"""
    with RosGraph(tmp_path) as g:
        topics = ('/imu/data_raw', '/imu/data', '/rc/in', '/motors/command')
        for name, prefix in (('ctl_raw_first', ''), ('ctl_imu_first', '/b')):
            g.start('quad_attitude', 'controller_node', name=name,
                    params={'imu_sync_timeout': SYNC_TIMEOUT},
                    remap={t: prefix + t for t in topics} if prefix else None)
        order = {'': ('/imu/data_raw', '/imu/data'), '/b': ('/imu/data', '/imu/data_raw')}
        pubs = {p: {t: g.publisher(p + t, m, RELIABLE)
                    for t, m in zip(topics[:3], (Imu, Imu, RcChannels))} for p in order}
        cmds = {p: g.collect(p + '/motors/command', MotorCommand, qos=RELIABLE) for p in order}
        _wait_sub(g, *(x for d in pubs.values() for x in d.values()))
        hover = [1500, 1500, 1400, 1500, 1000, 1000]
        t, phases = 50.0, {1: [], 2: []}
        for phase, raw_rate in ((1, 0.1), (2, 0.2)):
            deadline = time.monotonic() + 30.0
            while len(phases[phase]) < 80 and time.monotonic() < deadline:
                t = round(t + 0.005, 6)
                rc = _stamp(RcChannels(), t)
                rc.channels_us, rc.rssi = hover, 255
                msg = {'/imu/data_raw': _raw(t, np.eye(3), gyro=(raw_rate, 0.0, 0.0)),
                       '/imu/data': _raw(t, np.eye(3), gyro=(0.1, 0.0, 0.0))}
                set_orientation(msg['/imu/data'].orientation, np.eye(3))
                msg['/imu/data'].orientation_covariance[0] = 1e-4
                for p in order:
                    pubs[p]['/rc/in'].publish(rc)
                for k in range(2):
                    for p in order:
                        pubs[p][order[p][k]].publish(msg[order[p][k]])
                    time.sleep(0.002)
                # the next sample once both answered this one (as a lockstep sim does)
                if all(cmds[p].wait_for(1, timeout=5.0,
                                        predicate=lambda m: round(_t(m), 6) == t)
                       for p in order):
                    phases[phase].append(t)
            assert len(phases[phase]) == 80, (phase, len(phases[phase]))

        def by_stamp(p):
            return {round(_t(m), 6): (tuple(int(x) for x in m.pwm_us), m.armed)
                    for m in cmds[p].msgs}
        a, b = by_stamp(''), by_stamp('/b')
        stamps = phases[1][10:] + phases[2]         # from the first attitude on, both armed
        assert [a[s] for s in stamps] == [b[s] for s in stamps]
        ref = a[phases[1][-1]]
        assert ref[1] and ref[0][1] != ref[0][3], ref      # armed, the roll rate is acted on
        assert {a[s] for s in phases[2]} == {ref}


def test_controller_node(tmp_path):
    with RosGraph(tmp_path) as g:
        c = g.start('quad_attitude', 'controller_node',
                    params={'failsafe_disarm_s': 0.5, 'vision_timeout': 0.3, 'rc_timeout': 0.5,
                            'imu_sync_timeout': SYNC_TIMEOUT})
        cmds = g.collect('/motors/command', MotorCommand, qos=RELIABLE)
        status = g.collect('/controller/status', ControllerStatus, qos=STATUS_QOS)
        rosout = g.collect('/rosout', Log, qos=ROSOUT_QOS)
        f = _Feeder(g)
        deadline = time.monotonic() + 15.0      # until the command topic is matched both ways
        while len(cmds) == 0 and time.monotonic() < deadline:
            f.run(1)
            time.sleep(0.05)
        assert len(cmds) > 0, c.tail()
        warm = len(f.stamps)

        def wait_cmd(stamp):
            ok = cmds.wait_for(1, timeout=10.0, predicate=lambda m: round(_t(m), 6) == stamp)
            assert ok, c.tail()
            return [m for m in cmds.msgs if round(_t(m), 6) == stamp][-1]

        def last_status():
            assert status.wait_for(1, timeout=5.0)
            return status.msgs[-1]

        # 1. no RC yet: disarmed, all motors at minimum, every stamp answered
        last = f.run(20)
        m = wait_cmd(last)
        assert list(m.pwm_us) == [1000] * 4 and not m.armed
        # 2. RC with throttle low: still minimum
        low = [1500, 1500, 1000, 1500, 1000, 1000]
        m = wait_cmd(f.run(40, ch=low))
        assert list(m.pwm_us) == [1000] * 4 and not m.armed
        # 3. throttle near hover, level: armed, equal rotors at the collective. The step of a
        # sample uses the RC stamped before it: the hover RC stamped with the first sample
        # (and sent before it) counts from the next one, however early it arrived.
        hover = [1500, 1500, 1400, 1500, 1000, 1000]
        m = wait_cmd(f.run(1, ch=hover))
        assert list(m.pwm_us) == [1000] * 4 and not m.armed
        m = wait_cmd(f.run(1))
        assert m.armed
        m = wait_cmd(f.run(38, ch=hover))
        assert m.armed and int(max(m.pwm_us)) - int(min(m.pwm_us)) <= 2
        assert 1390 <= m.pwm_us[0] <= 1410
        st = last_status()
        assert st.source_active == ControllerStatus.SOURCE_IMU and st.armed
        assert not st.rc_failsafe
        # stamp echo: every raw stamp so far has exactly its command
        got = [round(_t(x), 6) for x in cmds.msgs]
        assert set(f.stamps[warm:]) <= set(got)
        assert set(got) <= set(f.stamps) and len(got) == len(set(got))

        # 4. IMU says rolled +10 deg: roll correction speeds up the right rotor (2)
        m = wait_cmd(f.run(20, ch=hover, imu_rpy=(math.radians(10), 0, 0)))
        assert int(m.pwm_us[1]) > int(m.pwm_us[3]) + 10

        # 5. channel 5 high: vision (rolled -10 deg) becomes the source
        vis = [1500, 1500, 1400, 1500, 2000, 1000]
        m = wait_cmd(f.run(40, ch=vis, vision_rpy=(math.radians(-10), 0, 0)))
        assert int(m.pwm_us[3]) > int(m.pwm_us[1]) + 10
        st = last_status()
        assert st.source_requested == ControllerStatus.SOURCE_VISION
        assert st.source_active == ControllerStatus.SOURCE_VISION and not st.vision_stale
        # 5b. vision 10 deg off the IMU (inside the 15 deg limit) for longer than
        # vision_sustained_s (0.5 s, counted from step 5): not used
        wait_cmd(f.run(80, ch=vis, vision_rpy=(math.radians(-10), 0, 0)))
        st = last_status()
        assert st.source_requested == ControllerStatus.SOURCE_VISION and not st.vision_stale
        assert st.source_active == ControllerStatus.SOURCE_IMU
        # 5c. vision within 5 deg of the IMU for vision_agree_s (0.5 s): used again
        wait_cmd(f.run(120, ch=vis, vision_rpy=(math.radians(-2), 0, 0)))
        assert last_status().source_active == ControllerStatus.SOURCE_VISION

        # 6. vision stops: after 0.3 s of stamps the IMU (level) takes over
        m = wait_cmd(f.run(120, ch=vis))
        st = last_status()
        assert st.vision_stale and st.source_active == ControllerStatus.SOURCE_IMU
        assert st.source_requested == ControllerStatus.SOURCE_VISION
        assert abs(int(m.pwm_us[1]) - int(m.pwm_us[3])) < 10
        # 7. a NaN gyro sample is answered (last command repeated), node stays up
        f.raw.publish(_raw(f.t + 0.001, np.eye(3), gyro=(math.nan, 0, 0)))
        wait_cmd(round(f.t + 0.001, 6))
        f.t += 0.001

        # 8. RC lost: failsafe with limited throttle, then motors stop after 0.5 s
        high = [1500, 1500, 1600, 1500, 1000, 1000]
        wait_cmd(f.run(20, ch=high))
        m = wait_cmd(f.run(130))            # 0.65 s without RC: failsafe active
        st = last_status()
        assert st.rc_failsafe
        assert any(x.armed and max(x.pwm_us) <= 1310 for x in cmds.msgs[-80:])
        m = wait_cmd(f.run(100))            # beyond rc_timeout + failsafe_disarm_s: stopped
        assert list(m.pwm_us) == [1000] * 4 and not m.armed
        # 9. RC back: failsafe cleared, armed again
        m = wait_cmd(f.run(40, ch=hover))
        assert m.armed and 1390 <= m.pwm_us[0] <= 1410
        assert not last_status().rc_failsafe
        # 10. a raw sample is answered after the /imu/data with its stamp, with that attitude
        # (here rolled +10 deg), not with the older (level) one
        t1 = round(f.t + 0.005, 6)
        f.raw.publish(_raw(t1, np.eye(3)))
        # marker: a status stamped t1 (the 10 Hz status carries the latest raw stamp) shows
        # the sample has been taken in; it must not have been answered
        assert status.wait_for(1, timeout=10.0, predicate=lambda s: round(_t(s), 6) == t1), \
            c.tail()
        assert not [m for m in cmds.msgs if round(_t(m), 6) == t1], 'answered before /imu/data'
        f.estimate(t1, (math.radians(10), 0, 0))
        m = wait_cmd(t1)
        assert m.armed and int(m.pwm_us[1]) > int(m.pwm_us[3]) + 10
        # 11. no /imu/data for a sample: answered after imu_sync_timeout, and the next sample
        # at once (the estimate that follows it, rolled -10 deg, is not waited for)
        t2, t3 = round(t1 + 0.005, 6), round(t1 + 0.010, 6)
        f.raw.publish(_raw(t2, np.eye(3)))
        wait_cmd(t2)
        sent = time.monotonic()
        f.raw.publish(_raw(t3, np.eye(3)))
        m = wait_cmd(t3)        # without its /imu/data, sooner than a sync timeout
        assert time.monotonic() - sent < SYNC_TIMEOUT, 'the next sample waited for /imu/data'
        assert m.armed and int(m.pwm_us[1]) > int(m.pwm_us[3]) + 10, list(m.pwm_us)
        f.estimate(t3, (math.radians(-10), 0, 0))
        g.assert_running(c)
        # A marker: an /rc/in without channels (a new warning); once its record is in, every
        # earlier warning of the node is too.
        f.rc.publish(_stamp(RcChannels(), f.t))
        assert wait_until(lambda: logged(rosout, 'controller_node', 'channels 1-4 missing'),
                          10.0), c.tail()

        def count(text):
            return len(logged(rosout, 'controller_node', text))
        assert count('vision pose stale') == 1
        assert count('RC lost') == 1 and count('non-finite gyro') >= 1
        assert count('no /imu/data within') == 1, c.tail()
        assert count('vision attitude disagrees with the IMU by 10.0 deg (> 5.0 for 0.5 s)') \
            == 1 and count('vision attitude agrees with the IMU again') == 1, c.tail()
