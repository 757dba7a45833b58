"""Closed loop at core level: quad_sim's gimbal rig + DCM + supervisor + two-loop PID,
lockstep at 200 Hz.

Each IMU sample is estimated and answered with a motor command before the simulation
advances (what sim_node's lockstep does over topics), so the runs are deterministic. The
command goes through the same quad_attitude.supervisor.Supervisor as controller_node's (RC
and attitude stamped with the sample: fresh, source IMU). Shared by
test_quad_attitude_closed_loop.py and bench/bench_attitude_closed_loop.py.
"""
import numpy as np
from quad_attitude import controller as ctl
from quad_attitude import dcm
from quad_attitude.supervisor import Stamped, Supervisor, SupervisorConfig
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
    sup = Supervisor(SupervisorConfig(source='imu', pwm_min=p.vehicle.pwm_min))
    est, cst, mag, t_prev, ref = None, ctl.ControllerState(), None, None, (0.0, 0.0, 0.0)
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
            t_prev = t
            d = sup.step(t, Stamped(t, sim.rc_sample()), Stamped(t, dcm.euler_zyx(est.r)),
                         None, cst.armed)
            assert d.armed, d       # fresh RC and attitude: the supervisor lets it fly
            cst, out, ref = ctl.supervised_step(cst, d, est.omega, ref[2], p)
            sim.set_command(out.pwm_us, out.armed)
            log.append((t, *sim.quad.euler(), *ref))
        sim.step()
    return np.array(log), sim.quad.stop_hits
