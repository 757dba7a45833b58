#!/usr/bin/env python3
"""Attitude-estimator benchmark: quad_attitude's DCM vs ahrs Mahony, ahrs Madgwick, imufusion.

IMU logs come from quad_sim's core (same noise models as sim_node, seeded):

* rig: the three-axis gimbal with the pivot at the CG, attitude moved by the scripted hand
  (roll/pitch sinusoids within the +-20 deg stops, a yaw sweep). The accelerometer sees
  gravity only: R^T (0, 0, g).
* rigc: the same with a calibrated accelerometer (initial bias std 0.01 instead of 0.05 m/s^2).
  On 'rig' every filter sits on the floor set by the accelerometer bias (a tilt error of
  b/g, which the magnetometer turns into a heading error of tan(inclination) times it).
* free: free flight, flown by quad_attitude's controller on the true attitude (so the log does
  not depend on any filter under test) with roll/pitch stick sines and yaw steps. The
  accelerometer sees only rotor thrust along body z: (0, 0, T/m).

Every filter gets the same samples (gyro rad/s, accel, magnetometer held between its 50 Hz
samples) in its own units and frame, and its output is converted to ENU/FLU:
ahrs Mahony's reference field lies along +y (ENU); ahrs Madgwick's along +x with z up (NWU);
imufusion is run with CONVENTION_ENU (gyro in deg/s, accel in g). The conversions are checked
at start-up on a static log facing north (yaw must come out +90 deg).

"Tuned" gains are chosen by a grid search on separate rig and rigc logs (other seeds) and
evaluated on the test logs; the same search is done for every filter, ours included.

Start and scores: the convention of quad_attitude.imu_log, shared with bench_attitude_real.py
(so a log gets the same figure in both): every filter starts from the attitude of the mean
accelerometer and magnetometer of the first 0.25 s (imu_log.initial_state, as dcm_node's
init_average) and runs over all samples from the first; imu_log.score rates it after the first
5 s: RMS ZYX Euler errors against ground truth, "total" = sqrt(roll^2 + pitch^2 + yaw^2) of
the RMS values, and the tilt (angle between estimated and true world-up) RMS and maximum.
Throughput is samples per second of the per-sample update loop (inputs prepared beforehand,
not timed): per log in the table, and best of 5 interleaved rounds on 20 s of a rig log
(the figure to compare, the machine is shared) with its ratios to each peer.

Run:  python bench/bench_attitude.py [--duration 60] [--quick]
Writes out/bench/bench_attitude.json.
"""
import argparse
import inspect
import json
import math
import pathlib
import time

from ahrs.filters import Madgwick, Mahony
import imufusion
import numpy as np
from quad_attitude import controller as ctl
from quad_attitude import dcm, imu_log
from quad_common import rotations as rot
from quad_sim.dynamics import Quadrotor
from quad_sim.params import MotorParams, VehicleParams
from quad_sim.pilot import Scenario
from quad_sim.sensors import ImuNoise
from quad_sim.simulator import SimConfig, Simulator

# quad_sim's state quaternion: x, y, z, w before the quad_common refactor, w, x, y, z after;
# the logs here always hold x, y, z, w.
SIM_WXYZ = tuple(inspect.signature(Quadrotor.reset).parameters['q'].default) == \
    (1.0, 0.0, 0.0, 0.0)


def sim_q_xyzw(q):
    """quad_sim's state quaternion as (x, y, z, w)."""
    return np.array([q[1], q[2], q[3], q[0]]) if SIM_WXYZ else np.array(q, dtype=float)


def quat_to_euler(q):
    """(roll, pitch, yaw) ZYX [rad] of an (x, y, z, w) quaternion."""
    return dcm.euler_zyx(dcm.matrix_from_quat(q))


ROOT = pathlib.Path(__file__).resolve().parents[1]
SKIP_S = imu_log.SKIP_S
CAL_ACCEL_BIAS = 0.01    # 'rigc' log: accelerometer bias after calibration, std per axis [m/s^2]


# -- logs ---------------------------------------------------------------------------------

def _collect(sim, t_end, on_imu=None):
    t, gyro, accel, mag, q_true = [], [], [], [], []
    m = None
    while sim.t < t_end:
        if sim.due('mag'):
            m = sim.mag_sample() * 1e6           # [uT]
        if sim.due('imu'):
            g, a = sim.imu_sample()
            if m is None:
                m = sim.mag_sample() * 1e6
            t.append(sim.t)
            gyro.append(g)
            accel.append(a)
            mag.append(m)
            q_true.append(sim_q_xyzw(sim.quad.q))
            if on_imu is not None:
                on_imu(sim)
        sim.step()
    return {'t': np.array(t), 'gyro': np.array(gyro), 'accel': np.array(accel),
            'mag': np.array(mag), 'q_true': np.array(q_true)}


def rig_log(duration, seed, accel_bias=None):
    hand = {'t0': 0.5, 'fade': 1.0,
            'roll': [{'amplitude_deg': 9, 'freq_hz': 0.23}, {'amplitude_deg': 4, 'freq_hz': 0.71}],
            'pitch': [{'amplitude_deg': 8, 'freq_hz': 0.17},
                      {'amplitude_deg': 5, 'freq_hz': 0.53, 'phase_deg': 0}],
            'yaw': [{'amplitude_deg': 40, 'freq_hz': 0.05}],
            'yaw_rate_deg_s': 8.0}
    noise = ImuNoise() if accel_bias is None else ImuNoise(accel_bias_init=accel_bias)
    sim = Simulator(VehicleParams(), MotorParams(),
                    SimConfig(rig='gimbal', camera_enabled=False, seed=seed),
                    imu_noise=noise, scenario=Scenario({'hand': hand}))
    return _collect(sim, duration)


def free_log(duration, seed):
    segs = [{'ch': 3, 'type': 'hold', 't0': 0.0, 'value': 1397},
            {'ch': 1, 'type': 'sine', 't0': 2.0, 'offset': 1500, 'amplitude': 200, 'period': 4.0},
            {'ch': 2, 'type': 'sine', 't0': 3.0, 'offset': 1500, 'amplitude': 150,
             'period': 5.3},
            {'ch': 4, 'type': 'step', 't0': 10.0, 'until': 20.0, 'value': 1700},
            {'ch': 4, 'type': 'step', 't0': 20.0, 'until': 30.0, 'value': 1350}]
    sim = Simulator(VehicleParams(), MotorParams(),
                    SimConfig(rig='free', camera_enabled=False, seed=seed,
                              initial_position=(0.0, 0.0, 200.0)),
                    scenario=Scenario({'rc': {'segments': segs}}))
    p = ctl.ControllerParams()
    st = {'c': ctl.ControllerState()}

    def control(s):
        ch = s.rc_sample()
        ref = ctl.rc_reference(ch, st['c'].yaw_ref, 0.005, p)
        st['c'], out = ctl.step(st['c'], quat_to_euler(sim_q_xyzw(s.quad.q)), s.quad.w, ref,
                                ch[2], 0.005, p)
        s.set_command(out.pwm_us, out.armed)

    log = _collect(sim, duration, control)
    log['min_z'] = float(sim.quad.p[2])
    return log


def static_north_log(duration=15.0, seed=3):
    sim = Simulator(VehicleParams(), MotorParams(),
                    SimConfig(rig='gimbal', camera_enabled=False, seed=seed,
                              initial_rpy_deg=(5.0, -4.0, 90.0)))
    return _collect(sim, duration)


# -- frames -------------------------------------------------------------------------------

def qmul_xyzw(a, b):
    """Hamilton product of (x, y, z, w) quaternions (the peers' and dcm's order)."""
    return rot.to_xyzw(rot.mul(rot.from_xyzw(a), rot.from_xyzw(b)))


Q_NWU_TO_ENU = np.array([0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4)])  # Rz(+90)
Q_ENU_TO_NWU = Q_NWU_TO_ENU * [-1, -1, -1, 1]


def as_imu_log(log, name='log'):
    """A log of this script (dict) as a quad_attitude.imu_log.ImuLog."""
    return imu_log.ImuLog(name, log['t'], log['gyro'], log['accel'], log['mag'],
                          log['q_true'])


def _initial_q(log):
    """The common initial attitude (imu_log.initial_state), x, y, z, w."""
    return dcm.quat_from_matrix(dcm.matrix(imu_log.initial_state(as_imu_log(log))))


# -- filters (each returns N x 4 quaternions x, y, z, w of base_link in ENU, seconds) -----

def run_dcm(log, params):
    # the loop of bench_attitude_real (which imports this module: imported here)
    from bench_attitude_real import run_dcm as run_dcm_log
    r, el = run_dcm_log(as_imu_log(log), params)
    return np.array([dcm.quat_from_matrix(x) for x in r]), el


def run_mahony(log, params):
    f = Mahony(frequency=200.0, **params)
    q = rot.from_xyzw(_initial_q(log))    # ahrs Mahony works in ENU (field reference +y)
    g, a, m = list(log['gyro']), list(log['accel']), list(log['mag'])
    n = len(g)
    out = np.empty((n, 4))
    t0 = time.perf_counter()
    for k in range(n):
        q = f.updateMARG(q, g[k], a[k], m[k], dt=0.005)
        out[k] = q
    el = time.perf_counter() - t0
    return np.array([rot.to_xyzw(x) for x in out]), el


def run_madgwick(log, params):
    f = Madgwick(frequency=200.0, **params)
    q = rot.from_xyzw(qmul_xyzw(Q_ENU_TO_NWU, _initial_q(log)))   # ahrs Madgwick works in NWU
    g, a, m = list(log['gyro']), list(log['accel']), list(log['mag'])
    n = len(g)
    out = np.empty((n, 4))
    t0 = time.perf_counter()
    for k in range(n):
        q = f.updateMARG(q, g[k], a[k], m[k], dt=0.005)
        out[k] = q
    el = time.perf_counter() - t0
    return np.array([qmul_xyzw(Q_NWU_TO_ENU, rot.to_xyzw(x)) for x in out]), el


def run_imufusion(log, params):
    ahrs = imufusion.Ahrs()
    # (imufusion 1.3.3 ignores AhrsSettings constructor arguments: set the attributes)
    settings = imufusion.AhrsSettings()
    settings.sample_rate = 200.0
    settings.convention = imufusion.CONVENTION_ENU
    for k, v in params.items():
        setattr(settings, k, v)
    ahrs.set_settings(settings)
    ahrs.set_sample_period(0.005)
    g = list(np.degrees(log['gyro']))
    a = list(log['accel'] / 9.81)
    m = list(log['mag'])
    n = len(g)
    out = np.empty((n, 4))
    t0 = time.perf_counter()
    for k in range(n):
        ahrs.update(g[k], a[k], m[k])
        out[k] = ahrs.get_quaternion()
    el = time.perf_counter() - t0
    return np.array([rot.to_xyzw(x) for x in out]), el


FILTERS = {
    'dcm (ours)': (run_dcm, lambda **kw: dcm.DcmParams(**kw), {}),
    'ahrs.Mahony': (run_mahony, dict, {}),
    'ahrs.Madgwick': (run_madgwick, dict, {}),
    'imufusion': (run_imufusion, dict, {}),
}

GRIDS = {
    'dcm (ours)': [dict(kp_rp=kp, ki_rp=ki, kp_yaw=ky, ki_yaw=kiy)
                   for kp in (0.5, 1.0, 2.0) for ki in (0.05, 0.2, 0.5)
                   for ky in (0.3, 1.0) for kiy in (0.02, 0.2)],
    'ahrs.Mahony': [dict(k_P=kp, k_I=ki) for kp in (0.1, 0.3, 1.0, 2.0)
                    for ki in (0.001, 0.05, 0.1, 0.3)],
    'ahrs.Madgwick': [dict(gain=gn)
                      for gn in (0.002, 0.005, 0.01, 0.02, 0.033, 0.05, 0.1, 0.3)],
    'imufusion': [dict(gain=gn, acceleration_rejection=ar, magnetic_rejection=ar)
                  for gn in (0.02, 0.05, 0.1, 0.25, 0.5, 1.0) for ar in (0.0, 10.0)],
}
QUICK_GRIDS = {
    'dcm (ours)': [dict(kp_rp=kp, ki_rp=0.1, kp_yaw=ky, ki_yaw=0.1)
                   for kp in (0.3, 1.0) for ky in (0.3, 1.0)],
    'ahrs.Mahony': [dict(k_P=kp, k_I=0.05) for kp in (0.3, 1.0)],
    'ahrs.Madgwick': [dict(gain=gn) for gn in (0.01, 0.033)],
    'imufusion': [dict(gain=gn) for gn in (0.1, 0.5)],
}


# -- metrics ------------------------------------------------------------------------------

def errors(log, q_est):
    """imu_log.score of x, y, z, w estimates: Euler RMS, total, tilt RMS / max after 5 s."""
    return imu_log.score(as_imu_log(log), imu_log.quat_to_rot(q_est))


def run(name, log, params):
    fn, make, _ = FILTERS[name]
    q, el = fn(log, make(**params))
    res = errors(log, q)
    res['samples_per_s'] = len(log['t']) / el
    return res


def run_many(name, logs, params):
    """Mean of the per-log metrics over several logs (seeds)."""
    rs = [run(name, log, params) for log in logs]
    return {k: float(np.mean([r[k] for r in rs])) for k in rs[0]}


def best_rates(runners, n, rounds=5):
    """Samples/s of each runner (name -> callable returning the seconds of its per-sample loop
    over n samples): the best of `rounds` rounds, the runners interleaved round by round (the
    machine is shared: the best round is the least disturbed one, and load hits all alike)."""
    best = {}
    for _ in range(rounds):
        for name, fn in runners.items():
            best[name] = max(best.get(name, 0.0), n / fn())
    return best


def print_rates(rates, peers):
    """One line per runner: samples/s and its ratio to each of `peers` (names in rates)."""
    head = ''.join(f' {"x " + p:>22}' for p in peers)
    print(f'  {"filter":24} {"samples/s":>10}{head}')
    for name, v in rates.items():
        print(f'  {name:24} {v:10.0f}' + ''.join(f' {v / rates[p]:22.1f}' for p in peers))


SPEED_PEERS = ('ahrs.Mahony', 'ahrs.Madgwick', 'imufusion')


def speed(log, rounds=5):
    """best_rates of our default (robust), our thesis mode and the peers' defaults on log."""
    runners = {'dcm robust (default)': lambda: run_dcm(log, dcm.DcmParams())[1],
               'dcm thesis mode': lambda: run_dcm(log, dcm.DcmParams(mode='thesis'))[1]}
    for name in SPEED_PEERS:
        fn, make, _ = FILTERS[name]
        runners[name] = (lambda fn=fn, make=make: fn(log, make())[1])
    return best_rates(runners, len(log['t']), rounds)


def frame_check():
    log = static_north_log()
    out = {}
    for name in FILTERS:
        r = run(name, log, {})
        q = FILTERS[name][0](log, FILTERS[name][1]())[0]
        yaw = math.degrees(quat_to_euler(q[-1])[2])
        out[name] = yaw
        if abs(yaw - 90.0) > 3.0 or r['total_deg'] > 5.0:
            raise RuntimeError(f'frame conversion of {name} is wrong: final yaw {yaw:.1f} deg '
                               f'(truth 90), errors {r}')
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--duration', type=float, default=60.0, help='log length [s]')
    ap.add_argument('--quick', action='store_true', help='small tuning grids')
    ap.add_argument('--seeds', type=int, default=3, help='test logs (seeds) per kind')
    args = ap.parse_args()
    t_start = time.time()
    yaws = frame_check()
    print('frame check (static, facing north, truth yaw 90 deg): '
          + ', '.join(f'{k} {v:.2f}' for k, v in yaws.items()))
    td = min(args.duration, 30.0)
    tune = [rig_log(td, seed=s) for s in (11, 12)] + \
        [rig_log(td, seed=s, accel_bias=CAL_ACCEL_BIAS) for s in (11, 12)]
    seeds = list(range(args.seeds))
    logs = {'rig': [rig_log(args.duration, seed=s) for s in seeds],
            'rigc': [rig_log(args.duration, seed=s, accel_bias=CAL_ACCEL_BIAS) for s in seeds],
            'free': [free_log(args.duration, seed=s) for s in seeds]}
    print(f'logs: {len(seeds)} x {len(logs["rig"][0]["t"])} rig samples and free-flight samples '
          f'at 200 Hz, seeds {seeds} (free flight ended at z = '
          f'{min(lg["min_z"] for lg in logs["free"]):.1f} m or above)')
    grids = QUICK_GRIDS if args.quick else GRIDS
    tuned = {}
    for name in FILTERS:
        best = min(grids[name], key=lambda p: run_many(name, tune, p)['total_deg'])
        tuned[name] = best
    results = {}
    for logname, lgs in logs.items():
        for name in FILTERS:
            for variant, params in (('default', {}), ('tuned', tuned[name])):
                results[(logname, name, variant)] = run_many(name, lgs, params)

    ours = {lg: results[(lg, 'dcm (ours)', 'tuned')] for lg in logs}
    hdr = (f'{"log":5} {"filter":14} {"gains":8} {"roll":>7} {"pitch":>7} {"yaw":>7} '
           f'{"total":>7} {"tot/ours":>8} {"tilt":>7} {"maxtilt":>7} {"samples/s":>10} '
           f'{"ours/it":>7}')
    print(f'\nRMS errors [deg] after the first {SKIP_S:g} s (start: mean of the first '
          f'{imu_log.INIT_S:g} s), mean over seeds {seeds}; ratios against our tuned DCM')
    print(hdr)
    print('-' * len(hdr))
    for (lg, name, variant), r in results.items():
        ratio = r['total_deg'] / ours[lg]['total_deg']
        sp = ours[lg]['samples_per_s'] / r['samples_per_s']
        print(f'{lg:5} {name:14} {variant:8} {r["roll_deg"]:7.3f} {r["pitch_deg"]:7.3f} '
              f'{r["yaw_deg"]:7.3f} {r["total_deg"]:7.3f} {ratio:8.2f} '
              f'{r["tilt_rms_deg"]:7.3f} {r["tilt_max_deg"]:7.2f} {r["samples_per_s"]:10.0f} '
              f'{sp:7.2f}')
    rig0 = logs['rig'][0]
    n20 = int(np.sum(rig0['t'] - rig0['t'][0] < 20.0))
    speed_log = {k: v[:n20] if isinstance(v, np.ndarray) else v for k, v in rig0.items()}
    rates = speed(speed_log)
    print(f'\nsamples/s, best of 5 interleaved rounds on 20 s of rig seed {seeds[0]} '
          '(with magnetometer: 9-axis updates):')
    print_rates(rates, SPEED_PEERS)
    print('\ntuned gains (grid search on separate rig and rigc logs, seeds 11 and 12):')
    for name, p in tuned.items():
        print(f'  {name}: {p}')
    dcm_def = results[('rig', 'dcm (ours)', 'default')]
    peers_rig = [r['total_deg'] for (lg, name, _), r in results.items()
                 if lg == 'rig' and name != 'dcm (ours)']
    print('\nrig = quad_sim default IMU (accel bias std 0.05 m/s^2); rigc = calibrated accel '
          f'(bias std {CAL_ACCEL_BIAS} m/s^2); free = free flight, accel sees thrust only')
    print(f'\nrig log: our DCM total {ours["rig"]["total_deg"]:.3f} deg tuned / '
          f'{dcm_def["total_deg"]:.3f} default vs best peer {min(peers_rig):.3f} deg; '
          f'{rates["dcm robust (default)"] / rates["ahrs.Mahony"]:.1f}x ahrs Mahony samples/s '
          '(best of 5)')
    out = {
        'duration_s': args.duration, 'skip_s': SKIP_S, 'init_s': imu_log.INIT_S, 'seeds': seeds,
        'frame_check_yaw_deg': yaws, 'tuned_gains': tuned,
        'results': [{'log': lg, 'filter': name, 'gains': v, **r}
                    for (lg, name, v), r in results.items()],
        'samples_per_s_best_of_5': rates,
        'wall_s': time.time() - t_start,
    }
    path = ROOT / 'out' / 'bench' / 'bench_attitude.json'
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=2))
    print(f'wrote {path} ({time.time() - t_start:.0f} s)')


if __name__ == '__main__':
    main()
