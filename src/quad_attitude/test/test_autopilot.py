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


def _loop(**kw):
    from quad_attitude.parameters import autopilot_config, AUTOPILOT_NODE
    from quad_common.params import defaults
    params, sup, cfg, problems = autopilot_config({**defaults(AUTOPILOT_NODE), **kw})
    assert not problems
    return ap.AutopilotLoop(sup, params, cfg)


def _fly(loop, t0, t1, rc, vision_bias=None, dt=0.01):
    """Steps at 100 Hz from t0 to t1 with RC `rc`, the autopilot level with heading 0 (its
    estimate), vision at 30 Hz = the autopilot's attitude rotated by vision_bias (None: no
    vision). Returns the steps."""
    from quad_attitude.supervisor import Stamped
    steps, t, next_v = [], t0, t0
    while t < t1 - 1e-9:
        loop.rc = Stamped(t, rc)
        if vision_bias is not None and t >= next_v:
            q = rot.mul(rot.IDENTITY, rot.conj(vision_bias))
            loop.on_vision(Stamped(t, tuple(rot.to_euler_rpy(q))))
            next_v += 1 / 30
        steps.append(loop.step(Stamped(t, (0.0, 0.0, 0.0))))
        t += dt
    return steps


RC_VISION = [1500, 1500, 1400, 1500, 1900, 1000]


def test_loop_flies_the_vision_attitude_and_stops_on_shutdown_or_vision_loss():
    loop = _loop(correction_tau=0.1)
    bias = _q(0.5, -0.3, 0.0)            # the autopilot's estimate is off by this
    s = _fly(loop, 0.0, 2.0, RC_VISION, bias)[-1]
    assert s.decision.source_active == 1 and s.target is not None and not s.held
    # holding q_ap = target, the vision attitude is target * delta^-1 = the reference (level)
    flown = rot.mul(s.target, rot.conj(loop.correction.delta))
    assert rot.angle_between(flown, rot.IDENTITY) < math.radians(0.01)
    assert rot.angle_between(loop.correction.delta, bias) < math.radians(0.01)
    assert s.thrust == pytest.approx(0.4)
    # ch 6 high: no target (the link falls back), then targets again
    shut = _fly(loop, 2.0, 2.5, RC_VISION[:5] + [1900], bias)
    assert all(x.target is None and x.held for x in shut)
    assert any('channel 6 high' in e.text for e in shut[0].events)
    again = _fly(loop, 2.5, 3.0, RC_VISION, bias)
    assert again[-1].target is not None
    # vision stops coming: stale after vision_timeout (0.3 s) -> no target (stabilize)
    lost = _fly(loop, 3.0, 4.0, RC_VISION, None)
    assert lost[0].target is not None and lost[-1].target is None and lost[-1].held
    assert any('vision lost' in e.text for x in lost for e in x.events)


def test_loop_imu_source_and_on_vision_loss_imu():
    loop = _loop(on_vision_loss='imu')
    bias = _q(0.5, -0.3, 0.0)
    _fly(loop, 0.0, 1.0, RC_VISION, bias)
    s = _fly(loop, 1.0, 2.0, RC_VISION, None)[-1]      # vision stale: the own attitude
    assert s.decision.source_active == 0 and s.target is not None
    assert rot.angle_between(s.target, rot.IDENTITY) < 1e-9     # the reference itself
    ch5_low = _fly(_loop(), 0.0, 1.0, [1500, 1600, 1400, 1500, 1000, 1000], bias)[-1]
    roll, pitch, _ = rot.to_euler_rpy(ch5_low.target)
    assert ch5_low.decision.source_active == 0 and math.degrees(pitch) == pytest.approx(4.0)
    off = _fly(_loop(), 0.0, 0.5, [1500, 1500, 1000, 1500, 1900, 1000], bias)[-1]
    assert off.thrust == 0.0          # throttle at the bottom: the motors stay stopped


def test_loop_gap_names_the_autopilot_attitude_topic():
    """The loop is stepped by /mavlink/attitude: a gap in it is reported under that name."""
    loop = _loop()
    _fly(loop, 0.0, 0.5, RC_VISION)
    steps = _fly(loop, 2.0, 2.1, RC_VISION)          # 1.5 s without an autopilot attitude
    texts = [e.text for s in steps for e in s.events]
    assert any(t.startswith('/mavlink/attitude: gap of 1.5') for t in texts), texts
    assert not any('/imu/data_raw' in t for t in texts)
