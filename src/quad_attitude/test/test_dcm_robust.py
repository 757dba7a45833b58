"""Unit tests of the robust-mode mechanisms of the DCM core and of the real-flight figures."""
import math
import pathlib

import numpy as np
import pytest

from quad_attitude import dcm, imu_log

G = dcm.G0
ROBUST = dcm.DcmParams(use_mag=False)
THESIS = dcm.DcmParams(use_mag=False, mode='thesis')
EUROC = pathlib.Path(__file__).resolve().parents[3] / '..' / 'shared' / 'data' / \
    'euroc_v101_micro'


def _tilt_deg(r, r_true):
    return math.degrees(math.acos(min(1.0, float(np.dot(r[2], r_true[2])))))


def _const_rate_log(n, dt, rate_fn, r0, bias, accel_fn=None, seed=0, gyro_sd=0.002,
                    acc_sd=0.03):
    rng = np.random.default_rng(seed)
    r = r0.copy()
    rs, gyro, accel = [], [], []
    for k in range(n):
        w = np.asarray(rate_fn(k * dt), dtype=float)
        th = np.linalg.norm(w) * dt
        if th > 0:
            kx = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]]) / \
                np.linalg.norm(w)
            r = r @ (np.eye(3) + math.sin(th) * kx + (1 - math.cos(th)) * kx @ kx)
        rs.append(r.copy())
        gyro.append(w + bias + rng.normal(0, gyro_sd, 3))
        a = r.T @ [0, 0, G] if accel_fn is None else accel_fn(k * dt, r, rng)
        accel.append(a + rng.normal(0, acc_sd, 3))
    return np.array(rs), np.array(gyro), np.array(accel)


def test_startup_bias_is_the_still_average():
    bias = np.array([0.07, -0.02, 0.01])     # 4 deg/s, like the EuRoC ADIS16448
    r0 = dcm.matrix_from_euler(0.1, -0.2, 0.0)
    rs, gyro, accel = _const_rate_log(1000, 0.005, lambda t: (0, 0, 0), r0, bias)
    st = dcm.initial_state(accel[0], None, ROBUST)
    states = []
    for g, a in zip(gyro, accel):
        st = dcm.update(st, g, a, None, 0.005, ROBUST)
        states.append(st)
    # during the start-up the bias is not yet applied; right after it, it is the average
    i_end = int(ROBUST.startup_time / 0.005) + 1
    assert states[i_end - 5].omega_i == (0.0, 0.0, 0.0)
    np.testing.assert_allclose(dcm.gyro_bias(states[i_end + 1]), bias, atol=5e-4)
    assert not states[-1].startup.open
    # the thesis mode has to learn it through the PI loop: after 2 s it is far off
    st = dcm.initial_state(accel[0], None, THESIS)
    for g, a in zip(gyro[:400], accel[:400]):
        st = dcm.update(st, g, a, None, 0.005, THESIS)
    assert np.abs(dcm.gyro_bias(st) - bias).max() > 0.01


def test_startup_average_ends_at_motion_and_leaves_out_its_onset():
    bias = np.array([0.03, 0.02, -0.01])

    def rate(t):     # still for 1 s, then a smooth onset of rotation
        return (0.5 * min(1.0, max(0.0, t - 1.0)) ** 2, 0.0, 0.0)

    r0 = np.eye(3)
    rs, gyro, accel = _const_rate_log(1000, 0.005, rate, r0, bias)
    st = dcm.initial_state(accel[0], None, ROBUST)
    for k, (g, a) in enumerate(zip(gyro, accel)):
        st = dcm.update(st, g, a, None, 0.005, ROBUST)
        if not st.startup.open:
            break
    assert k * 0.005 < ROBUST.startup_time     # closed by the motion, not by the time
    np.testing.assert_allclose(dcm.gyro_bias(st), bias, atol=1.5e-3)


def test_trust_is_high_on_a_stand_and_low_under_vibration():
    r0 = dcm.matrix_from_euler(0.05, 0.1, 0.0)
    n = 2000
    _, gyro, accel = _const_rate_log(n, 0.005, lambda t: (0, 0, 0), r0, np.zeros(3))
    vib = accel + np.random.default_rng(5).normal(0, 1.2, accel.shape)   # rotor vibration
    for acc, lo, hi in ((accel, 0.85, 1.0), (vib, 0.0, 0.05)):
        st = dcm.initial_state(acc[0], None, ROBUST)
        for g, a in zip(gyro, acc):
            st = dcm.update(st, g, a, None, 0.005, ROBUST)
        assert lo <= st.accel_weight <= hi, st.accel_weight


def test_thrust_only_accelerometer_is_distrusted():
    """quad_sim-style free flight: the accelerometer always reads (0, 0, T/m) while the
    vehicle rocks +-8 deg in roll; the robust mode leans on the gyro (after its start-up)."""
    def rate(t):
        return (math.radians(8) * 2 * math.pi / 4 * math.cos(2 * math.pi * (t - 3.5) / 4)
                if t > 3.5 else 0.0, 0.0, 0.0)

    bias = np.array([0.004, -0.003, 0.0])
    rs, gyro, accel = _const_rate_log(8000, 0.005, rate, np.eye(3), bias,
                                      accel_fn=lambda t, r, rng: np.array([0, 0, G]))
    errs = {}
    for name, p in (('robust', ROBUST), ('thesis', THESIS)):
        out, _, _ = dcm.run(gyro, accel, None, 0.005, p)
        e = [_tilt_deg(out[k], rs[k]) for k in range(2000, 8000)]
        errs[name] = math.sqrt(np.mean(np.square(e)))
    assert errs['robust'] < 0.6 * errs['thesis'], errs


def test_absent_magnetometer_keeps_yaw_and_levels():
    r_true = dcm.matrix_from_euler(0.2, -0.1, 0.7)
    rs, gyro, accel = _const_rate_log(3000, 0.005, lambda t: (0, 0, 0), r_true,
                                      np.array([0.01, 0.0, 0.005]))
    st = dcm.state_from_matrix(dcm.matrix_from_euler(0.0, 0.0, 0.7))    # 13 deg off in tilt
    out, bias, _ = dcm.run(gyro, accel, None, 0.005, dcm.DcmParams(), state=st)
    roll, pitch, yaw = dcm.euler_zyx(out[-1])
    assert abs(roll - 0.2) < math.radians(0.5) and abs(pitch + 0.1) < math.radians(0.5)
    # without a magnetometer the heading moves only by the (start-up-removed) gyro bias
    assert abs(yaw - 0.7) < math.radians(0.5)
    np.testing.assert_allclose(bias[-1], [0.01, 0.0, 0.005], atol=1e-3)


def test_accelerometer_misalignment_is_learned_under_rotation():
    """A 1 deg body-fixed accelerometer misalignment on a stand that yaws about a tilted
    axis: the estimate converges to it and the tilt error falls below the misalignment."""
    mis = np.radians([0.8, -0.6, 0.0])
    kx = np.array([[0, -mis[2], mis[1]], [mis[2], 0, -mis[0]], [-mis[1], mis[0], 0]])
    r_mis = np.eye(3) + kx                      # small rotation of the accelerometer axes
    r0 = dcm.matrix_from_euler(0.0, math.radians(20), 0.0)     # EuRoC-like 20 deg pitch
    up_body = r0.T @ [0, 0, 1.0]

    def rate(t):                # yaw back and forth about the world vertical, from 3.5 s
        return up_body * (0.3 * math.sin(0.4 * (t - 3.5)) if t > 3.5 else 0.0)

    rs, gyro, accel = _const_rate_log(24000, 0.005, rate, r0, np.array([0.01, -0.005, 0.0]),
                                      accel_fn=lambda t, r, rng: r_mis @ (r.T @ [0, 0, G]))
    err = {}
    for k_align in (0.0, dcm.DcmParams().k_align):
        p = dcm.DcmParams(use_mag=False, k_align=k_align)
        st = dcm.initial_state(accel[0], None, p)
        tilt = []
        for k, (g, a) in enumerate(zip(gyro, accel)):
            st = dcm.update(st, g, a, None, 0.005, p)
            if k >= 18000:
                tilt.append(_tilt_deg(np.array(st.r).reshape(3, 3), rs[k]))
        err[k_align] = math.sqrt(np.mean(np.square(tilt)))
        if k_align:
            # the tilt-relevant part (perpendicular to up) of the estimate
            d = np.asarray(st.align.delta)
            u = rs[-1].T @ [0, 0, 1.0]
            np.testing.assert_allclose(d - d.dot(u) * u, -(mis - mis.dot(u) * u),
                                       atol=math.radians(0.3))
    assert err[dcm.DcmParams().k_align] < 0.5 * err[0.0], err


def test_misalignment_gain_falls_with_the_excitation():
    """An aligned accelerometer (1 % noise) on a stand rocking about a tilted axis: with the
    gain falling as the trusted excitation J = int w |omega|^2 dt grows, the misalignment
    estimate averages the noise instead of wandering with it (as with a constant gain)."""
    r0 = dcm.matrix_from_euler(0.0, math.radians(20), 0.0)
    up_body = r0.T @ [0, 0, 1.0]

    def rate(t):
        return up_body * (0.3 * math.sin(0.4 * (t - 3.5)) if t > 3.5 else 0.0)

    rs, gyro, accel = _const_rate_log(24000, 0.005, rate, r0, np.array([0.01, -0.005, 0.0]),
                                      acc_sd=0.1)
    wander, j_end = {}, {}
    for half in (0.0, dcm.DcmParams().align_info_half):
        p = dcm.DcmParams(use_mag=False, align_info_half=half)
        st = dcm.initial_state(accel[0], None, p)
        dev, j = [], 0.0
        for k, (g, a) in enumerate(zip(gyro, accel)):
            st = dcm.update(st, g, a, None, 0.005, p)
            if st.t > p.startup_time:
                w = np.asarray(st.omega)
                j += st.accel_weight * float(w @ w) * 0.005
            if k >= 12000:
                u = rs[k].T @ [0, 0, 1.0]
                d = np.asarray(st.align.delta)
                dev.append(np.linalg.norm(d - d.dot(u) * u))
        wander[half] = math.degrees(math.sqrt(np.mean(np.square(dev))))
        j_end[half] = (st.align.excitation, j)
    for half in j_end:     # J as the filter keeps it (the rate taken before its bias update)
        assert math.isclose(*j_end[half], rel_tol=1e-4), j_end
    assert wander[dcm.DcmParams().align_info_half] < 0.5 * wander[0.0], wander


def test_each_measurement_is_compared_with_the_attitude_at_its_own_time():
    """Exact samples (no noise, no bias) of a stand rocking about all three axes, with a
    magnetometer: the robust mode compares sample k with the gyro-propagated attitude at
    k and stays on the truth; the thesis compares it with the attitude at k - 1, one step of
    omega dt behind, and its P gain follows that error."""
    field = np.array([0.0, 2e-5, -4e-5])       # ENU: north +y, down (northern hemisphere)

    def rate(t):
        return (0.5 * math.sin(0.8 * t), 0.3 * math.cos(0.6 * t), 0.4 * math.sin(0.3 * t))

    rs, gyro, accel = _const_rate_log(6000, 0.005, rate, dcm.matrix_from_euler(0.1, 0.2, 0.5),
                                      np.zeros(3), gyro_sd=0.0, acc_sd=0.0)
    mag = np.einsum('kji,j->ki', rs, field)     # R^T m: the field in body axes
    err = {}
    for mode in ('robust', 'thesis'):
        p = dcm.DcmParams(mode=mode)
        r_est, _, _ = dcm.run(gyro, accel, mag, 0.005, p, state=dcm.state_from_matrix(rs[0]))
        ang = [np.linalg.norm(dcm.quat_from_matrix(a.T @ b)[:3]) * 2 for a, b in
               zip(r_est[2000:], rs[2000:])]
        err[mode] = math.degrees(math.sqrt(np.mean(np.square(ang))))
    # one step of the rates above is 0.2-0.4 deg: the thesis error is a fraction of it
    assert err['robust'] < 0.005, err
    assert err['thesis'] > 10 * err['robust'] and err['thesis'] > 0.02, err


def test_misalignment_is_applied_in_proportion_to_its_significance():
    """An aligned accelerometer (1 % noise) on a stand rocking about a tilted axis: the
    misalignment estimate is a noise-driven walk, not large against V (the sum of its
    squared increments), so little of it is applied and the tilt error is that of a filter
    without the estimate; applied as estimated (align_significance 0) its wander adds to
    the tilt error (0.066-0.076 deg vs 0.037-0.043, seeds 0-2). A real 1 deg misalignment
    (the increments add up: delta^2 >> V) is applied: its tilt-relevant part is the truth."""
    r0 = dcm.matrix_from_euler(0.0, math.radians(20), 0.0)
    up_body = r0.T @ [0, 0, 1.0]

    def rate(t):
        return up_body * (0.3 * math.sin(0.4 * (t - 3.5)) if t > 3.5 else 0.0)

    rs, gyro, accel = _const_rate_log(12000, 0.005, rate, r0, np.zeros(3), acc_sd=0.1)
    tilt = {}
    on = dcm.DcmParams().align_significance
    for sig in (0.0, on):
        p = dcm.DcmParams(use_mag=False, align_significance=sig)
        r_est, _, _ = dcm.run(gyro, accel, None, 0.005, p)
        tilt[sig] = math.sqrt(np.mean([_tilt_deg(a, b) ** 2 for a, b in
                                       zip(r_est[2000:], rs[2000:])]))
    p0 = dcm.DcmParams(use_mag=False, k_align=0.0)
    r_est, _, _ = dcm.run(gyro, accel, None, 0.005, p0)
    tilt['off'] = math.sqrt(np.mean([_tilt_deg(a, b) ** 2 for a, b in
                                     zip(r_est[2000:], rs[2000:])]))
    assert tilt[on] < 0.75 * tilt[0.0], tilt
    assert tilt[on] < 1.1 * tilt['off'], tilt

    mis = np.radians([0.8, -0.6, 0.0])
    r_mis = np.eye(3) + np.array([[0, -mis[2], mis[1]], [mis[2], 0, -mis[0]],
                                  [-mis[1], mis[0], 0]])
    rs, gyro, accel = _const_rate_log(12000, 0.005, rate, r0, np.zeros(3), acc_sd=0.1,
                                      accel_fn=lambda t, r, rng: r_mis @ (r.T @ [0, 0, G]))
    _, _, st = dcm.run(gyro, accel, None, 0.005, dcm.DcmParams(use_mag=False))
    app = np.array([dcm._significant(x, v, on) for x, v in zip(st.align.delta, st.align.var)])
    u = rs[-1].T @ [0, 0, 1.0]       # the tilt-relevant part (perpendicular to up)
    np.testing.assert_allclose(app - app.dot(u) * u, -(mis - mis.dot(u) * u),
                               atol=math.radians(0.15))


def test_disturbed_magnetometer_is_not_followed():
    """A stand rocking under the Earth's field; from 10 s to 25 s a body-fixed offset of 30 %
    of the field (a motor current, iron nearby) is added to the magnetometer. The robust
    mode's field reference (start-up magnitude and dip) sees the disturbance and holds the
    yaw on the gyro (the magnetometer trust); with the trust off (mag_error_ref 10) it follows the
    disturbed heading, as the thesis mode does."""
    field = np.array([0.0, 2.1e-5, -4.3e-5])      # ENU: north +y, 64 deg dip

    def rate(t):
        return (0.3 * math.sin(0.8 * t), 0.2 * math.cos(0.5 * t), 0.3 * math.sin(0.3 * t))

    rs, gyro, accel = _const_rate_log(7000, 0.005, rate, dcm.matrix_from_euler(0.1, 0.0, 0.5),
                                      np.zeros(3))
    rng = np.random.default_rng(1)
    mag = np.einsum('kji,j->ki', rs, field) + rng.normal(0, 0.005 * 4.8e-5, (len(rs), 3))
    t = np.arange(len(rs)) * 0.005
    dist = (t >= 10.0) & (t < 25.0)
    mag[dist] += [0.3 * 4.8e-5, 0.0, 0.0]
    yaw = {}
    for name, p in (('default', dcm.DcmParams()), ('off', dcm.DcmParams(mag_error_ref=10.0)),
                    ('thesis', dcm.DcmParams(mode='thesis'))):
        r_est, _, _ = dcm.run(gyro, accel, mag, 0.005, p)
        d = [dcm.euler_zyx(a)[2] - dcm.euler_zyx(b)[2] for a, b in zip(r_est, rs)]
        d = np.degrees((np.array(d) + math.pi) % (2 * math.pi) - math.pi)
        yaw[name] = float(np.abs(d[dist]).max())
    assert yaw['default'] < 1.0, yaw
    assert yaw['off'] > 5.0 and yaw['thesis'] > 5.0, yaw


def test_magnetometer_reference_is_learned_again_after_a_disturbed_start():
    """The start-up next to iron: the field is 30 % off for the first 8 s, so the reference
    is the disturbed field and the heading starts wrong. The true field then stays below
    half trust; after MAG_RECOVER_S of it the reference is learned again from the field as
    it is, and the yaw converges to the truth."""
    field = np.array([0.0, 2.1e-5, -4.3e-5])

    def rate(t):            # still through the start-up, then rocking
        s = min(1.0, max(0.0, t - 3.5))
        return (0.2 * s * math.sin(0.8 * t), 0.15 * s * math.cos(0.5 * t),
                0.2 * s * math.sin(0.3 * t))

    rs, gyro, accel = _const_rate_log(14000, 0.005, rate, dcm.matrix_from_euler(0.0, 0.1, 0.5),
                                      np.zeros(3))
    mag = np.einsum('kji,j->ki', rs, field)
    t = np.arange(len(rs)) * 0.005
    mag[t < 8.0] += [0.3 * 4.8e-5, 0.0, 0.0]
    p = dcm.DcmParams()
    r_est, _, st = dcm.run(gyro, accel, mag, 0.005, p)
    d = [dcm.euler_zyx(a)[2] - dcm.euler_zyx(b)[2] for a, b in zip(r_est, rs)]
    d = np.abs(np.degrees((np.array(d) + math.pi) % (2 * math.pi) - math.pi))
    relearn = 8.0 + dcm.MAG_RECOVER_S
    assert d[(t > 10.0) & (t < relearn - 1.0)].min() > 5.0, d[(t > 10.0) & (t < relearn)].min()
    assert d[t > 65.0].max() < 1.0, d[t > 65.0].max()
    # learned again after the start-up phase: from MAG_REF_MIN samples (the start-up's had 600)
    assert st.mag.n == dcm.MAG_REF_MIN


def test_mode_thesis_ignores_the_robust_parameters():
    rs, gyro, accel = _const_rate_log(400, 0.005, lambda t: (0.3, -0.2, 0.1), np.eye(3),
                                      np.array([0.01, 0, 0]))
    a, _, _ = dcm.run(gyro, accel, None, 0.005, THESIS)
    other = dcm.DcmParams(use_mag=False, mode='thesis', kp_min=3.0, startup_time=0.0,
                          accel_noise=1e-3, ki_rate_band=1e-3)
    b, _, _ = dcm.run(gyro, accel, None, 0.005, other)
    np.testing.assert_array_equal(a, b)


@pytest.mark.skipif(not (EUROC / 'mav0').is_dir(), reason='no ../shared/data/euroc_v101_micro')
def test_euroc_v101_real_flight_tilt():
    """The real EuRoC V1_01 flight (ADIS16448, 145 s, Vicon truth): tilt RMS after 5 s."""
    log = imu_log.read_euroc(EUROC)
    # the rotation to FLU: at rest the accelerometer reads +z up
    a0 = log.accel[:200].mean(axis=0)
    assert a0[2] > 8.5 and abs(np.linalg.norm(a0) - G) < 0.2
    dts = np.diff(log.t, prepend=log.t[0] - 0.005)
    sel = log.t >= log.t[0] + 5.0
    rms = {}
    for name, p in (('robust', ROBUST), ('thesis', THESIS)):
        st = dcm.initial_state(log.accel[:50].mean(axis=0), None, p)   # dcm_node: 0.25 s
        out, _, _ = dcm.run(log.gyro, log.accel, None, dts, p, state=st)
        e = imu_log.tilt_error_deg(out, log.q_true)[sel]
        rms[name] = float(np.sqrt(np.mean(e ** 2)))
    # measured: robust 1.08 deg, thesis 1.94 deg (ahrs Mahony tuned on this log: 1.74 deg)
    assert rms['robust'] < 1.2, rms
    assert rms['thesis'] == pytest.approx(1.94, abs=0.05), rms
