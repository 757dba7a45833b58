"""Sensor models, scenario scripts and the tick-clock simulator."""
import math

import numpy as np
import pytest

from quad_common.rotations import (body_to_euler_rates, euler_rates_to_body, from_euler_rpy,
                                   from_rotation, to_euler_rpy, to_rotation)
from quad_sim.params import hover_pwm, MotorParams, VehicleParams
from quad_sim.pilot import HandScript, RcScript, Scenario
from quad_sim.sensors import earth_field_enu, Imu, ImuNoise, isa_pressure, Magnetometer
from quad_sim.simulator import SimConfig, Simulator

VEH, MOT = VehicleParams(), MotorParams()


def test_rotation_round_trips():
    rng = np.random.default_rng(3)
    for _ in range(50):
        rpy = rng.uniform([-3, -1.5, -3], [3, 1.5, 3])
        q = from_euler_rpy(*rpy)
        assert to_euler_rpy(q) == pytest.approx(tuple(rpy), abs=1e-9)
        r = to_rotation(q)
        assert r @ r.T == pytest.approx(np.eye(3), abs=1e-12)
        q2 = from_rotation(r)
        assert abs(abs(np.dot(q2, q)) - 1.0) < 1e-12
        rates = rng.normal(size=3)
        w = euler_rates_to_body(rpy[0], rpy[1], *rates)
        assert body_to_euler_rates(rpy[0], rpy[1], *w) == pytest.approx(tuple(rates))
    # yaw +90 deg turns body x (forward) into world y (north)
    assert to_rotation(from_euler_rpy(0, 0, math.pi / 2)) @ [1, 0, 0] == pytest.approx([0, 1, 0])


def test_imu_noise_statistics_and_seed():
    noise = ImuNoise(gyro_bias_walk=0.0, accel_bias_walk=0.0)
    imu = Imu(noise, 200.0, np.random.default_rng(5))
    g = np.array([imu.sample(np.zeros(3), np.array([0, 0, 9.81]))[0] for _ in range(20000)])
    std = g.std(axis=0)
    assert std == pytest.approx([noise.gyro_noise_density * math.sqrt(200)] * 3, rel=0.04)
    assert g.mean(axis=0) == pytest.approx(imu.gyro_bias, abs=3e-4)
    imu_a = Imu(ImuNoise(), 200.0, np.random.default_rng(9))
    imu_b = Imu(ImuNoise(), 200.0, np.random.default_rng(9))
    for _ in range(10):
        a, b = imu_a.sample(np.ones(3), np.ones(3)), imu_b.sample(np.ones(3), np.ones(3))
        assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])


def test_gyro_bias_random_walk_grows_like_sqrt_time():
    noise = ImuNoise(gyro_bias_init=0.0, gyro_bias_walk=1e-3)
    ends = []
    for seed in range(200):
        imu = Imu(noise, 200.0, np.random.default_rng(seed))
        for _ in range(400):                        # 2 s
            imu.sample(np.zeros(3), np.zeros(3))
        ends.append(imu.gyro_bias)
    assert np.std(ends) == pytest.approx(1e-3 * math.sqrt(2.0), rel=0.1)


def test_magnetometer_and_barometer():
    f = earth_field_enu(48e-6, 60.0, 0.0)
    assert np.linalg.norm(f) == pytest.approx(48e-6)
    assert math.degrees(math.atan2(-f[2], np.hypot(f[0], f[1]))) == pytest.approx(60.0)
    mag = Magnetometer(f, 0.0, np.random.default_rng(0))
    # facing north (yaw +90 deg in ENU) the horizontal field points along body +x
    m = mag.sample(from_euler_rpy(0, 0, math.pi / 2))
    assert m == pytest.approx([f[1], 0, f[2]], abs=1e-15)
    assert isa_pressure(0.0) == pytest.approx(101325.0)
    assert isa_pressure(11.0) - isa_pressure(10.0) == pytest.approx(-12.0, abs=0.2)


def test_rc_script():
    rc = RcScript({'defaults': {3: 1000, 'ch5': 1900},
                   'segments': [
                       {'ch': 3, 'type': 'ramp', 't0': 1.0, 't1': 3.0, 'from': 1000, 'to': 1400},
                       {'ch': 4, 'type': 'step', 't0': 2.0, 'until': 4.0, 'value': 1600},
                       {'ch': 2, 'type': 'sine', 't0': 0.0, 'offset': 1500,
                        'amplitude': 100, 'period': 4.0},
                       {'ch': 2, 'type': 'hold', 't0': 5.0, 'value': 1450}]})
    assert rc.channels(0.0) == [1500, 1500, 1000, 1500, 1900, 1000]
    assert rc.channels(2.0)[2:4] == [1200, 1600]
    assert rc.channels(1.0)[1] == 1600
    assert rc.channels(3.5)[2] == 1400
    assert rc.channels(4.0)[3] == 1500
    assert rc.channels(6.0)[1] == 1450
    with pytest.raises(ValueError):
        RcScript({'segments': [{'ch': 7, 'type': 'step', 'value': 1}]})


def test_hand_trajectory_rates_match_attitude_and_stay_in_limits():
    spec = {'t0': 0.5, 'fade': 1.0,
            'roll': [{'amplitude_deg': 12, 'freq_hz': 0.3},
                     {'amplitude_deg': 6, 'freq_hz': 0.71}],
            'pitch': [{'amplitude_deg': 13, 'freq_hz': 0.4, 'phase_deg': 30}],
            'yaw_rate_deg_s': 20.0}
    hand = HandScript(spec, limit_deg=20.0)
    h = 1e-5
    for t in np.linspace(0.0, 12.0, 97):
        q, w, (r, p, y) = hand.attitude(t)
        assert abs(r) <= math.radians(20) + 1e-12 and abs(p) <= math.radians(20) + 1e-12
        q2 = hand.attitude(t + h)[0]
        # body rate from the quaternion's finite difference: dq = 0.5 q (x) (w, 0)
        dq = (np.array(q2) - np.array(q)) / h
        wq, x, yv, z = q
        m = np.array([[-x, -yv, -z], [wq, -z, yv], [z, wq, -x], [-yv, x, wq]])   # dw dx dy dz
        w_fd = 2 * np.linalg.lstsq(m, dq, rcond=None)[0]
        assert w_fd == pytest.approx(w, abs=1e-4)
    assert hand.attitude(0.2)[2] == pytest.approx((0, 0, 0))
    with pytest.raises(ValueError):
        HandScript({'roll': [{'amplitude_deg': 15, 'freq_hz': 1},
                             {'amplitude_deg': 10, 'freq_hz': 2}]})


def _sim(seed, **kw):
    cfg = SimConfig(seed=seed, camera_enabled=kw.pop('camera', False), **kw)
    return Simulator(VEH, MOT, cfg)


def test_simulator_deterministic_for_a_seed():
    out = []
    for seed in (4, 4, 5):
        sim = _sim(seed, rig='gimbal')
        sim.set_command([1450, 1400, 1380, 1400])
        rec = []
        for _ in range(600):
            if sim.due('imu'):
                rec.append(np.concatenate(sim.imu_sample()))
            sim.step()
        rec.append(sim.ground_truth()[1])
        out.append(np.concatenate(rec))
    assert np.array_equal(out[0], out[1])
    assert not np.array_equal(out[0], out[2])


def test_simulator_clock_and_event_ticks():
    sim = _sim(0, camera=True)
    assert sim.every['imu'] == 6 and sim.every['cam'] == 20
    stamps = []
    for _ in range(1200):
        ft = sim.frame_due()
        if ft is not None:
            stamps.append(sim.tick_ns(ft))
            img = sim.render_frame()
            assert img.shape == (480, 640) and img.dtype == np.uint8
        sim.step()
    assert sim.tick_ns() == 1_000_000_000
    assert len(stamps) == 60 and stamps[1] - stamps[0] in (16_666_666, 16_666_667)


def test_simulator_hover_free_and_gimbal_accel():
    sim = _sim(1, rig='free', initial_position=(0, 0, 1.0))
    h = hover_pwm(VEH, MOT)
    sim.quad.rpm = [float(9.829 * h - 9463)] * 4
    sim.set_command([h] * 4)
    for _ in range(1200):
        sim.step()
    assert sim.quad.p[2] == pytest.approx(1.0, abs=1e-6)
    sim = _sim(1, rig='gimbal')
    acc = np.mean([sim.imu_sample()[1] for _ in range(400)], axis=0)
    assert acc == pytest.approx([0, 0, 9.81], abs=0.2)     # bias (std 0.05) + noise


def test_simulator_hand_drives_the_attitude():
    spec = {'hand': {'t0': 0.0, 'fade': 0.5, 'pitch': [{'amplitude_deg': 10, 'freq_hz': 0.5}]}}
    sim = Simulator(VEH, MOT, SimConfig(camera_enabled=False, rig='gimbal'),
                    scenario=Scenario(spec))
    sim.set_command([1800, 1000, 1000, 1000])      # ignored while the hand holds the vehicle
    for _ in range(1800):
        sim.step()
    _, q, _, w = sim.ground_truth()
    expected = HandScript(spec['hand']).attitude(1.5)
    assert to_euler_rpy(q) == pytest.approx(expected[2], abs=1e-12)
    assert w == pytest.approx(expected[1], abs=1e-12)
