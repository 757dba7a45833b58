"""dcm.update's fast per-sample paths and DcmFilter's compiled step (dcm_kernel) against
the readable reference implementations.

Robust mode: ``update`` vs ``_update_robust`` agree to rounding (1e-12) on every sample, over
logs built to reach every branch (start-up closed by motion and by time, free fall, a zero
accelerometer, clamps of the bias and of the misalignment estimate, dt beyond trust_tau,
magnetometer present / absent, fast rotation) and on the real EuRoC flight.
Thesis mode: ``update`` vs ``_update_thesis``, bit for bit.
"""
import dataclasses
import math
import pathlib
import types

import numpy as np
import pytest

from quad_attitude import dcm, imu_log

G = dcm.G0
MAG_W = np.array([0.0, 2.2e-5, -4.1e-5])   # Earth field, ENU [T]
TOL = 1e-12
EUROC = pathlib.Path(__file__).resolve().parents[3] / '..' / 'shared' / 'data' / \
    'euroc_v101_micro'


def _log(kind, seed=0):
    """(gyro, accel, mag or None per sample, dt) lists of a synthetic log of `kind`."""
    rng = np.random.default_rng(seed)
    n, dt0 = 2400, 0.005
    r = dcm.matrix_from_euler(0.1, -0.15, 0.4)
    # 'stand': x bias beyond integral_limit, so the start-up bias is clamped
    bias = np.array([0.25 if kind == 'stand' else 0.03, -0.02, 0.01])
    gyro, accel, mag, dts = [], [], [], []
    for k in range(n):
        t = k * dt0
        dt = dt0 * (1.0 + 0.2 * rng.uniform(-1, 1))
        if kind == 'stand':         # still 1.2 s (start-up closed by the motion), then rocking
            s = min(1.0, max(0.0, t - 1.2))
            w = s * np.array([0.8 * math.sin(1.1 * t), 0.6 * math.cos(0.7 * t), 0.5])
        elif kind == 'fast':        # still through the start-up, then up to ~30 rad/s
            s = min(1.0, max(0.0, (t - 3.2) / 2.0))
            w = s * 30.0 * np.array([math.sin(0.9 * t), math.cos(0.6 * t), 0.5 * math.sin(t)])
        else:                       # 'flight': thrust-only accelerometer
            w = np.array([0.7 * math.sin(2.0 * t), 0.5 * math.cos(1.3 * t), 0.3])
        th = np.linalg.norm(w) * dt
        if th > 0:
            kx = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]]) / \
                np.linalg.norm(w)
            r = r @ (np.eye(3) + math.sin(th) * kx + (1 - math.cos(th)) * kx @ kx)
        g = w + bias + rng.normal(0, 0.003, 3)
        if kind == 'flight':
            a = np.array([0.0, 0.0, G * (1.0 + 0.1 * math.sin(3.0 * t))]) + \
                rng.normal(0, 0.3, 3)        # rotor vibration
            if 600 <= k < 640:
                a = rng.normal(0, 0.3, 3)    # free fall
            if k in (700, 701):
                a = np.zeros(3)              # no direction at all
            if 900 <= k < 920:
                a = a * 3.0                  # 3 g
        else:
            a = r.T @ [0, 0, G] + rng.normal(0, 0.05, 3)
        m = r.T @ MAG_W + rng.normal(0, 2e-7, 3)
        if kind == 'stand' and 1600 <= k < 2000:
            m = m + [0.3 * np.linalg.norm(MAG_W), 0.0, 0.0]   # a disturbed magnetometer
        gyro.append(g.tolist())
        accel.append(a.tolist())
        mag.append(None if k % 4 else m.tolist())      # 50 Hz magnetometer
        dts.append(dt)
    return gyro, accel, mag, dts


LOGS = {kind: _log(kind) for kind in ('stand', 'flight', 'fast')}

VARIANTS = [
    {},
    {'use_mag': False},
    {'second_order': False},
    {'k_align': 0.0},
    {'startup_time': 0.0},
    {'declination': 0.3, 'kp_yaw': 1.0, 'ki_yaw': 0.2},
    {'trust_tau': 0.004},                         # dt > trust_tau: al = 1
    {'align_limit': 0.002, 'integral_limit': 0.05},   # both clamps bite
    {'align_significance': 0.0},                  # the misalignment applied as estimated
]


def _differences(a, b):
    """Largest difference of the float fields of two states, and whether the rest match.
    Scalars are compared relative to their size above 1: the time and the excitation
    integral align_j (thousands of rad^2/s on the 44 rad/s log) are sums."""
    d = 0.0
    for fa, fb in zip(a, b):
        if isinstance(fa, tuple):
            d = max([d] + [abs(x - y) for x, y in zip(fa, fb)])
        elif isinstance(fa, float):
            d = max(d, abs(fa - fb) / max(1.0, abs(fb)))
    return d, a.still_n == b.still_n and (a.gyro_lp is None) == (b.gyro_lp is None)


class _Update:
    """dcm.update behind DcmFilter's interface."""

    def __init__(self, state, params):
        self.state, self.params = state, params

    def update(self, g, a, m, dt):
        self.state = dcm.update(self.state, g, a, m, dt, self.params)


def _compare(log, params, start=None, runner=_Update):
    """Largest difference of `runner` (the pure fast path, or dcm.DcmFilter) from the
    reference over `log`, and the branches the log reached."""
    gyro, accel, mag, dts = log
    ref = start or dcm.initial_state(accel[0], mag[0], params)
    f = runner(ref, params)
    worst, seen = 0.0, set()
    for g, a, m, dt in zip(gyro, accel, mag, dts):
        open_ = ref.still_n == 0
        f.update(g, a, m, dt)
        fast = f.state
        ref = dcm._update_robust(ref, g, a, m, dt, params)
        d, same = _differences(fast, ref)
        assert same, (fast, ref)
        worst = max(worst, d)
        if max(abs(v) for v in ref.omega_i) == params.integral_limit:
            seen.add('bias clamped')
        if max(abs(v) for v in ref.align) == params.align_limit:
            seen.add('misalignment clamped')
        if open_ and ref.still_n == -1:
            seen.add('closed by motion' if ref.t <= params.startup_time else 'closed by time')
    return worst, seen


@pytest.mark.parametrize('kind', sorted(LOGS))
@pytest.mark.parametrize('variant', VARIANTS, ids=lambda v: ','.join(v) or 'default')
def test_robust_fast_path_equals_reference(kind, variant):
    p = dcm.DcmParams(**variant)
    assert p._fast is not None        # the fast path is the one under test
    worst, seen = _compare(LOGS[kind], p)
    assert worst < TOL, worst
    # the logs reach the branches they are built for
    expected = {'stand': {'closed by motion', 'bias clamped'}, 'fast': {'closed by time'}}
    if p.startup_time > 0.0:
        assert expected.get(kind, set()) <= seen, seen
    if 'align_limit' in variant:
        assert 'misalignment clamped' in seen


def test_compiled_step_copies_the_references_constants():
    """The kernel keeps its own copies of dcm's module constants (numba compiles them in, and
    its cache beside dcm_kernel.py would not see a change in dcm.py): they must agree."""
    from quad_attitude import dcm_kernel as k
    assert (k.STILL_TAU, k.STILL_MIN, k.STILL_BLOCK) == \
        (dcm.STILL_TAU, dcm.STILL_MIN, dcm.STILL_BLOCK)
    assert (k.MAG_REF_MIN, k.MAG_RECOVER_S) == (dcm.MAG_REF_MIN, dcm.MAG_RECOVER_S)
    assert k.INV_MAG_TAU == dcm.INV_MAG_TAU == 1.0 / dcm.MAG_TAU


@pytest.mark.parametrize('kind', sorted(LOGS))
@pytest.mark.parametrize('variant', VARIANTS, ids=lambda v: ','.join(v) or 'default')
def test_compiled_step_equals_reference(kind, variant):
    """DcmFilter's compiled step (dcm_kernel) on the logs and variants of the fast path."""
    p = dcm.DcmParams(**variant)
    assert dcm.DcmFilter(dcm.initial_state((0, 0, 9.8)), p).compiled
    worst, _ = _compare(LOGS[kind], p, runner=dcm.DcmFilter)
    assert worst < TOL, worst


@pytest.mark.parametrize('runner', [_Update, dcm.DcmFilter], ids=['fast', 'compiled'])
def test_robust_fast_path_from_a_given_state(runner):
    """A state with omega_I beyond the limit and a wrong attitude (state_from_matrix)."""
    p = dcm.DcmParams()
    st = dcm.state_from_matrix(dcm.matrix_from_euler(0.4, -0.3, 1.0), omega_i=(0.5, -0.5, 0.1))
    worst, _ = _compare(LOGS['stand'], p, start=st, runner=runner)
    assert worst < TOL, worst


def test_filter_mid_run_state_round_trip():
    """A DcmFilter started from another's state mid start-up (gyro_lp, the block sums set)
    continues exactly as the first."""
    p = dcm.DcmParams()
    gyro, accel, mag, dts = LOGS['stand']
    a = dcm.DcmFilter(dcm.initial_state(accel[0], mag[0], p), p)
    for k in range(100):
        a.update(gyro[k], accel[k], mag[k], dts[k])
    assert a.state.still_n == 0 and a.state.gyro_lp is not None
    b = dcm.DcmFilter(a.state, p)
    for k in range(100, 800):
        a.update(gyro[k], accel[k], mag[k], dts[k])
        b.update(gyro[k], accel[k], mag[k], dts[k])
    assert a.state == b.state and np.array_equal(a.r, b.r)


def test_filter_without_the_kernel_runs_update(monkeypatch):
    """Thesis mode, parameters the fast path cannot take, or no numba: DcmFilter is update."""
    gyro, accel, mag, dts = LOGS['flight']
    monkeypatch.setattr(dcm, 'load_kernel', lambda: None)       # as without numba
    cases = [dcm.DcmParams(), dcm.DcmParams(mode='thesis'), dcm.DcmParams(trust_tau=0.0)]
    for p in cases:
        f = dcm.DcmFilter(dcm.initial_state(accel[0], mag[0], p), p)
        s = f.state
        assert not f.compiled
        for k in range(300):
            f.update(gyro[k], accel[k], mag[k], dts[k])
            s = dcm.update(s, gyro[k], accel[k], mag[k], dts[k], p)
        assert f.state == s and f.r == s.r


@pytest.mark.parametrize('kind', sorted(LOGS))
@pytest.mark.parametrize('variant', [{}, {'second_order': False, 'use_mag': False},
                                     {'accel_lpf_tau': 0.02, 'declination': 0.3}],
                         ids=['default', 'first-order', 'lpf'])
def test_thesis_fast_path_is_bit_identical(kind, variant):
    p = dcm.DcmParams(mode='thesis', **variant)
    assert p._thesis is not None
    gyro, accel, mag, dts = LOGS[kind]
    fast = ref = dcm.initial_state(accel[0], mag[0], p)
    for g, a, m, dt in zip(gyro, accel, mag, dts):
        fast = dcm.update(fast, g, a, m, dt, p)
        ref = dcm._update_thesis(ref, g, a, m, dt, p)
        assert fast == ref


def test_parameters_outside_the_fast_path_run_the_reference():
    gyro, accel, mag, dts = LOGS['stand']
    p = dcm.DcmParams(trust_tau=0.0)       # a zero divisor of the fast path's constants
    assert p._fast is None
    duck = types.SimpleNamespace(**dataclasses.asdict(dcm.DcmParams()))   # not a DcmParams
    for params, reference in ((p, dcm._update_robust), (duck, dcm._update_robust)):
        a = b = dcm.initial_state(accel[0], mag[0])
        for k in range(400):
            a = dcm.update(a, gyro[k], accel[k], mag[k], dts[k], params)
            b = reference(b, gyro[k], accel[k], mag[k], dts[k], params)
        assert a == b
    # replace() derives the constants again
    q = dataclasses.replace(dcm.DcmParams(), mode='thesis')
    assert q._fast is None and q._thesis is not None


@pytest.mark.skipif(not (EUROC / 'mav0').is_dir(), reason='no ../shared/data/euroc_v101_micro')
def test_fast_paths_on_the_real_euroc_flight():
    log = imu_log.read_euroc(EUROC)
    gyro, accel = log.gyro.tolist(), log.accel.tolist()
    dts = np.diff(log.t, prepend=log.t[0] - 0.005).tolist()
    for mode in dcm.MODES:
        p = dcm.DcmParams(use_mag=False, mode=mode)
        ref_update = dcm._update_thesis if mode == 'thesis' else dcm._update_robust
        fast = ref = dcm.initial_state(log.accel[:50].mean(axis=0), None, p)
        f = dcm.DcmFilter(ref, p)
        assert f.compiled == (mode == 'robust')
        worst = 0.0
        for g, a, dt in zip(gyro, accel, dts):
            fast = dcm.update(fast, g, a, None, dt, p)
            f.update(g, a, None, dt)
            ref = ref_update(ref, g, a, None, dt, p)
            if mode == 'thesis':
                assert fast == ref == f.state
            else:
                worst = max(worst, _differences(fast, ref)[0], _differences(f.state, ref)[0])
        assert worst < TOL, worst
