"""rosbag2 record / replay / info / repair with the real executables."""
import json
import pathlib
import shutil
import sys
import time

from geometry_msgs.msg import PoseStamped
from harness import RosGraph, wait_exit, wait_until
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import numpy as np
import pytest
from quad_interfaces.msg import MotorCommand
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosbags.highlevel import AnyReader
from rosbags.typesys import get_types_from_msg, get_typestore, Stores
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image, Imu
import yaml

FIXTURE = str(pathlib.Path(__file__).parent / 'fixtures' / 'pub_fixture.py')
TOPICS = ['/imu/data_raw', '/camera/image_raw', '/motors/command']


def stored_counts(bag):
    """{topic: messages} bag_record has flushed to disk so far (it flushes every 0.5 s)."""
    from quad_sim.bag.common import _salvage_mcap, _salvage_sqlite, SIDECAR
    bag = pathlib.Path(bag)
    try:
        side = yaml.safe_load((bag / SIDECAR).read_text())
        topic = {int(c['id']): c['topic'] for c in side['connections']}
        if side['storage'] == 'mcap':
            msgs = _salvage_mcap(bag / f'{bag.name}.mcap')
        else:
            msgs = _salvage_sqlite(bag / f'{bag.name}.db3')
    except Exception:       # not written yet, or caught mid-write: ask again
        return {}
    counts = {}
    for cid, _, _ in msgs:
        counts[topic.get(cid)] = counts.get(topic.get(cid), 0) + 1
    return counts


def record(g, bag, duration, storage='mcap', extra=()):
    """Record the fixture's three topics for `duration` s; returns the fixture's log."""
    rec = g.start('quad_sim', 'bag_record', '-o', bag, '--storage', storage, *extra, *TOPICS)
    log = g.tmp / 'published.json'
    pub = g.start_cmd([sys.executable, FIXTURE, str(log), str(duration)], 'pub_fixture')
    assert wait_exit(pub, duration + 40) == 0, pub.tail()
    published = json.loads(log.read_text())
    # stop the recorder once everything published is in the bag on disk (or after 10 s: the
    # test's own count checks then say what is missing)
    wait_until(lambda: all(stored_counts(bag).get(t, 0) >= len(published[t]['seq'])
                           for t in TOPICS), timeout=10.0, period=0.25)
    assert g.stop(rec) == 0
    return rec, published


def image_seq(data):
    return int(np.frombuffer(bytes(data[:4]), np.uint32)[0])


def check_fields(topic, msg, i):
    """Fields of message i as pub_fixture made them."""
    assert msg.header.stamp.sec == i
    if topic == '/imu/data_raw':
        assert msg.angular_velocity.x == pytest.approx(i * 1e-3)
        assert msg.linear_acceleration.z == pytest.approx(9.81 + i * 1e-6)
        assert msg.header.frame_id == 'base_link'
    elif topic == '/camera/image_raw':
        assert (msg.width, msg.height, msg.encoding) == (640, 480, 'mono8')
        assert image_seq(msg.data) == i
    else:
        assert list(msg.pwm_us) == [1000 + i % 1000, 1100, 1200, 1300]
        assert msg.armed == bool(i % 2)


def typestore_with_custom():
    store = get_typestore(Stores.ROS2_JAZZY)
    msg_dir = pathlib.Path(__file__).parents[1] / 'src' / 'quad_interfaces' / 'msg'
    store.register(get_types_from_msg((msg_dir / 'MotorCommand.msg').read_text(),
                                      'quad_interfaces/msg/MotorCommand'))
    return store


def read_rosbags(bag):
    out = {t: [] for t in TOPICS}
    with AnyReader([pathlib.Path(bag)], default_typestore=typestore_with_custom()) as r:
        for conn, _, raw in r.messages():
            out[conn.topic].append(r.deserialize(raw, conn.msgtype))
    return out


def read_mcap(bag):
    out = {t: [] for t in TOPICS}
    (mcap_file,) = pathlib.Path(bag).glob('*.mcap')
    with open(mcap_file, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, _, msg in reader.iter_decoded_messages():
            out[channel.topic].append(msg)
    return out


@pytest.fixture(scope='module')
def flight_bag(tmp_path_factory):
    """(bag, the fixture's log) of 1.5 s of the three topics (MCAP), for the tests that only
    read a good recording."""
    tmp = tmp_path_factory.mktemp('flight_bag')
    bag = tmp / 'flight'
    with RosGraph(tmp) as g:
        _, log = record(g, bag, 1.5)
    return bag, log


def test_record_play_roundtrip(tmp_path):
    bag = tmp_path / 'flight'
    with RosGraph(tmp_path) as g:
        _, log = record(g, bag, 3.0)
        sent = {t: log[t]['seq'] for t in TOPICS}
        # 3 s at 200 / 60 / 200 Hz
        assert len(sent['/imu/data_raw']) >= 570 and len(sent['/camera/image_raw']) >= 170

        info = g.run('quad_sim', 'bag_info', '--json', bag)
        assert info.returncode == 0, info.stderr
        summary = json.loads(info.stdout)
        counts = {t['topic']: t['count'] for t in summary['topics']}
        assert counts == {t: len(sent[t]) for t in TOPICS}
        qos = {t['topic']: t['reliability'] for t in summary['topics']}
        assert qos == {'/imu/data_raw': 'best_effort', '/camera/image_raw': 'best_effort',
                       '/motors/command': 'reliable'}

        for reader in (read_rosbags, read_mcap):
            got = reader(bag)
            for t in TOPICS:
                assert len(got[t]) == len(sent[t]), (reader.__name__, t)
                for i, msg in zip(sent[t], got[t]):
                    check_fields(t, msg, i)

        # By default the player offers the QoS recorded in the bag.
        play = g.start('quad_sim', 'bag_play', bag, '--delay', '30', '--quiet')
        offered = {}
        deadline = time.monotonic() + 10.0
        while len(offered) < len(TOPICS) and time.monotonic() < deadline:
            for t in TOPICS:
                info = g.node.get_publishers_info_by_topic(t)
                if info:
                    offered[t] = ('best_effort' if info[0].qos_profile.reliability ==
                                  ReliabilityPolicy.BEST_EFFORT else 'reliable')
            time.sleep(0.1)
        g.stop(play)
        assert offered == qos

        # Every message, in order: --reliable serves a reliable subscriber without loss
        # however busy this test process is (best effort would drop some on a loaded machine).
        deep = QoSProfile(depth=2000, reliability=ReliabilityPolicy.RELIABLE)
        cols = {
            '/imu/data_raw': g.collect('/imu/data_raw', Imu, deep),
            '/camera/image_raw': g.collect('/camera/image_raw', Image, deep),
            '/motors/command': g.collect('/motors/command', MotorCommand, deep),
        }
        clock = g.collect('/clock', Clock, 100)
        play = g.start('quad_sim', 'bag_play', bag, '--clock', '--reliable',
                       '--wait-for-subscribers')
        assert wait_exit(play, 40) == 0, play.tail()
        for t in TOPICS:
            assert cols[t].wait_for(len(sent[t]), timeout=10.0), (t, len(cols[t]), len(sent[t]))
            seqs = [m.header.stamp.sec for m in cols[t].msgs]
            assert seqs == sent[t], f'{t}: replayed out of order or with gaps'
        assert len(clock) > 100
        stamps = [c.clock.sec * 10**9 + c.clock.nanosec for c in clock.msgs]
        assert stamps == sorted(stamps)
        assert stamps[-1] - stamps[0] > 2.5e9


@pytest.mark.parametrize('storage,extra,suffix', [
    ('sqlite3', (), '*.db3'),
    ('mcap', ('--zstd',), '*.mcap'),
])
def test_storage_variants(tmp_path, storage, extra, suffix):
    bag = tmp_path / 'flight'
    with RosGraph(tmp_path) as g:
        _, log = record(g, bag, 1.5, storage=storage, extra=extra)
        got = read_rosbags(bag)
        for t in TOPICS:
            assert len(got[t]) == len(log[t]['seq'])
            for i, msg in zip(log[t]['seq'], got[t]):
                check_fields(t, msg, i)
        assert list(bag.glob(suffix))


def test_kill_9_then_repair(tmp_path):
    bag = tmp_path / 'crashed'
    with RosGraph(tmp_path) as g:
        rec = g.start('quad_sim', 'bag_record', '-o', bag, *TOPICS)
        started = g.collect('/motors/command', MotorCommand, QoSProfile(depth=2000))
        log_file = tmp_path / 'published.json'
        pub = g.start_cmd([sys.executable, FIXTURE, str(log_file), '4.0'], 'pub_fixture')
        # Kill the recorder 2.5 s into publishing (command 500 at 200 Hz: five flushes; by
        # its sequence number, as this collector may have matched after the first ones).
        assert started.wait_for(1, timeout=40.0), pub.tail()
        assert started.wait_for(1, timeout=40.0, predicate=lambda m: m.header.stamp.sec >= 500), \
            (len(started), pub.tail())
        # The wall time the SIGKILL is sent: the recorder runs no code of its own after it. (Taken
        # after the kill, it also held the reaping of the process, 1.02 s once beside two
        # CPU-bound processes.)
        killed_wall = time.time()
        g.kill(rec)             # returns once the process is gone
        assert wait_exit(pub, 30) == 0
        log = json.loads(log_file.read_text())

        broken = g.run('quad_sim', 'bag_info', bag)
        assert broken.returncode != 0
        assert '--repair' in broken.stderr and 'Traceback' not in broken.stderr

        fixed = g.run('quad_sim', 'bag_info', '--repair', bag)
        assert fixed.returncode == 0, fixed.stderr
        got = read_rosbags(bag)
        with AnyReader([pathlib.Path(bag)], default_typestore=typestore_with_custom()) as r:
            last_write = max(ts for _, ts, _ in r.messages()) * 1e-9
        # What the recorder had received up to at most 1 s before it died is in the bag
        # (its receive times against the wall time it was gone: the recorder's own lag and
        # this test's do not enter).
        assert 0.0 <= killed_wall - last_write <= 1.0, killed_wall - last_write
        for t in TOPICS:
            recovered = [m.header.stamp.sec for m in got[t]]
            assert recovered == sorted(recovered), t
            # at least half of what was published before the bag's end (best effort may lose
            # some on the way; a lost chunk of the file would lose far more)
            before = [i for i, w in zip(log[t]['seq'], log[t]['wall']) if w < last_write - 0.2]
            assert len(recovered) >= 0.5 * len(before) > 0, (t, len(recovered), len(before))
        # the reliable topic: every message up to the bag's end, none missing in between
        cmds = [m.header.stamp.sec for m in got['/motors/command']]
        assert cmds == list(range(len(cmds)))


def test_bad_bags_give_one_line_errors(tmp_path, flight_bag):
    with RosGraph(tmp_path) as g:
        good = flight_bag[0]

        missing = g.run('quad_sim', 'bag_info', tmp_path / 'nope')
        assert missing.returncode != 0 and 'no such bag' in missing.stderr

        truncated = tmp_path / 'truncated'
        shutil.copytree(good, truncated)
        (mcap_file,) = truncated.glob('*.mcap')
        data = mcap_file.read_bytes()
        mcap_file.write_bytes(data[: len(data) // 2])

        corrupt = tmp_path / 'corrupt'
        shutil.copytree(good, corrupt)
        (mcap_file,) = corrupt.glob('*.mcap')
        data = bytearray(mcap_file.read_bytes())
        data[64:64 + 4096] = b'\xa5' * 4096  # the first chunk's record header and content
        mcap_file.write_bytes(bytes(data))

        bad_meta = tmp_path / 'bad_meta'
        shutil.copytree(good, bad_meta)
        (bad_meta / 'metadata.yaml').write_text('rosbag2_bagfile_information: [oops')

        for bag in (truncated, corrupt, bad_meta):
            for exe, args in (('bag_info', [bag]), ('bag_play', [bag, '--quiet'])):
                res = g.run('quad_sim', exe, *args)
                assert res.returncode != 0, (exe, bag, res.stdout)
                lines = [ln for ln in res.stderr.strip().splitlines() if ln.strip()]
                assert 'Traceback' not in res.stderr, res.stderr
                assert lines and str(bag) in lines[-1], res.stderr


def test_lockstep_waits_for_every_answer_and_resends_the_first(tmp_path, flight_bag):
    """--lockstep TRIGGER:ANSWER: every frame is answered before the replay goes on; the
    first, lost to its receiver (here: ignored once), is sent again until answered."""
    bag, log = flight_bag
    with RosGraph(tmp_path) as g:
        frames = log['/camera/image_raw']['seq']
        answer = g.publisher('/test/answer', PoseStamped, QoSProfile(depth=100))
        answered, seen, seen_at = [], [], []

        def on_frame(msg):
            seen.append(msg.header.stamp.sec)
            seen_at.append(time.monotonic())
            if len(seen) == 1:
                return                  # the first frame "lost"
            reply = PoseStamped()
            reply.header.stamp = msg.header.stamp
            answered.append(msg.header.stamp.sec)
            answer.publish(reply)
        g.node.create_subscription(Image, '/camera/image_raw', on_frame, QoSProfile(
            depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
        play = g.start('quad_sim', 'bag_play', bag, '--lockstep',
                       '/camera/image_raw:/test/answer', '--lockstep-timeout', '5')
        assert wait_exit(play, 60) == 0, play.tail()
        # no lockstep timeout: a timed-out frame would have stalled the replay for the
        # 5 s --lockstep-timeout before the next frame came
        gaps = np.diff(seen_at)
        assert gaps.max() < 5.0, (gaps.max(), play.tail())
        # every frame answered, in order (frame 0 may be answered twice: an answer that
        # reached bag_play after its next re-send)
        assert list(dict.fromkeys(answered)) == frames
        # the first frame, unanswered, was sent again
        assert seen[0] == seen[1] == frames[0]
