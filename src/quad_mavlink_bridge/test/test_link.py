"""MavLink message accounting without sockets: frames are built and parsed with pymavlink."""
import pytest

from quad_mavlink_bridge import fake_autopilot
from quad_mavlink_bridge.fake_autopilot import FakeAutopilot
from quad_mavlink_bridge.link import LinkConfig, load_signing_key, MavLink, mavlink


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
