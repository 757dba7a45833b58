"""quad_attitude.autopilot: the vision correction folded into an autopilot's attitude target."""
import math

import numpy as np
import pytest
from quad_attitude import autopilot as ap
from quad_common import rotations as rot


def _q(r, p, y):
    return rot.from_euler_rpy(*np.radians([r, p, y]))


def test_target_makes_the_vision_attitude_the_reference():
    # The autopilot's estimate is off by a bias b (q_ap = q_true * b). Holding q_ap = target,
    # the true (= vision) attitude is target * b^-1, which must equal the reference.
    bias = _q(0.7, -0.5, 1.5)
    ref = np.radians([3.0, -2.0, 40.0])
    corr = ap.VisionCorrection(ap.AutopilotConfig(correction_tau=0.2))
    for k in range(50):
        q_true = _q(1.0 + 0.1 * k, -1.0, 30.0 + k)
        corr.update(0.02 * k, q_true, rot.mul(q_true, bias))
    target = ap.attitude_target(ref, corr.delta)
    flown_true = rot.mul(target, rot.conj(bias))
    assert rot.angle_between(flown_true, rot.from_euler_rpy(*ref)) < 1e-9
    # without the correction the autopilot flies its own (biased) attitude
    plain = ap.attitude_target(ref)
    assert rot.angle_between(rot.mul(plain, rot.conj(bias)), rot.from_euler_rpy(*ref)) == \
        pytest.approx(rot.angle_between(bias, rot.IDENTITY), abs=1e-9)


def test_correction_low_pass_and_rejection():
    cfg = ap.AutopilotConfig(correction_tau=0.5, max_correction_deg=5.0)
    corr = ap.VisionCorrection(cfg)
    q = _q(0, 0, 10)
    assert corr.update(0.0, q, rot.mul(q, _q(1.0, 0, 0)))
    assert rot.angle_between(corr.delta, _q(1.0, 0, 0)) < 1e-12    # first pair: taken as is
    # a step to 2 deg: after one time constant 63 % of the way
    assert corr.update(0.5, q, rot.mul(q, _q(2.0, 0, 0)))
    roll = math.degrees(rot.to_euler_rpy(corr.delta)[0])
    assert roll == pytest.approx(1.0 + (1 - math.exp(-1.0)), abs=1e-6)
    # a difference beyond the limit is not folded in
    before = corr.delta.copy()
    assert not corr.update(1.0, q, rot.mul(q, _q(8.0, 0, 0)))
    assert corr.rejected == 1 and np.allclose(corr.delta, before)
    # a stamp going back restarts from the pair
    assert corr.update(0.2, q, rot.mul(q, _q(-1.0, 0, 0)))
    assert math.degrees(rot.to_euler_rpy(corr.delta)[0]) == pytest.approx(-1.0, abs=1e-9)


def test_history_interpolates_at_the_vision_stamp():
    h = ap.AttitudeHistory()
    for k in range(11):
        h.add(0.01 * k, _q(0, 0, 10.0 * k))      # 1000 deg/s of yaw, 10 ms apart
    q = h.at(0.025, max_gap=0.05)
    assert math.degrees(rot.to_euler_rpy(q)[2]) == pytest.approx(25.0, abs=1e-9)
    assert h.at(0.10, 0.05) is not None
    assert h.at(0.2, 0.05) is None and h.at(-0.1, 0.05) is None
    # a hole in the samples: no pair across it
    h.add(0.5, _q(0, 0, 0))
    assert h.at(0.3, 0.05) is None


def test_thrust_from_throttle():
    assert ap.thrust_target(1500) == pytest.approx(0.5)
    assert ap.thrust_target(900) == 0.0 and ap.thrust_target(2100) == 1.0
