"""Message conversions, calibration files and frame sources."""
import os

import cv2
import numpy as np
import pytest
from quad_vslam import conversions as conv
from quad_vslam import quaternion as quat
from quad_vslam.calibration import CalibrationError, load_calibration, parse_calibration
from quad_vslam.frame_source import FolderSource, open_source, SourceError, to_mono8
from sensor_msgs.msg import CameraInfo, Image, PointCloud2

DESK = '/work/shared/data/monoslam_desk'


def test_quaternion_order():
    from geometry_msgs.msg import Quaternion
    q = quat.from_euler_rpy(0.1, 0.2, 0.3)
    msg = conv.wxyz_to_quat_msg(q, Quaternion())
    assert (msg.x, msg.y, msg.z, msg.w) == pytest.approx((q[1], q[2], q[3], q[0]))
    np.testing.assert_allclose(conv.quat_msg_to_wxyz(msg), q)
    np.testing.assert_allclose(conv.xyzw_to_wxyz(conv.wxyz_to_xyzw(q)), q)
    # REP-103: yaw +90° turns base_link x (forward) to map y (north)
    R = quat.to_rotation(conv.quat_msg_to_wxyz(Quaternion(x=0.0, y=0.0, z=np.sqrt(0.5),
                                                          w=np.sqrt(0.5))))
    np.testing.assert_allclose(R @ [1, 0, 0], [0, 1, 0], atol=1e-12)


def _image(arr, enc, pad=0):
    msg = Image()
    msg.height, msg.width = arr.shape[:2]
    msg.encoding = enc
    row = arr.reshape(arr.shape[0], -1).view(np.uint8)
    if pad:
        row = np.hstack([row, np.zeros((row.shape[0], pad), np.uint8)])
    msg.step = row.shape[1]
    msg.data = row.tobytes()
    return msg


def test_image_encodings():
    rng = np.random.default_rng(0)
    grey = rng.integers(0, 256, (6, 8), dtype=np.uint8)
    out, c = conv.image_to_mono8(_image(grey, 'mono8', pad=3))
    np.testing.assert_array_equal(out, grey)
    assert c is None
    bgr = rng.integers(0, 256, (6, 8, 3), dtype=np.uint8)
    out, c = conv.image_to_mono8(_image(bgr, 'bgr8'))
    np.testing.assert_array_equal(out, cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY))
    out, c = conv.image_to_mono8(_image(bgr[:, :, ::-1].copy(), 'rgb8'))
    np.testing.assert_array_equal(out, cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY))
    assert c == 'rgb8'
    g16 = (grey.astype(np.uint16) << 8) | 0x7F
    out, _ = conv.image_to_mono8(_image(g16.astype('<u2'), 'mono16'))
    np.testing.assert_array_equal(out, grey)
    with pytest.raises(ValueError, match='encoding'):
        conv.image_to_mono8(_image(grey, 'yuv422'))
    bad = _image(grey, 'mono8')
    bad.data = bad.data[:10]
    with pytest.raises(ValueError, match='does not fit'):
        conv.image_to_mono8(bad)
    back = conv.mono8_to_image(grey, Image())
    np.testing.assert_array_equal(conv.image_to_mono8(back)[0], grey)


@pytest.mark.skipif(not os.path.isdir(DESK), reason='monoslam_desk data not present')
def test_calibration_and_camera_info_round_trip():
    cal = load_calibration(os.path.join(DESK, 'camera.yaml'))
    assert (cal.width, cal.height, cal.distortion_model) == (320, 240, 'rational_polynomial')
    info = conv.calibration_to_camera_info(cal, CameraInfo())
    model = conv.camera_info_to_model(info)
    assert (model.fx, model.cx, model.cy) == (195.0, 162.0, 125.0)
    # SceneLib's one-parameter model that the rational fit reproduces: r_u = r_d/√(1−2k r_d²)
    kd1 = 9e-6
    rd = 150.0
    pix = np.array([[162.0 + rd, 125.0]])
    xn = model.undistort(pix)
    ru = np.linalg.norm(xn[0]) * 195.0
    assert ru == pytest.approx(rd / np.sqrt(1 - 2 * kd1 * rd * rd), abs=0.01)
    # binning scales the intrinsics
    half = conv.calibration_to_camera_info(cal, CameraInfo(), (0.5, 0.5))
    assert half.width == 160 and half.k[0] == pytest.approx(97.5)


def test_bad_calibrations():
    good = ('image_width: 4\nimage_height: 3\ncamera_matrix: {rows: 3, cols: 3, data: '
            '[2, 0, 2, 0, 2, 1.5, 0, 0, 1]}\ndistortion_model: plumb_bob\n'
            'distortion_coefficients: {rows: 1, cols: 5, data: [0, 0, 0, 0, 0]}\n')
    assert parse_calibration(good).K[0, 0] == 2
    for text, msg in [('image_width: [\n', 'not valid YAML'),
                      ('- 1\n- 2\n', 'mapping'),
                      (good.replace('image_height: 3', ''), 'image_height'),
                      (good.replace('[2, 0, 2,', '[2, 0,'), 'do not fit'),
                      (good.replace('plumb_bob', 'fisheye'), 'unsupported'),
                      (good.replace('cols: 5, data: [0, 0, 0, 0, 0]', 'cols: 4, data: '
                                    '[0, 0, 0, 0]'), '5 distortion')]:
        with pytest.raises(CalibrationError, match=msg):
            parse_calibration(text)
    with pytest.raises(CalibrationError, match='cannot read'):
        load_calibration('/nonexistent/camera.yaml')
    info = CameraInfo()
    info.width, info.height = 4, 3
    with pytest.raises(ValueError, match='camera matrix'):
        conv.camera_info_to_model(info)


def test_point_cloud():
    pts = np.array([[1.0, 2.0, 3.0], [-1.0, 0.5, 0.25]])
    msg = conv.points_to_cloud(pts, PointCloud2())
    assert msg.width == 2 and msg.point_step == 12
    np.testing.assert_allclose(conv.cloud_to_points(msg), pts)


def test_frame_sources(tmp_path):
    for k in range(3):
        cv2.imwrite(str(tmp_path / f'{k:02d}.png'), np.full((4, 5, 3), 40 * k, np.uint8))
    (tmp_path / 'notes.txt').write_text('not an image')
    src = open_source(str(tmp_path))
    assert isinstance(src, FolderSource) and len(src.files) == 3
    frames = [to_mono8(src.read()) for _ in range(3)]
    assert src.read() is None
    assert [int(f[0, 0]) for f in frames] == [0, 40, 80]
    src.rewind()
    assert src.read() is not None
    with pytest.raises(SourceError):
        open_source(str(tmp_path / 'missing'))
    with pytest.raises(SourceError):
        to_mono8(np.zeros((2, 2), np.float32))
    assert to_mono8(np.full((2, 2), 0x1234, np.uint16))[0, 0] == 0x12


def test_status_carries_the_failure_counters():
    from quad_interfaces.msg import VslamStatus
    from quad_vslam import slam
    res = slam.FrameResult(1.5, slam.TRACKING, quat.IDENTITY, np.zeros(3), np.eye(6),
                           features_in_map=12, features_matched=9, mean_nis=1.25,
                           reset_count=2, update_failures=3, warp_failures=7)
    st = conv.fill_status(res, VslamStatus(), frames_dropped=4, frames_skipped=5, resets=1)
    assert (st.state, st.features_in_map, st.features_matched) == (VslamStatus.TRACKING, 12, 9)
    assert st.mean_nis == 1.25 and st.frames_dropped == 4 and st.frames_skipped == 5
    assert st.reset_count == 3              # the filter's resets + the node's own
    assert (st.update_failures, st.warp_failures) == (3, 7)
