"""quad_common.tum: the TUM RGB-D folder reader, the synthetic gyro, the Freiburg cameras."""
import os
import pathlib

import numpy as np
import pytest
from quad_common import rotations as rot
from quad_common import tum
from scipy.spatial.transform import Rotation

SHARED = pathlib.Path(__file__).resolve().parents[3].parent / 'shared' / 'data' \
    / 'tum_fr1_rpy_first_half'
T0 = 1305031229.528748
TG = 1305031229.5287                       # the truth's first stamp (4 decimals, as TUM's)
RATE = np.array([0.4, -0.3, 0.9])          # [rad/s] in the camera frame


def truth_rotation(t):
    """Constant body rate RATE from a tilted start: R_world_cam(t)."""
    start = Rotation.from_euler('xyz', [-110.0, 5.0, 30.0], degrees=True)
    return start * Rotation.from_rotvec(np.outer(t, RATE))


def make_folder(root, n_frames=5, truth_s=3.0):
    """A small TUM folder: frames at 30 Hz from T0 + 1 s, truth at 100 Hz from TG (its
    attitude truth_rotation(t - TG)) and accelerometer at 500 Hz from T0."""
    root = pathlib.Path(root)
    (root / 'rgb').mkdir(parents=True)
    lines = ['# color images', '# timestamp filename']
    for k in range(n_frames):
        s = f'{T0 + 1.0 + k / 30.0:.6f}'
        lines.append(f'{s} rgb/{s}.png')
        (root / 'rgb' / f'{s}.png').write_bytes(b'')
    (root / 'rgb.txt').write_text('\n'.join(lines) + '\n')
    t = np.arange(0.0, truth_s, 0.01)
    q = truth_rotation(t).as_quat()                      # x y z w
    gt = ['# ground truth trajectory', '# timestamp tx ty tz qx qy qz qw']
    for k, ti in enumerate(t):
        x, y, z, w = q[k] * (-1 if k % 7 == 3 else 1)    # sign flips, as files may have
        gt.append(f'{TG + ti:.4f} {0.1 * ti:.4f} 0.5 1.5 {x:.9f} {y:.9f} {z:.9f} {w:.9f}')
    (root / 'groundtruth.txt').write_text('\n'.join(gt) + '\n')
    ta = np.arange(0.0, truth_s, 0.002)
    acc = ['# accelerometer data', '# timestamp ax ay az']
    acc += [f'{T0 + ti:.6f} 0.1 9.8 -0.2' for ti in ta]
    (root / 'accelerometer.txt').write_text('\n'.join(acc) + '\n')
    return root


def test_load_exact_stamps_w_first_one_hemisphere(tmp_path):
    seq = tum.load(make_folder(tmp_path / 'seq'))
    assert len(seq.frame_t) == 5 and len(seq.truth_t) == 300 and len(seq.accel_t) == 1500
    # exact ns from the text, not through a float
    assert seq.frame_ns[0] == 1305031230528748000
    assert seq.truth_ns[1] == 1305031229538700000       # 4 decimals in the file
    assert seq.truth_t[1] == pytest.approx(TG + 0.01, abs=1e-6)
    assert seq.accel_ns.dtype == np.int64 and np.all(np.diff(seq.accel_ns) == 2_000_000)
    assert seq.frame_paths[0] == os.path.join(seq.folder, 'rgb', '1305031230.528748.png')
    # w-first, and neighbours in one hemisphere (the file flips some signs)
    want = truth_rotation(np.arange(0.0, 3.0, 0.01))
    got = Rotation.from_quat(rot.many_to_xyzw(seq.truth_q))
    assert np.degrees((got.inv() * want).magnitude()).max() < 1e-5
    assert np.all(np.sum(seq.truth_q[1:] * seq.truth_q[:-1], axis=1) > 0)
    np.testing.assert_allclose(seq.truth_p[10], [0.01, 0.5, 1.5], atol=1e-4)
    np.testing.assert_allclose(seq.accel[0], [0.1, 9.8, -0.2])
    # slerp inside, NaN outside
    q = seq.truth_at([TG + 1.234, TG - 1.0, TG + 10.0])
    ang = (Rotation.from_quat(rot.to_xyzw(q[0])).inv() * truth_rotation([1.234])).magnitude()
    assert np.degrees(ang[0]) < 1e-4
    assert np.isnan(q[1:]).all()


def test_optional_files(tmp_path):
    root = make_folder(tmp_path / 'seq')
    (root / 'groundtruth.txt').unlink()
    (root / 'accelerometer.txt').unlink()
    seq = tum.load(root)
    assert len(seq.truth_t) == 0 and seq.truth_q.shape == (0, 4) and len(seq.accel_ns) == 0
    assert np.isnan(seq.truth_at([T0])).all()
    with pytest.raises(tum.TumError, match='needs groundtruth.txt'):
        tum.synthesize_gyro(seq)


@pytest.mark.parametrize('name, line, bad', [
    ('rgb.txt', 4, '1305031230.56208x rgb/x.png'),
    ('rgb.txt', 5, '1305031230.7'),
    ('groundtruth.txt', 6, '1305031229.5487 0.1 0.5 1.5 0.1 0.2'),
    ('groundtruth.txt', 7, '1305031229.5587 0.1 0.5 nan 0.1 0.2 0.3 0.9'),
    ('accelerometer.txt', 3, '1305031229.528748 0.1 9.8 abc'),
])
def test_corrupt_line_names_file_and_line(tmp_path, name, line, bad):
    root = make_folder(tmp_path / 'seq')
    lines = (root / name).read_text().splitlines()
    lines[line - 1] = bad
    (root / name).write_text('\n'.join(lines) + '\n')
    with pytest.raises(tum.TumError) as exc:
        tum.load(root)
    assert str(exc.value).startswith(f'{root / name}:{line}: '), str(exc.value)


@pytest.mark.parametrize('name, line', [('rgb.txt', 5), ('groundtruth.txt', 8),
                                        ('accelerometer.txt', 9)])
def test_stamp_not_increasing_names_file_and_line(tmp_path, name, line):
    root = make_folder(tmp_path / 'seq')
    lines = (root / name).read_text().splitlines()
    lines[line - 1] = lines[line - 2]                     # the previous line again
    (root / name).write_text('\n'.join(lines) + '\n')
    with pytest.raises(tum.TumError, match=f'{name}:{line}: time stamp not after'):
        tum.load(root)


def test_missing_and_bad_files(tmp_path):
    with pytest.raises(tum.TumError, match='no such folder'):
        tum.load(tmp_path / 'nope')
    (tmp_path / 'empty').mkdir()
    with pytest.raises(tum.TumError, match=r'rgb\.txt: missing'):
        tum.load(tmp_path / 'empty')
    root = make_folder(tmp_path / 'seq')
    (root / 'accelerometer.txt').write_bytes(b'\xff\xfe\x00garbage')
    with pytest.raises(tum.TumError, match=r'accelerometer\.txt: not a text file'):
        tum.load(root)
    root = make_folder(tmp_path / 'seq2')
    lines = (root / 'groundtruth.txt').read_text().splitlines()
    lines[4] = lines[4].split()[0] + ' 0 0 0 0.5 0.5 0.5 0.1'
    (root / 'groundtruth.txt').write_text('\n'.join(lines) + '\n')
    with pytest.raises(tum.TumError, match=r'groundtruth\.txt:5: quaternion norm'):
        tum.load(root)


@pytest.fixture(scope='module')
def seq(tmp_path_factory):
    return tum.load(make_folder(tmp_path_factory.mktemp('tum') / 'seq'))


def test_truth_rates_of_a_constant_rate(seq):
    t = np.linspace(seq.truth_t[0] + 0.1, seq.truth_t[-1] - 0.1, 50)
    # float seconds of 1.3e9 s resolve 0.24 µs: 1e-5 of the ±10 ms difference window
    np.testing.assert_allclose(tum.truth_rates(seq.truth_t, seq.truth_q, t),
                               np.tile(RATE, (50, 1)), rtol=1e-4, atol=1e-5)


def test_synthetic_gyro_mean_minus_truth_is_the_bias(seq):
    spec = tum.SyntheticGyro(bias_dps=0.5, bias_walk=0.0, noise_density=1.7e-4, seed=4)
    R = rot.euler_to_rotation(0.2, -0.4, 1.0)             # output axes: R · camera
    t, w, bias = tum.synthesize_gyro(seq, spec, R)
    lo, hi = tum.gyro_span(seq, spec)
    assert lo <= t[0] and t[-1] <= hi and np.allclose(np.diff(t), 1.0 / spec.rate_hz, atol=1e-6)
    assert np.degrees(np.linalg.norm(bias)) == pytest.approx(0.5)
    err = w - R @ RATE
    # white noise: 1.7e-4 · √200 = 2.4e-3 rad/s per sample, over ~560 samples
    np.testing.assert_allclose(err.mean(axis=0), bias, atol=3e-4)
    assert err.std(axis=0) == pytest.approx(np.full(3, 1.7e-4 * np.sqrt(200)), rel=0.15)
    # seeded: the same spec gives the same samples, another seed others
    np.testing.assert_array_equal(tum.synthesize_gyro(seq, spec, R)[1], w)
    other = tum.synthesize_gyro(seq, tum.SyntheticGyro(seed=5), R)[1]
    assert not np.allclose(other, w)


def test_synthetic_gyro_exact_without_noise_at_given_stamps(seq):
    spec = tum.SyntheticGyro(bias_dps=1.0, bias_walk=0.0, noise_density=0.0, offset_s=0.0)
    t = seq.truth_t[0] + np.array([0.5, 0.75, 1.0])
    ts, w, bias = tum.synthesize_gyro(seq, spec, np.eye(3), t=t)
    np.testing.assert_array_equal(ts, t)
    np.testing.assert_allclose(w, np.tile(RATE + bias, (3, 1)), rtol=1e-4, atol=1e-5)
    with pytest.raises(tum.TumError, match='outside the truth'):
        tum.synthesize_gyro(seq, spec, t=[seq.truth_t[0]])


def test_camera_for_names():
    assert tum.camera_for('rgbd_dataset_freiburg1_rpy') == tum.FREIBURG['freiburg1']
    assert tum.camera_for('tum_fr2_desk') == tum.FREIBURG['freiburg2']
    assert tum.camera_for('Rgbd_Dataset_Freiburg3_Office') == tum.FREIBURG['freiburg3']
    assert tum.camera_for('euroc_v101') is None


@pytest.mark.skipif(not (SHARED / 'rgb.txt').is_file(), reason=f'no TUM data at {SHARED}')
def test_kinect_accelerometer_axes_on_the_real_sequence():
    """The specific force, turned into the camera frame by R_CAM_ACCEL_KINECT and into the
    motion-capture world by the truth, points up (z)."""
    seq = tum.load(SHARED)
    inside = (seq.accel_t > seq.truth_t[0]) & (seq.accel_t < seq.truth_t[-1])
    R_wc = rot.to_rotation_many(seq.truth_at(seq.accel_t[inside]))
    f = np.einsum('nij,jk,nk->ni', R_wc, tum.R_CAM_ACCEL_KINECT, seq.accel[inside])
    up = np.degrees(np.arccos(f[:, 2] / np.linalg.norm(f, axis=1)))
    assert np.median(up) < 6.0
    assert f.mean(axis=0)[2] == pytest.approx(9.8, abs=0.2)
