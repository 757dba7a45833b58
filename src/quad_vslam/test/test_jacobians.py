"""Analytic Jacobians against central finite differences."""
import numpy as np
import pytest

from quad_vslam import features as feat
from quad_vslam import measurement as meas
from quad_vslam import motion_model as mm
from quad_vslam import quaternion as quat
from quad_vslam.camera_model import CameraModel

RNG = np.random.default_rng(7)


def numdiff(f, x, eps=1e-6):
    x = np.asarray(x, dtype=float)
    f0 = np.asarray(f(x))
    J = np.zeros(f0.shape + (x.size,))
    for i in range(x.size):
        dx = np.zeros_like(x)
        dx[i] = eps
        J[..., i] = (np.asarray(f(x + dx)) - np.asarray(f(x - dx))) / (2 * eps)
    return J


def random_quat():
    return quat.normalize(RNG.normal(size=4))


def plumb_bob():
    return CameraModel(640, 480, 500.0, 505.0, 320.5, 241.0, [-0.25, 0.08, 1e-3, -5e-4, -0.01])


def rational():
    # the monoslam_desk lens (strong barrel distortion)
    return CameraModel(320, 240, 195.0, 195.0, 162.0, 125.0,
                       [0.6702446748, 0.09400066163, 0, 0, 0.001453256824, 1.012466181,
                        0.2648451079, 0.01432459628])


def test_product_matrices_and_jacobians():
    q, p = random_quat(), random_quat()
    np.testing.assert_allclose(quat.left_matrix(q) @ p, quat.right_matrix(p) @ q)
    np.testing.assert_allclose(numdiff(lambda a: quat.mul(a, p), q), quat.right_matrix(p),
                               atol=1e-8)
    np.testing.assert_allclose(numdiff(lambda b: quat.mul(q, b), p), quat.left_matrix(q),
                               atol=1e-8)
    # product agrees with rotation matrices
    np.testing.assert_allclose(quat.to_rotation(quat.mul(q, p)),
                               quat.to_rotation(q) @ quat.to_rotation(p), atol=1e-12)


@pytest.mark.parametrize('w', [[0.3, -1.2, 0.7], [1e-12, 0.0, -1e-12], [2.0, 0.0, 0.0]])
def test_q_of_omega_dt_jacobian(w):
    dt = 1 / 30
    J = quat.from_omega_dt_jacobian(np.array(w), dt)
    Jn = numdiff(lambda v: quat.from_rotvec(v * dt), np.array(w), eps=1e-7)
    np.testing.assert_allclose(J, Jn, atol=1e-7)


def test_rotate_jacobians():
    q = random_quat()
    V = RNG.normal(size=(5, 3))
    Jm = quat.rotate_jacobian_many(q, V)
    for k in range(5):
        Jn = numdiff(lambda a: quat.to_rotation(a) @ V[k], q)
        np.testing.assert_allclose(quat.rotate_jacobian(q, V[k]), Jn, atol=1e-8)
        np.testing.assert_allclose(Jm[k], Jn, atol=1e-8)
    q2 = q * 1.3
    np.testing.assert_allclose(quat.normalize_jacobian(q2),
                               numdiff(lambda a: a / np.linalg.norm(a), q2), atol=1e-8)


def test_rotation_round_trips():
    for _ in range(20):
        q = random_quat()
        q = q if q[0] >= 0 else -q
        np.testing.assert_allclose(quat.from_rotation(quat.to_rotation(q)), q, atol=1e-12)
        rpy = quat.to_euler_rpy(q)
        back = quat.from_euler_rpy(*rpy)
        assert quat.angle_between(back, q) < 1e-9
        np.testing.assert_allclose(quat.from_rotvec(quat.to_rotvec(q)) * np.sign(q[0]),
                                   q, atol=1e-12)
    # yaw 90 deg about z turns x into y
    qz = quat.from_euler_rpy(0, 0, np.pi / 2)
    np.testing.assert_allclose(quat.to_rotation(qz) @ [1, 0, 0], [0, 1, 0], atol=1e-12)


def _camera_state():
    xc = np.zeros(13)
    xc[0:3] = RNG.normal(size=3)
    xc[3:7] = random_quat()
    xc[7:10] = RNG.normal(size=3)
    xc[10:13] = RNG.normal(size=3)
    return xc


def test_motion_model_jacobians():
    dt = 1 / 30
    xc = _camera_state()
    F, G = mm.jacobians(xc, dt)
    np.testing.assert_allclose(F, numdiff(lambda x: mm.predict_state(x, dt), xc), atol=1e-7)
    np.testing.assert_allclose(G, numdiff(lambda n: mm.predict_with_noise(xc, n, dt),
                                          np.zeros(6)), atol=1e-7)


def test_block_prediction_equals_dense():
    dt = 0.02
    n = 13 + 6 * 4
    A = RNG.normal(size=(n, n))
    P = A @ A.T
    x = np.concatenate([_camera_state(), RNG.normal(size=n - 13)])
    F, G = mm.jacobians(x[:13], dt)
    Q = mm.process_noise(G, dt, 2.0, 3.0)
    Ffull = np.eye(n)
    Ffull[:13, :13] = F
    Qfull = np.zeros((n, n))
    Qfull[:13, :13] = Q
    dense = Ffull @ P @ Ffull.T + Qfull
    P2 = P.copy()
    x2 = x.copy()
    mm.predict(x2, P2, dt, 2.0, 3.0)
    np.testing.assert_allclose(P2, dense, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(x2[13:], x[13:])


@pytest.mark.parametrize('cam', [plumb_bob(), rational()], ids=['plumb_bob', 'rational'])
def test_distortion_jacobian_and_round_trip(cam):
    xn = RNG.uniform(-0.5, 0.5, size=(30, 2)) * [cam.width / cam.fx, cam.height / cam.fy] * 0.9
    uv, J = cam.distort(xn, jacobian=True)
    for k in range(0, 30, 5):
        Jn = numdiff(lambda a: cam.distort(a[None])[0], xn[k])
        np.testing.assert_allclose(J[k], Jn, rtol=1e-6, atol=1e-5)
    back, Ju = cam.undistort(uv, jacobian=True)
    np.testing.assert_allclose(back, xn, atol=1e-9)
    np.testing.assert_allclose(Ju, np.linalg.inv(J), rtol=1e-6, atol=1e-10)
    # the whole image, corners included, round-trips
    us, vs = np.meshgrid(np.linspace(0, cam.width - 1, 17), np.linspace(0, cam.height - 1, 13))
    pix = np.column_stack([us.ravel(), vs.ravel()])
    np.testing.assert_allclose(cam.distort(cam.undistort(pix)), pix, atol=1e-6)


def test_distortion_matches_opencv():
    import cv2
    cam = plumb_bob()
    pts = np.column_stack([RNG.uniform(-0.5, 0.5, 20), RNG.uniform(-0.4, 0.4, 20),
                           np.ones(20)])
    K = np.array([[cam.fx, 0, cam.cx], [0, cam.fy, cam.cy], [0, 0, 1.0]])
    ref, _ = cv2.projectPoints(pts.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K,
                               cam.dist[:5])
    uv, valid = cam.project(pts)
    np.testing.assert_allclose(uv, ref.reshape(-1, 2), atol=1e-9)


def test_projection_jacobian_and_validity():
    cam = rational()
    pc = np.array([[0.1, -0.2, 2.0], [0.0, 0.0, -1.0], [50.0, 0.0, 1.0]])
    uv, valid, J = cam.project(pc, jacobian=True)
    assert valid.tolist() == [True, False, False]
    Jn = numdiff(lambda p: cam.project(p[None])[0][0], pc[0])
    np.testing.assert_allclose(J[0], Jn, rtol=1e-6, atol=1e-6)


def _feature_setup(cam):
    r = RNG.normal(size=3) * 0.2
    q = quat.normalize(np.array([1.0, 0.05, -0.03, 0.02]))
    # features in front of the camera
    Y = []
    for _ in range(4):
        uv = np.array([RNG.uniform(60, cam.width - 60), RNG.uniform(50, cam.height - 50)])
        h = cam.ray(uv)[0]
        y, *_ = feat.init_from_ray(r + RNG.normal(size=3) * 0.05, q, h, 0.4)
        Y.append(y)
    return r, q, np.array(Y)


@pytest.mark.parametrize('cam', [plumb_bob(), rational()], ids=['plumb_bob', 'rational'])
def test_measurement_jacobians_inverse_depth(cam):
    r, q, Y = _feature_setup(cam)
    pr = meas.predict(cam, r, q, Y)
    assert pr.valid.all()
    for k in range(len(Y)):
        def h_of_cam(xc):
            return meas.predict(cam, xc[:3], xc[3:7], Y[k:k + 1]).uv[0]

        def h_of_feat(y):
            return meas.predict(cam, r, q, y[None]).uv[0]
        xc = np.concatenate([r, q, np.zeros(6)])
        np.testing.assert_allclose(pr.H_cam[k], numdiff(h_of_cam, xc), rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose(pr.H_feat[k], numdiff(h_of_feat, Y[k]), rtol=1e-5,
                                   atol=1e-5)


def test_measurement_jacobians_cartesian():
    cam = plumb_bob()
    r, q, Y = _feature_setup(cam)
    X = np.array([feat.to_point(y)[0] for y in Y])
    pr = meas.predict(cam, r, q, X, cartesian=True)
    pri = meas.predict(cam, r, q, Y)
    np.testing.assert_allclose(pr.uv, pri.uv, atol=1e-9)
    for k in range(len(X)):
        xc = np.concatenate([r, q, np.zeros(6)])
        Jc = numdiff(lambda a: meas.predict(cam, a[:3], a[3:7], X[k:k + 1], True).uv[0], xc)
        np.testing.assert_allclose(pr.H_cam[k], Jc, rtol=1e-5, atol=1e-5)
        Jf = numdiff(lambda p: meas.predict(cam, r, q, p[None], True).uv[0], X[k])
        np.testing.assert_allclose(pr.H_feat[k], Jf, rtol=1e-5, atol=1e-5)


def test_feature_init_jacobians():
    cam = rational()
    r = np.array([0.1, -0.2, 0.3])
    q = quat.normalize(np.array([0.9, 0.1, -0.2, 0.05]))
    uv = np.array([250.0, 60.0])

    def y_of(rr, qq, pix):
        return feat.init_from_ray(rr, qq, cam.ray(pix)[0], 0.1)[0]
    h, Jh = cam.ray(uv[None], jacobian=True)
    y, dy_dr, dy_dq, dy_dh = feat.init_from_ray(r, q, h[0], 0.1)
    np.testing.assert_allclose(dy_dr, numdiff(lambda a: y_of(a, q, uv), r), atol=1e-8)
    np.testing.assert_allclose(dy_dq, numdiff(lambda a: y_of(r, a, uv), q), atol=1e-7)
    np.testing.assert_allclose(dy_dh @ Jh[0], numdiff(lambda a: y_of(r, q, a), uv, eps=1e-4),
                               atol=1e-7)
    # the ray of the feature reprojects onto the pixel (at any depth)
    pr = meas.predict(cam, r, q, y[None])
    np.testing.assert_allclose(pr.uv[0], uv, atol=1e-6)


def test_to_point_jacobian():
    y = np.array([0.1, 0.2, -0.3, 0.4, -0.2, 0.5])
    p, J = feat.to_point(y)
    np.testing.assert_allclose(J, numdiff(lambda a: feat.to_point(a)[0], y), atol=1e-7)
    np.testing.assert_allclose(p, y[:3] + feat.direction(0.4, -0.2) / 0.5)
