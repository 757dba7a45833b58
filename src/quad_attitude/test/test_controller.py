"""Controller core: linear model, mixer, motor limits, RC mapping."""
import math

import numpy as np
import pytest
from quad_attitude import controller as ctl
from quad_attitude import pid_design
from scipy import signal

V = ctl.VehicleParams()
BIG = dict(i_limit=1e9, rate_limit=1e9, u_limit=1e9)


def _simulate_axis(gains, a, ref, t_end, dt=0.005, sub=20):
    """Discrete controller at 1/dt on the linear plant angle'' = A u (u held between steps)."""
    n = int(round(t_end / dt))
    ang, rate, integ = 0.0, 0.0, 0.0
    out = np.empty(n)
    h = dt / sub
    for k in range(n):
        out[k] = ang
        u, integ, _ = ctl.axis_step(ref - ang, rate, integ, gains, dt)
        for _ in range(sub):
            rate += a * u * h
            ang += rate * h
    return np.arange(n) * dt, out


@pytest.mark.parametrize('table,axis', [('3.4', 'pitch'), ('3.4', 'yaw'), ('3.3', 'roll')])
def test_axis_matches_linear_model(table, axis):
    kp, ki, kd = pid_design.TABLES[table][axis]
    a = pid_design.plant_gain(axis, a_scale=1.05)
    g = ctl.AxisGains(kp, ki, kd, **BIG)
    ref = 0.1
    t, y = _simulate_axis(g, a, ref, 6.0)
    _, y_ref = signal.step(pid_design.closed_loop(kp, ki, kd, a), T=t)
    err = np.abs(y / ref - y_ref)
    # one sample of delay at 200 Hz against -26.7 rad/s poles: a few percent at most
    assert err.max() < 0.05
    # and the real overshoot of the discrete loop is the one G(s) predicts
    os_model = pid_design.step_metrics(kp, ki, kd, a)[0]
    assert abs((y.max() / ref - 1) * 100 - os_model) < 5.0


def test_axis_step_integrator_limit_and_saturation():
    g = ctl.AxisGains(4.45, 0.65, 1.61, i_limit=0.2, rate_limit=2.0, u_limit=1.0)
    integ = 0.0
    for _ in range(10000):
        u, integ, rc = ctl.axis_step(1.0, 0.0, integ, g, 0.005)
    assert abs(g.ki * integ - 0.2) < 1e-12
    assert rc == 2.0 and u == 1.0
    u, _, _ = ctl.axis_step(-1.0, 5.0, 0.0, g, 0.005)
    assert u == -1.0


def test_wrap_pi():
    assert ctl.wrap_pi(math.radians(350)) == pytest.approx(math.radians(-10))
    assert ctl.wrap_pi(-math.radians(190)) == pytest.approx(math.radians(170))


def test_yaw_error_wraps():
    p = ctl.ControllerParams()
    st = ctl.ControllerState()
    # estimate 179 deg, reference -179 deg: the error is +2 deg, not -358
    _, out = ctl.step(st, (0, 0, math.radians(179)), (0, 0, 0), (0, 0, math.radians(-179)),
                      1400, 0.005, p)
    assert out.error[2] == pytest.approx(math.radians(2))
    assert out.u[2] > 0


def test_mixer_round_trip_and_signs():
    c = float(V.omega_sq(1400))
    u = (0.3, -0.2, 0.05)
    osq = ctl.mix(c, u, V)
    thrust, ur, up, uy = ctl.unmix(osq, V)
    assert thrust == pytest.approx(4 * V.b * c)
    np.testing.assert_allclose((ur, up, uy), u, rtol=1e-9)
    # positive roll u speeds up the left rotor (4) and slows the right (2)
    assert osq[3] > c > osq[1]
    # positive pitch u speeds up the rear rotor (3): nose down in FLU
    assert ctl.mix(c, (0, 0.2, 0), V)[2] > c


def test_pwm_round_trip():
    c = float(V.omega_sq(1400))
    u = (0.3, -0.2, 0.05)
    pwm = ctl.pwm_from_omega_sq(ctl.limit(c, u, V), V)
    assert all(isinstance(x, int) for x in pwm)
    thrust, ur, up, uy = ctl.unmix(V.omega_sq(pwm), V)
    # 1 us of PWM ~ 9.8 rpm ~ 0.012 N of thrust at hover: quantisation only
    np.testing.assert_allclose((ur, up), u[:2], atol=0.03)
    assert uy == pytest.approx(u[2], abs=0.03 * V.d / (V.b * V.arm) * 4)
    assert thrust == pytest.approx(4 * V.b * c, rel=0.01)
    # hover check of the motor map: 1395 us ~ 4250 rpm ~ 2.56 N per rotor
    assert V.b * float(V.omega_sq(1395)) == pytest.approx(2.56, rel=0.02)


def test_saturation_preserves_differential():
    hi = min(float(V.omega_sq(V.pwm_max)), V.rpm_max ** 2)
    lo = float(V.omega_sq(V.pwm_idle))
    u = (1.0, -0.5, 0.02)
    for coll in (hi, lo):          # full and idle throttle: collective shifts, u kept
        osq = ctl.limit(coll, u, V)
        assert osq.max() <= hi + 1e-6 and osq.min() >= lo - 1e-6
        _, ur, up, uy = ctl.unmix(osq, V)
        np.testing.assert_allclose((ur, up, uy), u, rtol=1e-9, atol=1e-12)
    # unlimited mixing would have clipped a rotor and lost roll authority
    raw = np.clip(ctl.mix(hi, u, V), lo, hi)
    assert abs(ctl.unmix(raw, V)[1] - u[0]) > 0.1


def test_saturation_drops_yaw_first_then_scales():
    span = V.rpm_max ** 2 - float(V.omega_sq(V.pwm_idle))
    c = float(V.omega_sq(1500))
    # roll needs 80 % of the range; big yaw on top does not fit -> yaw reduced, roll kept
    u_roll = 0.8 * span * V.b
    osq = ctl.limit(c, (u_roll, 0.0, 20.0), V)
    _, ur, up, uy = ctl.unmix(osq, V)
    assert ur == pytest.approx(u_roll, rel=1e-9)
    assert 0 < uy < 20.0
    assert osq.max() - osq.min() == pytest.approx(span, rel=1e-9)
    # roll + pitch beyond the range: both scaled by the same factor, no yaw
    osq = ctl.limit(c, (2 * span * V.b, span * V.b, 1.0), V)
    _, ur, up, uy = ctl.unmix(osq, V)
    assert ur / up == pytest.approx(2.0, rel=1e-9)
    assert uy == pytest.approx(0.0, abs=1e-9)


def test_rc_reference_and_throttle_cutoff():
    p = ctl.ControllerParams()
    ch = [1500, 1500, 1400, 1500, 1000, 1000]
    assert ctl.rc_reference(ch, 0.0, 0.005, p) == (0.0, 0.0, 0.0)
    r, pi, y = ctl.rc_reference([2000, 1250, 1400, 1750], 0.0, 0.005, p)
    assert r == pytest.approx(math.radians(20))
    assert pi == pytest.approx(math.radians(-10))
    assert y == pytest.approx(math.radians(45))
    pr = ctl.ControllerParams(yaw_mode='rate')
    y = 0.0
    for _ in range(200):            # 1 s at half stick: 45 deg of heading
        y = ctl.rc_reference([1500, 1500, 1400, 1750], y, 0.005, pr)[2]
    assert y == pytest.approx(math.radians(45))
    st = ctl.ControllerState(integral=(0.1, 0.1, 0.1), armed=True)
    st, out = ctl.step(st, (0.1, 0, 0), (0, 0, 0), (0, 0, 0), 1040, 0.005, p)
    assert out.pwm_us == (1000, 1000, 1000, 1000) and not out.armed
    assert st.integral == (0.0, 0.0, 0.0)
    st, out = ctl.step(st, (0.1, 0, 0), (0, 0, 0), (0, 0, 0), 1400, 0.005, p, armed=False)
    assert out.pwm_us == (1000, 1000, 1000, 1000)
    st, out = ctl.step(st, (0.0, 0, 0), (0, 0, 0), (0, 0, 0), 1400, 0.005, p)
    assert out.armed and out.pwm_us == (1400, 1400, 1400, 1400)
    # armed just above the cutoff: rotors held at idle, not stopped
    _, out = ctl.step(st, (0.0, 0, 0), (0, 0, 0), (0, 0, 0), 1041, 0.005, p)
    assert out.pwm_us == (V.pwm_idle,) * 4
