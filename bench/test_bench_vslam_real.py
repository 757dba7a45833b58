"""Checks of bench_vslam_real.py's TUM helpers that need neither pycolmap nor real frames.

Run on demand (the benches are not part of CI):
    .venv/bin/python -m pytest bench/test_bench_vslam_real.py -q
"""
import os
import sys

import numpy as np
from scipy.spatial.transform import Rotation

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import bench_vslam_real as bench  # noqa: E402, I100
from quad_common import rotations as rot  # noqa: E402


def _bearings(rng, n):
    v = np.c_[rng.uniform(-0.6, 0.6, (n, 2)), np.ones(n)]
    return v / np.linalg.norm(v, axis=1)[:, None]


def test_kabsch_recovers_an_exact_rotation():
    rng = np.random.default_rng(1)
    R = Rotation.from_rotvec([0.1, -0.05, 0.2]).as_matrix()
    a = _bearings(rng, 20)
    assert np.allclose(bench.kabsch(a, a @ R.T), R, atol=1e-12)


def test_rotation_ransac_ignores_outliers():
    rng = np.random.default_rng(2)
    R = Rotation.from_rotvec(np.radians([3.0, -4.0, 5.0])).as_matrix()
    a = _bearings(rng, 200)
    b = a @ R.T
    b += rng.normal(scale=2e-4, size=b.shape)           # ~0.1 px at f = 500 px
    bad = rng.choice(200, 60, replace=False)             # 30 % outliers
    b[bad] = _bearings(rng, 60)
    b /= np.linalg.norm(b, axis=1)[:, None]
    est, n = bench.rotation_ransac(a, b, threshold=2e-3, rng=np.random.default_rng(0))
    assert 135 <= n <= 145
    err = np.degrees(Rotation.from_matrix(est.T @ R).magnitude())
    assert err < 0.02


def test_rotation_ransac_refuses_too_few_points():
    rng = np.random.default_rng(3)
    a = _bearings(rng, 5)
    assert bench.rotation_ransac(a, a, 1e-3, rng, min_inliers=8) == (None, 0)


def test_score_relative_starts_at_the_first_estimate_and_solves_the_mount():
    rng = np.random.default_rng(4)
    n = 50
    truth = rot.from_rotation_many(
        Rotation.from_rotvec(np.cumsum(rng.normal(scale=0.05, size=(n, 3)), axis=0))
        .as_matrix())
    truth = truth * np.sign(truth[:, :1])
    X = Rotation.from_rotvec([0.3, 0.2, -0.1]).as_matrix()         # estimate frame in truth's
    other_world = Rotation.from_rotvec([1.0, -2.0, 0.5]).as_matrix()
    R_est = np.einsum('ij,njk,kl->nil', other_world, rot.to_rotation_many(truth), X)
    est = rot.from_rotation_many(R_est)
    est[:3] = np.nan                                     # not estimated at first
    est[10] = np.nan
    out = bench.score_relative(est, truth)
    assert out['first'] == 3 and out['scored'] == n - 4
    assert out['estimated'] == (n - 4) / n
    assert out['rms'] < 1e-6 and out['max'] < 1e-6


def test_score_relative_needs_two_estimates():
    q = np.full((5, 4), np.nan)
    q[2] = [1.0, 0.0, 0.0, 0.0]
    out = bench.score_relative(q, np.tile([1.0, 0.0, 0.0, 0.0], (5, 1)))
    assert out['rms'] is None and out['estimated'] == 0.2


def test_window_start():
    t = np.array([0.0, 0.033, 0.97, 1.0, 1.5, 2.0000000001])
    assert [bench.window_start(t, s) for s in (0.0, 1.0, 2.0, 3.0)] == [0, 3, 5, 6]


def test_colmap_key_follows_images_and_settings(tmp_path):
    paths = []
    for k in range(2):
        p = tmp_path / f'{k}.png'
        p.write_bytes(bytes([k]) * 10)
        paths.append(str(p))
    names = ['0.png', '1.png']
    cam = (500.0, 500.0, 320.0, 240.0)
    key = bench.colmap_key(names, paths, cam, {'every': 2}, '1.0')
    assert key == bench.colmap_key(names, paths, cam, {'every': 2}, '1.0')
    assert key != bench.colmap_key(names, paths, cam, {'every': 3}, '1.0')
    assert key != bench.colmap_key(names, paths, cam, {'every': 2}, '1.1')
    assert key != bench.colmap_key(names, paths, (501.0, 500.0, 320.0, 240.0),
                                   {'every': 2}, '1.0')
    with open(paths[1], 'ab') as f:
        f.write(b'x')
    assert key != bench.colmap_key(names, paths, cam, {'every': 2}, '1.0')


def test_worst_start_and_peer_ratio_after_a_json_round_trip():
    row = {'starts': {'0.0': {'rms': 2.0}, '3.0': {'rms': 6.0}, '6.0': {'rms': None}}}
    peer = {'starts': {'0.0': {'rms': 1.0}, '3.0': {'rms': 3.0}}}
    assert bench._tum_worst(row) == (np.inf, 6.0)          # too few estimates: worst
    assert bench._tum_worst(peer) == (3.0, 3.0)
    assert bench._tum_mean_ratio(row, peer) == 2.0         # starts 0 and 3 only
