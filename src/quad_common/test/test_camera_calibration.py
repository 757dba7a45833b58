"""quad_common.camera_calibration: ROS camera_calibration YAML read without ROS."""
import numpy as np
import pytest
from quad_common import camera_calibration as cc

GOOD = """\
image_width: 640
image_height: 480
camera_name: kinect
camera_matrix:
  rows: 3
  cols: 3
  data: [517.3, 0, 318.6, 0, 516.5, 255.3, 0, 0, 1]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [0.26, -0.95, -0.005, 0.0026, 1.16]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]
projection_matrix:
  rows: 3
  cols: 4
  data: [517.3, 0, 318.6, 0, 0, 516.5, 255.3, 0, 0, 0, 1, 0]
"""


def test_parse_and_camera_info(tmp_path):
    f = tmp_path / 'cam.yaml'
    f.write_text(GOOD)
    cal = cc.load(f)
    assert (cal.width, cal.height, cal.camera_name) == (640, 480, 'kinect')
    np.testing.assert_allclose(cal.K, [[517.3, 0, 318.6], [0, 516.5, 255.3], [0, 0, 1]])
    info = cal.camera_info()
    assert info['distortion_model'] == 'plumb_bob' and len(info['p']) == 12
    np.testing.assert_allclose(info['d'], [0.26, -0.95, -0.005, 0.0026, 1.16])
    np.testing.assert_allclose(info['r'], np.eye(3).ravel())
    # without R and P: R = I, P = [K | 0]
    text = GOOD.split('rectification_matrix')[0]
    cal = cc.parse(text)
    np.testing.assert_allclose(cal.P, np.hstack([cal.K, np.zeros((3, 1))]))


def test_from_intrinsics_pads_k3():
    cal = cc.from_intrinsics(640, 480, 500.0, 501.0, 320.0, 240.0, (0.1, -0.2, 0.0, 0.0))
    np.testing.assert_allclose(cal.D, [0.1, -0.2, 0.0, 0.0, 0.0])
    assert cal.camera_info()['k'] == [500.0, 0.0, 320.0, 0.0, 501.0, 240.0, 0.0, 0.0, 1.0]
    with pytest.raises(cc.CalibrationError, match='4 or 5'):
        cc.from_intrinsics(640, 480, 500.0, 501.0, 320.0, 240.0, (0.1, 0.2))
    with pytest.raises(cc.CalibrationError, match='focal'):
        cc.from_intrinsics(640, 480, -500.0, 501.0, 320.0, 240.0)


@pytest.mark.parametrize('edit, needle', [
    (lambda t: t.replace('image_width: 640', 'image_width: wide'), 'image_width'),
    (lambda t: t.replace('[517.3, 0, 318.6, 0, 516.5, 255.3, 0, 0, 1]', '[1, 2, 3]'),
     'do not fit'),
    (lambda t: t.replace('plumb_bob', 'fisheye'), 'unsupported distortion_model'),
    (lambda t: t.replace('[0.26, -0.95, -0.005, 0.0026, 1.16]', '[0.26, -0.95]')
     .replace('cols: 5', 'cols: 2'), 'needs 5'),
    (lambda t: t.replace('517.3, 0, 318.6', '.nan, 0, 318.6', 1), 'non-finite'),
    (lambda t: t + '\n  bad: [indent\n', 'not valid YAML'),
    (lambda t: '- a list\n', 'must be a mapping'),
    (lambda t: 'image_width: 3\n', 'no camera_matrix'),
])
def test_bad_calibrations_name_the_file(tmp_path, edit, needle):
    f = tmp_path / 'cam.yaml'
    f.write_text(edit(GOOD))
    with pytest.raises(cc.CalibrationError) as exc:
        cc.load(f)
    msg = str(exc.value)
    assert msg.startswith(f'{f}: ') and needle in msg and '\n' not in msg, msg


def test_unreadable_files(tmp_path):
    with pytest.raises(cc.CalibrationError, match='cannot read'):
        cc.load(tmp_path / 'nope.yaml')
    (tmp_path / 'bin.yaml').write_bytes(b'\xff\xfe\x00\x01')
    with pytest.raises(cc.CalibrationError, match='not a text file'):
        cc.load(tmp_path / 'bin.yaml')


def test_dump_writes_what_parse_reads():
    cal = cc.from_intrinsics(640, 480, 532.8, 532.9, 342.5, 233.9,
                             (-0.28, 0.025, 0.0012, -0.00014, 0.16), 'left')
    back = cc.parse(cc.dump(cal))
    assert (back.width, back.height, back.camera_name, back.distortion_model) == \
        (640, 480, 'left', 'plumb_bob')
    for a in ('K', 'D', 'R', 'P'):
        np.testing.assert_array_equal(getattr(back, a), getattr(cal, a))
    rp = cc.CameraCalibration(320, 240, cal.K, np.arange(8) * 0.01, 'rational_polynomial')
    np.testing.assert_array_equal(cc.parse(cc.dump(rp)).D, rp.D)
    with pytest.raises(cc.CalibrationError, match='needs 5 distortion coefficients'):
        cc.dump(cc.CameraCalibration(640, 480, cal.K, np.zeros(4)))
