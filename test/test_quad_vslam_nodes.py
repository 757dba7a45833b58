"""camera_node + vslam_node over real topics: monoslam_desk playback, bad frames, services."""
import os
import time

from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped, Quaternion
from harness import RosGraph, wait_until
import numpy as np
import pytest
from quad_common import sched
from quad_interfaces.msg import VslamStatus
from rclpy.qos import qos_profile_sensor_data, QoSProfile
from sensor_msgs.msg import CameraInfo, Image, Imu, PointCloud2
from std_srvs.srv import Trigger

DESK = '/work/shared/data/monoslam_desk'
pytestmark = pytest.mark.skipif(not os.path.isdir(DESK), reason='monoslam_desk data missing')


def _stamp(s):
    return s.sec * 1_000_000_000 + s.nanosec


def _rotation_angle_deg(q1, q2):
    d = abs(q1.x * q2.x + q1.y * q2.y + q1.z * q2.z + q1.w * q2.w)
    return np.degrees(2 * np.arccos(min(1.0, d)))


def test_desk_playback_and_services(tmp_path):
    with RosGraph(tmp_path) as g:
        images = g.collect('/camera/image_raw', Image, qos=qos_profile_sensor_data)
        infos = g.collect('/camera/camera_info', CameraInfo, qos=qos_profile_sensor_data)
        # deep: a lagging test process must not lose poses or statuses from its queue
        poses = g.collect('/vslam/pose', PoseStamped, qos=QoSProfile(depth=2000))
        status = g.collect('/vslam/status', VslamStatus, qos=QoSProfile(depth=2000))
        pose_cov = g.collect('/vslam/pose_cov', PoseWithCovarianceStamped)
        debug = g.collect('/vslam/debug_image', Image, qos=qos_profile_sensor_data)
        cloud = g.collect('/vslam/map', PointCloud2)
        vs = g.start('quad_vslam', 'vslam_node')
        g.start('quad_vslam', 'camera_node', params={
            'source': os.path.join(DESK, 'frames'), 'rate': 30.0, 'loop': False,
            'calibration_file': os.path.join(DESK, 'camera.yaml')})
        assert status.wait_for(90, timeout=30.0), vs.tail()
        # the vision path runs ahead of normal processes: every thread under SCHED_FIFO at
        # priority 10 (the default), or, unprivileged, a warning that says so
        fifo = {sched.fifo_priority_of(int(t)) for t in os.listdir(f'/proc/{vs.pid}/task')}
        if os.geteuid() == 0:
            assert fifo == {10}, fifo
        else:
            assert 'SCHED_FIFO priority 10 refused' in vs.output(), vs.tail()
        # services
        reset = g.wait_for_service(Trigger, '/vslam_node/reset')
        align = g.wait_for_service(Trigger, '/vslam_node/align_to_imu')
        assert reset and align
        r = g.call(reset, Trigger.Request())
        assert r.success, r.message
        r = g.call(align, Trigger.Request())
        assert not r.success and 'imu' in r.message.lower()
        imu_pub = g.publisher('/imu/data', Imu, qos=qos_profile_sensor_data)
        assert g.wait_for_subscriber(imu_pub)
        imu = Imu()
        imu.header.frame_id = 'base_link'
        # roll 10°, yaw 40°
        imu.orientation.x, imu.orientation.y = 0.08217, 0.02991
        imu.orientation.z, imu.orientation.w = 0.33722, 0.93727
        t_align = None
        for _ in range(20):
            imu.header.stamp = g.node.get_clock().now().to_msg()
            imu_pub.publish(imu)
            time.sleep(0.05)
        r = g.call(align, Trigger.Request())
        assert r.success, r.message
        t_align = g.node.get_clock().now().nanoseconds
        n_before = len(poses)
        assert poses.wait_for(n_before + 5, timeout=10.0)
        g.assert_running()

    # the stream: stamps, frames, content
    st = list(status.msgs)
    ps = list(poses.msgs)
    img_stamps = {_stamp(m.header.stamp) for m in images.msgs}
    info_stamps = {_stamp(m.header.stamp) for m in infos.msgs}
    assert len(img_stamps & info_stamps) >= 0.9 * len(img_stamps)   # same stamp per frame
    assert all(m.header.frame_id == 'camera_optical' for m in images.msgs[:5])
    assert all(p.header.frame_id == 'map' for p in ps)
    # pose stamp = image stamp: the harness's own best-effort image subscription misses many
    # frames on a busy machine, so require exact matches for a good share, not for all
    seen = img_stamps | info_stamps
    assert sum(_stamp(p.header.stamp) in seen for p in ps) >= min(20, 0.25 * len(ps))
    assert _stamp(ps[-1].header.stamp) < max(seen) + 2e9
    assert [_stamp(s.header.stamp) for s in st] == sorted(_stamp(s.header.stamp) for s in st)
    # one status per pose (the stream was cut at an arbitrary point, and the two
    # subscriptions may have matched at different times: compare where both were listening)
    first = max(_stamp(st[0].header.stamp), _stamp(ps[0].header.stamp))
    last = min(_stamp(st[-1].header.stamp), _stamp(ps[-1].header.stamp))
    assert {_stamp(s.header.stamp) for s in st if first <= _stamp(s.header.stamp) <= last} == \
        {_stamp(p.header.stamp) for p in ps if first <= _stamp(p.header.stamp) <= last}
    tracking = [s for s in st if s.state == VslamStatus.TRACKING]
    assert len(tracking) >= 0.9 * len(st)
    assert sum(s.state == VslamStatus.LOST for s in st) <= 2
    assert np.median([s.features_matched for s in tracking]) >= 8
    assert all(0.0 < s.latency_ms < 2000.0 for s in st)
    assert all(s.processing_time_ms > 0.0 for s in st)
    assert st[-1].reset_count >= 1                       # the reset service
    # covariance, debug view and map
    pc = pose_cov.msgs[-1]
    cov = np.array(pc.pose.covariance).reshape(6, 6)
    assert pc.header.frame_id == 'map' and np.all(np.diag(cov) >= 0)
    assert np.allclose(cov, cov.T)
    assert len(debug) > 0
    d = debug.msgs[-1]
    assert (d.encoding, d.width, d.height) == ('bgr8', 320, 240)
    assert len(d.data) == 320 * 240 * 3
    assert len(cloud) > 0 and cloud.msgs[-1].width > 0
    assert cloud.msgs[-1].header.frame_id == 'map'
    after = [p for p in ps if _stamp(p.header.stamp) > t_align]
    assert after
    q_imu = Quaternion(x=0.08217, y=0.02991, z=0.33722, w=0.93727)
    assert _rotation_angle_deg(after[0].pose.orientation, q_imu) < 10.0


def _info(w=320, h=240):
    info = CameraInfo()
    info.header.frame_id = 'camera_optical'
    info.width, info.height = w, h
    info.distortion_model = 'plumb_bob'
    info.d = [0.0] * 5
    info.k = [200.0, 0.0, w / 2, 0.0, 200.0, h / 2, 0.0, 0.0, 1.0]
    info.p = [200.0, 0.0, w / 2, 0.0, 0.0, 200.0, h / 2, 0.0, 0.0, 0.0, 1.0, 0.0]
    return info


def _img(stamp, w=320, h=240, enc='mono8', seed=0):
    rng = np.random.default_rng(seed)
    msg = Image()
    msg.header.stamp = stamp
    msg.header.frame_id = 'camera_optical'
    msg.width, msg.height, msg.encoding = w, h, enc
    ch = {'mono8': 1, 'rgb8': 3, 'yuv422': 2}[enc]
    data = rng.integers(0, 256, (h // 8, w // 8, ch), dtype=np.uint8)
    data = np.kron(data, np.ones((8, 8, 1), np.uint8))
    msg.step = w * ch
    msg.data = data.tobytes()
    return msg


def test_bad_frames_are_skipped(tmp_path):
    with RosGraph(tmp_path) as g:
        status = g.collect('/vslam/status', VslamStatus)
        vs = g.start('quad_vslam', 'vslam_node')
        img_pub = g.publisher('/camera/image_raw', Image, qos=qos_profile_sensor_data)
        info_pub = g.publisher('/camera/camera_info', CameraInfo, qos=qos_profile_sensor_data)
        assert g.wait_for_subscriber(img_pub) and g.wait_for_subscriber(info_pub)
        clock = g.node.get_clock()

        def send(img, info=True):
            if info:
                i = _info()
                i.header.stamp = img.header.stamp
                info_pub.publish(i)
                time.sleep(0.02)
            img_pub.publish(img)
            time.sleep(0.1)
        # No camera info yet: frames are kept. (Sent until the node says it got one, as the
        # first may arrive before its subscription has matched ours; then three more.)
        early = []
        while 'before a valid /camera/camera_info' not in vs.output() and len(early) < 50:
            early.append(clock.now().to_msg())
            send(_img(early[-1]), info=False)
        for _ in range(3):
            early.append(clock.now().to_msg())
            send(_img(early[-1]), info=False)
        assert len(status) == 0
        send(_img(clock.now().to_msg(), enc='yuv422'))        # unsupported encoding
        # Its camera info came first, and with it the kept frames were processed, in order:
        # all that arrived (at least the last three), which is what the node reports.
        assert status.wait_for(3, timeout=5.0), vs.tail()
        got = [m.header.stamp for m in status.msgs]
        assert 3 <= len(got) <= len(early) and got == early[-len(got):]
        assert f'{len(got)} frame(s) received before the camera info processed with it' \
            in vs.output()
        send(_img(clock.now().to_msg(), w=160, h=120))        # size differs from info
        good = clock.now().to_msg()
        send(_img(good))
        assert status.wait_for(len(got) + 1, timeout=5.0), vs.tail()
        # the frames before it were skipped, counted: the encoding and the size
        assert status.msgs[-1].header.stamp == good and status.msgs[-1].frames_skipped == 2
        send(_img(good))                                      # same stamp again
        older = clock.now().to_msg()
        older.sec -= 5
        send(_img(older))                                     # stamp going backwards
        rgb = clock.now().to_msg()
        send(_img(rgb, enc='rgb8'))                           # converted, processed
        assert status.wait_for(1, timeout=5.0,
                               predicate=lambda m: m.header.stamp == rgb), vs.tail()
        # Statuses arrive in order: none came for the two skipped frames (sent before this
        # one), which the node counted instead.
        assert len(status) == len(got) + 2
        assert status.msgs[-1].frames_skipped == 4
        g.assert_running(vs)
        out = vs.output()
        for text in ('before a valid /camera/camera_info', 'unsupported image encoding',
                     'does not match camera info', 'not after the previous',
                     'rgb8 converted'):
            assert text in out, f'no warning {text!r}:\n{out}'
        # warned once, not per frame: a second bad frame is counted (seen by the status of
        # the next good frame), not warned again
        send(_img(clock.now().to_msg(), enc='yuv422'))
        last = clock.now().to_msg()
        send(_img(last))
        assert status.wait_for(1, timeout=5.0,
                               predicate=lambda m: m.header.stamp == last), vs.tail()
        assert status.msgs[-1].frames_skipped == 5
        assert len(status) == len(got) + 3          # one status per processed frame, no more
        assert vs.output().count('unsupported image encoding') == 1


def test_camera_node_errors(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('image_width: 320\nimage_height: 240\ncamera_matrix: {rows: 3, cols: 3, '
                   'data: [1, 2]}\n')
    with RosGraph(tmp_path) as g:
        cam = g.start('quad_vslam', 'camera_node', params={
            'source': os.path.join(DESK, 'frames'), 'calibration_file': str(bad)})
        deadline = time.monotonic() + 10.0
        while cam.poll() is None and time.monotonic() < deadline:
            time.sleep(0.1)
        assert cam.poll() == 1
        assert 'camera_matrix' in cam.output()
        g.stop(cam, expect_code=1)
        # a missing device is reported and retried, not a crash
        dev = g.start('quad_vslam', 'camera_node', params={'source': '/dev/video97',
                                                           'retry_period': 0.2})
        assert wait_until(lambda: 'cannot be opened; retrying' in dev.output()
                          or dev.poll() is not None, 20.0), dev.tail()
        # then five retry periods: it keeps retrying (a crash would end it)
        wait_until(lambda: dev.poll() is not None, 1.0)
        g.assert_running(dev)
        assert 'cannot be opened; retrying' in dev.output()
        g.stop(dev)


def test_align_delay_counts_from_the_first_image(tmp_path):
    """align_on_start + align_delay: the frame aligned to the IMU is the first one align_delay
    after the first image, even when this node hears /imu/data only later (a late match)."""
    from rclpy.time import Time
    delay = 0.49          # frames every 25 ms: frame 20 (0.5 s) is the first after it
    q_imu = (0.08217, 0.02991, 0.33722, 0.93727)          # roll 10°, yaw 40° (x, y, z, w)
    with RosGraph(tmp_path) as g:
        status = g.collect('/vslam/status', VslamStatus, qos=QoSProfile(depth=2000))
        poses = g.collect('/vslam/pose', PoseStamped, qos=QoSProfile(depth=2000))
        vs = g.start('quad_vslam', 'vslam_node', params={'align_on_start': True,
                                                         'align_delay': delay})
        img_pub = g.publisher('/camera/image_raw', Image, qos=qos_profile_sensor_data)
        info_pub = g.publisher('/camera/camera_info', CameraInfo, qos=qos_profile_sensor_data)
        imu_pub = g.publisher('/imu/data', Imu, qos=QoSProfile(depth=100))
        for p in (img_pub, info_pub, imu_pub):
            assert g.wait_for_subscriber(p)
        t0 = g.node.get_clock().now().nanoseconds
        stamps = [Time(nanoseconds=t0 + k * 25_000_000).to_msg() for k in range(37)]
        for k, stamp in enumerate(stamps[:-1]):
            # /imu/data only from 0.3 s on, each sample a frame ahead of its image (the two
            # topics are not ordered: so it is surely there when its frame is processed)
            if k + 1 >= 12:
                imu = Imu()
                imu.header.stamp = stamps[k + 1]
                imu.header.frame_id = 'base_link'
                imu.orientation.x, imu.orientation.y, imu.orientation.z, imu.orientation.w = \
                    q_imu
                imu_pub.publish(imu)
            info = _info()
            info.header.stamp = stamp
            # one frame at a time, each until it is answered (the first may be sent before
            # the node's subscription has matched ours)
            for _ in range(20):
                info_pub.publish(info)
                img_pub.publish(_img(stamp, seed=k % 3))
                if status.wait_for(1, timeout=0.5,
                                   predicate=lambda s, st=stamp: s.header.stamp == st):
                    break
            else:
                raise AssertionError(f'frame {k} never answered:\n{vs.tail()}')
        g.assert_running(vs)
    assert 'attitude aligned to /imu/data: roll 10.0' in vs.output(), vs.output()
    ref = Quaternion(x=q_imu[0], y=q_imu[1], z=q_imu[2], w=q_imu[3])
    # (before: about 40° from the IMU attitude; from the aligned frame on, within a few)
    first = next(p for p in poses.msgs if _rotation_angle_deg(p.pose.orientation, ref) < 5.0)
    # frame 20 (0.5 s after the first image); counted from the first /imu/data it would be 32
    assert first.header.stamp == stamps[20], (_stamp(first.header.stamp) - t0) * 1e-9
