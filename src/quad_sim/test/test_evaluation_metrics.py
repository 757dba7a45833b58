"""Evaluation numerics: Euler conversion, interpolation, statistics, step responses.

scipy's Rotation (x, y, z, w) is the independent reference for the w-first core.
"""
import numpy as np
import pytest
from quad_common.rotations import from_xyzw, to_xyzw
from quad_sim.evaluation import metrics
from scipy.spatial.transform import Rotation, Slerp


def scipy_rot(q_wxyz):
    return Rotation.from_quat(np.array([to_xyzw(q) for q in np.reshape(q_wxyz, (-1, 4))]))


def wxyz(r):
    return np.array([from_xyzw(q) for q in np.reshape(r.as_quat(), (-1, 4))])


def test_euler_roundtrip_and_convention():
    rng = np.random.default_rng(1)
    e = np.column_stack([rng.uniform(-170, 170, 200), rng.uniform(-80, 80, 200),
                         rng.uniform(-170, 170, 200)])
    q = metrics.euler_deg_to_quat(e)
    np.testing.assert_allclose(metrics.quat_to_euler_deg(q), e, atol=1e-9)
    # Z-Y-X: yaw 90° turns body x onto map y (ENU north); roll 90° turns body y onto map z.
    r = scipy_rot(metrics.euler_deg_to_quat([[0, 0, 90]]))[0]
    np.testing.assert_allclose(r.apply([1, 0, 0]), [0, 1, 0], atol=1e-12)
    r = scipy_rot(metrics.euler_deg_to_quat([[90, 0, 0]]))[0]
    np.testing.assert_allclose(r.apply([0, 1, 0]), [0, 0, 1], atol=1e-12)
    # the same Z-Y-X angles as scipy's intrinsic 'ZYX'
    np.testing.assert_allclose(scipy_rot(q).as_euler('ZYX', degrees=True)[:, ::-1], e,
                               atol=1e-9)


def test_slerp_and_mean_match_scipy():
    rng = np.random.default_rng(7)
    t = np.linspace(0.0, 4.0, 41)
    ref = metrics.Series(t, wxyz(Rotation.from_rotvec(rng.normal(0, 0.4, (41, 3)))))
    ts = np.sort(rng.uniform(-0.5, 4.5, 300))
    inside, q = metrics.interpolate(ref, ts)
    assert inside.sum() == np.sum((ts >= 0.0) & (ts <= 4.0))
    expected = Slerp(ref.t, scipy_rot(ref.q))(ts[inside])
    np.testing.assert_allclose(np.abs(np.sum(q * wxyz(expected), axis=1)), 1.0, atol=1e-12)
    qs = wxyz(Rotation.from_rotvec(rng.normal(0, 0.2, (100, 3))))
    m = metrics.mean_rotation(qs)
    assert abs(np.dot(m, wxyz(scipy_rot(qs).mean())[0])) == pytest.approx(1.0, abs=1e-12)


def test_errors_against_interpolated_reference():
    t = np.linspace(0, 10, 1001)
    truth_e = np.column_stack([10 * np.sin(t), 5 * np.cos(t), 30 * t - 150])  # yaw wraps
    truth = metrics.Series(t, metrics.euler_deg_to_quat(truth_e))
    te = np.linspace(0.05, 9.95, 300)
    est_e = np.column_stack([10 * np.sin(te) + 0.5, 5 * np.cos(te) - 0.2, 30 * te - 150 + 1.0])
    est = metrics.Series(te, metrics.euler_deg_to_quat(est_e))
    _, err = metrics.attitude_errors(est, truth)
    s = metrics.axis_stats(err)
    assert s['roll']['mean_deg'] == pytest.approx(0.5, abs=0.01)
    assert s['pitch']['mean_deg'] == pytest.approx(-0.2, abs=0.01)
    assert s['yaw']['mean_deg'] == pytest.approx(1.0, abs=0.01)  # across the ±180° wrap
    assert s['yaw']['std_deg'] < 0.01
    assert s['roll']['rms_deg'] == pytest.approx(np.hypot(s['roll']['mean_deg'],
                                                          s['roll']['std_deg']))


def test_step_response_and_settling():
    t = np.linspace(0, 5, 5001)
    wn, zeta = 6.0, 0.6
    wd = wn * np.sqrt(1 - zeta ** 2)
    y = 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / np.sqrt(1 - zeta ** 2)
                                      * np.sin(wd * t))
    r = metrics.step_response(t, 10 * y, 0.0, 0.0, 10.0, 5.0)
    expected = 100 * np.exp(-zeta * np.pi / np.sqrt(1 - zeta ** 2))
    assert r['overshoot_pct'] == pytest.approx(expected, rel=0.01)
    assert 0.8 < r['settling_s'] < 1.2  # ≈ 4 / (zeta wn) for 2 %


def test_change_times_and_settled_mask():
    t = np.arange(0, 10, 0.1)
    ref = np.zeros((len(t), 3))
    ref[t >= 3.0, 2] = 30.0
    ref[t >= 6.0, 2] = -30.0
    ch = metrics.change_times(t, ref)
    assert ch == pytest.approx([3.0, 6.0])
    mask = metrics.settled_mask(t, ch, 1.0, t_start=0.0)
    assert not mask[(t >= 3.0) & (t < 4.0)].any() and mask[(t > 4.05) & (t < 5.95)].all()
    assert not mask[t < 1.0].any()


def test_tum_format():
    lines = metrics.tum_lines([1.5], [[1, 0, 0, 0]], [[1, 2, 3]])     # w-first identity
    assert lines == ['1.500000000 1.000000 2.000000 3.000000 0.000000000 0.000000000 '
                     '0.000000000 1.000000000']


def test_align_world_removes_constant_frame_rotation():
    rng = np.random.default_rng(3)
    t = np.linspace(0, 20, 2001)
    truth_e = np.column_stack([10 * np.sin(0.5 * t), 8 * np.cos(0.3 * t), 40 * np.sin(0.1 * t)])
    truth = metrics.Series(t, metrics.euler_deg_to_quat(truth_e))
    w = Rotation.from_euler('ZYX', [2.0, -0.5, 1.0], degrees=True)  # yaw, pitch, roll offset
    noise = Rotation.from_rotvec(rng.normal(0, np.radians(0.05), (len(t), 3)))
    est = metrics.Series(t, wxyz(w * scipy_rot(truth.q) * noise))
    _, err = metrics.attitude_errors(est, truth)
    assert metrics.axis_stats(err)['yaw']['rms_deg'] > 1.5  # raw: the offset dominates
    aligned, w_est, angle = metrics.align_world(est, truth)
    assert angle == pytest.approx(np.degrees(w.magnitude()), abs=0.01)
    _, err = metrics.attitude_errors(aligned, truth)
    s = metrics.axis_stats(err)
    for axis in metrics.AXES:
        assert s[axis]['rms_deg'] < 0.1, (axis, s[axis])  # only the 0.05° noise remains


def _hand_moved(n=1201, seed=0):
    t = np.linspace(0, 12, n)
    rng = np.random.default_rng(seed)
    ph = rng.uniform(0, 2 * np.pi, 3)
    e = np.column_stack([30 * np.sin(0.9 * t + ph[0]), 20 * np.sin(1.3 * t + ph[1]),
                         50 * np.sin(0.5 * t + ph[2])])
    return t, Rotation.from_euler('ZYX', e[:, ::-1], degrees=True)


def test_relative_attitude_in_another_world_with_a_body_rotation():
    t, truth_r = _hand_moved()
    truth = metrics.Series(t, wxyz(truth_r))
    world = Rotation.from_euler('ZYX', [120.0, 10.0, -40.0], degrees=True)
    X = Rotation.from_euler('ZYX', [3.0, -2.0, 1.0], degrees=True)       # R_truth_est
    est = metrics.Series(t[::3] + 1e-4, wxyz(world * truth_r[::3] * X))
    # the absolute comparison sees the other world; the relative attitude does not
    _, err = metrics.attitude_errors(est, truth)
    assert metrics.axis_stats(err)['yaw']['rms_deg'] > 20
    ts, r = metrics.relative_attitude(est, truth, t_min=1.0)
    assert ts[0] >= 1.0 and r.n == len(ts)
    assert r.rms_deg < 0.01 and r.max_deg < 0.02
    block = metrics.relative_block((ts, r))
    assert block['n'] == r.n and set(block) == {'rms_deg', 'max_deg', 'n', 'mount_rpy_deg'}
    np.testing.assert_allclose(block['mount_rpy_deg'], [1.0, -2.0, 3.0], atol=0.01)
    assert metrics.relative_attitude(est, truth, t_min=100.0) is None
    assert metrics.relative_block(None)['n'] == 0


def test_report_relative_attitude_block_summary_and_plot(tmp_path):
    from quad_sim.evaluation.flight_log import FlightLog
    from quad_sim.evaluation.report import evaluate, markdown, plot_relative
    t, truth_r = _hand_moved(601)
    world = Rotation.from_euler('z', 70.0, degrees=True)
    log = FlightLog('tum', truth=metrics.Series(t, wxyz(truth_r)))
    log.estimates['vslam'] = metrics.Series(t[::2], wxyz(world * truth_r[::2]))
    log.estimates['dcm'] = metrics.Series(t, wxyz(truth_r))
    rep = evaluate(log, skip_s=1.5)
    for name in ('vslam', 'dcm'):
        r = rep['estimators'][name]['relative_attitude']
        assert r['rms_deg'] < 0.01 and r['n'] > 100, (name, r)
    assert rep['estimators']['vslam']['vs_truth']['yaw']['rms_deg'] > 60
    md = markdown({'tum': rep})
    assert 'Relative attitude vs truth' in md and '| vslam | 0.00 | 0.00 |' in md
    path = plot_relative(log, rep, tmp_path)
    assert path.name == 'tum_relative_attitude.png' and path.stat().st_size > 10_000
    # without a V-SLAM pose: no relative block, no figure
    del log.estimates['vslam']
    rep = evaluate(log, skip_s=1.5)
    assert 'relative_attitude' not in rep['estimators']['dcm']
    assert 'Relative attitude' not in markdown({'tum': rep})
    assert plot_relative(log, rep, tmp_path) is None
