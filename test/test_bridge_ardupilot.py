"""bridge_node against the real autopilot: ArduCopter SITL (the firmware as a Linux program).

The binary is `ARDUPILOT_SITL` (default ../shared/tools/ardupilot-sitl/arducopter next to the
workspace); `copter.parm` is taken from beside it (or `ARDUPILOT_COPTER_PARM`), the external
navigation parameters from the package's own `config/extnav.parm`, as the README tells users.
Skipped, with the reason, where there is no binary, or where this process is not in a private
network namespace (SITL binds 0.0.0.0: scripts/test.sh, as root, runs the tests in one).
Every SITL run has its own temporary working directory (eeprom.bin, logs/, terrain/), its
built-in physics (`--model +`), and is reached on TCP 5760 (SERIAL0); stopped by PID.

Measured on message stamps (the autopilot's clock mapped to ROS time), never on receive
times; every wait is a predicate with a deadline. The figures are printed (pytest -s).
"""
import contextlib
import os
import pathlib
import signal

from geometry_msgs.msg import PoseStamped
from harness import RosGraph, wait_until
import numpy as np
import pytest
from quad_interfaces.msg import LinkStatus, RcChannels
from rcl_interfaces.msg import Log
from rclpy.qos import DurabilityPolicy, qos_profile_sensor_data, QoSProfile, ReliabilityPolicy
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import FluidPressure, Imu, MagneticField

ROOT = pathlib.Path(__file__).resolve().parents[1]
SITL = pathlib.Path(os.environ.get(
    'ARDUPILOT_SITL', ROOT.parent / 'shared' / 'tools' / 'ardupilot-sitl' / 'arducopter'))
COPTER_PARM = pathlib.Path(os.environ.get('ARDUPILOT_COPTER_PARM', SITL.parent / 'copter.parm'))
EXTNAV_PARM = ROOT / 'src' / 'quad_mavlink_bridge' / 'config' / 'extnav.parm'
HOME = '41.1,29.0,100,0'  # lat, lon, alt AMSL [m], heading [deg]: nose north
BANNER_RUNS = 12  # bound on the undecodable runs of one SITL boot (seen: 4-5)
STATUS_QOS = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
ROSOUT_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)
DEEP = QoSProfile(depth=1000, reliability=qos_profile_sensor_data.reliability)
BRIDGE = {
    'connection_url': 'tcp:127.0.0.1:5760',
    'heartbeat_timeout': 1.5,
    'reconnect_max': 0.5,
    'rc_override_enabled': True,  # gcs_system_id: the default, 255
    'setpoint_timeout': 1.0,
}


def _private_netns():
    """True when this process's network namespace has nothing but loopback."""
    try:
        lines = pathlib.Path('/proc/self/net/dev').read_text().splitlines()[2:]
    except OSError:
        return False
    return [ln.split(':')[0].strip() for ln in lines] == ['lo']


def _skip_reason():
    if not os.access(SITL, os.X_OK):
        return f'no ArduPilot SITL binary at {SITL} (set ARDUPILOT_SITL)'
    if not COPTER_PARM.is_file():
        return f'no copter.parm at {COPTER_PARM} (set ARDUPILOT_COPTER_PARM)'
    if not _private_netns():
        return ('not in a private network namespace (SITL binds 0.0.0.0); run as root through '
                'scripts/test.sh, or under `unshare -n`')
    return None


pytestmark = pytest.mark.skipif(_skip_reason() is not None, reason=str(_skip_reason()))


def start_sitl(g, tmp_path, run):
    wd = pathlib.Path(tmp_path) / f'sitl{run}'
    wd.mkdir()
    return g.start_cmd(['env', '-C', str(wd), str(SITL), '--model', '+', '--speedup', '1',
                        '-I0', '--home', HOME, '-w', '--defaults',
                        f'{COPTER_PARM},{EXTNAV_PARM}'], f'arducopter{run}')


def stop_sitl(g, proc):
    g.stop(proc, timeout=5.0, expect_code=None, sig=signal.SIGTERM)


def stamp_s(stamp):
    return stamp.sec + stamp.nanosec * 1e-9


def msgs_of(col):
    with col._cond:
        return list(col.msgs)


def stamp_rate(col, seconds):
    """Rate [Hz] on the stamps of the messages collected over `seconds` of autopilot time."""
    def span():
        m = msgs_of(col)
        return stamp_s(m[-1].header.stamp) - stamp_s(m[0].header.stamp) if len(m) > 1 else 0
    assert wait_until(lambda: span() >= seconds, seconds + 15.0), f'{len(col)} messages'
    m = msgs_of(col)
    t = np.array([stamp_s(x.header.stamp) for x in m])
    assert np.all(np.diff(t) > 0), 'stamps not increasing'
    return (len(t) - 1) / (t[-1] - t[0])


def logged(rosout, text):
    with rosout._cond:
        return [m for m in rosout.msgs if m.name == 'bridge_node' and text in m.msg]


def enu_yaw_deg(imu):
    o = imu.orientation
    return Rotation.from_quat([o.x, o.y, o.z, o.w]).as_euler('ZYX', degrees=True)[0]


def collect(g):
    return {
        'imu': g.collect('/imu/data_raw', Imu, qos=DEEP),
        'mag': g.collect('/imu/mag', MagneticField, qos=DEEP),
        'baro': g.collect('/baro', FluidPressure, qos=DEEP),
        'rc': g.collect('/rc/in', RcChannels, qos=100),
        'att': g.collect('/mavlink/attitude', Imu, qos=DEEP),
        'status': g.collect('/mavlink/status', LinkStatus, qos=STATUS_QOS),
        'log': g.collect('/rosout', Log, qos=ROSOUT_QOS),
    }


def wait_streams(c, timeout=30.0):
    for k in ('imu', 'mag', 'baro', 'rc', 'att'):
        assert c[k].wait_for(5, timeout=timeout), f'no {k} from SITL'


@contextlib.contextmanager
def ardupilot(tmp_path):
    """SITL (instance 0) and bridge_node in one graph, both stopped by PID at the end; the
    test may replace run['sitl'] (a restart)."""
    with RosGraph(tmp_path) as g:
        c = collect(g)
        run = {'sitl': start_sitl(g, tmp_path, 0)}
        run['bridge'] = g.start('quad_mavlink_bridge', 'bridge_node', params=BRIDGE)
        try:
            yield g, c, run
        finally:
            g.stop(run['bridge'])
            stop_sitl(g, run['sitl'])


def assert_no_reboot(c):
    """The newest LinkStatus: connected, no reboot counted or logged; returns it."""
    st = msgs_of(c['status'])[-1]
    assert st.connected and st.reboots == 0
    assert not logged(c['log'], 'reboot detected')
    return st


def test_ardupilot_rates_signs_rc_override_no_false_reboot(tmp_path):
    from pymavlink import mavutil
    with ardupilot(tmp_path) as (g, c, run):
        wait_streams(c)
        for k in ('imu', 'att', 'baro', 'rc', 'mag'):
            c[k].clear()
        rates = {k: stamp_rate(c[k], 2.0) for k in ('imu', 'att', 'baro', 'rc')}
        print('SITL rates on stamps [Hz]:', {k: round(v, 1) for k, v in rates.items()})
        assert rates['imu'] == pytest.approx(200.0, rel=0.05)  # rate_imu 200
        assert rates['att'] == pytest.approx(100.0, rel=0.05)  # rate_attitude 100
        assert rates['baro'] == pytest.approx(20.0, rel=0.1)
        assert rates['rc'] == pytest.approx(20.0, rel=0.1)
        # At rest on the ground, level, nose north (home heading 0): FLU / ENU signs.
        acc = np.array([[m.linear_acceleration.x, m.linear_acceleration.y,
                         m.linear_acceleration.z] for m in msgs_of(c['imu'])])
        gyro = np.array([[m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z]
                         for m in msgs_of(c['imu'])])
        a = acc.mean(axis=0)
        print(f'accel FLU {a.round(3)} m/s^2, gyro |mean| {np.abs(gyro.mean(0)).max():.4f}')
        assert a[2] == pytest.approx(9.8, abs=0.15) and np.all(np.abs(a[:2]) < 0.3)
        assert np.abs(gyro.mean(axis=0)).max() < 0.02
        mag = np.mean([[m.magnetic_field.x, m.magnetic_field.y, m.magnetic_field.z]
                       for m in msgs_of(c['mag'])], axis=0)
        print(f'mag FLU {mag * 1e6} uT')
        # Northern hemisphere, nose north: field forward (+x) and down (-z, FLU up).
        assert mag[0] > 5e-6 and mag[2] < -5e-6 and abs(mag[1]) < mag[0]
        p = np.mean([m.fluid_pressure for m in msgs_of(c['baro'])])
        print(f'baro {p:.0f} Pa')
        assert 98000 < p < 102000  # 100 m AMSL
        att = msgs_of(c['att'])[-1]
        rpy = Rotation.from_quat([att.orientation.x, att.orientation.y, att.orientation.z,
                                  att.orientation.w]).as_euler('ZYX', degrees=True)
        print(f'attitude ENU yaw {rpy[0]:.2f}, pitch {rpy[1]:.2f}, roll {rpy[2]:.2f} deg')
        assert abs(rpy[1]) < 2 and abs(rpy[2]) < 2
        assert abs(((rpy[0] - 90.0) + 180) % 360 - 180) < 10  # nose north = ENU yaw 90

        # RC override: from system 1 (on SERIAL1) ArduPilot ignores it; the bridge's,
        # sent as gcs_system_id 255 (default), shows in RC_CHANNELS -> /rc/in.
        radio = list(msgs_of(c['rc'])[-1].channels_us)
        serial1 = mavutil.mavlink_connection('tcp:127.0.0.1:5762', source_system=1,
                                             source_component=191, dialect='ardupilotmega',
                                             autoreconnect=False, retries=3)
        gcs = mavutil.mavlink.MAVLink(serial1, srcSystem=255, srcComponent=190)
        try:
            c['rc'].clear()
            keep = [65535] * 8
            for _ in range(5):
                ch = list(keep)
                ch[3] = 1700  # yaw, as system 1: must be ignored
                serial1.mav.rc_channels_override_send(1, 1, *ch)
            ch = list(keep)
            ch[6] = 1800  # channel 7, as 255 on the same connection after: a marker
            gcs.rc_channels_override_send(1, 1, *ch)
            assert c['rc'].wait_for(1, timeout=5.0,
                                    predicate=lambda m: m.channels_us[6] == 1800)
            assert all(m.channels_us[3] == radio[3] for m in msgs_of(c['rc'])), \
                'an override from system 1 was accepted'
            rel = list(keep)
            rel[6] = 0
            gcs.rc_channels_override_send(1, 1, *rel)
        finally:
            serial1.close()
        pub = g.publisher('/bridge_node/rc_override', RcChannels)
        assert g.wait_for_subscriber(pub)
        c['rc'].clear()

        def send_override(throttle):
            rc = RcChannels()
            rc.header.stamp = g.node.get_clock().now().to_msg()
            rc.channels_us = [0, 0, throttle]  # 0 = leave the channel alone
            pub.publish(rc)
            return True
        t_sent = g.node.get_clock().now().nanoseconds * 1e-9
        assert wait_until(lambda: send_override(1300) and c['rc'].wait_for(
            1, timeout=0.05, predicate=lambda m: m.channels_us[2] == 1300), 5.0)
        first = [m for m in msgs_of(c['rc']) if m.channels_us[2] == 1300][0]
        print(f'override in RC_CHANNELS {stamp_s(first.header.stamp) - t_sent:.3f} s '
              'after the first was published')
        # No reboot over the run (stalls of this loaded machine included).
        st = assert_no_reboot(c)
        print(f'status: received {st.packets_received}, lost {st.packets_lost}, '
              f'undecodable {st.packets_undecodable}, reboots {st.reboots}')
        # ArduPilot's console on SERIAL0: the banner, "Init Gyro", then a '*' per gyro
        # calibration step between MAVLink frames: a few runs (pymavlink: 24 BAD_DATA).
        texts = [m.msg for m in logged(c['log'], 'text on the autopilot link')]
        print(f'{len(texts)} text runs logged, first: {texts[0][-120:]!r}')
        assert 1 <= st.packets_undecodable <= BANNER_RUNS
        assert 'Init ArduCopter' in texts[0]
        g.assert_running(run['sitl'], run['bridge'])


def test_ardupilot_vision_accepted_and_yaw_followed(tmp_path):
    with ardupilot(tmp_path) as (g, c, run):
        wait_streams(c)
        pub = g.publisher('/vslam/pose', PoseStamped)
        assert g.wait_for_subscriber(pub)
        q = Rotation.from_euler('z', 30, degrees=True).as_quat()  # ENU yaw 30 = NED 60
        sent = []

        def tick():
            msg = PoseStamped()
            msg.header.stamp = g.node.get_clock().now().to_msg()
            msg.header.frame_id = 'map'
            o = msg.pose.orientation
            o.x, o.y, o.z, o.w = q
            pub.publish(msg)
            sent.append(stamp_s(msg.header.stamp))
        timer = g.node.create_timer(1 / 30, tick)  # a camera's 30 Hz
        try:
            assert wait_until(lambda: logged(c['log'], 'using external nav data'), 40.0), \
                [m.msg for m in msgs_of(c['log']) if 'autopilot' in m.msg][-10:]
            rec = logged(c['log'], 'using external nav data')[0]
            print(f'"{rec.msg}" {stamp_s(rec.stamp) - sent[0]:.2f} s after the first pose '
                  f'({len(sent)} sent)')

            def yaw_followed():
                m = msgs_of(c['att'])
                return m and abs(enu_yaw_deg(m[-1]) - 30.0) < 1.0
            assert wait_until(yaw_followed, 30.0), enu_yaw_deg(msgs_of(c['att'])[-1])
            c['att'].clear()
            assert c['att'].wait_for(50, timeout=5.0)
            yaws = [enu_yaw_deg(m) for m in msgs_of(c['att'])]
            ned = 90.0 - np.mean(yaws)
            print(f'ATTITUDE yaw: ENU {np.mean(yaws):.2f} deg = NED {ned:.2f} deg '
                  '(vision ENU 30)')
            assert ned == pytest.approx(60.0, abs=1.0)
        finally:
            g.node.destroy_timer(timer)
        assert_no_reboot(c)
        g.assert_running(run['sitl'], run['bridge'])


def test_ardupilot_link_loss_and_restart(tmp_path):
    with ardupilot(tmp_path) as (g, c, run):
        wait_streams(c)
        assert c['status'].wait_for(1, predicate=lambda s: s.connected)
        # Let the autopilot's clock run 5 s, so that the restarted one's is clearly behind
        # (a reboot is a boot time that goes back by more than 0.5 s).
        t0 = stamp_s(msgs_of(c['imu'])[0].header.stamp)
        assert wait_until(lambda: stamp_s(msgs_of(c['imu'])[-1].header.stamp) - t0 > 5.0,
                          20.0)
        n_bad = msgs_of(c['status'])[-1].packets_undecodable
        c['status'].clear()
        t_kill = g.node.get_clock().now().nanoseconds * 1e-9
        g.kill(run['sitl'])  # SIGKILL by PID: the TCP peer vanishes
        assert c['status'].wait_for(1, timeout=10.0, predicate=lambda s: not s.connected)
        down = [s for s in msgs_of(c['status']) if not s.connected][0]
        loss = stamp_s(down.header.stamp) - t_kill
        print(f'link loss reported {loss * 1e3:.0f} ms after the kill')
        assert loss < 2.0  # EOF at once; at worst the 1.5 s watchdog
        for k in ('imu', 'status'):
            c[k].clear()
        run['sitl'] = start_sitl(g, tmp_path, 1)
        t_start = g.node.get_clock().now().nanoseconds * 1e-9
        assert c['status'].wait_for(1, timeout=30.0, predicate=lambda s: s.connected)
        assert c['imu'].wait_for(20, timeout=30.0)
        back = stamp_s(msgs_of(c['imu'])[0].header.stamp) - t_start
        print(f'IMU again {back:.2f} s after the restart (first stamp)')
        assert back > 0, 'stamps of the restarted autopilot on the old clock offset'
        st = msgs_of(c['status'])[-1]
        print(f'after restart: undecodable {n_bad} -> {st.packets_undecodable}, '
              f'reboots {st.reboots}')
        # The restarted SITL's console text (issue 14 saw 0 -> 24 BAD_DATA).
        assert 1 <= st.packets_undecodable - n_bad <= BANNER_RUNS
        assert wait_until(lambda: len(logged(c['log'], 'Init ArduCopter')) >= 2, 5)
        # The new SITL booted from 0: exactly one reboot, no false ones.
        assert c['status'].wait_for(1, timeout=5.0, predicate=lambda s: s.reboots == 1)
        assert all(s.reboots <= 1 for s in msgs_of(c['status']))
        g.assert_running(run['sitl'], run['bridge'])
