"""Closed loop at core level: quad_sim's gimbal rig + DCM + two-loop PID, lockstep at 200 Hz.

Each IMU sample is estimated and answered with a motor command before the simulation
advances (what sim_node's lockstep does over topics), so the runs are deterministic. Shared by
test_quad_attitude_closed_loop.py and bench/bench_attitude_closed_loop.py.
"""
import numpy as np
from quad_attitude import controller as ctl
from quad_attitude import dcm
from quad_sim.params import MotorParams, VehicleParams
from quad_sim.pilot import Scenario
from quad_sim.simulator import SimConfig, Simulator

# Throttle ramp to hover (1395 us) over 0.5-1.5 s; the flights' own segments follow.
SPIN_UP = {'ch': 3, 'type': 'ramp', 't0': 0.5, 't1': 1.5, 'from': 1000, 'to': 1395}


def fly(gains, motor_tau, segments, t_end, seed=0):
    """Returns (log array [t, true roll, pitch, yaw, ref roll, pitch, yaw] [s, rad],
    gimbal stop hits)."""
    sim = Simulator(VehicleParams(), MotorParams(tau=motor_tau),
                    SimConfig(rig='gimbal', camera_enabled=False, seed=seed),
                    scenario=Scenario({'rc': {'segments': [SPIN_UP] + list(segments)}}))
    p = ctl.ControllerParams(gains=gains)
    est, cst, mag, t_prev = None, ctl.ControllerState(), None, None
    log = []
    while sim.t < t_end:
        if sim.due('mag'):
            mag = sim.mag_sample().tolist()
        if sim.due('imu'):
            gyro, accel = sim.imu_sample()
            t = sim.t
            if est is None:
                est = dcm.initial_state(accel, mag)
            else:
                est = dcm.update(est, gyro.tolist(), accel.tolist(), mag, t - t_prev)
            dt = 0.0 if t_prev is None else t - t_prev
            t_prev = t
            ch = sim.rc_sample()
            ref = ctl.rc_reference(ch, cst.yaw_ref, dt, p)
            cst, out = ctl.step(cst, dcm.euler_zyx(est.r), est.omega, ref, ch[2], dt, p)
            sim.set_command(out.pwm_us, out.armed)
            log.append((t, *sim.quad.euler(), *ref))
        sim.step()
    return np.array(log), sim.quad.stop_hits
