"""Gyro motion model: Jacobians vs finite differences, integration, block-structured prediction;
1-point RANSAC selection and coarse-to-fine search on synthetic data."""
import numpy as np

from quad_vslam import gyro_motion as gm
from quad_vslam import matching
from quad_vslam import pyramid
from quad_vslam import quaternion as quat
from quad_vslam import ransac

from scene import texture  # noqa: I100


def _state(rng):
    x = np.zeros(13)
    x[0:3] = rng.normal(size=3)
    x[3:7] = quat.normalize(rng.normal(size=4))
    x[7:10] = rng.normal(size=3) * 0.5
    x[10:13] = rng.normal(size=3) * 0.05
    return x


def test_jacobians_match_finite_differences():
    rng = np.random.default_rng(3)
    for _ in range(5):
        x = _state(rng)
        w = rng.normal(size=3) * 3.0
        dt = 0.005
        F, G = gm.jacobians(x, w, dt)
        eps = 1e-7
        Fn = np.zeros((13, 13))
        for i in range(13):
            d = np.zeros(13)
            d[i] = eps
            Fn[:, i] = (gm.predict_state(x + d, w, dt)
                        - gm.predict_state(x - d, w, dt)) / (2 * eps)
        np.testing.assert_allclose(F, Fn, atol=1e-7)
        Gn = np.zeros((13, 9))
        for i in range(9):
            d = np.zeros(9)
            d[i] = eps
            Gn[:, i] = (gm.predict_with_noise(x, w, d, dt)
                        - gm.predict_with_noise(x, w, -d, dt)) / (2 * eps)
        np.testing.assert_allclose(G, Gn, atol=1e-7)


def test_integration_of_a_rate_ramp_about_a_fixed_axis():
    # ω(t) = (a + b t) u: the exact angle is a T + b T²/2; trapezoidal segments are exact
    u = np.array([1.0, 2.0, -2.0]) / 3.0
    a, b, T = 2.0, 30.0, 0.2
    times = np.arange(0.0, T + 1e-9, 0.005)
    gyros = (a + b * times)[:, None] * u
    x = np.zeros(13)
    x[3] = 1.0
    segs = gm.segments_between(times, gyros, 0.0123, T - 0.0031)   # frame times in between
    xc, _, _ = gm.propagate_camera(x, np.eye(13) * 1e-6, segs, 1.0, 1e-3, 1e-4)
    t0, t1 = 0.0123, T - 0.0031
    ang = a * (t1 - t0) + 0.5 * b * (t1 ** 2 - t0 ** 2)
    assert quat.angle_between(xc[3:7], quat.from_rotvec(ang * u)) < 1e-9
    # the bias is subtracted: a constant bias equal to the rate means no rotation
    x[10:13] = 0.7 * u
    segs = gm.segments_between(times, np.tile(0.7 * u, (len(times), 1)), 0.0, T)
    xc, _, _ = gm.propagate_camera(x, np.eye(13) * 1e-6, segs, 1.0, 1e-3, 1e-4)
    assert quat.angle_between(xc[3:7], quat.IDENTITY) < 1e-12
    assert gm.segments_between(times, gyros, 0.1, 0.1) == []


def test_scale_noise_makes_a_turn_uncertain_by_that_fraction_of_itself():
    """Over one frame interval T at a constant rate, the rate-proportional gyro noise adds
    (s |omega| T)^2 to the attitude variance about each axis (small angles: dtheta = 2 dq_vec),
    however the interval is cut into IMU samples; without a rate it adds nothing."""
    x = np.zeros(13)
    x[3:7] = quat.IDENTITY
    T, s = 1.0 / 30.0, 0.1

    def added(w, n):
        segs = [(T / n, np.asarray(w, float))] * n
        _, p0, _ = gm.propagate_camera(x, np.zeros((13, 13)), segs, 1.0, 1e-3, 0.0, T)
        _, p1, _ = gm.propagate_camera(x, np.zeros((13, 13)), segs, 1.0, 1e-3, 0.0, T, s)
        return 4.0 * np.diag(p1 - p0)[4:7]

    for n in (1, 7):
        np.testing.assert_allclose(added([0.0, 0.0, 2.0], n), (s * 2.0 * T) ** 2, rtol=0.02)
        np.testing.assert_allclose(added([1.2, -0.9, 0.0], n), (s * 1.5 * T) ** 2, rtol=0.02)
    np.testing.assert_allclose(added([0.0, 0.0, 0.0], 7), 0.0, atol=1e-18)


def test_block_prediction_equals_dense_prediction():
    rng = np.random.default_rng(5)
    x = np.concatenate([_state(rng), rng.normal(size=12)])
    A = rng.normal(size=(25, 25)) * 0.1
    P = A @ A.T + 1e-3 * np.eye(25)
    segs = [(0.004, rng.normal(size=3)), (0.005, rng.normal(size=3)), (0.001, rng.normal(size=3))]
    Pd = P.copy()
    xd = x[:13].copy()
    for dt, w in segs:
        F, G = gm.jacobians(xd, w, dt)
        Ff = np.eye(25)
        Ff[:13, :13] = F
        Q = np.zeros((25, 25))
        Q[:13, :13] = (G * gm.noise_variances(dt, 1.0, 1e-3, 1e-4)) @ G.T
        Pd = Ff @ Pd @ Ff.T + Q
        xd = gm.predict_state(xd, w, dt)
    xb, Pb = x.copy(), P.copy()
    gm.predict(xb, Pb, segs, 1.0, 1e-3, 1e-4)
    np.testing.assert_allclose(xb[:13], xd, atol=1e-12)
    np.testing.assert_allclose(xb[13:], x[13:])
    np.testing.assert_allclose(Pb, Pd, atol=1e-12)


def test_one_point_ransac_finds_the_consistent_set():
    # state: a 2-D image shift with a broad prior; 12 matches, 3 shifted by 6 px the same way
    rng = np.random.default_rng(2)
    m = 12
    H = np.tile(np.eye(2), (m, 1))
    P = np.eye(2) * 100.0
    truth = np.array([7.0, -4.0])
    z = H @ truth + rng.normal(0.0, 0.5, 2 * m)
    out = [1, 5, 9]
    for j in out:
        z[2 * j:2 * j + 2] += [6.0, 3.0]
    nu = z                              # prior mean zero
    PHt = P @ H.T
    S = H @ PHt + 0.25 * np.eye(2 * m)
    sel = ransac.select(nu, H, PHt, S, 1.5, 30, rng)
    expect = np.ones(m, bool)
    expect[out] = False
    np.testing.assert_array_equal(sel.inliers, expect)
    assert sel.hypotheses == m


def test_coarse_to_fine_search_reaches_beyond_the_full_resolution_limit():
    img = texture(512, 4)
    true_uv = np.array([300.0, 260.0])
    tpl = matching.extract_patch(img, true_uv, 10)
    pred = true_uv + np.array([-70.0, 45.0])                        # far-off prediction
    S = np.eye(2) * 60.0 ** 2
    assert matching.search(img, tpl, pred, S, 5.991, 0.8, 50.0) is None   # box limit 50 px
    ps = pyramid.PyramidSearch(img, 5.991, 0.8, 50.0, 16.0)
    mt = ps.search(tpl, pred, S)
    assert mt is not None and ps.coarse_searches == 1
    assert np.linalg.norm(mt.uv - true_uv) < 0.3
    # small ellipses take the plain full-resolution path
    mt2 = ps.search(tpl, true_uv + [1.0, -1.0], np.eye(2) * 4.0)
    assert ps.coarse_searches == 1 and np.linalg.norm(mt2.uv - true_uv) < 0.3


def test_gyro_message_conversion():
    from geometry_msgs.msg import Vector3
    from quad_vslam import conversions as conv
    np.testing.assert_array_equal(conv.vector3_to_array(Vector3(x=0.1, y=-2.0, z=3.5)),
                                  [0.1, -2.0, 3.5])
