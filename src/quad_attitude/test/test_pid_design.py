"""pid_design reproduces the thesis tables and reports the real step response."""
import json

import numpy as np
import pytest

from quad_attitude import pid_design as pd


def test_design1_poles_and_table33():
    poles = pd.spec_poles(pd.Spec(10.0, 0.75, 5.0))
    np.testing.assert_allclose(sorted(poles.real), [-26.667, -5.333, -5.333], atol=1e-3)
    assert max(poles.imag) == pytest.approx(7.276, abs=2e-3)
    res = pd.design(pd.Spec(10.0, 0.75, 5.0), a_scale=1.05)
    for axis in pd.AXES:
        kp, ki, kd = pd.TABLES['3.3'][axis]
        assert res[axis]['Kp'] == pytest.approx(kp, abs=0.01)
        assert res[axis]['Ki'] == pytest.approx(ki, abs=0.2)
        assert res[axis]['Kd'] == pytest.approx(kd, abs=0.0065)
    # the real overshoot is ~34 %, not the 10 % of the prototype
    assert 32.0 < res['pitch']['overshoot_pct'] < 36.0
    assert 0.78 < res['pitch']['settling_s'] < 0.9


def test_design2_reproduces_table34():
    res = pd.design(pd.Spec(0.0, 1.5, 5.0, damping=3.0), arm=0.221)
    for axis in pd.AXES:
        kp, ki, kd = pd.TABLES['3.4'][axis]
        assert res[axis]['Kp'] == pytest.approx(kp, abs=0.005)
        assert res[axis]['Ki'] == pytest.approx(ki, abs=0.006)
        assert round(res[axis]['Kd'], 2) == pytest.approx(kd, abs=1e-9)


@pytest.mark.parametrize('table,os_lo,os_hi,ts_lo,ts_hi', [
    ('3.3', 32.0, 36.0, 0.78, 0.90),
    ('3.4', 2.3, 3.3, 3.6, 4.2),
])
def test_table_gains_truth(table, os_lo, os_hi, ts_lo, ts_hi):
    for axis in pd.AXES:
        kp, ki, kd = pd.TABLES[table][axis]
        a = pd.plant_gain(axis, a_scale=1.05)
        os_pct, ts, t, y, poles, zero = pd.step_metrics(kp, ki, kd, a)
        assert os_lo < os_pct < os_hi
        assert ts_lo < ts < ts_hi
        assert abs(y[-1] - 1.0) < 1e-3


def test_metrics_of_pure_second_order_match_formula():
    # A third pole far away and a zero cancelling the slow pole: close to the prototype.
    # Check settling/overshoot code on G(s) with Ki -> 0 (zero at 0 cancels a pole at 0).
    os_pct, ts, *_ = pd.step_metrics(kp=5.0, ki=1e-9, kd=0.5, a=20.0)
    # remaining loop: s^2 + 10 s + 50 -> zeta = 0.707 -> 4.3 % overshoot
    assert os_pct == pytest.approx(4.32, abs=0.1)


def test_cli_json_and_plot(tmp_path, capsys):
    png = tmp_path / 'steps.png'
    assert pd.main(['--table', '3.3', '--a-scale', '1.05', '--json', '--plot', str(png)]) == 0
    data = json.loads(capsys.readouterr().out)
    assert set(data) == {'roll', 'pitch', 'yaw'}
    for axis in pd.AXES:
        assert {'Kp', 'Ki', 'Kd', 'overshoot_pct', 'settling_s'} <= set(data[axis])
        assert 32 < data[axis]['overshoot_pct'] < 36
    assert png.stat().st_size > 10000
    assert pd.main(['--overshoot', '0', '--settling', '1.5', '--arm', '0.221']) == 0
    out = capsys.readouterr().out
    assert '4.448' in out and '1.613' in out
    assert pd.main(['--gains', '4.45', '0.65', '1.61', '--a-scale', '1.05', '--json']) == 0
    data = json.loads(capsys.readouterr().out)
    assert 2.3 < data['pitch']['overshoot_pct'] < 3.3
    assert pd.main(['--overshoot', '0', '--damping', '0.5']) == 2
