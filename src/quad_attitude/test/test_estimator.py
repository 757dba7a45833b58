"""DcmEstimator's life cycle without DDS: start-up, stamps, gaps, resets, magnetometer."""
import math

import numpy as np
import pytest
from quad_attitude import dcm
from quad_attitude.estimator import DcmEstimator, EstimatorConfig
from quad_common import rotations

G = 9.80665
MAG_W = np.array([0.0, 2.2e-5, -4.1e-5])     # Earth field in ENU, north = +y [T]
DT = 0.005


def body(rpy):
    r = rotations.euler_to_rotation(*rpy)
    return tuple(r.T @ [0.0, 0.0, G]), tuple(r.T @ MAG_W)


def rpy_deg(state):
    return np.degrees(rotations.rotation_to_euler(dcm.matrix(state)))


def feed(est, t0, n, rpy=(0.0, 0.0, math.pi / 2), mag_every=4, gyro=(0.0, 0.0, 0.0)):
    accel, mag = body(rpy)
    out = []
    for k in range(n):
        t = round(t0 + k * DT, 6)
        if mag_every and k % mag_every == 0:
            est.on_mag(t, mag)
        out.append((t, est.on_imu(t, gyro, accel)))
    return out


def test_startup_averages_then_initialises_with_heading():
    est = DcmEstimator(EstimatorConfig(init_average=0.25))
    out = feed(est, 100.0, 100)
    first = next(k for k, (_, s) in enumerate(out) if s is not None)
    assert out[first][0] == pytest.approx(100.25)     # the first sample at init_average
    assert all(s is not None for _, s in out[first:])
    np.testing.assert_allclose(rpy_deg(out[-1][1]), [0, 0, 90], atol=0.1)
    ev = est.take_events()
    assert [e.text for e in ev] == ['attitude initialised: roll 0.0 pitch 0.0 yaw 90.0 deg']
    assert est.take_events() == []


def test_startup_without_magnetometer_waits_then_yaw_zero():
    est = DcmEstimator(EstimatorConfig(init_average=0.25, init_mag_wait=1.0))
    out = feed(est, 0.0, 300, rpy=(0.1, 0.0, 0.5), mag_every=0)
    first = next(t for t, s in out if s is not None)
    assert first == pytest.approx(1.0)
    texts = [e.text for e in est.take_events()]
    assert 'no /imu/mag sample: initialised with yaw = 0' in texts
    np.testing.assert_allclose(rpy_deg(out[-1][1])[[0, 2]], [math.degrees(0.1), 0.0], atol=0.1)
    # use_mag false: no wait
    est = DcmEstimator(EstimatorConfig(params=dcm.DcmParams(use_mag=False)))
    out = feed(est, 0.0, 100, mag_every=0)
    assert next(t for t, s in out if s is not None) == pytest.approx(0.25)
    assert not [e for e in est.take_events() if 'no /imu/mag' in e.text]


def test_bad_samples_repeated_and_backward_stamps_dropped_once_per_kind():
    est = DcmEstimator()
    feed(est, 10.0, 100)
    est.take_events()
    accel, _ = body((0, 0, math.pi / 2))
    t = 10.495
    assert est.on_imu(t + 0.001, (math.nan, 0, 0), accel) is None
    assert est.on_imu(t + 0.002, (0, 0, 0), (0, math.inf, G)) is None
    assert est.on_imu(t + 0.003, (500.0, 0, 0), accel) is None
    assert est.on_imu(t + 0.004, (0, 0, 0), (0, 0, 1e5)) is None
    assert est.on_imu(t, (1.0, 0, 0), accel) is None               # repeated
    assert est.on_imu(t - 0.05, (1.0, 0, 0), accel) is None        # backwards (< reset_jump)
    assert est.on_imu(t - 0.06, (1.0, 0, 0), accel) is None
    assert not est.on_mag(t, (math.nan, 0, 0)) and not est.on_mag(t, (0, 0, 0))
    assert not est.on_mag(t, (1.0, 0, 0))                          # 1 T: absurd
    assert est.on_imu(t + DT, (0, 0, 0), accel) is not None       # good again
    keys = [e.once for e in est.take_events()]
    assert keys == ['imu:non-finite gyro', 'imu:non-finite accel', 'imu:absurd gyro magnitude',
                    'imu:absurd accel magnitude', 'imu:repeated', 'imu:backwards',
                    'imu:backwards', 'mag:non-finite mag', 'mag:zero mag',
                    'mag:absurd mag magnitude']
    assert est.dropped['imu:backwards'] == 2 and est.resets == 0


def test_samples_without_gyro_are_refused_with_one_warning():
    """An accelerometer-only stream (gyro unknown, REP-145) never starts or moves the
    estimate: with zeros for the gyro the filter would hold a wrong attitude."""
    est = DcmEstimator(EstimatorConfig(params=dcm.DcmParams(use_mag=False)))
    accel, _ = body((0.3, 0.0, 0.0))
    assert all(est.on_imu(round(k * DT, 6), (0.0, 0.0, 0.0), accel, gyro_known=False) is None
               for k in range(200))
    assert est.state is None and est.dropped['imu:no gyro'] == 200
    ev = est.take_events()
    assert {e.once for e in ev} == {'imu:no gyro'}
    assert ev[0].text == ('/imu/data_raw: no gyro in the samples (angular_velocity_covariance[0]'
                          ' = -1): refused, no /imu/data is published for them')
    # once initialised, a sample without gyro changes nothing either
    out = feed(est, 2.0, 100, rpy=(0.3, 0.0, 0.0), mag_every=0)
    state = out[-1][1]
    assert est.on_imu(2.6, (0.0, 0.0, 0.0), body((0.0, 0.0, 0.0))[0], gyro_known=False) is None
    assert est.state is state and est.last_t == out[-1][0]


def test_backward_jump_beyond_reset_jump_reinitialises():
    est = DcmEstimator(EstimatorConfig(reset_jump=1.0))
    feed(est, 50.0, 100, rpy=(0.0, 0.0, 0.0))
    est.take_events()
    out = feed(est, 10.0, 100, rpy=(0.2, 0.0, 0.0))     # time reset: a new start-up
    assert est.resets == 1
    texts = [e.text for e in est.take_events()]
    assert texts[0] == '/imu/data_raw stamp jumped back 40.495 s: time reset, re-initialising ' \
        'the attitude'
    assert any(t.startswith('attitude initialised: roll 11.5') for t in texts), texts
    first = next(t for t, s in out if s is not None)
    assert first == pytest.approx(10.25)
    np.testing.assert_allclose(rpy_deg(out[-1][1])[0], math.degrees(0.2), atol=0.1)


def test_gap_is_not_integrated_and_logged_once_per_episode():
    est = DcmEstimator(EstimatorConfig(max_dt=0.1))
    feed(est, 0.0, 100)
    est.take_events()
    before = est.state
    accel, _ = body((0.0, 0.0, math.pi / 2))
    # 0.5 s gap with a big rate on the first sample after it: not integrated
    s = est.on_imu(0.995, (1.0, 0.0, 0.0), accel)
    assert s is before
    (e,) = est.take_events()
    assert e.text == '/imu/data_raw: gap of 0.500 s > max_dt 0.100 s not integrated; ' \
        'estimate resumes'
    assert est.on_imu(1.2, (0, 0, 0), accel) is before      # a second gap soon: not logged
    assert est.take_events() == []
    assert est.on_imu(1.205, (0, 0, 0), accel) is not before


def test_magnetometer_chosen_by_stamp_not_arrival():
    """A magnetometer sample stamped at or after the IMU sample, or too old, is not used."""
    cfg = EstimatorConfig(mag_timeout=0.5)
    rpy = (0.0, 0.0, math.pi / 2)
    accel, mag = body(rpy)
    a = DcmEstimator(cfg)
    b = DcmEstimator(cfg)
    feed(a, 0.0, 100, rpy=rpy)
    feed(b, 0.0, 100, rpy=rpy)
    # b gets a wrong field stamped like (and after) the IMU sample: must be ignored
    wrong = tuple(rotations.euler_to_rotation(0, 0, 1.0).T @ mag)
    b.on_mag(0.5, wrong)
    b.on_mag(0.6, wrong)
    for est in (a, b):
        s = est.on_imu(0.5, (0, 0, 0), accel)
    assert a.state == b.state
    # no magnetometer for longer than mag_timeout: the yaw correction stops (gyro only)
    est = DcmEstimator(cfg)
    feed(est, 0.0, 100, rpy=rpy)
    t = 0.5
    for k in range(150):        # 0.75 s without /imu/mag, yaw rate 0.1 rad/s
        t = round(t + DT, 6)
        s = est.on_imu(t, (0, 0, 0.1), accel)
    no_mag = rpy_deg(s)[2]
    assert no_mag == pytest.approx(90.0 + math.degrees(0.1 * 0.75), abs=1.0)


def test_startup_counts_a_sample_sent_again_once():
    """Lockstep re-sends an unanswered IMU sample with its stamp: the start-up average must
    be the same as without the repeat (it counted the first sample twice before)."""
    cfg = EstimatorConfig(init_average=0.05, params=dcm.DcmParams(use_mag=False))
    samples = [(round(k * DT, 6), (0.5 * (k == 0), 0.0, G)) for k in range(12)]
    states = []
    for repeat in (False, True):
        est = DcmEstimator(cfg)
        out = None
        for k, (t, acc) in enumerate(samples):
            out = est.on_imu(t, (0.0, 0.0, 0.0), acc) or out
            if repeat and k == 0:
                est.on_imu(t, (0.0, 0.0, 0.0), acc)     # the same sample again
        states.append(rpy_deg(out))
    np.testing.assert_array_equal(states[0], states[1])
    # a real time reset during the start-up restarts the average
    est = DcmEstimator(cfg)
    est.on_imu(5.0, (0.0, 0.0, 0.0), (3.0, 0.0, G))
    for t, acc in samples:
        out = est.on_imu(t, (0.0, 0.0, 0.0), (0.0, 0.0, G)) or out
    np.testing.assert_allclose(rpy_deg(out)[:2], [0.0, 0.0], atol=1e-9)


def test_disturbed_magnetometer_is_named_once_per_episode():
    """A still vehicle: a field 20 % stronger for 2 s is one warning (with its deviation),
    its end one info line; a second episode another pair; a field that stays different for
    MAG_RECOVER_S becomes the reference, said once."""
    est = DcmEstimator()
    accel, mag = body((0.0, 0.0, 0.5))
    strong = tuple(1.2 * c for c in mag)
    t, k = 100.0, 0

    def run(seconds, m):
        nonlocal t, k
        for _ in range(int(round(seconds / DT))):
            t = round(100.0 + k * DT, 6)
            if k % 4 == 0:
                est.on_mag(t, m)
            est.on_imu(t, (0.0, 0.0, 0.0), accel)
            k += 1
        return [e for e in est.take_events() if '/imu/mag' in e.text]

    assert run(5.0, mag) == []                  # start-up: the reference, trusted
    ev = run(2.0, strong)
    assert len(ev) == 1 and ev[0].level == 'warning' and 'magnitude +20.0 %' in ev[0].text
    ev = run(2.0, mag)
    assert len(ev) == 1 and ev[0].level == 'info' and 'trusted' in ev[0].text
    assert len(run(2.0, strong)) == 1 and len(run(2.0, mag)) == 1
    ev = run(dcm.MAG_RECOVER_S + 2.0, strong)
    assert [e.level for e in ev] == ['warning', 'warning'], ev
    assert 'learned again' in ev[1].text
    assert dcm.mag_trust(est.state) > 0.99      # the stronger field is the reference now
