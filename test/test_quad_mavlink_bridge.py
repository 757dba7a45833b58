"""bridge_node against a fake ArduCopter (pymavlink) over UDP, a pseudo-terminal and signing.

Checks: streams requested with SET_MESSAGE_INTERVAL for the right message ids and rates; the
published topics carry the fake's values converted to ENU/FLU and SI units, at the requested
rates; vision estimates reach the fake in NED/FRD; the heartbeat watchdog and reconnect work
when the fake autopilot is killed and restarted (and when the serial device vanishes);
garbage, truncated frames, unknown messages and a second system id neither crash the node nor
leak into the topics; MAVLink 2 signing drops unsigned / wrongly signed frames; the ground
link forwards telemetry and nothing comes back.

Everything is observed on messages with deadlines: the topics, /mavlink/status, what the fake
autopilot received, and the bridge's log as rcl_interfaces/Log on /rosout (level and text,
in publication order). An absence ("nothing more is sent") is proved by a later message
that went the same way (a marker), or, where no marker can follow the same path, watched for
a window tied to the period that would have sent it.
"""
import math
import os
import pathlib
import threading
import time
import tty

from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from harness import RosGraph, wait_until
import numpy as np
from pymavlink import mavutil
from quad_interfaces.msg import LinkStatus, MotorCommand, RcChannels, VslamStatus
from quad_mavlink_bridge.fake_autopilot import ARDUPILOT_BOOT_TEXT, FakeAutopilot, FakeState, mav
from rcl_interfaces.msg import Log
from rclpy.qos import DurabilityPolicy, qos_profile_sensor_data, QoSProfile, ReliabilityPolicy
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import FluidPressure, Imu, MagneticField
from std_srvs.srv import SetBool

STATUS_QOS = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
# /rosout as rcl publishes it (reliable, transient local, keep last 1000)
ROSOUT_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)
BASE_PARAMS = {
    'heartbeat_timeout': 1.5,
    'reconnect_max': 0.5,
    'rate_imu': 100.0,
    'rate_attitude': 50.0,
    'rate_scaled_pressure': 10.0,
    'rate_rc_channels': 10.0,
    'rate_servo_output_raw': 10.0,
}
EXPECTED_INTERVALS_US = {
    mav.MAVLINK_MSG_ID_RAW_IMU: 10000.0,
    mav.MAVLINK_MSG_ID_ATTITUDE: 20000.0,
    mav.MAVLINK_MSG_ID_SCALED_PRESSURE: 100000.0,
    mav.MAVLINK_MSG_ID_RC_CHANNELS: 100000.0,
    mav.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: 100000.0,
}


def last(col):
    with col._cond:
        return col.msgs[-1] if col.msgs else None


def expected_attitude_enu(st):
    """Independent reference (scipy): R_ENU_FLU = R_ENU_NED R_NED_FRD R_FRD_FLU."""
    r_ned_frd = Rotation.from_euler('ZYX', [st.yaw, st.pitch, st.roll]).as_matrix()
    r_enu_ned = np.array([[0, 1, 0], [1, 0, 0], [0, 0, -1.0]])
    r_frd_flu = np.diag([1.0, -1.0, -1.0])
    return Rotation.from_matrix(r_enu_ned @ r_ned_frd @ r_frd_flu)


def quat_of(msg):
    o = msg.orientation
    return Rotation.from_quat([o.x, o.y, o.z, o.w])


def requested(fake):
    return {mid: iv for _, mid, iv in fake.requests}


def logged(rosout, text, level=None, node='bridge_node'):
    """The /rosout records of `node` containing `text` (at `level`, if given), in order."""
    with rosout._cond:
        return [m for m in rosout.msgs if m.name == node and text in m.msg
                and (level is None or m.level == level)]


def collect_all(g):
    # best effort like the publishers, with a deep queue: the fake sends late ticks in a burst
    # and this test process may be busy when they arrive
    deep = QoSProfile(depth=500, reliability=qos_profile_sensor_data.reliability)
    return {
        'imu': g.collect('/imu/data_raw', Imu, qos=deep),
        'mag': g.collect('/imu/mag', MagneticField, qos=deep),
        'baro': g.collect('/baro', FluidPressure, qos=deep),
        'rc': g.collect('/rc/in', RcChannels),
        'att': g.collect('/mavlink/attitude', Imu, qos=deep),
        'servo': g.collect('/mavlink/servo_output', MotorCommand, qos=deep),
        'status': g.collect('/mavlink/status', LinkStatus, qos=STATUS_QOS),
        'log': g.collect('/rosout', Log, qos=ROSOUT_QOS),
    }


def check_values(c, st):
    """Every stream published, with the fake's values converted (hand-checked numbers)."""
    for k in ('imu', 'mag', 'baro', 'rc', 'att', 'servo'):
        assert c[k].wait_for(3, timeout=10.0), f'no messages on {k}'
    imu = last(c['imu'])
    assert imu.header.frame_id == 'base_link'
    assert imu.orientation_covariance[0] == -1.0
    a, w = imu.linear_acceleration, imu.angular_velocity
    # (100, -50, -1000) mG FRD -> FLU m/s^2; (10, -20, 30) mrad/s FRD -> FLU rad/s.
    np.testing.assert_allclose([a.x, a.y, a.z], [0.980665, 0.4903325, 9.80665], rtol=1e-6)
    np.testing.assert_allclose([w.x, w.y, w.z], [0.010, 0.020, -0.030], rtol=1e-6)
    m = last(c['mag']).magnetic_field
    np.testing.assert_allclose([m.x, m.y, m.z], [2e-5, 1e-5, -4e-5], rtol=1e-6)
    assert last(c['baro']).fluid_pressure == 101325.0
    rc = last(c['rc'])
    assert list(rc.channels_us) == list(st.rc_us) and rc.rssi == 200
    # servo1..4 = (1100, 1200, 1300, 1400) = motors right, left, front, back
    # -> rotors front, right, rear, left.
    assert list(last(c['servo']).pwm_us) == [1300, 1100, 1400, 1200]
    att = last(c['att'])
    err = (quat_of(att) * expected_attitude_enu(st).inv()).magnitude()
    assert err < 1e-6, f'attitude off by {err} rad'
    r = att.angular_velocity
    np.testing.assert_allclose([r.x, r.y, r.z], [0.01, 0.02, -0.03], rtol=1e-6)


def stamp_s(stamp):
    return stamp.sec + stamp.nanosec * 1e-9


def stamp_span(col):
    """Seconds between the stamps of the first and the last message collected."""
    with col._cond:
        if len(col.msgs) < 2:
            return 0.0
        return stamp_s(col.msgs[-1].header.stamp) - stamp_s(col.msgs[0].header.stamp)


def vision_at(fake, y_ned):
    """VISION_POSITION_ESTIMATEs that carry NED y (= ENU x) `y_ned`: a marker pose."""
    return [m for _, m in fake.messages('VISION_POSITION_ESTIMATE') if abs(m.y - y_ned) < 1e-6]


def check_stamps_and_rate(col, hz, fake, seconds=2.0, stream='RAW_IMU'):
    """The requested rate reaches ROS, on the autopilot's clock, in the ROS time base.

    Nothing here depends on how fast this (shared, loaded) machine runs the fake or this
    test: the fake sends every tick of its clock stamped with the tick time and records the
    ticks it sent, and everything is compared on stamps, not on receive times.
    """
    col.clear()
    # `seconds` of the autopilot's clock, however long this machine takes to deliver them
    assert wait_until(lambda: stamp_span(col) >= seconds, seconds + 10.0), \
        f'{len(col)} messages spanning {stamp_span(col):.2f} s'
    with col._cond:
        msgs = list(col.msgs)
        times = np.array(col.times)
    ticks = np.array(fake.sent_ticks[stream])
    assert len(msgs) >= 20, f'only {len(msgs)} messages in {seconds} s'
    stamps = np.array([stamp_s(m.header.stamp) for m in msgs])
    assert np.all(np.diff(stamps) > 0), 'stamps not increasing'
    # Stamp spacing follows the autopilot clock (10 ms), not the receive jitter.
    np.testing.assert_allclose(np.median(np.diff(stamps)), 1.0 / hz, rtol=0.02)
    # Stamps are the ticks' times in the ROS (wall) time base: each within 3 ms of a tick
    # sent (the time sync's error; the ticks are 1/hz apart), none after its receipt.
    k = np.clip(np.searchsorted(ticks, stamps), 1, len(ticks) - 1)
    err = np.minimum(np.abs(stamps - ticks[k - 1]), np.abs(stamps - ticks[k]))
    assert np.median(err) < 0.003, f'median stamp - tick {np.median(err) * 1e3:.1f} ms'
    wall_minus_mono = time.time() - time.monotonic()
    assert np.all(stamps <= times + wall_minus_mono + 0.01), 'stamps after their receipt'
    # (nearly) every tick sent between the first and the last stamp is published
    sent = np.count_nonzero((ticks >= stamps[0] - 0.005) & (ticks <= stamps[-1] + 0.005))
    assert len(msgs) >= 0.9 * sent, f'published {len(msgs)} of {sent}'


class GroundReceiver:
    """Plain pymavlink GCS on the ground link."""

    def __init__(self, url):
        self.conn = mavutil.mavlink_connection(url, dialect='ardupilotmega')
        self.seen = {}
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()

    def _run(self):
        while not self._stop.is_set():
            m = self.conn.recv_match(blocking=True, timeout=0.1)
            if m is not None and m.get_type() != 'BAD_DATA':
                key = (m.get_type(), m.get_srcSystem())
                self.seen[key] = self.seen.get(key, 0) + 1
                if m.get_type() == 'ATTITUDE':
                    self.last_attitude = m

    def send_command(self):
        # A GCS trying to arm the vehicle through the ground link.
        self.conn.mav.command_long_send(1, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1,
                                        0, 0, 0, 0, 0, 0)

    def close(self):
        self._stop.set()
        self._t.join(2.0)
        self.conn.close()


def test_udp_streams_values_vision_ground_and_arm(tmp_path):
    ground = GroundReceiver('udpin:127.0.0.1:14621')
    with RosGraph(tmp_path) as g:
        c = collect_all(g)
        bridge = g.start('quad_mavlink_bridge', 'bridge_node', params=dict(
            BASE_PARAMS, connection_url='udpin:127.0.0.1:14620',
            ground_url='udpout:127.0.0.1:14621'))
        assert g.wait_for_topic('/mavlink/status')
        fake = FakeAutopilot('udpout:127.0.0.1:14620').start()
        try:
            # Streams requested for exactly the right ids and intervals.
            assert wait_until(lambda: set(requested(fake)) >= set(EXPECTED_INTERVALS_US), 8)
            assert requested(fake) == EXPECTED_INTERVALS_US
            check_values(c, fake.state)
            check_stamps_and_rate(c['imu'], 100.0, fake)
            assert c['status'].wait_for(1, predicate=lambda s: s.connected and s.mode ==
                                        'STABILIZE' and s.system_id == 1 and s.autopilot ==
                                        mav.MAV_AUTOPILOT_ARDUPILOTMEGA)

            # Vision out: pose of base_link in map (ENU/FLU) -> NED/FRD.
            pub = g.publisher('/vslam/pose', PoseStamped)
            pub_st = g.publisher('/vslam/status', VslamStatus)
            assert g.wait_for_subscriber(pub) and g.wait_for_subscriber(pub_st)
            st = VslamStatus()
            st.reset_count = 259  # -> reset_counter 3 (uint8)
            pub_st.publish(st)
            # ENU yaw 0 (nose east), pitch nose-down 10 deg (FLU +y rotation), at
            # (east 1, north 2, up 3): NED (2, 1, -3), roll 0, pitch -10 deg, yaw +90 deg.
            q = Rotation.from_euler('y', 10, degrees=True).as_quat()
            stamps = []
            for _ in range(15):
                msg = PoseStamped()
                msg.header.stamp = g.node.get_clock().now().to_msg()
                stamps.append(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9)
                msg.header.frame_id = 'map'
                msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = 1.0, 2.0, 3.0
                o = msg.pose.orientation
                o.x, o.y, o.z, o.w = q
                pub.publish(msg)
                time.sleep(1 / 30)
            assert wait_until(lambda: len(fake.messages('VISION_POSITION_ESTIMATE')) >= 12, 5)
            t_rx, v = fake.messages('VISION_POSITION_ESTIMATE')[-1]
            np.testing.assert_allclose([v.x, v.y, v.z], [2, 1, -3], atol=1e-6)
            np.testing.assert_allclose([v.roll, v.pitch, v.yaw],
                                       [0, math.radians(-10), math.radians(90)], atol=1e-6)
            assert v.reset_counter == 3 and math.isnan(v.covariance[0])
            # A pose with NaN is dropped with one warning. Good marker poses (ENU x = 5, then
            # 6) before and after the bad ones: the subscription takes them in order, so once
            # the second marker is at the autopilot the bad poses have been handled.
            marker = PoseStamped()
            marker.header.stamp = g.node.get_clock().now().to_msg()
            marker.pose.position.x = 5.0
            marker.pose.orientation.w = 1.0
            pub.publish(marker)
            assert wait_until(lambda: vision_at(fake, 5.0), 5)
            n_vis = len(fake.messages('VISION_POSITION_ESTIMATE'))
            bad = PoseStamped()
            bad.header.stamp = g.node.get_clock().now().to_msg()
            bad.pose.position.x = float('nan')
            bad.pose.orientation.w = 1.0
            for _ in range(3):
                pub.publish(bad)
            marker.header.stamp = g.node.get_clock().now().to_msg()
            marker.pose.position.x = 6.0
            pub.publish(marker)
            assert wait_until(lambda: vision_at(fake, 6.0), 5)
            assert len(fake.messages('VISION_POSITION_ESTIMATE')) == n_vis + 1  # the marker
            assert wait_until(lambda: logged(c['log'], 'non-finite', Log.WARN), 5)
            # (that it was logged once only is counted below, after a later log line)
            # usec is the pose's stamp in the autopilot's boot time: within 15 ms (half the
            # spacing of the poses) of the boot time of one of the stamps sent, and not after
            # the message arrived.
            sync_err = min(abs(v.usec - fake.boot_us(s)) for s in stamps) * 1e-6
            assert sync_err < 0.015, sync_err
            assert v.usec <= fake.boot_us(t_rx) + 5000

            # With /vslam/pose_cov the covariance goes along (east var 1 -> y, north 2 -> x).
            pub_cov = g.publisher('/vslam/pose_cov', PoseWithCovarianceStamped)
            assert g.wait_for_subscriber(pub_cov)
            n0 = len(fake.messages('VISION_POSITION_ESTIMATE'))
            for i in range(5):
                mc = PoseWithCovarianceStamped()
                mc.header.stamp = g.node.get_clock().now().to_msg()
                mc.pose.pose.orientation.w = 1.0
                cov = np.diag([1.0, 2.0, 3.0, 0.01, 0.02, 0.03])
                mc.pose.covariance = cov.ravel().tolist()
                pub_cov.publish(mc)
                if i == 0:
                    assert wait_until(
                        lambda: len(fake.messages('VISION_POSITION_ESTIMATE')) > n0, 3)
                else:
                    pub.publish(msg)  # the plain pose is ignored while pose_cov flows
                time.sleep(0.05)  # (20 Hz)
            # A marker pose_cov (ENU x = 4) after the last plain pose: once it is at the
            # autopilot, the plain poses before it have been handled.
            mc.header.stamp = g.node.get_clock().now().to_msg()
            mc.pose.pose.position.x = 4.0
            pub_cov.publish(mc)
            assert wait_until(lambda: vision_at(fake, 4.0), 5)
            vis = [m for _, m in fake.messages('VISION_POSITION_ESTIMATE')[n0:]]
            assert abs(vis[-1].y - 4.0) < 1e-6, 'estimates after the marker'
            vis = vis[:-1]
            assert len(vis) == 5, f'{len(vis)} estimates for 5 pose_cov (+4 ignored poses)'
            tri = vis[-1].covariance
            assert (tri[0], tri[6], tri[11], tri[15], tri[18], tri[20]) == pytest_approx(
                [2.0, 1.0, 3.0, 0.01, 0.02, 0.03])

            # Arming only through the service.
            assert not fake.armed
            cli = g.wait_for_service(SetBool, '/bridge_node/arm')
            assert cli is not None
            resp = g.call(cli, SetBool.Request(data=True))
            assert resp is not None and resp.success, resp
            assert fake.armed
            assert c['status'].wait_for(1, timeout=3.0, predicate=lambda s: s.armed)
            # /rosout comes in the order it was logged: with this later line in, every
            # warning about the NaN poses is too, and there was one.
            assert wait_until(lambda: logged(c['log'], 'arm requested by service'), 5)
            assert len(logged(c['log'], 'non-finite')) == 1

            # Ground link: telemetry forwarded; a command from the ground is not.
            assert wait_until(lambda: ground.seen.get(('HEARTBEAT', 1), 0) >= 2, 5)
            assert ground.seen.get(('ATTITUDE', 1), 0) > 20
            n_cmd = len(fake.messages('COMMAND_LONG'))
            ground.send_command()
            # Nothing observable follows a dropped ground message (LinkStatus has no counter
            # of them), so watch: the reader would forward it within one select pass (20 ms).
            assert not wait_until(lambda: len(fake.messages('COMMAND_LONG')) > n_cmd, 0.5)
            # Garbage datagrams on the ground socket: counted, one per datagram, apart from
            # the autopilot link's counter; a datagram ending in an unfinished frame does not
            # swallow the valid command after it (dropped, like the one above: counted).
            s0 = last(c['status'])
            for junk in (b'garbage', bytes(range(256)), b'\xfd\x20half a frame'):
                ground.conn.write(junk)
            ground.send_command()
            assert c['status'].wait_for(1, timeout=5.0, predicate=lambda s: (
                s.ground_packets_undecodable >= s0.ground_packets_undecodable + 3))
            st = last(c['status'])
            assert st.ground_packets_undecodable == s0.ground_packets_undecodable + 3, st
            assert st.packets_undecodable == s0.packets_undecodable
            assert not wait_until(lambda: len(fake.messages('COMMAND_LONG')) > n_cmd, 0.3)
            # No plain pose got through while pose_cov flowed (checked again now, seconds
            # later, in case one was handled after the marker).
            assert not [m for _, m in fake.messages('VISION_POSITION_ESTIMATE')[n0:]
                        if abs(m.y - 1.0) < 1e-6]
            g.assert_running(bridge)
        finally:
            fake.stop()
            ground.close()


def pytest_approx(values, tol=1e-6):
    import pytest
    return pytest.approx(tuple(values), abs=tol)


def test_udp_watchdog_restart_garbage_foreign_and_unknown(tmp_path):
    with RosGraph(tmp_path) as g:
        c = collect_all(g)
        bridge = g.start('quad_mavlink_bridge', 'bridge_node', params=dict(
            BASE_PARAMS, connection_url='udpin:127.0.0.1:14622'))
        fake = FakeAutopilot('udpout:127.0.0.1:14622').start()
        intruder = None
        try:
            assert c['imu'].wait_for(20, timeout=10.0)
            # Garbage and truncated frames on the line.
            rng = np.random.default_rng(0)
            s0 = last(c['status'])
            for _ in range(20):
                fake.write_raw(rng.integers(0, 256, 300, dtype=np.uint8).tobytes())
            frame = mav.MAVLink_attitude_message(1, 9.0, 9.0, 9.0, 0, 0, 0).pack(fake.conn.mav)
            fake.write_raw(frame[:len(frame) // 2])  # truncated
            bad_crc = bytearray(frame)
            bad_crc[-1] ^= 0xFF
            fake.write_raw(bytes(bad_crc))
            # A storm of well-formed frames with unknown message ids.
            for _ in range(10):
                fake.write_raw(b''.join(fake.unknown_frame() for _ in range(100)))
            # A second system (id 7) on the same link, with its own heartbeat, attitude
            # stream and commands.
            intruder = FakeAutopilot('udpout:127.0.0.1:14622', sysid=7,
                                     state=FakeState(roll=1.0, pitch=0.5, yaw=-2.0),
                                     streams={mav.MAVLINK_MSG_ID_ATTITUDE: 50.0}).start()
            intruder._send('command_long', 1, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1,
                           0, 0, 0, 0, 0, 0)
            # (foreign: about a second of system 7's 50 Hz ATTITUDE stream, dropped)
            assert c['status'].wait_for(1, timeout=10.0, predicate=lambda s: (
                s.packets_undecodable >= s0.packets_undecodable + 20
                and s.packets_unknown >= s0.packets_unknown + 900  # of 1000 sent
                and s.packets_foreign >= s0.packets_foreign + 50)), (s0, last(c['status']))
            g.assert_running(bridge)
            st = last(c['status'])
            assert st.system_id == 1 and st.connected
            # No attitude from system 7 ever published.
            ref = expected_attitude_enu(fake.state)
            with c['att']._cond:
                atts = list(c['att'].msgs)
            worst = max((quat_of(m) * ref.inv()).magnitude() for m in atts)
            assert worst < 1e-5, f'foreign attitude leaked ({worst} rad)'
            assert wait_until(lambda: logged(c['log'], 'system ids other than', Log.WARN), 5)
            assert wait_until(lambda: logged(c['log'], 'unknown message ids', Log.WARN), 5)
            check_values(c, fake.state)
            intruder.stop()

            # Kill the autopilot: watchdog fires; restart it (reboot: boot time from 0).
            c['status'].clear()
            fake.stop()
            t_kill = time.time()
            assert c['status'].wait_for(1, timeout=10.0, predicate=lambda s: not s.connected)
            down = [s for s in c['status'].msgs if not s.connected][0]
            # The last heartbeat came 0..1 s before the kill; timeout 1.5 s; status at 1 Hz.
            # (On the report's own stamp: when this test receives it does not matter.)
            dt = down.header.stamp.sec + down.header.stamp.nanosec * 1e-9 - t_kill
            assert 0.4 < dt < 2.5, f'watchdog after {dt:.2f} s'
            assert 1.5 <= down.seconds_since_heartbeat < 2.5
            fake = FakeAutopilot('udpout:127.0.0.1:14622').start()
            t_restart = time.monotonic()
            c['imu'].clear()
            c['status'].clear()
            assert wait_until(lambda: set(requested(fake)) >= set(EXPECTED_INTERVALS_US), 8)
            assert c['imu'].wait_for(20, timeout=5.0)
            assert c['status'].wait_for(1, predicate=lambda s: s.connected)
            # The restarted autopilot's boot time started again from zero.
            assert c['status'].wait_for(1, predicate=lambda s: s.reboots >= 1)
            print(f'restart -> streams again after {time.monotonic() - t_restart:.2f} s')
            check_values(c, fake.state)
            g.assert_running(bridge)
        finally:
            fake.stop()
            if intruder is not None:
                intruder.stop()


def test_tcp_setpoints_mode_origin_mocap_statustext_and_reconnect(tmp_path):
    from geometry_msgs.msg import QuaternionStamped
    from std_msgs.msg import Float32
    from std_srvs.srv import Trigger
    with RosGraph(tmp_path) as g:
        c = collect_all(g)
        # (like ArduCopter SITL: its boot banner on SERIAL0 before MAVLink)
        fake = FakeAutopilot('tcpin:127.0.0.1:14626', boot_text=ARDUPILOT_BOOT_TEXT).start()
        bridge = g.start('quad_mavlink_bridge', 'bridge_node', params=dict(
            BASE_PARAMS, connection_url='tcp:127.0.0.1:14626',
            vision_message='att_pos_mocap', mode='ALT_HOLD', rc_override_enabled=True,
            attitude_target_enabled=True, gps_origin_enabled=True, gps_origin_lat=47.397742,
            gps_origin_lon=8.545594, gps_origin_alt=488.0,
            # (1 s: a stall of this test's 20 Hz setpoint loop must not make them stale)
            setpoint_timeout=1.0))
        try:
            want = dict(EXPECTED_INTERVALS_US)
            want[mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT] = 500000.0
            assert wait_until(lambda: set(requested(fake)) >= set(want), 10)
            assert requested(fake) == want
            check_values(c, fake.state)
            # The banner is logged as text and counted as undecodable input: 2 runs (before
            # and after the first frames), not the 24 BAD_DATA pymavlink makes of it.
            assert wait_until(lambda: logged(c['log'], 'Init ArduCopter V4.7.0-dev'), 5)
            assert c['status'].wait_for(1, predicate=lambda s: s.packets_undecodable >= 1)
            n_bad = last(c['status']).packets_undecodable
            assert 1 <= n_bad <= 3, n_bad
            # STATUSTEXT -> ROS log at the matching severity.
            fake._send('statustext', mav.MAV_SEVERITY_WARNING, b'PreArm: fake check')
            assert wait_until(lambda: logged(c['log'], 'autopilot: PreArm: fake check'), 5)
            assert logged(c['log'], 'PreArm: fake')[0].level == Log.WARN
            # EKF origin: sent until the autopilot reports it, then no more.
            assert wait_until(lambda: fake.origin is not None, 5)
            assert fake.origin == (473977420, 85455940, 488000)
            assert wait_until(lambda: logged(c['log'], 'EKF origin confirmed'), 5)
            n_origin = len(fake.messages('SET_GPS_GLOBAL_ORIGIN'))
            # (no marker can follow a message that is no longer sent: watch 1.5 periods)
            assert not wait_until(
                lambda: len(fake.messages('SET_GPS_GLOBAL_ORIGIN')) > n_origin, 1.5)
            # Mode only through the service.
            assert fake.custom_mode == 0
            cli = g.wait_for_service(Trigger, '/bridge_node/set_mode')
            resp = g.call(cli, Trigger.Request())
            assert resp is not None and resp.success, resp
            assert fake.custom_mode == 2  # ArduCopter ALT_HOLD
            assert c['status'].wait_for(1, timeout=3.0, predicate=lambda s: s.mode == 'ALT_HOLD')

            # ATT_POS_MOCAP carries the w-first NED/FRD quaternion.
            pub = g.publisher('/vslam/pose', PoseStamped)
            assert g.wait_for_subscriber(pub)
            msg = PoseStamped()
            msg.header.stamp = g.node.get_clock().now().to_msg()
            msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = 1.0, 2.0, 3.0
            msg.pose.orientation.w = 1.0  # nose east, level
            pub.publish(msg)
            assert wait_until(lambda: fake.messages('ATT_POS_MOCAP'), 5)
            m = fake.messages('ATT_POS_MOCAP')[-1][1]
            np.testing.assert_allclose([m.x, m.y, m.z], [2, 1, -3], atol=1e-6)
            s2 = math.sqrt(0.5)
            np.testing.assert_allclose(list(m.q), [s2, 0, 0, s2], atol=1e-6)  # NED yaw 90

            # RC override and attitude target while the sources are fresh; stopped at once
            # (RC released) when they go stale.
            pub_rc = g.publisher('/bridge_node/rc_override', RcChannels)
            pub_q = g.publisher('/bridge_node/attitude_target', QuaternionStamped)
            pub_t = g.publisher('/bridge_node/thrust_target', Float32)
            for p in (pub_rc, pub_q, pub_t):
                assert g.wait_for_subscriber(p)
            c['rc'].clear()
            for _ in range(15):
                rc = RcChannels()
                rc.header.stamp = g.node.get_clock().now().to_msg()
                rc.channels_us = [1500, 0, 1300, 0, 1900]
                pub_rc.publish(rc)
                qs = QuaternionStamped()
                qs.header.stamp = rc.header.stamp
                qs.quaternion.w = 1.0
                pub_q.publish(qs)
                pub_t.publish(Float32(data=0.4))
                time.sleep(0.05)
            t_stop = time.time()

            def released():
                return [i for i, (_, m) in enumerate(fake.messages('RC_CHANNELS_OVERRIDE'))
                        if m.chan1_raw == 0]
            assert wait_until(lambda: released(), 10.0)
            n_ov = len(fake.messages('RC_CHANNELS_OVERRIDE'))
            # then nothing more: watched for 10 setpoint periods (20 Hz)
            assert not wait_until(lambda: len(fake.messages('RC_CHANNELS_OVERRIDE')) > n_ov, 0.5)
            ov = fake.messages('RC_CHANNELS_OVERRIDE')
            active = [m for _, m in ov if m.chan1_raw != 0]
            assert len(active) >= 8
            # Sent as the GCS (255, ArduPilot's SYSID_MYGCS): the fake, like ArduPilot, took
            # them and showed them in RC_CHANNELS (throttle 1100 -> 1300 us) -> /rc/in.
            assert {m.get_srcSystem() for _, m in ov} == {255}
            assert fake.overrides_ignored == 0
            with c['rc']._cond:
                thr = [m.channels_us[2] for m in c['rc'].msgs]
            assert 1300 in thr and thr[-1] == 1100, thr
            a = active[-1]
            assert (a.chan1_raw, a.chan2_raw, a.chan3_raw, a.chan4_raw, a.chan5_raw,
                    a.chan6_raw) == (1500, 65535, 1300, 65535, 1900, 65535)
            # The source stops at t_stop; stale after setpoint_timeout (1 s, counted from the
            # bridge's receipt of the last one, sent before t_stop): one release (chan = 0
            # hands the channels back to the radio), then nothing more.
            rel = released()
            assert len(rel) == 1 and rel[0] == len(ov) - 1, 'no single final release'
            assert ov[-1][0] > t_stop + 0.9, ov[-1][0] - t_stop
            att = fake.messages('SET_ATTITUDE_TARGET')
            assert att and max(t for t, _ in att) > t_stop + 0.1  # sent while fresh ...
            # ... and stopped: nothing after the release
            assert max(t for t, _ in att) <= ov[-1][0] + 0.1
            np.testing.assert_allclose(list(att[-1][1].q), [s2, 0, 0, s2], atol=1e-6)
            assert att[-1][1].thrust == np.float32(0.4)

            # The TCP peer goes away (SITL restarted): EOF, refused reconnects, then back.
            c['status'].clear()
            fake.stop()
            assert c['status'].wait_for(1, timeout=5.0, predicate=lambda s: not s.connected)
            assert wait_until(lambda: logged(c['log'], 'cannot open tcp:', Log.WARN), 5)
            n_bad = last(c['status']).packets_undecodable
            fake = FakeAutopilot('tcpin:127.0.0.1:14626', boot_text=ARDUPILOT_BOOT_TEXT).start()
            c['imu'].clear()
            assert wait_until(lambda: set(requested(fake)) >= set(want), 10)
            assert c['imu'].wait_for(20, timeout=5.0)
            check_values(c, fake.state)
            # Issue 14: "packets_undecodable 0 -> 24 across a reconnect" was this banner of
            # the restarted autopilot; now a run or two, and logged as text again.
            assert wait_until(lambda: len(logged(c['log'], 'Init ArduCopter')) >= 2, 5)
            assert c['status'].wait_for(1, predicate=lambda s: s.packets_undecodable > n_bad)
            assert last(c['status']).packets_undecodable - n_bad <= 3
            assert logged(c['log'], 'TCP peer closed', Log.WARN)  # (logged before 'cannot open')
            g.assert_running(bridge)
        finally:
            fake.stop()


def _new_pty(link):
    master, slave = os.openpty()
    tty.setraw(slave)
    tmp = link.with_suffix('.new')
    if tmp.is_symlink():
        tmp.unlink()
    tmp.symlink_to(os.ttyname(slave))
    os.replace(tmp, link)  # atomic re-point, like a udev by-id link
    return master, slave


def test_serial_pty_values_garbage_and_device_vanishing(tmp_path):
    link = pathlib.Path(tmp_path) / 'ttyAUTOPILOT'
    master, slave = _new_pty(link)
    with RosGraph(tmp_path) as g:
        c = collect_all(g)
        bridge = g.start('quad_mavlink_bridge', 'bridge_node', params=dict(
            BASE_PARAMS, connection_url=str(link), baud=115200))
        fake = FakeAutopilot(f'fd:{master}').start()
        try:
            assert wait_until(lambda: set(requested(fake)) >= set(EXPECTED_INTERVALS_US), 8)
            assert requested(fake) == EXPECTED_INTERVALS_US
            check_values(c, fake.state)
            check_stamps_and_rate(c['imu'], 100.0, fake, seconds=1.5)
            # Garbage on the serial line, including bytes that look like frame starts.
            s0 = last(c['status'])
            rng = np.random.default_rng(1)
            for _ in range(10):
                junk = bytearray(rng.integers(0, 256, 200, dtype=np.uint8).tobytes())
                junk[::37] = b'\xfd' * len(junk[::37])
                fake.write_raw(bytes(junk))
                time.sleep(0.02)
            # (status comes at 1 Hz: wait for one that has counted them, however late)
            assert c['status'].wait_for(1, timeout=10.0, predicate=lambda s: (
                s.packets_undecodable > s0.packets_undecodable)), last(c['status'])
            st = last(c['status'])
            assert st.connected
            c['imu'].clear()
            assert c['imu'].wait_for(20, timeout=3.0)
            check_values(c, fake.state)

            # The device vanishes (cable / XBee unplugged) and comes back.
            c['status'].clear()
            fake.stop()
            os.close(master)
            os.close(slave)
            assert c['status'].wait_for(1, timeout=5.0, predicate=lambda s: not s.connected)
            assert wait_until(lambda: logged(c['log'], f'cannot open {link}', Log.WARN), 5)
            master, slave = _new_pty(link)
            fake = FakeAutopilot(f'fd:{master}').start()
            c['imu'].clear()
            c['status'].clear()
            assert wait_until(lambda: set(requested(fake)) >= set(EXPECTED_INTERVALS_US), 10)
            assert c['imu'].wait_for(20, timeout=5.0)
            assert c['status'].wait_for(1, predicate=lambda s: s.connected)
            check_values(c, fake.state)
            assert logged(c['log'], 'lost', Log.WARN)
            assert wait_until(lambda: len(logged(c['log'], 'opened')) >= 2, 5)
            g.assert_running(bridge)
        finally:
            fake.stop()
            for fd in (master, slave):
                try:
                    os.close(fd)
                except OSError:
                    pass


def test_signing_drops_unsigned_and_wrongly_signed(tmp_path):
    key = bytes(range(32))
    key_file = pathlib.Path(tmp_path) / 'mavlink.key'
    key_file.write_bytes(key.hex().encode() + b'\n')
    with RosGraph(tmp_path) as g:
        c = collect_all(g)
        bridge = g.start('quad_mavlink_bridge', 'bridge_node', params=dict(
            BASE_PARAMS, connection_url='udpin:127.0.0.1:14623',
            signing_key_file=str(key_file)))
        fake = FakeAutopilot('udpout:127.0.0.1:14623', signing_key=key).start()
        try:
            # The fake only accepts signed frames: the requests prove the bridge signs.
            assert wait_until(lambda: set(requested(fake)) >= set(EXPECTED_INTERVALS_US), 8)
            check_values(c, fake.state)
            assert c['status'].wait_for(1, predicate=lambda s: s.signing_enabled and s.connected)
            s0 = last(c['status'])
            # Unsigned and wrongly signed ATTITUDE frames from "system 1".
            evil = FakeState(roll=1.2)
            unsigned = mavutil.mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
            wrong = mavutil.mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
            wrong.signing.secret_key = bytes(32)
            wrong.signing.sign_outgoing = True
            wrong.signing.timestamp = int((time.time() - 1420070400) * 1e5)
            for i in range(25):
                for enc in (unsigned, wrong):
                    m = mav.MAVLink_attitude_message(fake.boot_ms(), evil.roll, 0, 0, 0, 0, 0)
                    fake.write_raw(m.pack(enc))
                time.sleep(0.01)
            # (status comes at 1 Hz: wait for one that has counted them, however late)
            assert c['status'].wait_for(1, timeout=10.0, predicate=lambda s: (
                s.packets_rejected_signature >= s0.packets_rejected_signature + 50)), \
                last(c['status'])
            with c['att']._cond:
                rolls = [quat_of(m) for m in c['att'].msgs]
            ref = expected_attitude_enu(fake.state)
            assert max((q * ref.inv()).magnitude() for q in rolls) < 1e-5
            g.assert_running(bridge)
        finally:
            fake.stop()


def test_mavproxy_on_ground_link_sees_vehicle_and_attitude(tmp_path):
    """MAVProxy, headless, on the ground link: detects the vehicle, logs its telemetry."""
    import shutil
    import signal
    import subprocess
    mavproxy = shutil.which('mavproxy.py')
    assert mavproxy, 'MAVProxy (mavproxy.py) not installed in the venv'
    state = pathlib.Path(tmp_path) / 'mavproxy'
    state.mkdir()
    tlog = state / 'ground.tlog'
    with RosGraph(tmp_path) as g:
        g.start('quad_mavlink_bridge', 'bridge_node', params=dict(
            BASE_PARAMS, connection_url='udpin:127.0.0.1:14624',
            ground_url='udpout:127.0.0.1:14625', forward_ground_to_autopilot=True))
        out = open(state / 'stdout.txt', 'w')
        mp = subprocess.Popen(
            [mavproxy, '--master=udpin:127.0.0.1:14625', '--non-interactive', '--daemon',
             '--mav20', '--nowait', f'--logfile={tlog}', f'--state-basedir={state}'],
            stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
            start_new_session=True, env=g.env)
        fake = FakeAutopilot('udpout:127.0.0.1:14624').start()
        try:
            assert wait_until(lambda: 'Detected vehicle 1:1' in
                              (state / 'stdout.txt').read_text(), 15)
            assert wait_until(lambda: 'Mode STABILIZE' in (state / 'stdout.txt').read_text(), 10)
            assert wait_until(lambda: any(m.get_srcSystem() == 255
                                          for _, m in fake.messages('HEARTBEAT')), 10)
            # two seconds of the autopilot's 50 Hz ATTITUDE for MAVProxy to log
            assert wait_until(lambda: len(fake.sent_ticks['ATTITUDE']) >= 100, 10)
        finally:
            fake.stop()
            try:
                os.killpg(mp.pid, signal.SIGTERM)
                mp.wait(10)
            except subprocess.TimeoutExpired:
                os.killpg(mp.pid, signal.SIGKILL)
                mp.wait(5)
            out.close()
        text = (state / 'stdout.txt').read_text()
        assert 'Mode STABILIZE' in text
        # forward_ground_to_autopilot: MAVProxy's own heartbeats (system 255) reached the
        # autopilot through the bridge.
        assert any(m.get_srcSystem() == 255 for _, m in fake.messages('HEARTBEAT'))
        log = mavutil.mavlink_connection(str(tlog), dialect='ardupilotmega')
        seen = {}
        while True:
            m = log.recv_msg()
            if m is None:
                break
            seen[(m.get_type(), m.get_srcSystem())] = m
        assert ('HEARTBEAT', 1) in seen and ('ATTITUDE', 1) in seen, sorted(seen)
        a = seen[('ATTITUDE', 1)]
        assert (a.roll, a.pitch, a.yaw) == pytest_approx([0.1, -0.2, 0.3])
