"""MavLink message accounting without sockets: frames are built and parsed with pymavlink."""
import math

import numpy as np
import pytest
from quad_common import rotations as rot

from quad_mavlink_bridge import fake_autopilot
from quad_mavlink_bridge.fake_autopilot import FakeAutopilot
from quad_mavlink_bridge.link import LinkConfig, load_signing_key, MavLink, mavlink, resync


def _frames(sysid=1, compid=1, seqs=(0, 1, 2)):
    enc = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    out = b''
    for s in seqs:
        enc.seq = s
        out += mavlink.MAVLink_attitude_message(1000 + s, 0.1, 0.2, 0.3, 0, 0, 0).pack(enc)
    return out


def _heartbeat(sysid=1, compid=1):
    enc = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    return mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
        mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_SAFETY_ARMED, 5,
        mavlink.MAV_STATE_ACTIVE, 3).pack(enc)


def _feed(link, data, key=None):
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    if key is not None:
        parser.signing.secret_key = key
        parser.signing.allow_unsigned_callback = lambda m, i: False
    msgs = []
    for i in range(len(data)):  # byte by byte, like a slow serial line
        m = parser.parse_char(data[i:i + 1])
        if m is not None:
            msgs.append(m)
    while True:
        m = parser.parse_char(b'')
        if m is None:
            break
        msgs.append(m)
    for k, m in enumerate(msgs):
        link._handle(m, 100.0 + k * 0.01)
    return msgs


def _link(**kw):
    got = []
    link = MavLink(LinkConfig(url='udpin:127.0.0.1:0', **kw),
                   on_message=lambda m, t: got.append((m.get_type(), m.get_srcSystem(), t)))
    return link, got


def test_sequence_gaps_counted_per_stream():
    link, got = _link()
    _feed(link, _frames(seqs=(0, 1, 2, 5, 6, 255, 0)))  # gaps: 2 (3, 4) + 248 (7..254)
    st = link.state()
    assert st.received == 7
    assert st.lost == 2 + 248
    assert [g[0] for g in got] == ['ATTITUDE'] * 7


def test_heartbeat_sets_state_and_mode():
    link, _ = _link()
    _feed(link, _heartbeat())
    st = link.state()
    assert st.connected and st.armed and st.system_id == 1
    assert st.mode == 'LOITER'  # ArduCopter custom mode 5


def test_foreign_system_unknown_and_garbage_are_counted_not_delivered():
    link, got = _link()
    fake = FakeAutopilot('udpin:127.0.0.1:0')
    data = (_frames(sysid=7) + b'\x00garbage\x01\x02' + fake.unknown_frame() * 3
            + _frames(sysid=1, seqs=(10,)))
    good = bytearray(_frames(seqs=(11,)))
    good[-1] ^= 0x55  # CRC error
    _feed(link, data + bytes(good))
    st = link.state()
    assert st.foreign == 3
    assert st.unknown == 3
    assert st.undecodable >= 2  # one garbage run + the CRC-failed frame
    assert [(g[0], g[1]) for g in got] == [('ATTITUDE', 1)]


def _read_stream(data, sysid=None):
    """Parse a byte stream as pymavlink's stream links read it (the bytes the parser asks
    for, then parse_char), through resync unless sysid is None; the messages."""
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    out, i = [], 0
    while True:
        n = parser.bytes_needed()
        chunk = data[i:i + n]
        i += len(chunk)
        m = parser.parse_char(chunk)
        if sysid is not None:
            m = resync(parser, m, sysid)
        if m is not None:
            out.append(m)
        elif not chunk:
            return out


def test_a_marker_byte_in_garbage_does_not_swallow_the_frames_behind_it():
    """Garbage with 0xFD every 37 bytes between real frames: pymavlink alone takes each stray
    marker for a frame start, reads the length from the byte after it and consumes that many
    bytes, real frames with them; through resync every real frame comes out, and the garbage
    still counts as undecodable."""
    rng = np.random.default_rng(1)
    real, data = 0, b''
    for k in range(40):
        junk = bytearray(rng.integers(0, 256, 200, dtype=np.uint8).tobytes())
        junk[::37] = b'\xfd' * len(junk[::37])
        data += bytes(junk) + _heartbeat() + _frames(seqs=(k % 250,))
        real += 2
    plain = [m for m in _read_stream(data) if m.get_type() in ('HEARTBEAT', 'ATTITUDE')]
    assert len(plain) < real                     # the loss this guards against
    msgs = _read_stream(data, sysid=1)
    good = [m for m in msgs if m.get_type() in ('HEARTBEAT', 'ATTITUDE')]
    assert len(good) == real and all(m.get_srcSystem() == 1 for m in good)
    assert sum(m.get_type() == 'BAD_DATA' for m in msgs) >= 40
    # a well-formed frame of an unknown id from the autopilot is kept as such
    fake = FakeAutopilot('udpin:127.0.0.1:0')
    msgs = _read_stream(fake.unknown_frame() * 3 + _heartbeat(), sysid=1)
    assert [m.get_type() for m in msgs] == ['UNKNOWN_60000'] * 3 + ['HEARTBEAT']


def test_lock_on_first_autopilot_heartbeat():
    link, got = _link(target_system=0)
    _feed(link, _frames(sysid=3) + _heartbeat(sysid=3) + _frames(sysid=3, seqs=(9,))
          + _frames(sysid=4, seqs=(1,)))
    assert link.system_id == 3
    assert [(g[0], g[1]) for g in got] == [('HEARTBEAT', 3), ('ATTITUDE', 3)]
    assert link.state().foreign == 1


def test_stamps_follow_the_boot_clock():
    link, got = _link()
    _feed(link, _frames(seqs=(0, 1, 2)))  # time_boot_ms 1000, 1001, 1002; rx 100.00 .. 100.02
    stamps = [g[2] for g in got]
    # Offset = min(rx - boot) = 100.00 - 1.000 = 99.0 (the first, least-delayed sample).
    assert stamps == pytest.approx([100.0, 100.001, 100.002])


def test_signing_key_file(tmp_path):
    raw = bytes(range(32))
    (tmp_path / 'raw.key').write_bytes(raw)
    (tmp_path / 'hex.key').write_text(raw.hex() + '\n')
    (tmp_path / 'bad.key').write_text('not a key')
    assert load_signing_key(tmp_path / 'raw.key') == raw
    assert load_signing_key(tmp_path / 'hex.key') == raw
    with pytest.raises(ValueError):
        load_signing_key(tmp_path / 'bad.key')


def test_fake_autopilot_executable(tmp_path, capsys):
    # (udpin on a free port: nothing to talk to, it just runs and stops)
    assert fake_autopilot.main(['--url', 'udpin:127.0.0.1:0', '--duration', '0.3']) == 0
    assert 'system 1 on udpin:127.0.0.1:0' in capsys.readouterr().out
    (tmp_path / 'bad.key').write_text('not a key')
    assert fake_autopilot.main(['--signing-key-file', str(tmp_path / 'bad.key')]) == 2
    assert 'must hold 32 raw bytes' in capsys.readouterr().err


def test_garbage_and_text_runs_count_once_and_text_is_logged():
    # ArduCopter's boot banner on SERIAL0 (read in pieces, here byte by byte), MAVLink,
    # more console text, MAVLink: two runs, not one BAD_DATA per piece.
    logs = []
    link = MavLink(LinkConfig(url='udpin:127.0.0.1:0'), logger=lambda lv, t: logs.append(
        (lv, t)))
    banner = fake_autopilot.ARDUPILOT_BOOT_TEXT
    msgs = _feed(link, banner + _heartbeat() + b'Init Gyro**\n' + _frames(seqs=(0, 1)))
    assert sum(m.get_type() == 'BAD_DATA' for m in msgs) > 20  # what pymavlink reports
    st = link.state()
    assert st.undecodable == 2 and st.received == 3
    texts = [t for lv, t in logs if 'text on the autopilot link' in t]
    assert len(texts) == 2 and 'Init ArduCopter V4.7.0-dev' in texts[0]
    assert 'Init Gyro**' in texts[1]
    # Binary garbage is counted, not logged; a CRC-failed frame between valid ones counts.
    bad = bytearray(_frames(seqs=(5,)))
    bad[-1] ^= 0x55
    _feed(link, bytes(range(1, 60)) + _frames(seqs=(2,)) + bytes(bad) + _frames(seqs=(3,)))
    assert link.state().undecodable == 4
    assert len([t for lv, t in logs if 'text on the autopilot link' in t]) == 2


def test_overrides_go_out_as_the_gcs_system_id():
    sent = []

    class Wire:
        def write(self, buf):
            sent.append(bytes(buf))

    class Conn:
        def __init__(self):
            self.mav = mavlink.MAVLink(Wire(), srcSystem=1, srcComponent=191)

    link = MavLink(LinkConfig(url='udpin:127.0.0.1:0'))  # gcs_system_id 255 by default
    link._conn = Conn()
    assert link.send_as_gcs('rc_channels_override', 1, 1, *([1500] * 8), *([65535] * 10))
    assert link.send('heartbeat', mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
                     mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE)
    parser = mavlink.MAVLink(None)
    got = [parser.parse_buffer(b)[0] for b in sent]
    assert [(m.get_type(), m.get_srcSystem(), m.get_srcComponent()) for m in got] == [
        ('RC_CHANNELS_OVERRIDE', 255, 191), ('HEARTBEAT', 1, 191)]


def test_ground_link_counts_undecodable_datagrams():
    import select
    import socket
    link = MavLink(LinkConfig(url='udpin:127.0.0.1:0', ground_url='udpin:127.0.0.1:0'))
    link._try_open_ground(0.0)
    try:
        port = link._ground.port.getsockname()[1]
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        datagrams = [b'garbage', bytes(range(256)), _heartbeat(sysid=255), b'\xfd\x09junk',
                     b'more junk', _heartbeat(sysid=255)]
        for d in datagrams:
            tx.sendto(d, ('127.0.0.1', port))
        tx.close()
        for _ in range(50):
            if not select.select([link._ground.fd], [], [], 0.1)[0]:
                break
            link._read_ground()
        st = link.state()
        assert st.ground_undecodable == 4, st
        assert st.ground_dropped == 2  # the valid ones (forwarding is off)
        assert st.undecodable == 0  # the autopilot link's counter is separate
    finally:
        link.stop()


def test_fake_autopilot_takes_overrides_only_from_its_gcs():
    fake = FakeAutopilot('udpin:127.0.0.1:0')  # (not started: messages handed in directly)
    radio = fake.rc_channels()
    assert radio[:6] == [1500, 1510, 1100, 1490, 1900, 1000]

    def override(sysid, *chans):
        enc = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=191)
        m = mavlink.MAVLink_rc_channels_override_message(1, 1, *chans, *([65535] * 10))
        return mavlink.MAVLink(None).parse_buffer(m.pack(enc))[0]

    t = 1000.0
    fake._rc_override(override(1, 1200, 1300, 1400, 1600, 65535, 65535, 65535, 65535), t)
    assert fake.overrides_ignored == 1 and fake.rc_channels(t) == radio  # ArduPilot's rule
    fake._rc_override(override(255, 1200, 65535, 1400, 65535, 65535, 65535, 65535, 65535), t)
    assert fake.rc_channels(t)[:4] == [1200, 1510, 1400, 1490]
    assert fake.rc_channels(t + 3.5) == radio  # RC_OVERRIDE_TIME (3 s) passed
    fake._rc_override(override(255, 0, 65535, 65535, 65535, 65535, 65535, 65535, 65535), t)
    assert fake.rc_channels(t)[:4] == [1500, 1510, 1400, 1490]  # ch 1 released
    other = FakeAutopilot('udpin:127.0.0.1:0', gcs_sysid=1)
    other._rc_override(override(1, 1200, 1300, 1400, 1600, 0, 0, 0, 0), t)
    assert other.rc_channels(t)[:4] == [1200, 1300, 1400, 1600]


def test_fake_autopilot_flies_attitude_targets_only_armed_in_guided_nogps():
    """As ArduCopter (checked against SITL: 10 deg roll target -> 10.09 deg, the last target
    kept when targets stop): armed GUIDED_NOGPS flies it, any other mode ignores it."""
    fake = FakeAutopilot('udpin:127.0.0.1:0')  # (not started: messages handed in directly)
    q = rot.from_euler_rpy(math.radians(10.0), 0.0, math.radians(45.0))

    def target():
        m = mavlink.MAVLink_set_attitude_target_message(0, 1, 1, 0b111, list(q), 0, 0, 0, 0.6)
        return mavlink.MAVLink(None).parse_buffer(m.pack(mavlink.MAVLink(None, 1, 191)))[0]

    before = fake.state
    fake._attitude_target(target())                 # disarmed, STABILIZE
    fake.armed = True
    fake._attitude_target(target())                 # armed, STABILIZE
    assert fake.targets_ignored == 2 and fake.state == before
    fake.custom_mode = 20
    fake._attitude_target(target())
    assert math.degrees(fake.state.roll) == pytest.approx(10.0)
    assert math.degrees(fake.state.yaw) == pytest.approx(45.0)
    assert fake.thrust == pytest.approx(0.6)
    fake.custom_mode = 0                              # back to STABILIZE: the target stays
    assert math.degrees(fake.state.roll) == pytest.approx(10.0)
