"""A minimal ArduCopter stand-in written with pymavlink, for tests, benchmarks and bench checks.

Also the `fake_autopilot` executable, for trying bridge_node without a vehicle:

    scripts/ros2run quad_mavlink_bridge fake_autopilot --url udpout:127.0.0.1:14550
    scripts/ros2run quad_mavlink_bridge bridge_node      # connection_url udpin:0.0.0.0:14550

It behaves like ArduPilot towards a companion computer: sends only HEARTBEAT (1 Hz) until a
stream is asked for with MAV_CMD_SET_MESSAGE_INTERVAL, then streams it at that rate; acks
commands; arms/disarms and changes mode on command; accepts SET_GPS_GLOBAL_ORIGIN and then
reports it in GLOBAL_POSITION_INT; takes RC_CHANNELS_OVERRIDE only from its GCS system id
(`gcs_sysid`, ArduPilot's SYSID_MYGCS, 255) and shows the overridden channels in RC_CHANNELS
until released or `override_timeout` (RC_OVERRIDE_TIME, 3 s) old, ignoring (and counting)
overrides from any other system id; armed in GUIDED_NOGPS (custom mode 20), flies a
SET_ATTITUDE_TARGET at once (ATTITUDE reports the target) and keeps the last target when they
stop, as ArduCopter does (it does not level by itself), ignoring targets in any other mode;
with `boot_text`, writes that text on the link before
any MAVLink, as ArduPilot writes its boot banner to SERIAL0; records every message it
receives (with receive time).

The values it streams are fixed and known (see `FakeState`), so a test can check the
conversions end to end. With `encode_sequence` it encodes a per-stream counter in one field
(RAW_IMU.xmag, ATTITUDE.roll) and remembers the wall-clock send time of each, so a benchmark
can measure send -> receive latency and loss through any receiver.
"""
import argparse
import collections
import dataclasses
import os
import select
import signal
import struct
import sys
import threading
import time

os.environ.setdefault('MAVLINK20', '1')

from pymavlink import mavutil  # noqa: E402
from quad_common import contract, rotations  # noqa: E402

mavutil.set_dialect('ardupilotmega')
mav = mavutil.mavlink

SEQ_MOD = 30000  # sequence counter wraps here (RAW_IMU.xmag is int16)
ROLL_SEQ_STEP = 1e-4  # [rad] per count when the sequence is encoded in ATTITUDE.roll
MAX_BACKLOG = 0.25  # [s] stream ticks later than this are dropped, not sent in a burst
GCS_SYSID = 255  # ArduPilot SYSID_MYGCS (MAV_GCS_SYSID) default
GUIDED_NOGPS = 20  # ArduCopter custom mode
# What ArduCopter SITL V4.7.0-dev writes on SERIAL0 at boot (its console), before and
# between its first MAVLink frames: 24 BAD_DATA for pymavlink reading a TCP link.
ARDUPILOT_BOOT_TEXT = (b'\n\nInit ArduCopter V4.7.0-dev (90700977)\n\nFree RAM: 524288\n'
                       b'Booting 0/0\nFirmware change: erasing EEPROM...\ndone.\n'
                       b'0 0 0 AP_Logger_File: buffer size=204800\nInit Gyro**\n')


def _rc_us(roll, pitch, throttle, yaw, source, shutdown, *rest):
    """RC_CHANNELS chan1.. [us] from the contract channels (quad_common.contract RC_*)."""
    ch = [0] * contract.RC_CHANNELS
    ch[contract.RC_ROLL], ch[contract.RC_PITCH] = roll, pitch
    ch[contract.RC_THROTTLE], ch[contract.RC_YAW] = throttle, yaw
    ch[contract.RC_SOURCE], ch[contract.RC_SHUTDOWN] = source, shutdown
    return tuple(ch) + tuple(rest)


@dataclasses.dataclass
class FakeState:
    roll: float = 0.1  # [rad] FRD in NED
    pitch: float = -0.2  # [rad]
    yaw: float = 0.3  # [rad]
    rates: tuple = (0.01, -0.02, 0.03)  # [rad/s] FRD body rates
    acc_mg: tuple = (100, -50, -1000)  # [mG] FRD specific force
    gyro_mrad: tuple = (10, -20, 30)  # [mrad/s] FRD
    mag_mgauss: tuple = (200, -100, 400)  # [mgauss] FRD
    press_hpa: float = 1013.25  # [hPa]
    # [us] sticks near centre, throttle low, attitude source vision, no shutdown, 7-8 centred
    rc_us: tuple = _rc_us(1500, 1510, 1100, 1490, 1900, 1000, 1500, 1500)
    servo_us: tuple = (1100, 1200, 1300, 1400)  # [us] servo1..4 = ArduCopter motors 1..4


def _euler_of(q):
    """ZYX roll, pitch, yaw [rad] of a w-first quaternion (SET_ATTITUDE_TARGET.q)."""
    return tuple(float(a) for a in rotations.to_euler_rpy(rotations.normalize(q)))


class FdLink(mavutil.mavfile):
    """A MAVLink connection on an open file descriptor (e.g. the master side of a pty)."""

    def __init__(self, fd, source_system, source_component):
        os.set_blocking(fd, False)
        mavutil.mavfile.__init__(self, fd, f'fd:{fd}', source_system=source_system,
                                 source_component=source_component)

    def recv(self, n=None):
        try:
            return os.read(self.fd, n or 1024)
        except (BlockingIOError, InterruptedError):
            return b''

    def write(self, buf):
        view = memoryview(bytes(buf))
        while view:
            try:
                k = os.write(self.fd, view)
            except BlockingIOError:
                select.select([], [self.fd], [], 0.1)
                continue
            view = view[k:]

    def close(self):
        pass  # the owner of the descriptor closes it


class FakeAutopilot:
    def __init__(self, url, sysid=1, compid=1, baud=115200, signing_key=None,
                 encode_sequence=False, state=None, streams=None, gcs_sysid=GCS_SYSID,
                 override_timeout=3.0, boot_text=None):
        self.url = url
        self.sysid = sysid
        self.compid = compid
        self.gcs_sysid = gcs_sysid
        self.override_timeout = override_timeout  # [s] ArduPilot RC_OVERRIDE_TIME
        self.boot_text = boot_text
        self._boot_text_sent = False
        self.rc_override = {}  # channel index (0-based) -> (us, wall time set)
        self.overrides_ignored = 0  # [count] RC_CHANNELS_OVERRIDE from other system ids
        self.targets_ignored = 0  # [count] SET_ATTITUDE_TARGET outside armed GUIDED_NOGPS
        self.thrust = None  # the last SET_ATTITUDE_TARGET thrust flown
        self.baud = baud
        self.signing_key = signing_key
        self.encode_sequence = encode_sequence
        self.state = state or FakeState()
        self.armed = False
        self.custom_mode = 0  # STABILIZE
        self.origin = None  # (lat_e7, lon_e7, alt_mm)
        self.intervals = {}  # msg id -> interval [s]
        self.requests = []  # (wall time, msg id, interval_us) of SET_MESSAGE_INTERVAL
        self.received = collections.defaultdict(list)  # type -> [(wall rx time, msg)]
        self.sent_times = collections.defaultdict(dict)  # type -> {seq: wall send time}
        # type -> tick times (wall) of the stream messages sent, the newest 20000
        self.sent_ticks = collections.defaultdict(lambda: collections.deque(maxlen=20000))
        self._seq = collections.Counter()
        self._next_due = {}
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = None
        self.conn = None
        self.boot_wall = None  # wall time of "boot" (time_boot_ms = 0)
        for mid, hz in (streams or {}).items():  # streams sent without being asked
            self.intervals[mid] = 1.0 / hz
            self._next_due[mid] = 0.0

    # -- control ------------------------------------------------------------------------------
    def start(self):
        if self.url.startswith('fd:'):
            self.conn = FdLink(int(self.url[3:]), self.sysid, self.compid)
        else:
            self.conn = mavutil.mavlink_connection(self.url, baud=self.baud,
                                                   source_system=self.sysid,
                                                   source_component=self.compid,
                                                   dialect='ardupilotmega')
        if self.signing_key is not None:
            self.conn.setup_signing(self.signing_key, sign_outgoing=True,
                                    allow_unsigned_callback=lambda m, i: False)
        self.boot_wall = time.time()
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, daemon=True, name='fake-autopilot')
        self._thread.start()
        return self

    def stop(self):
        self._stop.set()
        if self._thread is not None:
            self._thread.join(3.0)
        if self.conn is not None:
            try:
                self.conn.close()
            except Exception:  # noqa: BLE001
                pass

    def write_raw(self, data):
        """Inject raw bytes on the line (garbage, truncated frames, foreign frames)."""
        with self._lock:
            self.conn.write(data)

    def unknown_frame(self, msg_id=60000, payload=b'\x01\x02\x03\x04'):
        """A well-formed MAVLink 2 frame with a message id no dialect defines."""
        hdr = struct.pack('<BBBBBBBHB', 0xFD, len(payload), 0, 0, 0, self.sysid, self.compid,
                          msg_id & 0xFFFF, msg_id >> 16)
        return hdr + payload + b'\x00\x00'

    def boot_ms(self, now=None):
        return int(((now or time.time()) - self.boot_wall) * 1e3)

    def boot_us(self, now=None):
        return int(((now or time.time()) - self.boot_wall) * 1e6)

    def messages(self, mtype):
        with self._lock:
            return list(self.received.get(mtype, []))

    # -- loop -----------------------------------------------------------------------------------
    def _link_up(self):
        """The link can carry bytes (a TCP server: once a client is connected)."""
        return not isinstance(self.conn, mavutil.mavtcpin) or self.conn.port is not None

    def _run(self):
        next_hb = 0.0
        while not self._stop.is_set():
            now = time.time()
            if self.boot_text and not self._boot_text_sent and self._link_up():
                self._boot_text_sent = True
                self.write_raw(self.boot_text)
            if now >= next_hb:
                next_hb = now + 1.0
                self._send_heartbeat()
            with self._lock:
                due = [(mid, t) for mid, t in self._next_due.items()]
            for mid, t in due:
                # A real autopilot samples on its own clock and queues what the link has not
                # sent yet: every tick is sent, stamped with its tick time, late ones in a
                # burst. A backlog longer than MAX_BACKLOG is dropped (a full UART buffer).
                if now - t > MAX_BACKLOG:
                    t = now
                while now >= t:
                    self._send_stream(mid, t)
                    with self._lock:
                        iv = self.intervals.get(mid)
                        if iv is None:
                            break
                        t += iv
                        self._next_due[mid] = t
            with self._lock:
                nxt = min([next_hb] + list(self._next_due.values()))
            wait = max(0.0, min(0.05, nxt - time.time()))
            try:
                r, _, _ = select.select([self.conn.fd], [], [], wait)
            except (OSError, ValueError):
                return
            if r:
                self._receive()

    def _receive(self):
        for _ in range(200):
            try:
                m = self.conn.recv_msg()
            except Exception:  # noqa: BLE001 - the peer went away; keep running
                return
            if m is None:
                return
            t = time.time()
            mtype = m.get_type()
            with self._lock:
                self.received[mtype].append((t, m))
            if getattr(m, 'target_system', self.sysid) not in (0, self.sysid):
                continue  # addressed to another system
            if mtype == 'COMMAND_LONG':
                self._command(m)
            elif mtype == 'SET_GPS_GLOBAL_ORIGIN':
                self.origin = (m.latitude, m.longitude, m.altitude)
                self._send('gps_global_origin', m.latitude, m.longitude, m.altitude,
                           self.boot_us())
            elif mtype == 'SET_MODE':
                self.custom_mode = m.custom_mode
            elif mtype == 'RC_CHANNELS_OVERRIDE':
                self._rc_override(m, t)
            elif mtype == 'SET_ATTITUDE_TARGET':
                self._attitude_target(m)

    def _rc_override(self, m, t):
        if m.get_srcSystem() != self.gcs_sysid:
            # ArduPilot: "Only accept control from our gcs", silently.
            self.overrides_ignored += 1
            return
        with self._lock:
            for i in range(18):
                v = getattr(m, f'chan{i + 1}_raw')
                if i < 8:
                    release, ignore = v == 0, v == 65535
                else:
                    release, ignore = v == 65534, v in (0, 65535)
                if release:
                    self.rc_override.pop(i, None)
                elif not ignore:
                    self.rc_override[i] = (v, t)

    def _attitude_target(self, m):
        if not (self.armed and self.custom_mode == GUIDED_NOGPS):
            self.targets_ignored += 1
            return
        roll, pitch, yaw = _euler_of(m.q)
        with self._lock:
            self.state = dataclasses.replace(self.state, roll=roll, pitch=pitch, yaw=yaw)
            self.thrust = m.thrust

    def rc_channels(self, now=None):
        """RC_CHANNELS chan1..18 [us] as reported: the radio's, overridden where overrides
        younger than override_timeout are in force."""
        now = now or time.time()
        ch = list(self.state.rc_us) + [65535] * (18 - len(self.state.rc_us))
        with self._lock:
            for i, (v, t) in list(self.rc_override.items()):
                if now - t <= self.override_timeout:
                    ch[i] = v
        return ch

    def _command(self, m):
        result = mav.MAV_RESULT_ACCEPTED
        if m.command == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
            mid, iv = int(m.param1), m.param2
            with self._lock:
                self.requests.append((time.time(), mid, iv))
                if iv > 0:
                    self.intervals[mid] = iv * 1e-6
                    self._next_due.setdefault(mid, time.time())
                elif iv < 0:
                    self.intervals.pop(mid, None)
                    self._next_due.pop(mid, None)
        elif m.command == mav.MAV_CMD_COMPONENT_ARM_DISARM:
            self.armed = m.param1 > 0.5
        elif m.command == mav.MAV_CMD_DO_SET_MODE:
            self.custom_mode = int(m.param2)
        else:
            result = mav.MAV_RESULT_UNSUPPORTED
        self._send('command_ack', m.command, result)

    def _send(self, name, *args, **kw):
        with self._lock:
            try:
                getattr(self.conn.mav, name + '_send')(*args, **kw)
            except OSError:
                pass

    def _send_heartbeat(self):
        base = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mav.MAV_MODE_FLAG_STABILIZE_ENABLED
        if self.armed:
            base |= mav.MAV_MODE_FLAG_SAFETY_ARMED
        self._send('heartbeat', mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_ARDUPILOTMEGA,
                   base, self.custom_mode, mav.MAV_STATE_ACTIVE)

    def _next_seq(self, mtype, now):
        s = self._seq[mtype] % SEQ_MOD
        self._seq[mtype] += 1
        self.sent_times[mtype][s] = time.time()  # just before the send
        return s

    def _send_stream(self, mid, now):
        st = self.state
        t_ms = self.boot_ms(now)
        name = mav.mavlink_map[mid].msgname if mid in mav.mavlink_map else None
        if mid == mav.MAVLINK_MSG_ID_ATTITUDE:
            roll = st.roll
            if self.encode_sequence:
                roll = self._next_seq('ATTITUDE', now) * ROLL_SEQ_STEP - 1.5
            self._send('attitude', t_ms, roll, st.pitch, st.yaw, *st.rates)
        elif mid in (mav.MAVLINK_MSG_ID_RAW_IMU, mav.MAVLINK_MSG_ID_SCALED_IMU):
            mag = list(st.mag_mgauss)
            if self.encode_sequence:
                mag[0] = self._next_seq(name, now)
            if mid == mav.MAVLINK_MSG_ID_RAW_IMU:
                self._send('raw_imu', self.boot_us(now), *st.acc_mg, *st.gyro_mrad, *mag)
            else:
                self._send('scaled_imu', t_ms, *st.acc_mg, *st.gyro_mrad, *mag)
        elif mid == mav.MAVLINK_MSG_ID_SCALED_PRESSURE:
            self._send('scaled_pressure', t_ms, st.press_hpa, 0.0, 2500)
        elif mid == mav.MAVLINK_MSG_ID_RC_CHANNELS:
            ch = self.rc_channels()
            self._send('rc_channels', t_ms, len(st.rc_us), *ch, 200)
        elif mid == mav.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW:
            sv = list(st.servo_us) + [0] * (8 - len(st.servo_us))
            self._send('servo_output_raw', self.boot_us(now) & 0xFFFFFFFF, 0, *sv)
        elif mid == mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
            lat, lon, alt = self.origin or (0, 0, 0)
            self._send('global_position_int', t_ms, lat, lon, alt, 0, 0, 0, 0, 0)
        else:
            return
        self.sent_ticks[name].append(now)


def main(argv=None):
    """fake_autopilot: run the stand-in until SIGINT/SIGTERM (or --duration)."""
    ap = argparse.ArgumentParser(
        prog='fake_autopilot',
        description='A pymavlink ArduCopter stand-in: HEARTBEAT at 1 Hz, the streams a '
                    'companion asks for with SET_MESSAGE_INTERVAL (fixed, known values), '
                    'arming and mode changes on command.')
    ap.add_argument('--url', default='udpout:127.0.0.1:14550',
                    help='pymavlink connection (default: to the default udpin of bridge_node)')
    ap.add_argument('--sysid', type=int, default=1, help='system id (default 1)')
    ap.add_argument('--compid', type=int, default=1, help='component id (default 1)')
    ap.add_argument('--baud', type=int, default=115200, help='serial baud rate [bit/s]')
    ap.add_argument('--signing-key-file', help='32-byte MAVLink 2 signing key (raw or hex)')
    ap.add_argument('--gcs-sysid', type=int, default=GCS_SYSID,
                    help='system id whose RC_CHANNELS_OVERRIDE is accepted (ArduPilot '
                         'SYSID_MYGCS; default 255)')
    ap.add_argument('--boot-text', action='store_true',
                    help="write ArduPilot's boot banner (text) on the link before MAVLink")
    ap.add_argument('--duration', type=float, default=0.0,
                    help='stop after this many seconds (default 0: run until stopped)')
    args = ap.parse_args(argv)
    key = None
    if args.signing_key_file:
        from .link import load_signing_key
        try:
            key = load_signing_key(args.signing_key_file)
        except (OSError, ValueError) as e:
            print(f'fake_autopilot: {e}', file=sys.stderr)
            return 2
    try:
        fake = FakeAutopilot(args.url, sysid=args.sysid, compid=args.compid, baud=args.baud,
                             signing_key=key, gcs_sysid=args.gcs_sysid,
                             boot_text=ARDUPILOT_BOOT_TEXT if args.boot_text else None).start()
    except Exception as e:  # noqa: BLE001 - any open failure: one line, not a traceback
        print(f'fake_autopilot: cannot open {args.url}: {e}', file=sys.stderr)
        return 2
    print(f'fake_autopilot: system {args.sysid} on {args.url}', flush=True)
    stop = threading.Event()
    previous = {sig: signal.signal(sig, lambda *_: stop.set())
                for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        stop.wait(args.duration if args.duration > 0 else None)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        fake.stop()
    return 0


if __name__ == '__main__':
    sys.exit(main())
