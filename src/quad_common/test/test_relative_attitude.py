"""quad_common.relative_attitude: a known mount recovered, worlds that differ, errors measured.

scipy's Rotation is the independent reference for the rotations fed in.
"""
import numpy as np
import pytest
from quad_common import relative_attitude as ra
from quad_common import rotations as rot
from scipy.spatial.transform import Rotation

X_TRUE = Rotation.from_euler('ZYX', [25.0, -10.0, 70.0], degrees=True).as_matrix()
WORLD = Rotation.from_euler('ZYX', [140.0, 5.0, -30.0], degrees=True).as_matrix()


def wxyz(R):
    return rot.from_rotation_many(np.asarray(R))


def hand_motion(n=400, seed=0):
    """Truth R_world_C (n×3×3): roll / pitch / yaw sinusoids of 20-60°, all three axes."""
    t = np.linspace(0.0, 12.0, n)
    rng = np.random.default_rng(seed)
    ph = rng.uniform(0, 2 * np.pi, 3)
    e = np.column_stack([np.radians(40) * np.sin(0.9 * t + ph[0]),
                         np.radians(25) * np.sin(1.3 * t + ph[1]),
                         np.radians(60) * np.sin(0.5 * t + ph[2])])
    return Rotation.from_euler('xyz', e).as_matrix()


def test_known_mount_recovered_whatever_the_worlds():
    R_c = hand_motion()
    # estimate of frame B = C·X in a world rotated by WORLD against the truth's
    R_b = np.einsum('ij,njk,kl->nil', WORLD, R_c, X_TRUE)
    r = ra.error(wxyz(R_b), wxyz(R_c))
    np.testing.assert_allclose(r.X, X_TRUE, atol=1e-9)
    assert r.rms_deg < 1e-8 and r.max_deg < 1e-8 and r.n == len(R_c)
    np.testing.assert_allclose(r.err_deg, 0.0, atol=1e-8)


def test_error_of_a_perturbed_estimate_is_the_perturbation():
    R_c = hand_motion(seed=1)
    # a 2° error about a fixed body axis from sample 200 on: the relative error is 2° there
    bump = Rotation.from_rotvec(np.radians(2.0) * np.array([0.0, 0.6, 0.8])).as_matrix()
    R_b = np.einsum('ij,njk,kl->nil', WORLD, R_c, X_TRUE)
    R_b[200:] = R_b[200:] @ bump
    r = ra.error(wxyz(R_b), wxyz(R_c), X=X_TRUE)        # mount given: not solved
    np.testing.assert_allclose(r.err_deg[:200], 0.0, atol=1e-8)
    np.testing.assert_allclose(r.err_deg[200:], 2.0, atol=1e-8)
    assert r.max_deg == pytest.approx(2.0)
    assert r.rms_deg == pytest.approx(np.sqrt(0.5 * 4.0), rel=1e-6)
    # solving the mount too cannot make the fit worse than the true mount
    assert ra.error(wxyz(R_b), wxyz(R_c)).rms_deg <= r.rms_deg + 1e-9


def test_noisy_estimate_mount_close_and_error_the_noise():
    R_c = hand_motion(n=600, seed=2)
    rng = np.random.default_rng(5)
    noise = Rotation.from_rotvec(rng.normal(0, np.radians(0.3), (600, 3))).as_matrix()
    R_b = np.einsum('ij,njk,kl,nlm->nim', WORLD, R_c, X_TRUE, noise)
    r = ra.error(wxyz(R_b), wxyz(R_c))
    # the first sample's own noise (0.5° in all) is in every relative rotation: the mount
    # comes out within about that
    angle = np.degrees(Rotation.from_matrix(r.X.T @ X_TRUE).magnitude())
    assert angle < 0.6
    # each sample carries its own noise and the first's: rms ≈ 0.3° · √3 · √2
    assert 0.5 < r.rms_deg < 0.9


def test_nan_rows_skipped_and_bad_input_refused():
    R_c = hand_motion(n=50)
    q_c = wxyz(R_c)
    q_b = wxyz(np.einsum('ij,njk,kl->nil', WORLD, R_c, X_TRUE))
    q_b[[10, 20]] = np.nan
    r = ra.error(q_b, q_c)
    assert r.n == 48 and np.isnan(r.err_deg[[10, 20]]).all()
    assert np.nanmax(r.err_deg) < 1e-8
    with pytest.raises(ValueError, match='first sample'):
        ra.error(np.vstack([np.full(4, np.nan), q_b[1:]]), q_c)
    with pytest.raises(ValueError):
        ra.error(q_b[:10], q_c)
    with pytest.raises(ValueError):
        ra.error(np.zeros((0, 4)), np.zeros((0, 4)))


def test_no_motion_gives_identity_mount_and_zero_error():
    q = np.tile(rot.from_euler_rpy(0.1, 0.2, 0.3), (20, 1))
    r = ra.error(q, q)
    np.testing.assert_allclose(r.X, np.eye(3))
    assert r.rms_deg == 0.0 and r.n == 20


def test_log_near_identity_and_near_pi():
    for v in ([1e-9, -2e-9, 3e-9], [0.3, -0.2, 0.1], [0.0, 0.0, np.pi - 1e-4],
              [np.pi / np.sqrt(2) - 1e-5, np.pi / np.sqrt(2) - 1e-5, 0.0]):
        R = Rotation.from_rotvec(v).as_matrix()
        got = ra._log_many(R[None])[0]
        np.testing.assert_allclose(Rotation.from_rotvec(got).as_matrix(), R, atol=1e-12)
        assert np.linalg.norm(got) == pytest.approx(np.linalg.norm(v), rel=1e-9, abs=1e-15)
