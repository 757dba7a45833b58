"""Unit tests of the DCM core against simulated ground truth."""
import math

import numpy as np
import pytest

from quad_attitude import dcm

G = dcm.G0
MAG_W = np.array([0.0, 2.2e-5, -4.1e-5])   # Earth field, ENU, north along +y [T]


def _rodrigues(w, dt):
    th = np.linalg.norm(w) * dt
    if abs(th) < 1e-12:
        return np.eye(3)
    k = w / np.linalg.norm(w)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(th) * kx + (1 - math.cos(th)) * kx @ kx


def _trajectory(n, dt, rate_fn, r0=np.eye(3), bias=(0, 0, 0), gyro_sd=0.0, acc_sd=0.0,
                mag_sd=0.0, seed=1):
    rng = np.random.default_rng(seed)
    rs = np.empty((n, 3, 3))
    gyro = np.empty((n, 3))
    r = r0.copy()
    for k in range(n):
        w = np.asarray(rate_fn(k * dt))
        r = r @ _rodrigues(w, dt)
        rs[k] = r
        gyro[k] = w
    gyro = gyro + np.asarray(bias) + rng.normal(0, gyro_sd, (n, 3))
    accel = np.einsum('nji,j->ni', rs, [0, 0, G]) + rng.normal(0, acc_sd, (n, 3))
    mag = np.einsum('nji,j->ni', rs, MAG_W) + rng.normal(0, mag_sd, (n, 3))
    return rs, gyro, accel, mag


def _angle_err(ra, rb):
    c = (np.trace(ra.T @ rb) - 1) / 2
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))


def test_initial_state_level_north():
    # Level, body x pointing north: yaw = +90 deg in ENU.
    r_true = dcm.matrix_from_euler(0, 0, math.pi / 2)
    st = dcm.initial_state(r_true.T @ [0, 0, G], r_true.T @ MAG_W)
    np.testing.assert_allclose(dcm.matrix(st), r_true, atol=1e-9)
    roll, pitch, yaw = dcm.euler_zyx(st.r)
    assert abs(yaw - math.pi / 2) < 1e-9 and abs(roll) < 1e-9 and abs(pitch) < 1e-9


@pytest.mark.parametrize('rpy', [(0.3, -0.2, 1.0), (-0.5, 0.4, -2.5), (0.0, 0.0, 0.0)])
def test_initial_state_tilted(rpy):
    r_true = dcm.matrix_from_euler(*rpy)
    st = dcm.initial_state(r_true.T @ [0, 0, G], r_true.T @ MAG_W)
    np.testing.assert_allclose(dcm.matrix(st), r_true, atol=1e-9)
    np.testing.assert_allclose(dcm.euler_zyx(st.r), rpy, atol=1e-9)


def test_initial_state_declination():
    dec = math.radians(10.0)
    # Field whose horizontal part points 10 deg east of true north.
    mag_w = np.array([math.sin(dec), math.cos(dec), -1.5]) * 3e-5
    r_true = dcm.matrix_from_euler(0.1, 0.2, 0.7)
    st = dcm.initial_state(r_true.T @ [0, 0, G], r_true.T @ mag_w,
                           dcm.DcmParams(declination=dec))
    np.testing.assert_allclose(dcm.matrix(st), r_true, atol=1e-9)


def test_initial_state_rejects_zero_accel():
    with pytest.raises(ValueError):
        dcm.initial_state([0, 0, 0])


@pytest.mark.parametrize('mode', dcm.MODES)
def test_converges_static_from_wrong_start(mode):
    r_true = dcm.matrix_from_euler(0.2, -0.3, 0.8)
    n, dt = 5000, 0.005     # 25 s: the integral term winds up while the error is large
    rs, gyro, accel, mag = _trajectory(n, dt, lambda t: (0, 0, 0), r0=r_true,
                                       gyro_sd=0.002, acc_sd=0.05, mag_sd=2e-7)
    st = dcm.state_from_matrix(np.eye(3))    # 0.2/0.3/0.8 rad off
    fast = dcm.DcmParams(kp_rp=1.0, ki_rp=0.2, kp_yaw=1.0, ki_yaw=0.2, mode=mode)
    out, _, _ = dcm.run(gyro, accel, mag, dt, fast, state=st)
    assert _angle_err(out[0], r_true) > 30
    errs = [_angle_err(out[k], r_true) for k in range(n - 200, n)]
    assert max(errs) < 0.5


@pytest.mark.parametrize('mode', dcm.MODES)
def test_tracks_rotation_with_bias_and_learns_bias(mode):
    bias = np.array([0.02, -0.015, 0.01])
    n, dt = 12000, 0.005    # 60 s

    def rate(t):
        return (0.6 * math.sin(1.3 * t), 0.5 * math.sin(0.9 * t + 1), 0.4 * math.cos(0.5 * t))

    rs, gyro, accel, mag = _trajectory(n, dt, rate, bias=bias, gyro_sd=0.003,
                                       acc_sd=0.05, mag_sd=2e-7)
    out, b_est, _ = dcm.run(gyro, accel, mag, dt, dcm.DcmParams(mode=mode))
    errs = np.array([_angle_err(out[k], rs[k]) for k in range(0, n, 10)])
    assert errs[len(errs) // 2:].max() < 1.5     # after 30 s
    assert np.sqrt(np.mean(errs[len(errs) // 2:] ** 2)) < 0.6
    np.testing.assert_allclose(b_est[-2000:].mean(axis=0), bias, atol=0.004)
    # pure gyro integration of the same data drifts far more
    st = dcm.state_from_matrix(rs[0])
    free, _, _ = dcm.run(gyro, accel, None, dt, dcm.DcmParams(kp_rp=0, ki_rp=0, mode='thesis'),
                         state=st)
    assert _angle_err(free[-1], rs[-1]) > 20


@pytest.mark.parametrize('second_order,max_err', [(False, None), (True, 5.0)])
def test_orthonormality_maintained(second_order, max_err):
    n, dt = 20000, 0.005    # 100 s at 4-5 rad/s, no drift correction
    rs, gyro, accel, mag = _trajectory(n, dt, lambda t: (2.0, -3.0, 4.0 * math.sin(t)))
    p = dcm.DcmParams(kp_rp=0, ki_rp=0, use_mag=False, second_order=second_order, mode='thesis')
    out, _, _ = dcm.run(gyro, accel, mag, dt, p,
                        state=dcm.state_from_matrix(rs[0] @ _rodrigues(gyro[0], -dt)))
    ortho = np.abs(np.einsum('nij,nkj->nik', out, out) - np.eye(3)).max()
    assert ortho < 1e-5
    dets = np.linalg.det(out)
    assert np.all(np.abs(dets - 1) < 1e-5)
    if max_err is not None:
        # gyro-only integration stays close to the exact rotation
        assert _angle_err(out[-1], rs[-1]) < max_err


@pytest.mark.parametrize('mode', dcm.MODES)
def test_accel_weight_backs_off(mode):
    st = dcm.state_from_matrix(np.eye(3))
    tilt = dcm.matrix_from_euler(0.3, 0, 0)
    a = tilt.T @ [0, 0, G]
    p = dcm.DcmParams(mode=mode)
    s1 = dcm.update(st, (0, 0, 0), a, None, 0.01, p)
    assert s1.accel_weight == pytest.approx(1.0)
    s2 = dcm.update(st, (0, 0, 0), 2.0 * a, None, 0.01, p)     # 2 g: no roll/pitch correction
    assert s2.accel_weight == 0.0
    np.testing.assert_allclose(dcm.matrix(s2), np.eye(3), atol=1e-12)
    s3 = dcm.update(st, (0, 0, 0), 1.25 * a, None, 0.01, p)
    assert s3.accel_weight == pytest.approx(0.5)
    # the correction direction rotates r_z toward the measured up: roll increases
    assert dcm.euler_zyx(s1.r)[0] > 0
    assert 0 < dcm.euler_zyx(s3.r)[0] < dcm.euler_zyx(s1.r)[0]


@pytest.mark.parametrize('mode', dcm.MODES)
def test_mag_correction_sign(mode):
    # Estimate yaw 0, truth yaw 0.5: the yaw estimate must move toward 0.5.
    r_true = dcm.matrix_from_euler(0, 0, 0.5)
    st = dcm.state_from_matrix(np.eye(3))
    p = dcm.DcmParams(kp_yaw=1.0, ki_yaw=0.0, mode=mode)
    for _ in range(2000):
        st = dcm.update(st, (0, 0, 0), (0, 0, G), r_true.T @ MAG_W, 0.005, p)
    assert abs(dcm.euler_zyx(st.r)[2] - 0.5) < 0.02


def test_update_does_not_mutate_and_bad_input_detected():
    st = dcm.initial_state((0, 0, G))
    before = st
    dcm.update(st, (0.1, 0, 0), (0, 0, G), None, 0.005)
    assert st == before
    assert dcm.sample_problem((0, 0, 0), (0, 0, G), (1e-5, 0, 0)) is None
    assert dcm.sample_problem((math.nan, 0, 0), (0, 0, G)) == 'non-finite gyro'
    assert dcm.sample_problem((0, 0, 0), (0, math.inf, G)) == 'non-finite accel'
    assert dcm.sample_problem((100, 0, 0), (0, 0, G)) == 'absurd gyro magnitude'
    assert dcm.sample_problem((0, 0, 0), (0, 0, 1e4)) == 'absurd accel magnitude'
    assert dcm.sample_problem((0, 0, 0), (0, 0, G), (1.0, 0, 0)) == 'absurd mag magnitude'


def test_quaternion_round_trip():
    rng = np.random.default_rng(3)
    for _ in range(50):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        q = q if q[3] >= 0 else -q
        np.testing.assert_allclose(dcm.quat_from_matrix(dcm.matrix_from_quat(q)), q, atol=1e-9)
    # 90 deg about z: x, y, z, w order
    q = dcm.quat_from_matrix(dcm.matrix_from_euler(0, 0, math.pi / 2))
    np.testing.assert_allclose(q, [0, 0, math.sqrt(0.5), math.sqrt(0.5)], atol=1e-12)


def test_sample_before_takes_the_newest_stamped_before_whatever_the_order():
    samples = [(0.30, 'c'), (0.10, 'a'), (0.20, 'b'), (0.40, 'same stamp as the IMU')]
    assert dcm.sample_before(samples, 0.40, 0.5) == (0.30, 'c')      # not the equal stamp
    assert dcm.sample_before(samples, 0.25, 0.5) == (0.20, 'b')      # arrival order ignored
    assert dcm.sample_before(samples, 0.10, 0.5) is None             # nothing before
    assert dcm.sample_before(samples, 0.85, 0.5) == (0.40, 'same stamp as the IMU')
    assert dcm.sample_before(samples, 1.00, 0.5) is None             # all too old
    assert dcm.sample_before([], 1.0, 0.5) is None
