"""ImuSync: controller_node's pairing of raw IMU samples with the DCM estimate of their stamp
(which samples wait, which are stepped when, the gyro bias), without DDS."""
import math

from quad_attitude.imu_sync import BAD, IGNORE, ImuSync, REPEAT, STEP, WAIT

G = (0.0, 0.0, 9.81)
DT_NS = 5_000_000


def raw(sync, k, now=0.0, gyro=(0.1, 0.0, 0.0), accel=G):
    return sync.on_raw(k * DT_NS, k * 0.005, k, gyro, accel, f's{k}', now)


def estimate(sync, k, rate=(0.08, 0.0, 0.0)):
    return sync.on_estimate(k, k * 0.005, (0.0, 0.0, 0.0), rate)


def test_before_the_first_estimate_every_sample_is_stepped_at_once():
    s = ImuSync(0.02, 0.5)
    assert raw(s, 1) == (STEP, ['s1'])


def test_a_sample_waits_for_the_estimate_of_its_stamp():
    s = ImuSync(0.02, 0.5)
    estimate(s, 1)
    assert raw(s, 2) == (WAIT, []) and s.waiting
    assert raw(s, 3) == (WAIT, [])
    assert raw(s, 3) == (IGNORE, [])            # sent again while waiting
    assert estimate(s, 2) == ['s2']             # released by its own stamp's estimate
    assert estimate(s, 3) == ['s3'] and not s.waiting
    s.stepped(3 * DT_NS)
    assert raw(s, 3) == (REPEAT, [])            # the sample stepped last, sent again


def test_no_wait_with_a_stale_estimate_or_an_accelerometer_the_dcm_drops():
    s = ImuSync(0.02, 0.5)
    estimate(s, 1)
    assert raw(s, 1 + 101) == (STEP, ['s102'])  # 0.505 s after the latest estimate
    assert raw(s, 2, accel=(0.0, 0.0, math.nan)) == (STEP, ['s2'])
    assert raw(s, 3, gyro=(math.inf, 0.0, 0.0)) == (BAD, 'non-finite gyro')
    assert ImuSync(0.0, 0.5).on_raw(0, 0.0, 0, (0, 0, 0), G, 'x', 0.0) == (STEP, ['x'])


def test_a_timeout_releases_the_waiting_samples_and_stops_waiting_until_an_estimate():
    s = ImuSync(0.02, 0.5)
    estimate(s, 1)
    raw(s, 2, now=10.0)
    raw(s, 3, now=10.01)
    assert s.on_timer(10.015) == (False, [])
    assert s.on_timer(10.021) == (True, ['s2', 's3']) and s.lost
    assert raw(s, 4, now=10.03) == (STEP, ['s4'])     # no wait while lost
    estimate(s, 4)
    assert not s.lost and raw(s, 5) == (WAIT, [])


def test_a_step_that_waits_releases_the_older_waiting_samples_first():
    s = ImuSync(0.02, 0.5)
    estimate(s, 1)
    raw(s, 2)
    assert raw(s, 3, accel=(0.0, 0.0, 1e6)) == (STEP, ['s2', 's3'])


def test_the_bias_pairs_the_raw_and_the_estimate_of_one_stamp_in_either_order():
    a, b = ImuSync(0.02, 0.5), ImuSync(0.02, 0.5)
    raw(a, 1, gyro=(0.10, 0.02, -0.01))
    estimate(a, 1, rate=(0.07, 0.02, 0.0))
    estimate(b, 1, rate=(0.07, 0.02, 0.0))
    raw(b, 1, gyro=(0.10, 0.02, -0.01))
    for s in (a, b):
        assert all(math.isclose(x, y, abs_tol=1e-15)
                   for x, y in zip(s.bias, (0.03, 0.0, -0.01)))
    estimate(a, 2, rate=(math.nan, 0.0, 0.0))   # a non-finite rate does not change it
    raw(a, 2)
    assert math.isclose(a.bias[0], 0.03)
