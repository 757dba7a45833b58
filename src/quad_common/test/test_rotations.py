"""The project's one rotation implementation against scipy, and the x,y,z,w boundary."""
import math

import numpy as np
import pytest
from quad_common import rotations as rot
from scipy.spatial.transform import Rotation


def _random_q(rng):
    return rot.normalize(rng.normal(size=4))


def test_matrix_quaternion_round_trip_and_scipy():
    rng = np.random.default_rng(0)
    for _ in range(200):
        q = _random_q(rng)
        R = rot.to_rotation(q)
        assert np.allclose(R, Rotation.from_quat(rot.to_xyzw(q)).as_matrix(), atol=1e-12)
        q2 = rot.from_rotation(R)
        assert q2[0] >= 0
        assert np.allclose(q2, rot.canonical(q), atol=1e-12)


def test_product_composes_rotations():
    rng = np.random.default_rng(1)
    for _ in range(50):
        a, b = _random_q(rng), _random_q(rng)
        assert np.allclose(rot.to_rotation(rot.mul(a, b)),
                           rot.to_rotation(a) @ rot.to_rotation(b), atol=1e-12)
        assert np.allclose(rot.mul(a, b), rot.right_matrix(b) @ a, atol=1e-12)
        assert np.allclose(rot.mul(a, rot.conj(a)), rot.IDENTITY, atol=1e-12)


def test_euler_zyx_matches_scipy_and_rep103_signs():
    rng = np.random.default_rng(2)
    for _ in range(100):
        r, p, y = rng.uniform(-3, 3), rng.uniform(-1.5, 1.5), rng.uniform(-3, 3)
        q = rot.from_euler_rpy(r, p, y)
        ref = Rotation.from_euler('ZYX', [y, p, r]).as_quat()
        assert np.allclose(rot.to_xyzw(q), ref, atol=1e-12) or \
            np.allclose(rot.to_xyzw(q), -ref, atol=1e-12)
        assert np.allclose(rot.to_euler_rpy(q), [r, p, y], atol=1e-9)
    # positive pitch about +y (left) puts the nose (body +x) down in ENU (z up)
    nose = rot.to_rotation(rot.from_euler_rpy(0.0, 0.3, 0.0)) @ [1.0, 0.0, 0.0]
    assert nose[2] < 0
    # positive yaw about +z (up) turns the nose to +y (left)
    nose = rot.to_rotation(rot.from_euler_rpy(0.0, 0.0, 0.3)) @ [1.0, 0.0, 0.0]
    assert nose[1] > 0


def test_rotvec_and_angle():
    w = np.array([0.3, -0.2, 0.5])
    q = rot.from_rotvec(w)
    assert np.allclose(rot.to_rotvec(q), w, atol=1e-12)
    assert math.isclose(rot.angle_between(rot.IDENTITY, q), np.linalg.norm(w), abs_tol=1e-12)
    # exact near zero too (an arccos of the dot product gives 0 or ~1.5e-8 here)
    tiny = rot.from_rotvec([1e-10, 0.0, 0.0])
    assert math.isclose(rot.angle_between(q, rot.mul(q, tiny)), 1e-10, rel_tol=1e-5)
    assert np.allclose(rot.skew(w) @ [1.0, 2.0, 3.0], np.cross(w, [1.0, 2.0, 3.0]))


def test_euler_rates_round_trip():
    rates = rot.euler_rates_to_body(0.2, -0.4, 0.1, 0.3, -0.5)
    assert np.allclose(rot.body_to_euler_rates(0.2, -0.4, *rates), [0.1, 0.3, -0.5])


def test_message_boundary_order():
    q = np.array([0.9, 0.1, 0.2, 0.3])
    assert list(rot.to_xyzw(q)) == [0.1, 0.2, 0.3, 0.9]
    assert list(rot.from_xyzw(rot.to_xyzw(q))) == list(q)


def test_bad_quaternion():
    with pytest.raises(ValueError):
        rot.normalize([0.0, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError):
        rot.normalize([float('nan'), 0.0, 0.0, 1.0])


def test_many_at_once_equal_one_at_a_time():
    rng = np.random.default_rng(5)
    qs = np.array([rot.canonical(rng.normal(size=4)) for _ in range(100)])
    Rs = rot.to_rotation_many(qs)
    for q, R in zip(qs, Rs):
        assert np.allclose(R, rot.to_rotation(q), atol=1e-12)
    assert np.allclose(rot.from_rotation_many(Rs), qs, atol=1e-9)
    assert np.allclose(rot.many_from_xyzw(rot.many_to_xyzw(qs)), qs)
    ps = np.array([rot.canonical(rng.normal(size=4)) for _ in range(100)])
    for q, p, qp, qc, e in zip(qs, ps, rot.mul_many(qs, ps), rot.conj_many(qs),
                               rot.to_euler_rpy_many(qs)):
        assert np.allclose(qp, rot.mul(q, p), atol=1e-12)
        assert np.allclose(qc, rot.conj(q), atol=0)
        assert np.allclose(e, rot.to_euler_rpy(q), atol=1e-12)
    assert np.allclose(rot.mul_many(qs[0], ps), [rot.mul(qs[0], p) for p in ps], atol=1e-12)
    # Euler angles back and forth, at and beyond the gimbal-lock edge (pitch clipped to ±90°)
    e = np.column_stack([rng.uniform(-3, 3, 100), rng.uniform(-1.5, 1.5, 100),
                         rng.uniform(-3, 3, 100)])
    for ei, qi in zip(e, rot.from_euler_rpy_many(e)):
        assert np.allclose(qi, rot.from_euler_rpy(*ei), atol=1e-12)
    assert np.allclose(rot.to_euler_rpy_many(rot.from_euler_rpy_many(e)), e, atol=1e-9)
    assert np.isclose(rot.to_euler_rpy_many(rot.from_euler_rpy_many([[0, np.pi / 2, 0]]))[0, 1],
                      np.pi / 2)


def test_slerp_scalar_and_many():
    q0 = rot.from_euler_rpy(0.1, 0.0, 0.0)
    q1 = rot.from_euler_rpy(0.5, 0.2, -0.3)
    mid = rot.slerp(q0, q1, 0.5)
    assert np.isclose(rot.angle_between(q0, mid), rot.angle_between(mid, q1), atol=1e-12)
    many = rot.slerp_many(np.array([0.0, 1.0]), np.array([q0, -q1]), np.array([0.0, 0.5, 2.0]))
    assert np.allclose(rot.canonical(many[1]), rot.canonical(mid), atol=1e-12)
    assert np.allclose(rot.canonical(many[2]), rot.canonical(q1), atol=1e-12)   # clamped
