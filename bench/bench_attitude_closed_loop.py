#!/usr/bin/env python3
"""Closed-loop study on quad_sim's gimbal rig: Table 3.3 vs Table 3.4 gains against motor lag.

quad_sim's core (nonlinear rigid body, Table 3.1 motor map, first-order motor lag tau, default
IMU noise and biases) is flown in lockstep at 200 Hz by quad_attitude's DCM + two-loop PID.
For each motor time constant and gain table: a +10 deg roll stick step (1750 us) at 3 s from
hover; reported are the real overshoot and 2 % settling of the step (relative to the change
reached; 'inf' = never settles within the run), the oscillation left in
the last 2 s, hard-stop hits of the +-20 deg gimbal, and the level-hold RMS before the step.
The linear model's prediction (pid_design, A = l/I) is printed alongside.

Run:  python bench/bench_attitude_closed_loop.py
Writes out/bench/bench_attitude_closed_loop.json.
"""
import json
import math
import pathlib
import sys
import time

import numpy as np
from quad_attitude import controller as ctl
from quad_attitude import pid_design

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'test'))  # closed_loop.py, shared with the closed-loop test
TAUS = (0.0, 0.02, 0.05, 0.065, 0.08, 0.1)
STEP_T, STEP_DEG, T_END = 8.0, 10.0, 14.0


def fly(gains, tau, seed=0):
    import closed_loop
    return closed_loop.fly(gains, tau, [{'ch': 1, 'type': 'step', 't0': STEP_T, 'value': 1750}],
                           T_END, seed)


def metrics(log, hits):
    t = log[:, 0]
    roll, pitch = np.degrees(log[:, 1]), np.degrees(log[:, 2])
    hold = (t > 4.0) & (t < STEP_T)
    after = t >= STEP_T
    r0 = roll[hold].mean()
    final = roll[t > T_END - 1.0].mean()
    # response normalised by the change actually reached (the DCM's accelerometer-bias offset
    # shifts the final angle by a few tenths of a degree)
    y = (roll[after] - r0) / (final - r0)
    outside = np.nonzero(np.abs(y - 1.0) > 0.02)[0]
    settle = (t[after][min(outside[-1] + 1, len(y) - 1)] - STEP_T) if len(outside) else 0.0
    if len(outside) and outside[-1] == len(y) - 1:
        settle = math.inf
    return {'overshoot_pct': float(max(0.0, (y.max() - 1.0) * 100.0)),
            'final_deg': float(final),
            'settling_s': float(settle),
            'osc_std_last2s_deg': float(roll[t > T_END - 2.0].std()),
            'stop_hits': int(hits),
            'hold_rms_deg': float(np.sqrt(np.mean(roll[hold] ** 2 + pitch[hold] ** 2) / 2.0))}


def main():
    t0 = time.time()
    rows = []
    print(f'roll step {STEP_DEG:g} deg on the gimbal, DCM feedback, lockstep 200 Hz')
    print(f'{"gains":6} {"tau s":>6} {"overshoot %":>11} {"settle s":>9} {"final":>6} '
          f'{"osc std":>8} {"stop hits":>9} {"hold rms":>8}   linear model (tau 0): '
          'overshoot %, settle s')
    for table, gains in (('3.3', ctl.TABLE_33), ('3.4', ctl.TABLE_34)):
        kp, ki, kd = pid_design.TABLES[table]['roll']
        os_lin, ts_lin, *_ = pid_design.step_metrics(kp, ki, kd, pid_design.plant_gain('roll'))
        for tau in TAUS:
            m = metrics(*fly(gains, tau))
            rows.append({'gains': table, 'motor_tau_s': tau, **m,
                         'linear_overshoot_pct': os_lin, 'linear_settling_s': ts_lin})
            print(f'{table:6} {tau:6.3f} {m["overshoot_pct"]:11.1f} {m["settling_s"]:9.2f} '
                  f'{m["final_deg"]:6.2f} {m["osc_std_last2s_deg"]:8.3f} {m["stop_hits"]:9d} '
                  f'{m["hold_rms_deg"]:8.3f}   {os_lin:.1f}, {ts_lin:.2f}')
    path = ROOT / 'out' / 'bench' / 'bench_attitude_closed_loop.json'
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({'step_deg': STEP_DEG, 'rows': rows}, indent=2))
    print(f'wrote {path} ({time.time() - t0:.0f} s)')


if __name__ == '__main__':
    main()
