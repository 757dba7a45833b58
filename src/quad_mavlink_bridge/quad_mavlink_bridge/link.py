"""MAVLink link to the autopilot (and an optional ground link), without ROS.

One reader thread owns both connections: it opens them (with back-off when a serial device
has vanished, a TCP peer is gone or a port is busy), waits on their file descriptors with
select(), parses every message, stamps it with ROS time (TimeSync) and hands it to the
`on_message` callback immediately (no queueing, so the added latency is one parse). The same
thread sends our HEARTBEAT, requests the streams with MAV_CMD_SET_MESSAGE_INTERVAL until they
arrive (again after every reconnect, watchdog timeout and autopilot reboot), runs the
heartbeat watchdog and forwards the autopilot's telemetry raw to the ground link.

Sending from other threads (vision estimates, setpoints, commands) goes through `send()`,
serialised by a lock.

Bad input: bytes that are not MAVLink, CRC errors and truncated frames come out of pymavlink
(robust parsing) as BAD_DATA, several per garbage run (a stream link is read in pieces of
the size the parser asks for, each piece of garbage is one BAD_DATA): `BadInput` counts one
per run of undecodable input between two valid frames, and logs a run that is plain text
(ArduPilot writes its boot banner, "Init ArduCopter V4.7.0-dev ...", to SERIAL0 before
MAVLink starts: that text, not a stale parser buffer, is what a reconnect to a restarted SITL
shows; every (re)open makes a new connection with an empty parser). When signing is on,
unsigned or wrongly signed frames are rejected by pymavlink and counted separately; frames
from system ids other than the autopilot's are counted and dropped; unknown message ids are
counted and dropped. On UDP every datagram starts a new run (one count per bad datagram).
A marker byte inside garbage is not allowed to swallow the real frames behind it
(`resync`).
The ground link's undecodable input is counted on its own, the same way.

Sender ids: our own messages go out as `source_system` (0 = the autopilot's, as a companion
computer's do), but ArduPilot takes RC_CHANNELS_OVERRIDE (and MANUAL_CONTROL) only from its
GCS, the system id in SYSID_MYGCS (MAV_GCS_SYSID since 4.6; 255 by default), and drops the
others silently: `send_as_gcs()` sends them as `gcs_system_id`.
"""
import dataclasses
import os
import select
import socket
import threading
import time

os.environ.setdefault('MAVLINK20', '1')  # MAVLink 2 framing (must precede the import)

from pymavlink import mavutil  # noqa: E402

from .timesync import REBOOT, STEP, TimeSync  # noqa: E402

DIALECT = 'ardupilotmega'
mavutil.set_dialect(DIALECT)
mavlink = mavutil.mavlink  # the ardupilotmega dialect module, MAVLink 2.0

# Message ids the bridge can request (name -> id).
STREAM_IDS = {
    'ATTITUDE': mavlink.MAVLINK_MSG_ID_ATTITUDE,
    'RAW_IMU': mavlink.MAVLINK_MSG_ID_RAW_IMU,
    'SCALED_IMU': mavlink.MAVLINK_MSG_ID_SCALED_IMU,
    'SCALED_PRESSURE': mavlink.MAVLINK_MSG_ID_SCALED_PRESSURE,
    'RC_CHANNELS': mavlink.MAVLINK_MSG_ID_RC_CHANNELS,
    'SERVO_OUTPUT_RAW': mavlink.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW,
    'GLOBAL_POSITION_INT': mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
}

SIGNATURE_REJECTED = 'Invalid signature'
TEXT_BYTES = frozenset(range(0x20, 0x7F)) | {0x09, 0x0A, 0x0D}
MAX_TEXT_LOGS = 5  # text runs logged per connection
UNIX_EPOCH_USEC = 1e15  # [us] time_usec above this is UNIX time, not time since boot


def load_signing_key(path):
    """32-byte MAVLink 2 signing key from a file: raw 32 bytes, or 64 hex characters."""
    with open(path, 'rb') as f:
        data = f.read()
    if len(data) == 32:
        return data
    text = data.strip()
    try:
        key = bytes.fromhex(text.decode('ascii'))
    except (UnicodeDecodeError, ValueError):
        key = b''
    if len(key) != 32:
        raise ValueError(f'signing key file {path} must hold 32 raw bytes or 64 hex digits')
    return key


class BadInput:
    """Runs of undecodable input on one link: consecutive BAD_DATA, with no valid frame
    between them, are one run (counted once); a run that is plain text is kept for the log.
    """

    def __init__(self, keep=240):
        self.runs = 0  # [count] runs started
        self.bytes = 0  # [count] undecodable bytes
        self._keep = keep
        self._in_run = False
        self._head = bytearray()  # first `keep` bytes of the current run
        self._text = True  # current run is printable text so far

    def bad(self, data):
        """One BAD_DATA with its bytes; True when it starts a new run."""
        data = bytes(data or b'')
        self.bytes += len(data)
        started = not self._in_run
        if started:
            self.runs += 1
            self._in_run = True
            self._head.clear()
            self._text = True
        if len(self._head) < self._keep:
            self._head += data[:self._keep - len(self._head)]
        self._text = self._text and all(b in TEXT_BYTES for b in data)
        return started

    def end(self):
        """End the current run (a valid frame, a new datagram, a reconnect); its text if the
        run was plain text (at least one word), else None."""
        if not self._in_run:
            return None
        self._in_run = False
        text = self._head.decode('ascii', 'replace').strip()
        return text if self._text and len(text) >= 4 else None


@dataclasses.dataclass
class LinkConfig:
    url: str  # pymavlink connection string: /dev/ttyUSB0, udpin:host:port, tcp:host:port
    baud: int = 57600  # [bit/s] serial links only
    target_system: int = 1  # autopilot system id; 0 = lock on the first autopilot heartbeat
    target_component: int = 1  # autopilot component id (MAV_COMP_ID_AUTOPILOT1)
    source_system: int = 0  # our system id; 0 = the autopilot's
    source_component: int = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER  # our component id
    gcs_system_id: int = 255  # sender id of GCS-role messages (ArduPilot SYSID_MYGCS)
    heartbeat_period: float = 1.0  # [s] our HEARTBEAT period
    heartbeat_timeout: float = 3.0  # [s] watchdog: no autopilot heartbeat for this long
    reconnect_min: float = 0.25  # [s] first back-off after a failed open / lost device
    reconnect_max: float = 4.0  # [s] back-off cap
    stream_rates: dict = dataclasses.field(default_factory=dict)  # msg id -> [Hz], <0 = off
    stream_retry: float = 1.0  # [s] re-send a stream request until the stream arrives
    signing_key: bytes = None  # 32-byte key; None = no signing
    signing_link_id: int = 0  # MAVLink 2 signing link id
    ground_url: str = ''  # optional ground link ('' = none)
    ground_baud: int = 57600  # [bit/s] ground link serial baud
    forward_ground_to_autopilot: bool = False  # forward ground traffic to the autopilot
    select_timeout: float = 0.02  # [s] reader wake-up period when idle


@dataclasses.dataclass
class LinkState:
    open: bool = False  # autopilot connection is open
    connected: bool = False  # heartbeats arriving within the watchdog timeout
    system_id: int = 0
    component_id: int = 0
    autopilot: int = 0  # MAV_AUTOPILOT of the heartbeat
    vehicle_type: int = 0  # MAV_TYPE of the heartbeat
    armed: bool = False
    mode: str = ''
    last_heartbeat: float = None  # [s, monotonic]
    received: int = 0  # [count] valid messages from the autopilot
    lost: int = 0  # [count] sequence gaps from the autopilot
    undecodable: int = 0  # [count] runs of undecodable input (garbage, text, CRC, framing)
    rejected_signature: int = 0  # [count] unsigned / wrongly signed frames dropped
    foreign: int = 0  # [count] messages from other system ids, dropped
    unknown: int = 0  # [count] frames with unknown message ids, dropped
    reconnects: int = 0  # [count] successful (re)opens of the autopilot connection
    reboots: int = 0  # [count] autopilot reboots detected from its boot time
    ground_forwarded: int = 0  # [count] autopilot messages sent to the ground link
    ground_dropped: int = 0  # [count] ground messages not forwarded to the autopilot
    ground_undecodable: int = 0  # [count] undecodable ground datagrams (UDP) / runs (stream)
    clock_steps: int = 0  # [count] autopilot clock steps (stall, unseen reboot) re-anchored
    signing_enabled: bool = False

    def seconds_since_heartbeat(self, now):
        return float('inf') if self.last_heartbeat is None else now - self.last_heartbeat


def _open(url, baud, source_system, source_component, udp_timeout=0.0):
    # udp_timeout: a udpin link stops sending to peers silent for this long (a restarted
    # autopilot comes from a new port; writes to the dead one would fail the others).
    return mavutil.mavlink_connection(
        url, baud=baud, source_system=source_system, source_component=source_component,
        dialect=DIALECT, autoreconnect=False, retries=0, robust_parsing=True,
        udp_timeout=udp_timeout)


def _forget_udp_peers(conn):
    """udpin link: forget the peers; the live ones are re-learnt from their next datagram."""
    if isinstance(conn, mavutil.mavudp) and conn.udp_server:
        conn.clients.clear()
        conn.clients_last_alive.clear()


def _is_tcp(conn):
    return isinstance(conn, mavutil.mavtcp)


def _is_datagram(conn):
    return isinstance(conn, mavutil.mavudp)


# pymavlink's reasons for a frame that failed its own checks (BAD_DATA): its first byte was a
# marker inside garbage, not the start of a frame
_FRAME_CHECKS = ('invalid MAVLink CRC', 'invalid incompat_flags',
                 'invalid MAVLink message length', 'Unable to unpack MAVLink')
_MARKERS = (mavlink.PROTOCOL_MARKER_V1, mavlink.PROTOCOL_MARKER_V2)


def resync(parser, m, sysid=0):
    """m, the parser's latest output; or, when m is a frame made up by a stray marker byte in
    garbage, a BAD_DATA of that one byte, with the bytes after it given back to the parser to
    be read again. pymavlink takes a frame's length from the byte after a marker (0xFD, 0xFE)
    and consumes that many bytes (up to 280) whatever they hold, so the real frames behind a
    stray marker were lost with it; a heartbeat among them made the link look lost. Made up:
    a frame that fails its CRC or header checks, or one with an unknown message id (which
    pymavlink cannot check) from a system other than `sysid` (0: unknown ids are not
    questioned)."""
    if m is None:
        return None
    buf = bytes(m.get_msgbuf() or b'')
    if len(buf) < 2 or buf[0] not in _MARKERS:
        return m
    mtype = m.get_type()
    if mtype == 'BAD_DATA':
        if not any(r in str(getattr(m, 'reason', '')) for r in _FRAME_CHECKS):
            return m
    elif mtype.startswith('UNKNOWN'):
        v2 = buf[0] == mavlink.PROTOCOL_MARKER_V2
        at = 5 if v2 else 3                       # the sender's system id in the header
        if not sysid or len(buf) <= at or buf[at] == sysid:
            return m
    else:
        return m
    parser.buf = bytearray(buf[1:]) + parser.buf[parser.buf_index:]
    parser.buf_index = 0
    parser.expected_length = mavlink.HEADER_LEN_V1 + 2
    return mavlink.MAVLink_bad_data(bytearray(buf[:1]), 'a frame start in garbage')


def recv_msg(conn, sysid=0):
    """conn.recv_msg() through `resync`, except that on a UDP link a datagram never continues
    a frame begun in the previous one: MAVLink frames do not span datagrams, so the unfinished
    bytes a garbage datagram leaves in the parser (a stray 0xFD) are dropped as BAD_DATA of
    that datagram instead of swallowing the valid frames of the next. Returns (message or
    None, True if a new datagram was read)."""
    if not _is_datagram(conn):
        return resync(conn.mav, conn.recv_msg(), sysid), False
    parser = conn.mav
    conn.pre_message()
    pending = getattr(conn, '_quad_datagram_pending', False)  # read, not parsed yet
    conn._quad_datagram_pending = False
    m = resync(parser, parser.parse_char(b''), sysid)  # frames left from the last datagram
    if m is not None:
        conn.post_message(m)
        return m, pending
    if pending:
        return None, True
    data = conn.recv()
    if not data:
        return None, False
    if conn.first_byte:
        conn.auto_mavlink_version(data)
        parser = conn.mav
    if parser.buf_len() > 0:
        rest = bytes(parser.buf[parser.buf_index:])
        parser.buf, parser.buf_index = bytearray(), 0
        parser.expected_length = mavlink.HEADER_LEN_V1 + 2
        parser.buf.extend(data)
        conn._quad_datagram_pending = True
        return mavlink.MAVLink_bad_data(rest, 'unfinished frame at the end of a datagram'), False
    m = resync(parser, parser.parse_char(data), sysid)
    if m is not None:
        conn.post_message(m)
    return m, True


class MavLink:
    """Reader thread + send API. Callbacks run in the reader thread."""

    def __init__(self, config, on_message=None, on_event=None, ros_clock=time.time,
                 logger=None):
        self.cfg = config
        self.on_message = on_message or (lambda msg, stamp: None)
        self.on_event = on_event or (lambda kind, detail: None)
        self.ros_clock = ros_clock  # () -> ROS time [s]
        self.log = logger or (lambda level, text: None)
        self.sync = TimeSync()
        self._sync_lock = threading.Lock()
        self._state = LinkState(signing_enabled=config.signing_key is not None)
        self._state_lock = threading.Lock()
        self._send_lock = threading.Lock()
        self._stop = threading.Event()
        self._conn = None
        self._ground = None
        self._thread = None
        self._sysid = config.target_system
        self._last_seq = {}
        self._next_heartbeat = 0.0
        self._backoff = config.reconnect_min
        self._next_open = 0.0
        self._ground_next_open = 0.0
        self._ground_backoff = config.reconnect_min
        self._pending_streams = {}  # msg id -> last request time (monotonic) or None
        self._open_errors_logged = set()
        self._handler_errors = set()
        self._bad = BadInput()
        self._ground_bad = BadInput()
        self._text_logs = 0

    # -- public API --------------------------------------------------------------------------
    def start(self):
        self._thread = threading.Thread(target=self._run, name='mavlink-reader', daemon=True)
        self._thread.start()

    def stop(self, timeout=2.0):
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)
        self._close('stopped')
        if self._ground is not None:
            try:
                self._ground.close()
            except Exception:  # noqa: BLE001 - closing a broken port must not raise
                pass
            self._ground = None

    def state(self):
        with self._state_lock:
            return dataclasses.replace(self._state)

    @property
    def system_id(self):
        return self._sysid

    def send(self, name, *args, **kwargs):
        """Send `name`_send(*args) on the autopilot link; False if the link is not open."""
        with self._send_lock:
            conn = self._conn
            if conn is None:
                return False
            try:
                getattr(conn.mav, name + '_send')(*args, **kwargs)
                return True
            except (OSError, socket.error) as e:
                self.log('warn', f'send {name} failed: {e}')
                return False

    def send_as_gcs(self, name, *args, **kwargs):
        """Like send(), with `gcs_system_id` as the sender's system id (ArduPilot accepts
        RC_CHANNELS_OVERRIDE and MANUAL_CONTROL only from SYSID_MYGCS)."""
        with self._send_lock:
            conn = self._conn
            if conn is None:
                return False
            mav = conn.mav
            own = mav.srcSystem
            mav.srcSystem = self.cfg.gcs_system_id
            try:
                getattr(mav, name + '_send')(*args, **kwargs)
                return True
            except (OSError, socket.error) as e:
                self.log('warn', f'send {name} failed: {e}')
                return False
            finally:
                mav.srcSystem = own

    def command_long(self, command, *params):
        p = list(params) + [0.0] * (7 - len(params))
        return self.send('command_long', self._sysid or 0, self.cfg.target_component,
                         command, 0, *p)

    def mode_mapping(self):
        """{mode name: custom_mode} for the autopilot's vehicle type ({} before a heartbeat)."""
        st = self.state()
        if not st.vehicle_type:
            return {}
        return mavutil.mode_mapping_byname(st.vehicle_type) or {}

    def request_streams(self, holdoff=0.3):
        """Ask again for every configured stream (reader thread only).

        A stream already requested within `holdoff` seconds (e.g. on the heartbeat that
        preceded a detected reboot) keeps its request time instead of being sent twice.
        """
        now = time.monotonic()
        old = self._pending_streams
        self._pending_streams = {
            mid: (old[mid] if old.get(mid) is not None and now - old[mid] < holdoff else None)
            for mid in self.cfg.stream_rates}

    # -- reader thread -----------------------------------------------------------------------
    def _run(self):
        while not self._stop.is_set():
            try:
                self._step()
            except Exception as e:  # noqa: BLE001 - the reader must survive any bug
                self._close(f'reader error {e!r}')
                self._stop.wait(0.1)

    def _step(self):
        now = time.monotonic()
        if self._conn is None and now >= self._next_open:
            self._try_open(now)
        if self.cfg.ground_url and self._ground is None and now >= self._ground_next_open:
            self._try_open_ground(now)
        fds = []
        if self._conn is not None:
            fds.append(self._conn.fd)
        if self._ground is not None:
            fds.append(self._ground.fd)
        if not fds:
            self._stop.wait(min(self.cfg.select_timeout, max(0.0, self._next_open - now)))
            self._service(time.monotonic())
            return
        try:
            ready, _, _ = select.select(fds, [], [], self.cfg.select_timeout)
        except (OSError, ValueError) as e:
            self._close(f'select failed: {e}')
            ready = []
        if self._conn is not None and self._conn.fd in ready:
            self._read_autopilot()
        if self._ground is not None and self._ground.fd in ready:
            self._read_ground()
        self._service(time.monotonic())

    def _try_open(self, now):
        src_sys = self.cfg.source_system or self._sysid or 1
        try:
            conn = _open(self.cfg.url, self.cfg.baud, src_sys, self.cfg.source_component,
                         udp_timeout=self.cfg.heartbeat_timeout)
        except Exception as e:  # noqa: BLE001 - any open failure means "retry later"
            key = type(e).__name__ + str(e)[:60]
            if key not in self._open_errors_logged:
                self._open_errors_logged.add(key)
                self.log('warn', f'cannot open {self.cfg.url}: {e}; retrying with back-off')
            self._next_open = now + self._backoff
            self._backoff = min(self._backoff * 2.0, self.cfg.reconnect_max)
            return
        if self.cfg.signing_key is not None:
            conn.setup_signing(self.cfg.signing_key, sign_outgoing=True,
                               allow_unsigned_callback=lambda mav, msg_id: False,
                               link_id=self.cfg.signing_link_id)
        with self._send_lock:
            self._conn = conn
        self._backoff = self.cfg.reconnect_min
        self._open_errors_logged.clear()
        self._last_seq.clear()
        self._end_bad_run()  # (the new connection has a new, empty parser)
        self._text_logs = 0
        with self._sync_lock:
            self.sync.restart()  # the peer may be a restarted autopilot: re-learn the offset
        self._pending_streams = {}
        self.request_streams()
        self._next_heartbeat = 0.0
        with self._state_lock:
            self._state.open = True
            self._state.reconnects += 1
        self.log('info', f'opened {self.cfg.url}')
        self.on_event('open', self.cfg.url)

    def _try_open_ground(self, now):
        try:
            self._ground = _open(self.cfg.ground_url, self.cfg.ground_baud, 255, 0)
            self._ground_backoff = self.cfg.reconnect_min
            self.log('info', f'ground link {self.cfg.ground_url} open')
        except Exception as e:  # noqa: BLE001
            self._ground = None
            self._ground_next_open = now + self._ground_backoff
            self._ground_backoff = min(self._ground_backoff * 2.0, self.cfg.reconnect_max)
            if self._ground_backoff >= self.cfg.reconnect_max:
                self.log('warn', f'cannot open ground link {self.cfg.ground_url}: {e}')

    def _close(self, reason):
        with self._send_lock:
            conn, self._conn = self._conn, None
        if conn is None:
            return
        self._end_bad_run()
        try:
            conn.close()
        except Exception:  # noqa: BLE001
            pass
        was_connected = False
        with self._state_lock:
            was_connected = self._state.connected
            self._state.open = False
            self._state.connected = False
        now = time.monotonic()
        self._next_open = now + self._backoff
        self._backoff = min(self._backoff * 2.0, self.cfg.reconnect_max)
        if self._stop.is_set():
            return  # shutting down: no events (the node may be gone)
        self.log('warn', f'link {self.cfg.url} lost ({reason}); reconnecting')
        self.on_event('closed', reason)
        if was_connected:
            self.on_event('disconnected', reason)

    def _read_autopilot(self):
        conn = self._conn
        try:
            if _is_tcp(conn):
                # EOF on a TCP socket: select says readable, a peek returns nothing.
                try:
                    if conn.port.recv(1, socket.MSG_PEEK) == b'':
                        self._close('TCP peer closed the connection')
                        return
                except BlockingIOError:
                    return
            for _ in range(500):  # bounded, so the service tasks still run under a flood
                msg, new_datagram = recv_msg(conn, self._sysid)
                if new_datagram:
                    self._end_bad_run()  # on UDP, every datagram is a run of its own
                if msg is None:
                    break
                self._handle(msg, self.ros_clock())  # receive time of this very message
        except (OSError, socket.error, mavutil.mavlink.MAVError) as e:
            self._close(str(e))
        except Exception as e:  # noqa: BLE001 - e.g. serial.SerialException (device gone)
            if type(e).__name__ == 'SerialException' or isinstance(e.__cause__, OSError):
                self._close(str(e))
            else:
                raise

    def _read_ground(self):
        g = self._ground
        try:
            for _ in range(200):
                msg, new_datagram = recv_msg(g)
                if new_datagram:
                    self._ground_bad.end()  # a new datagram: a new run
                if msg is None:
                    break
                if msg.get_type() == 'BAD_DATA':
                    if self._ground_bad.bad(msg.get_msgbuf()):
                        with self._state_lock:
                            self._state.ground_undecodable += 1
                    continue
                self._ground_bad.end()
                if self.cfg.forward_ground_to_autopilot and self._conn is not None:
                    with self._send_lock:
                        if self._conn is not None:
                            self._conn.write(msg.get_msgbuf())
                else:
                    with self._state_lock:
                        self._state.ground_dropped += 1
        except Exception as e:  # noqa: BLE001 - ground link trouble never stops the bridge
            self.log('warn', f'ground link error: {e}; reopening')
            try:
                g.close()
            except Exception:  # noqa: BLE001
                pass
            self._ground = None
            self._ground_next_open = time.monotonic() + self._ground_backoff

    def _end_bad_run(self):
        text = self._bad.end()
        if text is not None and self._text_logs < MAX_TEXT_LOGS:
            self._text_logs += 1
            more = '' if self._text_logs < MAX_TEXT_LOGS else ' (no more of these logged)'
            self.log('info', f'text on the autopilot link, not MAVLink (console output, e.g. '
                     f'its boot banner; counted as undecodable): {text[:200]!r}{more}')

    def _handle(self, msg, rx):
        mtype = msg.get_type()
        if mtype == 'BAD_DATA':
            reason = getattr(msg, 'reason', '')
            if SIGNATURE_REJECTED in str(reason):
                with self._state_lock:
                    self._state.rejected_signature += 1
                return
            if self._bad.bad(msg.get_msgbuf()):
                with self._state_lock:
                    self._state.undecodable += 1
            return
        self._end_bad_run()
        if msg.get_msgId() < 0 or mtype.startswith('UNKNOWN'):
            with self._state_lock:
                self._state.unknown += 1
            return
        src = msg.get_srcSystem()
        comp = msg.get_srcComponent()
        if self._sysid == 0:
            if (mtype == 'HEARTBEAT' and msg.autopilot != mavlink.MAV_AUTOPILOT_INVALID
                    and msg.type != mavlink.MAV_TYPE_GCS):
                self._sysid = src
                self.log('info', f'locked on autopilot system id {src}')
                if self.cfg.source_system == 0:
                    with self._send_lock:
                        if self._conn is not None:
                            self._conn.mav.srcSystem = src
            else:
                return
        if src != self._sysid:
            with self._state_lock:
                self._state.foreign += 1
            return
        # Sequence gaps per (system, component) stream.
        key = (src, comp)
        seq = msg.get_seq()
        last = self._last_seq.get(key)
        lost = 0 if last is None else (seq - last - 1) % 256
        self._last_seq[key] = seq
        with self._state_lock:
            self._state.received += 1
            self._state.lost += lost
        if self._ground is not None:
            try:
                self._ground.write(msg.get_msgbuf())
                with self._state_lock:
                    self._state.ground_forwarded += 1
            except Exception:  # noqa: BLE001
                pass
        mid = msg.get_msgId()
        if self._pending_streams.get(mid) is not None:  # requested at least once
            self._pending_streams.pop(mid)
        if mtype == 'HEARTBEAT' and comp == self.cfg.target_component:
            self._heartbeat(msg)
        stamp = self._stamp(msg, rx)
        try:
            self.on_message(msg, stamp)
        except Exception as e:  # noqa: BLE001 - a handler bug must not kill the reader
            if mtype not in self._handler_errors:
                self._handler_errors.add(mtype)
                self.log('error', f'handler for {mtype} failed: {e!r}')

    def _stamp(self, msg, rx):
        boot = None
        if msg.get_type() == 'SERVO_OUTPUT_RAW':
            return rx  # its time_usec is 32-bit and wraps after 71 min: not a boot clock
        if hasattr(msg, 'time_boot_ms'):
            boot = msg.time_boot_ms * 1e-3
        elif hasattr(msg, 'time_usec') and 0 < msg.time_usec < UNIX_EPOCH_USEC:
            boot = msg.time_usec * 1e-6
        if boot is None:
            return rx
        with self._sync_lock:
            event = self.sync.update(boot, rx)
            stamp = self.sync.to_ros(boot, rx)
            step = self.sync.last_step
        if event == REBOOT:
            with self._state_lock:
                self._state.reboots += 1
            self.log('warn', f'autopilot reboot detected: its boot time went back to '
                     f'{boot:.3f} s ({msg.get_type()}); re-requesting streams')
            self.request_streams()
            self.on_event('reboot', boot)
        elif event == STEP:
            with self._state_lock:
                self._state.clock_steps += 1
            self.log('warn', f'autopilot clock fell {step:.2f} s behind the time sync and '
                     'stayed there (a stalled autopilot, or a reboot unseen during an outage); '
                     'time sync re-anchored (not counted as a reboot)')
        return stamp

    def to_boot(self, ros_time):
        """ROS time [s] -> autopilot boot time [s] (any thread); None before any sample."""
        with self._sync_lock:
            return self.sync.to_boot(ros_time)

    def _heartbeat(self, hb):
        now = time.monotonic()
        changed = False
        with self._state_lock:
            s = self._state
            armed = bool(hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            mode = mavutil.mode_string_v10(hb)
            new = (True, hb.get_srcSystem(), hb.get_srcComponent(), hb.autopilot, hb.type,
                   armed, mode)
            old = (s.connected, s.system_id, s.component_id, s.autopilot, s.vehicle_type,
                   s.armed, s.mode)
            was_connected = s.connected
            (s.connected, s.system_id, s.component_id, s.autopilot, s.vehicle_type,
             s.armed, s.mode) = new
            s.last_heartbeat = now
            changed = new != old
        if not was_connected:
            with self._sync_lock:
                self.sync.restart()  # after a silence the clock may be another boot's
            self.log('info', f'autopilot {hb.get_srcSystem()}/{hb.get_srcComponent()} '
                     'heartbeat received')
            self.request_streams()
            self.on_event('connected', None)
        elif changed:
            self.on_event('changed', None)

    def _service(self, now):
        conn = self._conn
        if conn is None:
            return
        if now >= self._next_heartbeat:
            self._next_heartbeat = now + self.cfg.heartbeat_period
            self.send('heartbeat', mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
                      mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE)
        lost = False
        with self._state_lock:
            s = self._state
            if s.connected and s.seconds_since_heartbeat(now) > self.cfg.heartbeat_timeout:
                s.connected = False
                lost = True
        if lost:
            with self._send_lock:
                _forget_udp_peers(conn)
            self.log('warn', f'no heartbeat from the autopilot for '
                     f'{self.cfg.heartbeat_timeout:.1f} s')
            self.request_streams()
            self.on_event('disconnected', 'heartbeat timeout')
        if self._sysid == 0:
            return
        for mid, last in list(self._pending_streams.items()):
            if last is None or now - last >= self.cfg.stream_retry:
                rate = self.cfg.stream_rates[mid]
                interval = -1.0 if rate <= 0 else 1e6 / rate
                self.command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, float(mid), interval)
                if rate <= 0:
                    self._pending_streams.pop(mid)  # nothing to wait for
                else:
                    self._pending_streams[mid] = now
