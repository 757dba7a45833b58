"""Bad input: parameters, parameter files, camera info, calibration files and bags.

Each case must give one clear line naming what is wrong (the parameter and its allowed
range, the file), a non-zero exit where the input makes starting impossible, no traceback,
and leave everything else working.
"""
import os
import pathlib
import shutil
import sqlite3
import time

from geometry_msgs.msg import PoseStamped
from harness import RosGraph, wait_exit, wait_until
import numpy as np
import pytest
from quad_interfaces.msg import VslamStatus
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.qos import qos_profile_sensor_data, QoSProfile
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import get_types_from_msg, get_typestore, Stores
from sensor_msgs.msg import CameraInfo, Image, Imu

DESK = '/work/shared/data/monoslam_desk'


def last_line(proc):
    lines = [ln for ln in proc.output().strip().splitlines() if ln.strip()]
    return lines[-1] if lines else ''


# (package, executable, args, text the one line must contain)
OUT_OF_RANGE = [
    ('quad_attitude', 'dcm_node', {'kp_rp': 500.0}, ['kp_rp', 'Min: 0.0', 'Max: 100.0']),
    ('quad_attitude', 'controller_node', {'rc_timeout': -1.0},
     ['rc_timeout', 'Min: 0.0', 'Max: 10.0']),
    ('quad_sim', 'sim_node', {'camera_rate_hz': 5000.0},
     ['camera_rate_hz', 'Min: 0.1', 'Max: 1000.0']),
    ('quad_mavlink_bridge', 'bridge_node', {'baud': 5}, ['baud', 'Min: 1200', 'Max: 3000000']),
    ('quad_vslam', 'vslam_node', {'max_features': 0}, ['max_features', 'Min: 1', 'Max: 200']),
]


@pytest.mark.parametrize('pkg,exe,params,texts', OUT_OF_RANGE)
def test_out_of_range_parameter_rejected_at_start(tmp_path, pkg, exe, params, texts):
    with RosGraph(tmp_path) as g:
        p = g.start(pkg, exe, params=params)
        code = wait_exit(p)
        g.stop(p, expect_code=None)
        out = p.output()
        assert code not in (None, 0), out
        assert 'Traceback' not in out, out
        line = last_line(p)
        for t in texts:
            assert t in line, (t, line)
        assert line.startswith(f'{exe}:'), line


@pytest.mark.parametrize('pkg,exe', [('quad_attitude', 'dcm_node'),
                                     ('quad_attitude', 'controller_node'),
                                     ('quad_sim', 'sim_node'),
                                     ('quad_mavlink_bridge', 'bridge_node')])
def test_malformed_parameter_files_and_types(tmp_path, pkg, exe):
    broken = tmp_path / 'broken.yaml'
    broken.write_text(f'/{exe}:\n  ros__parameters:\n    kp_rp: [oops\n')
    not_a_map = tmp_path / 'not_a_map.yaml'
    not_a_map.write_text(f'/{exe}:\n  ros__parameters: 5\n')
    with RosGraph(tmp_path) as g:
        for name, args in (('broken', ['--params-file', broken]),
                           ('not_a_map', ['--params-file', not_a_map]),
                           ('wrong_type', ['-p', 'use_sim_time:=maybe'])):
            p = g.start_cmd([str(_exe(pkg, exe)), '--ros-args', *map(str, args)],
                            f'{exe}_{name}')
            code = wait_exit(p)
            g.stop(p, expect_code=None)
            out = p.output()
            assert code not in (None, 0), (name, out)
            assert 'Traceback' not in out, (name, out)
            line = last_line(p)
            assert line.startswith(f'{exe}:'), (name, line)
            if name != 'wrong_type':
                assert str(args[1]) in line, (name, line)
            else:
                assert 'use_sim_time' in line and 'BOOL' in line, line


def _exe(pkg, exe):
    from harness import resolve_executable
    return resolve_executable(pkg, exe)


@pytest.mark.parametrize('node,name,bad,good,texts', [
    ('dcm_node', 'kp_rp', 500.0, 2.0, ['kp_rp', 'Min: 0.0', 'Max: 100.0']),
    ('controller_node', 'failsafe_throttle_us', 900.0, 1200.0,
     ['failsafe_throttle_us', 'Min: 1000.0', 'Max: 2000.0'])])
def test_out_of_range_set_is_refused_with_the_range(tmp_path, node, name, bad, good, texts):
    with RosGraph(tmp_path) as g:
        p = g.start('quad_attitude', node)
        setp = g.wait_for_service(SetParameters, f'/{node}/set_parameters', timeout=20.0)
        getp = g.wait_for_service(GetParameters, f'/{node}/get_parameters', timeout=20.0)
        assert setp and getp, p.tail()
        before = g.call(getp, GetParameters.Request(names=[name])).values[0].double_value

        def set_to(v):
            req = SetParameters.Request(parameters=[Parameter(name=name, value=ParameterValue(
                type=ParameterType.PARAMETER_DOUBLE, double_value=v))])
            return g.call(setp, req).results[0]
        res = set_to(bad)
        assert not res.successful
        for t in texts:
            assert t in res.reason, res.reason
        after = g.call(getp, GetParameters.Request(names=[name])).values[0].double_value
        assert after == before
        assert set_to(good).successful
        g.assert_running(p)


def test_camera_info_with_zeros_then_valid(tmp_path):
    """vslam_node: an all-zero CameraInfo is rejected once; a valid one starts the filter."""
    with RosGraph(tmp_path) as g:
        status = g.collect('/vslam/status', VslamStatus)
        vs = g.start('quad_vslam', 'vslam_node')
        img_pub = g.publisher('/camera/image_raw', Image, qos=qos_profile_sensor_data)
        info_pub = g.publisher('/camera/camera_info', CameraInfo, qos=qos_profile_sensor_data)
        assert g.wait_for_subscriber(img_pub, timeout=20.0)
        assert g.wait_for_subscriber(info_pub, timeout=20.0)
        rng = np.random.default_rng(1)
        base = np.kron(rng.integers(0, 256, (30, 40), dtype=np.uint8),
                       np.ones((8, 8), np.uint8))

        def send(info):
            st = g.node.get_clock().now().to_msg()
            info.header.stamp = st
            info_pub.publish(info)
            time.sleep(0.02)
            img = Image(height=240, width=320, encoding='mono8', step=320)
            img.header.stamp = st
            img.header.frame_id = 'camera_optical'
            img.data = base.tobytes()
            img_pub.publish(img)
            time.sleep(0.1)
        zeros = CameraInfo(width=320, height=240, distortion_model='plumb_bob')
        zeros.d = [0.0] * 5
        for _ in range(5):
            send(zeros)
        assert len(status) == 0
        good = CameraInfo(width=320, height=240, distortion_model='plumb_bob')
        good.d = [0.0] * 5
        good.k = [200.0, 0.0, 160.0, 0.0, 200.0, 120.0, 0.0, 0.0, 1.0]
        for _ in range(5):
            send(good)
        assert status.wait_for(2, timeout=10.0), vs.tail()
        g.assert_running(vs)
        out = vs.output()
        assert out.count('camera info rejected') == 1, out
        assert 'no valid camera matrix' in out


def test_gyro_model_refuses_samples_without_a_gyro(tmp_path):
    """vslam_node, motion_model gyro: /imu/data_raw samples that carry no gyro (REP-145:
    angular_velocity_covariance[0] = -1, as an accelerometer-only recording is imported)
    feed nothing into the filter: one warning, no /vslam/pose_fast from them, the node keeps
    running; a sample with a gyro then gives a fast pose."""
    with RosGraph(tmp_path) as g:
        fast = g.collect('/vslam/pose_fast', PoseStamped, qos=qos_profile_sensor_data)
        vs = g.start('quad_vslam', 'vslam_node', params={'motion_model': 'gyro'})
        info_pub = g.publisher('/camera/camera_info', CameraInfo, qos=qos_profile_sensor_data)
        imu_pub = g.publisher('/imu/data_raw', Imu, qos=qos_profile_sensor_data)
        assert g.wait_for_subscriber(info_pub, timeout=20.0)
        assert g.wait_for_subscriber(imu_pub, timeout=20.0)
        info = CameraInfo(width=320, height=240, distortion_model='plumb_bob')
        info.d = [0.0] * 5
        info.k = [200.0, 0.0, 160.0, 0.0, 200.0, 120.0, 0.0, 0.0, 1.0]

        def has_filter():
            info_pub.publish(info)
            return 'camera 320x240' in vs.output()
        assert wait_until(has_filter, timeout=20.0, period=0.1), vs.tail()
        t0 = g.node.get_clock().now().nanoseconds

        def sample(k, gyro):
            m = Imu()
            t = t0 + k * 5_000_000
            m.header.stamp.sec, m.header.stamp.nanosec = divmod(t, 1_000_000_000)
            m.header.frame_id = 'base_link'
            m.angular_velocity.x = 0.1
            m.linear_acceleration.z = 9.81
            if not gyro:
                m.angular_velocity_covariance[0] = -1.0
            return m
        for k in range(20):
            imu_pub.publish(sample(k, gyro=False))
            time.sleep(0.01)
        assert wait_until(lambda: 'carries no gyro' in vs.output(), timeout=10.0), vs.tail()
        good = 20

        def fast_pose_after_a_gyro_sample():
            nonlocal good
            imu_pub.publish(sample(good, gyro=True))
            good += 1
            return len(fast) > 0
        assert wait_until(fast_pose_after_a_gyro_sample, timeout=10.0, period=0.05), vs.tail()
        g.assert_running(vs)
        st = fast.msgs[0].header.stamp
        t_first = st.sec * 1_000_000_000 + st.nanosec
        assert t_first >= t0 + 20 * 5_000_000     # none from the samples without a gyro
        assert vs.output().count('carries no gyro') == 1, vs.output()


@pytest.mark.skipif(not os.path.isdir(DESK), reason='monoslam_desk data missing')
@pytest.mark.parametrize('name,text,expect', [
    ('syntax.yaml', 'image_width: 320\nimage_height: [240\n', 'not valid YAML'),
    ('list.yaml', '- 1\n- 2\n', 'must be a mapping'),
    ('negative.yaml', 'image_width: 320\nimage_height: 240\ncamera_matrix: {rows: 3, '
     'cols: 3, data: [-1, 0, 160, 0, -1, 120, 0, 0, 1]}\n', 'focal lengths must be positive'),
    ('binary.yaml', '\x00\x01\x02garbage\xff', 'not valid YAML'),
    ('missing.yaml', None, 'cannot read')])
def test_corrupt_calibration_file(tmp_path, name, text, expect):
    """camera_node exits 1 with one line naming the problem; no traceback."""
    path = tmp_path / name
    if text is not None:
        path.write_text(text)
    with RosGraph(tmp_path) as g:
        cam = g.start('quad_vslam', 'camera_node', params={
            'source': os.path.join(DESK, 'frames'), 'calibration_file': str(path)})
        code = wait_exit(cam, 20.0)
        g.stop(cam, expect_code=None)
        out = cam.output()
        assert code == 1, out
        assert 'Traceback' not in out, out
        errors = [ln for ln in out.splitlines() if ln.strip() and 'WARN' not in ln
                  and 'INFO' not in ln]
        assert len(errors) == 1, errors
        assert errors[0].startswith('camera_node:') and expect in errors[0], errors


# -- bags ------------------------------------------------------------------------------------
WIDGET = 'acme_msgs/msg/Widget'


def _write_bag(path, storage='mcap'):
    """A bag with an Imu topic and a topic of a type that is not installed anywhere."""
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(get_types_from_msg('int32 a\nstring b\n', WIDGET))
    imu_t = store.types['sensor_msgs/msg/Imu']
    plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
    with Writer(path, version=8, storage_plugin=plugin) as w:
        c_imu = w.add_connection('/imu/data_raw', 'sensor_msgs/msg/Imu', typestore=store)
        c_w = w.add_connection('/acme/widget', WIDGET, typestore=store)
        Widget = store.types[WIDGET]
        for i in range(50):
            ts = 1_000_000_000 + i * 5_000_000
            stamp = store.types['builtin_interfaces/msg/Time'](sec=1, nanosec=i * 5_000_000)
            hdr = store.types['std_msgs/msg/Header'](stamp=stamp, frame_id='base_link')
            v3 = store.types['geometry_msgs/msg/Vector3']
            q = store.types['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0)
            cov = np.zeros(9)
            imu = imu_t(header=hdr, orientation=q, orientation_covariance=cov,
                        angular_velocity=v3(x=0.0, y=0.0, z=0.0), angular_velocity_covariance=cov,
                        linear_acceleration=v3(x=0.0, y=0.0, z=9.81),
                        linear_acceleration_covariance=cov)
            w.write(c_imu, ts, store.serialize_cdr(imu, 'sensor_msgs/msg/Imu'))
            w.write(c_w, ts, store.serialize_cdr(Widget(a=i, b='x'), WIDGET))


def test_bag_with_unknown_message_type(tmp_path):
    from sensor_msgs.msg import Imu
    bag = tmp_path / 'unknown'
    _write_bag(bag)
    with RosGraph(tmp_path) as g:
        info = g.run('quad_sim', 'bag_info', bag)
        assert info.returncode == 0, info.stderr
        assert WIDGET in info.stdout and '/acme/widget' in info.stdout
        play = g.start('quad_sim', 'bag_play', bag, '--wait-for-subscribers')
        # It holds the replay until the topic has a subscriber (and says so after 2 s) ...
        assert wait_until(lambda: 'waiting for subscribers on /imu/data_raw' in play.output(),
                          20.0), play.tail()
        assert play.poll() is None
        # ... then plays it whole: reliable (the bag has no QoS recorded), so none is lost.
        imu = g.collect('/imu/data_raw', Imu, qos=QoSProfile(depth=100))
        assert wait_exit(play, 40.0) == 0, play.tail()
        out = play.output()
        assert out.count(f'message type {WIDGET} is not installed; topic skipped') == 1, out
        assert 'Traceback' not in out
        assert imu.wait_for(50, timeout=5.0), len(imu)   # the known topic is replayed, whole


def test_corrupt_sqlite_and_missing_storage(tmp_path):
    good = tmp_path / 'good'
    _write_bag(good, storage='sqlite3')
    corrupt = tmp_path / 'corrupt_db'
    shutil.copytree(good, corrupt)
    (db,) = corrupt.glob('*.db3')
    data = bytearray(db.read_bytes())
    data[100:] = b'\x5a' * (len(data) - 100)     # keep the header, destroy every page
    db.write_bytes(bytes(data))
    missing = tmp_path / 'no_storage'
    shutil.copytree(good, missing)
    for f in missing.glob('*.db3'):
        f.unlink()
    empty = tmp_path / 'empty_mcap'
    _write_bag(empty)
    for f in empty.glob('*.mcap'):
        f.write_bytes(b'')
    with RosGraph(tmp_path) as g:
        ok = g.run('quad_sim', 'bag_info', good)
        assert ok.returncode == 0, ok.stderr
        for bag in (corrupt, missing, empty):
            for exe, args in (('bag_info', [bag]), ('bag_play', [bag, '--quiet'])):
                res = g.run('quad_sim', exe, *args)
                assert res.returncode != 0, (exe, bag, res.stdout)
                assert 'Traceback' not in res.stderr, res.stderr
                lines = [ln for ln in res.stderr.strip().splitlines() if ln.strip()]
                assert lines and str(bag) in lines[-1], (exe, bag, res.stderr)
    # sqlite3 cannot be half-read: the good bag is untouched by all of this
    con = sqlite3.connect(str(next(good.glob('*.db3'))))
    assert con.execute('SELECT COUNT(*) FROM messages').fetchone()[0] == 100
    con.close()
    assert pathlib.Path(good / 'metadata.yaml').is_file()


def test_repair_keeps_topics_when_a_type_is_not_installed(tmp_path):
    """An interrupted recording whose sidecar lists a type no longer installed."""
    import yaml
    bag = tmp_path / 'interrupted'
    _write_bag(bag)
    (bag / 'metadata.yaml').unlink()        # as if the recorder had been killed
    (bag / 'recording.yaml').write_text(yaml.safe_dump({'storage': 'mcap', 'connections': [
        {'id': 1, 'topic': '/imu/data_raw', 'type': 'sensor_msgs/msg/Imu',
         'qos': [['best_effort', 'volatile', 5]]},
        {'id': 2, 'topic': '/acme/widget', 'type': WIDGET, 'qos': [['reliable', 'volatile', 10]]},
    ]}))
    with RosGraph(tmp_path) as g:
        res = g.run('quad_sim', 'bag_info', '--repair', '--json', bag)
        assert res.returncode == 0, res.stderr
        assert 'Traceback' not in res.stderr
        assert f'/acme/widget ({WIDGET})' in res.stderr
        import json
        info = json.loads(res.stdout[res.stdout.index('{'):])
        assert {t['topic']: t['count'] for t in info['topics']} == {'/imu/data_raw': 50}
