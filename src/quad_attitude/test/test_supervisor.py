"""Supervisor rules, one by one, without DDS: stamps, RC, source, vision plausibility."""
import math

import pytest
from quad_attitude import controller as ctl
from quad_attitude.supervisor import (IMU, rc_problem, Stamped, Supervisor, SupervisorConfig,
                                      VISION)
from quad_common.contract import RC_CHANNELS, RC_SOURCE, RC_SWITCH_US, RC_THROTTLE

DT = 0.005
LEVEL = (0.0, 0.0, 0.0)


def channels(throttle=1400, source_us=1000):
    ch = [1500] * RC_CHANNELS
    ch[RC_THROTTLE], ch[RC_SOURCE] = throttle, source_us
    return ch


VISION_CH = channels(source_us=RC_SWITCH_US)     # exactly at the threshold: high


class Flight:
    """Drives a Supervisor at 200 Hz with fresh inputs unless told otherwise."""

    def __init__(self, **cfg):
        self.sup = Supervisor(SupervisorConfig(**cfg))
        self.t = 10.0
        self.rc = self.imu = self.vision = None
        self.armed = False
        self.events = []

    def run(self, seconds, ch=None, imu=LEVEL, vision=None, rc_fresh=True, imu_fresh=True,
            vision_fresh=True):
        d = None
        for _ in range(max(1, int(round(seconds / DT)))):
            self.t = round(self.t + DT, 6)
            if ch is not None and rc_fresh:
                self.rc = Stamped(self.t, ch)
            if imu is not None and imu_fresh:
                self.imu = Stamped(self.t, imu)
            if vision is not None and vision_fresh:
                self.vision = Stamped(self.t, vision)
            d = self.sup.step(self.t, self.rc, self.imu, self.vision, self.armed)
            self.armed = d.armed and d.throttle_us > 1040
            self.events += d.events
        return d

    def texts(self, part):
        return [e.text for e in self.events if part in e.text]


def test_no_rc_disarmed_then_rc_arms():
    f = Flight()
    d = f.run(0.1)
    assert not d.armed and d.rc_failsafe and d.reason == 'no_rc' and d.sticks is None
    assert d.throttle_us == 1000
    assert not f.texts('RC lost')       # never had RC: nothing lost
    d = f.run(0.1, ch=channels())
    assert d.armed and not d.rc_failsafe and d.reason == 'rc'
    assert d.throttle_us == 1400 and d.sticks == channels()
    assert d.source_requested == d.source_active == IMU and d.attitude == LEVEL


def test_source_switch_both_ways_by_channel_5():
    f = Flight()
    f.run(0.1, ch=channels(), vision=(0.01, 0.0, 0.0))
    d = f.run(DT, ch=VISION_CH, vision=(0.01, 0.0, 0.0))
    assert d.source_requested == d.source_active == VISION and d.attitude == (0.01, 0.0, 0.0)
    d = f.run(DT, ch=channels(source_us=RC_SWITCH_US - 1), vision=(0.01, 0.0, 0.0))
    assert d.source_requested == d.source_active == IMU and d.attitude == LEVEL
    # a receiver without channel 5: IMU
    d = f.run(DT, ch=channels()[:4], vision=(0.01, 0.0, 0.0))
    assert d.source_requested == IMU


@pytest.mark.parametrize('source,want', [('imu', IMU), ('vision', VISION)])
def test_source_parameter_overrides_channel_5(source, want):
    f = Flight(source=source)
    d = f.run(0.1, ch=VISION_CH if want == IMU else channels(), vision=LEVEL)
    assert d.source_requested == d.source_active == want


def test_bad_source_refused():
    with pytest.raises(ValueError):
        Supervisor(SupervisorConfig(source='gps'))


def test_stale_vision_falls_back_and_recovers_once_per_episode():
    f = Flight(vision_timeout=0.3)
    d = f.run(0.1, ch=VISION_CH)               # requested, none received
    assert d.source_requested == VISION and d.source_active == IMU and d.vision_stale
    assert f.texts('vision pose stale (none received > 0.3 s)')
    d = f.run(0.1, ch=VISION_CH, vision=LEVEL)
    assert d.source_active == VISION and not d.vision_stale
    assert len(f.texts('vision pose fresh again')) == 1
    f.run(0.3, ch=VISION_CH, vision=LEVEL, vision_fresh=False)
    d = f.run(0.1, ch=VISION_CH, vision=LEVEL, vision_fresh=False)  # 0.4 s old
    assert d.vision_stale and d.source_active == IMU and d.attitude == LEVEL
    assert len(f.texts('vision pose stale')) == 2 and f.texts('vision pose stale (age 0.30')
    # switching to IMU clears the flag without a word; back to vision: a new episode
    d = f.run(0.1, ch=channels())
    assert not d.vision_stale and len(f.texts('vision pose stale')) == 2
    f.run(DT, ch=VISION_CH)
    assert len(f.texts('vision pose stale')) == 3


def test_gross_disagreement_at_once_and_recovery_after_agree_time():
    f = Flight()
    d = f.run(DT, ch=VISION_CH, vision=(math.radians(16), 0.0, 0.0))
    assert d.source_requested == VISION and d.source_active == IMU and not d.vision_stale
    assert f.texts('disagrees with the IMU by 16.0 deg (> 15.0)')
    d = f.run(0.5, ch=VISION_CH, vision=(math.radians(2), 0.0, 0.0))
    assert d.source_active == IMU            # agreeing, but not yet for vision_agree_s
    d = f.run(2 * DT, ch=VISION_CH, vision=(math.radians(2), 0.0, 0.0))
    assert d.source_active == VISION
    assert len(f.texts('agrees with the IMU again')) == 1


def test_sustained_disagreement_onset_hysteresis_and_reset():
    f = Flight()
    off = (0.0, math.radians(-10), 0.0)      # pitch 10 deg off: inside 15, beyond 5
    d = f.run(0.49, ch=VISION_CH, vision=off)
    assert d.source_active == VISION          # not for 0.5 s yet
    d = f.run(0.02, ch=VISION_CH, vision=off)
    assert d.source_active == IMU
    assert f.texts('disagrees with the IMU by 10.0 deg (> 5.0 for 0.5 s)')
    # agreement interrupted: the agree timer starts again
    f.run(0.4, ch=VISION_CH, vision=(0.0, math.radians(-4), 0.0))
    f.run(DT, ch=VISION_CH, vision=off)
    d = f.run(0.4, ch=VISION_CH, vision=(0.0, math.radians(-4), 0.0))
    assert d.source_active == IMU
    d = f.run(0.11, ch=VISION_CH, vision=(0.0, math.radians(-4), 0.0))
    assert d.source_active == VISION
    assert len(f.texts('disagrees')) == 1 and len(f.texts('agrees with the IMU again')) == 1
    # the sustained timer restarts after agreement: 0.3 s apart, agree, 0.3 s apart: kept
    f.run(0.3, ch=VISION_CH, vision=off)
    f.run(DT, ch=VISION_CH, vision=LEVEL)
    d = f.run(0.3, ch=VISION_CH, vision=off)
    assert d.source_active == VISION and len(f.texts('disagrees')) == 1
    # yaw does not count, angles wrap
    d = f.run(1.0, ch=VISION_CH, vision=(2 * math.pi, 0.0, 3.0))
    assert d.source_active == VISION


def test_disagreement_checks_off_and_without_recent_imu():
    f = Flight(vision_max_disagreement_deg=0.0)
    d = f.run(1.0, ch=VISION_CH, vision=(math.radians(40), 0.0, 0.0))
    assert d.source_active == VISION
    f = Flight(vision_sustained_disagreement_deg=0.0)
    d = f.run(1.0, ch=VISION_CH, vision=(math.radians(10), 0.0, 0.0))
    assert d.source_active == VISION
    # IMU attitude older than both timeouts: the disagreement state is kept, not re-judged
    f = Flight()
    f.run(0.1, ch=VISION_CH, vision=LEVEL)
    f.run(0.31, ch=VISION_CH, vision=LEVEL, imu_fresh=False)
    d = f.run(0.5, ch=VISION_CH, vision=(math.radians(40), 0.0, 0.0), imu_fresh=False)
    assert d.source_active == VISION and not f.texts('disagrees')


def test_stale_imu_attitude_stops_the_motors():
    f = Flight(attitude_timeout=0.1)
    f.run(0.1, ch=channels())
    d = f.run(0.1, ch=channels(), imu_fresh=False)      # exactly at the limit: still used
    assert d.armed
    d = f.run(DT, ch=channels(), imu_fresh=False)
    assert not d.armed and d.attitude is None and d.reason == 'no_attitude'
    assert [e.once for e in f.events if 'no recent attitude' in e.text] == ['att:none']
    d = f.run(DT, ch=channels())
    assert d.armed
    # no attitude at all
    f = Flight()
    d = f.run(0.1, ch=channels(), imu=None)
    assert not d.armed and d.reason == 'no_attitude'


def test_vision_attitude_too_old_for_vision_timeout():
    # used vision pose within vision_timeout: fine even when older than attitude_timeout
    f = Flight(vision_timeout=0.3, attitude_timeout=0.1)
    f.run(0.1, ch=VISION_CH, vision=LEVEL)
    d = f.run(0.2, ch=VISION_CH, vision=LEVEL, vision_fresh=False)
    assert d.source_active == VISION and d.armed


def test_rc_loss_failsafe_throttle_and_disarm_timeout_then_recovery():
    f = Flight(rc_timeout=0.5, failsafe_disarm_s=1.0, failsafe_throttle_us=1300.0)
    f.run(0.5, ch=channels(throttle=1600))
    d = f.run(0.5, ch=channels(throttle=1600), rc_fresh=False)   # exactly rc_timeout: ok
    assert not d.rc_failsafe and d.throttle_us == 1600
    d = f.run(DT, ch=channels(throttle=1600), rc_fresh=False)
    assert d.rc_failsafe and d.armed and d.reason == 'failsafe'
    assert d.sticks is None and d.throttle_us == 1300.0
    assert f.texts('RC lost (no /rc/in for > 0.5 s)')
    d = f.run(0.99, ch=channels(throttle=1600), rc_fresh=False)
    assert d.armed and d.reason == 'failsafe'
    d = f.run(0.01, ch=channels(throttle=1600), rc_fresh=False)
    assert not d.armed and d.reason == 'failsafe_disarmed' and d.throttle_us == 1000
    assert len(f.texts('RC lost')) == 1
    # RC back: cleared at once, from the sticks
    d = f.run(DT, ch=channels(throttle=1400))
    assert not d.rc_failsafe and d.armed and d.throttle_us == 1400
    assert len(f.texts('RC back: failsafe cleared')) == 1
    # failsafe throttle never raises a low stick
    f.run(0.1, ch=channels(throttle=1200))
    f.run(0.6, ch=channels(throttle=1200), rc_fresh=False)
    assert f.run(DT, ch=channels(throttle=1200), rc_fresh=False).throttle_us == 1200.0


def test_rc_loss_while_disarmed_keeps_the_motors_stopped():
    f = Flight(rc_timeout=0.5)
    f.run(0.1, ch=channels(throttle=1000))
    d = f.run(0.6, ch=channels(throttle=1000), rc_fresh=False)
    assert d.rc_failsafe and not d.armed and d.reason == 'failsafe_disarmed'


def test_rc_loss_drops_a_vision_request():
    f = Flight(rc_timeout=0.5)
    f.run(0.1, ch=VISION_CH, vision=LEVEL)
    d = f.run(0.6, ch=VISION_CH, vision=LEVEL, rc_fresh=False)
    assert d.rc_failsafe and d.source_requested == IMU


def test_backward_stamp_and_gap_give_zero_dt():
    sup = Supervisor(SupervisorConfig(max_dt=0.1))
    imu, rc = Stamped(1.0, LEVEL), Stamped(1.0, channels())
    assert sup.step(1.0, rc, imu, None, False).dt == 0.0        # first sample
    assert sup.step(1.005, rc, imu, None, False).dt == pytest.approx(0.005)
    d = sup.step(0.955, rc, imu, None, False)                   # 50 ms back
    assert d.dt == 0.0 and d.events[0].once == 'raw:dt'
    assert 'stamp step -0.050 s' in d.events[0].text
    assert sup.last_t == 1.005                                  # newest stamp kept
    assert sup.step(1.010, rc, imu, None, False).dt == pytest.approx(0.005)
    d = sup.step(1.510, rc, Stamped(1.51, LEVEL), None, False)  # 0.5 s gap
    assert d.dt == 0.0 and 'gap of 0.500 s' in d.events[0].text
    # a gap is logged once per episode: not again within GAP_LOG_PERIOD unless twice as long
    d = sup.step(1.710, rc, Stamped(1.71, LEVEL), None, False)
    assert d.dt == 0.0 and not [e for e in d.events if 'gap' in e.text]


def test_gap_log_throttle():
    sup = Supervisor(SupervisorConfig(max_dt=0.1))
    t = 0.0
    sup.step(t, None, None, None, False)
    logged = []
    for gap in (0.5, 0.5, 1.2, 0.5):
        t += gap
        logged.append(any('gap of' in e.text for e in sup.step(t, None, None, None, False)
                          .events))
    assert logged == [True, False, True, False]
    t += 5.0
    assert any('gap of' in e.text for e in sup.step(t, None, None, None, False).events)


@pytest.mark.parametrize('ch,key', [([1500, 1500, 1400], 'rc:short'),
                                    ([1500, 0, 1400, 1500], 'rc:short'),
                                    ([1500, 1500, 2300, 1500], 'rc:range'),
                                    ([700, 1500, 1400, 1500, 1000], 'rc:range')])
def test_rc_problems(ch, key):
    assert rc_problem(ch)[0] == key
    assert rc_problem(channels()) is None and rc_problem(channels()[:4]) is None


def test_supervised_step_flies_the_decision():
    p = ctl.ControllerParams()
    f = Flight()
    d = f.run(0.1, ch=channels(throttle=1400), imu=(0.0, 0.0, 0.3))
    st, out, ref = ctl.supervised_step(ctl.ControllerState(), d, (0, 0, 0), 0.0, p)
    assert out.armed and ref == (0.0, 0.0, 0.0)       # centred sticks
    # failsafe: level, heading held at the previous reference
    d = f.run(0.6, ch=channels(throttle=1400), imu=(0.0, 0.0, 0.3), rc_fresh=False)
    assert d.reason == 'failsafe'
    st, out, ref = ctl.supervised_step(st, d, (0, 0, 0), 0.2, p)
    assert ref == (0.0, 0.0, 0.2) and out.armed
    # no attitude: motors at pwm_min
    d = d._replace(armed=False, attitude=None)
    st, out, ref = ctl.supervised_step(st, d, (0, 0, 0), 0.2, p)
    assert not out.armed and out.pwm_us == (1000,) * 4
