"""Closed loop at core level (test/closed_loop.py): Table 3.4 / 3.3 gains on the gimbal rig."""
import math

from closed_loop import fly
import numpy as np
import pytest
from quad_attitude import controller as ctl


def test_imu_hold_and_yaw_step_table34():
    # Hover on the gimbal with the sim's default 50 ms motor lag and default IMU noise/biases;
    # yaw step of 18 deg at 14 s. The hold window starts after the DCM has learnt the gyro
    # bias and the slow integral mode of the Table 3.4 gains (pole near -0.15) has crept in;
    # what remains is mostly the accelerometer bias, which no IMU-only estimate can see.
    yaw_step = {'ch': 4, 'type': 'step', 't0': 14.0, 'value': 1600}
    log, hits = fly(ctl.TABLE_34, 0.05, [yaw_step], t_end=19.0)
    t = log[:, 0]
    hold = (t > 8.0) & (t < 14.0)
    rms = np.degrees(np.sqrt(np.mean(log[hold, 1:3] ** 2, axis=0)))
    assert np.all(rms < 0.5), rms
    assert hits == 0
    yaw, yaw_ref = np.degrees(log[:, 3]), np.degrees(log[:, 6])
    assert yaw_ref[-1] == pytest.approx(18.0)
    assert np.abs(yaw[hold]).max() < 1.0
    late = t > 18.0
    assert np.all(np.abs(yaw[late] - 18.0) < 1.5), yaw[late]


def test_motor_lag_table33_oscillates_table34_holds():
    step = [{'ch': 1, 'type': 'step', 't0': 3.0, 'value': 1750}]   # +10 deg roll
    res = {}
    for name, gains in (('3.3', ctl.TABLE_33), ('3.4', ctl.TABLE_34)):
        log, hits = fly(gains, 0.08, step, t_end=8.0)
        t, roll = log[:, 0], np.degrees(log[:, 1])
        res[name] = (roll[t > 6.0].std(), abs(roll[-1] - 10.0), hits)
    std33, _, hits33 = res['3.3']
    std34, err34, hits34 = res['3.4']
    assert std33 > 1.0 or hits33 > 0, res       # sustained oscillation / hits the stops
    assert std34 < 0.1 and err34 < 0.5 and hits34 == 0, res
    # without lag both designs are stable
    for gains in (ctl.TABLE_33, ctl.TABLE_34):
        log, hits = fly(gains, 0.0, step, t_end=8.0)
        roll = np.degrees(log[:, 1])
        assert hits == 0 and abs(roll[-1] - 10.0) < 0.6 and roll[log[:, 0] > 6.0].std() < 0.1
    assert math.isfinite(std33)
