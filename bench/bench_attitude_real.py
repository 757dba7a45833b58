#!/usr/bin/env python3
"""Attitude estimators on real and file logs: dcm core (robust default, thesis mode) vs peers.

Logs (quad_attitude.imu_log format, FLU body / ENU world):

* euroc: the real EuRoC MAV V1_01 flight (``../shared/data/euroc_v101_micro``; ADIS16448
  200 Hz, 145 s, Vicon truth, no magnetometer), IMU -> FLU with
  ``R_FLU_IMU = [[0, 0, 1], [0, -1, 0], [1, 0, 0]]`` (imu_log.read_euroc);
* rig / rigc / free: quad_sim's stand (gimbal, hand-moved; rigc = calibrated accelerometer)
  and free-flight logs of bench_attitude.py (seeds 0..2, 60 s, with magnetometer);
* gen: stand logs of an independent generator, ahrs.Sensors (NED/FRD, with magnetometer;
  seeds 0..19, 60 s; generator_logs), converted by imu_log.from_ned_frd. More seeds than
  the quad_sim logs: its errors are hundredths of a degree and the yaw part wanders by seed
  (one seed's total ranges 0.07-0.15 deg for one filter), so a mean of 3 cannot order the
  filters; each filter's mean is printed with its standard error over the seeds, and our
  default's paired difference to the best peer (same seeds) with its standard error;
* gen_dist: the first 5 generator logs with a disturbed magnetometer: a body-fixed offset of
  30 % of the field added from 20 s to 40 s (a motor current, iron nearby; disturbed_logs);
* any file given with ``--log PATH`` (EuRoC folder, rosbag2 with /imu/data_raw, .npz, .csv).

Start and scores: the convention of quad_attitude.imu_log, shared with bench_attitude.py (so
a quad_sim log gets the same figure in both). Every filter gets the same samples and starts
from the same attitude, the mean of the first 0.25 s of accelerometer and magnetometer
(imu_log.initial_state, as dcm_node's init_average; imufusion starts itself), and runs over
all samples from the first. imu_log.score rates it after the first 5 s: tilt RMS (angle
between the estimated and the true world-up; yaw-free, so valid against a motion-capture
world of arbitrary heading) and, for logs with a magnetometer, the total RMS of the ZYX Euler
errors (sqrt(roll^2 + pitch^2 + yaw^2)). Samples/s: the per-sample update loop only, per log,
and best of 5 interleaved rounds on 20 s of the first log and, with the quad_sim logs, of a
rig log with magnetometer (the figures to compare: the machine is shared), with the ratios to
ahrs Mahony, ahrs Madgwick and imufusion (defaults) in the same run. "ratio" columns of the
error table divide by our default on the same log in the same run.

Peers: ahrs Mahony (default k_P 1, k_I 0.3, and k_P 0.5 / k_I 0.1, the gains tuned on the
EuRoC log in issue 13), ahrs Madgwick (default, and beta 0.15), imufusion (default, and
gain 3); they use their 9-axis update where a magnetometer sample exists, else 6-axis.

Run:  python bench/bench_attitude_real.py [--log PATH ...] [--no-sim] [--seeds 3]
      [--gen-seeds 20]
Writes out/bench/bench_attitude_real.json.
"""
import argparse
import json
import math
import pathlib
import sys
import time

from ahrs.filters import Madgwick, Mahony
from bench_attitude import best_rates, print_rates, Q_NWU_TO_ENU, qmul_xyzw
import imufusion
import numpy as np
from quad_attitude import dcm, imu_log

ROOT = pathlib.Path(__file__).resolve().parents[1]
EUROC = ROOT / '..' / 'shared' / 'data' / 'euroc_v101_micro'
SKIP_S = imu_log.SKIP_S


def _mag_rows(log):
    n = len(log.t)
    if log.mag is None:
        return [None] * n
    return [None if not np.all(np.isfinite(m)) else m for m in log.mag]


def _dts(log):
    return np.diff(log.t, prepend=log.t[0] - np.median(np.diff(log.t))).tolist()


def _dcm_inputs(log):
    g, a, m = log.gyro.tolist(), log.accel.tolist(), _mag_rows(log)
    m = [None if x is None else x.tolist() for x in m]      # plain floats: numpy scalars are slow
    return g, a, m, _dts(log), len(g)


def run_dcm(log, params):
    """dcm_node's core as it runs: dcm.DcmFilter."""
    g, a, m, dts, n = _dcm_inputs(log)
    out = np.empty((n, 9))
    f = dcm.DcmFilter(imu_log.initial_state(log, params), params)
    update = f.update
    t0 = time.perf_counter()
    for k in range(n):
        update(g[k], a[k], m[k], dts[k])
        out[k] = f.r
    el = time.perf_counter() - t0
    return out.reshape(n, 3, 3), el


def _run_ahrs(f, q, log, dt):
    """An ahrs filter over the log from q (its w-first quaternion); (N x 4 outputs, seconds)."""
    g, a, m = list(log.gyro), list(log.accel), _mag_rows(log)
    out = np.empty((len(g), 4))
    t0 = time.perf_counter()
    for k in range(len(g)):
        q = f.updateIMU(q, g[k], a[k], dt=dt) if m[k] is None else \
            f.updateMARG(q, g[k], a[k], m[k], dt=dt)
        out[k] = q
    return out, time.perf_counter() - t0


def run_mahony(log, params):
    dt = float(np.median(np.diff(log.t)))
    f = Mahony(frequency=1.0 / dt, **params)
    q = dcm.quat_from_matrix(dcm.matrix(imu_log.initial_state(log)))
    q = np.array([q[3], q[0], q[1], q[2]])        # ENU, field reference +y
    out, el = _run_ahrs(f, q, log, dt)
    return imu_log.quat_to_rot(out[:, [1, 2, 3, 0]]), el


def run_madgwick(log, params):
    dt = float(np.median(np.diff(log.t)))
    f = Madgwick(frequency=1.0 / dt, **params)
    q0 = qmul_xyzw(Q_NWU_TO_ENU * [-1, -1, -1, 1],
                   dcm.quat_from_matrix(dcm.matrix(imu_log.initial_state(log))))
    q = np.array([q0[3], q0[0], q0[1], q0[2]])    # NWU
    out, el = _run_ahrs(f, q, log, dt)
    enu = np.array([qmul_xyzw(Q_NWU_TO_ENU, [x[1], x[2], x[3], x[0]]) for x in out])
    return imu_log.quat_to_rot(enu), el


def run_imufusion(log, params):
    dt = float(np.median(np.diff(log.t)))
    ahrs = imufusion.Ahrs()
    settings = imufusion.AhrsSettings()
    settings.sample_rate = 1.0 / dt
    settings.convention = imufusion.CONVENTION_ENU
    for k, v in params.items():
        setattr(settings, k, v)
    ahrs.set_settings(settings)
    ahrs.set_sample_period(dt)
    g = list(np.degrees(log.gyro))
    a = list(log.accel / 9.81)
    m = _mag_rows(log)
    n = len(g)
    out = np.empty((n, 4))
    t0 = time.perf_counter()
    for k in range(n):
        if m[k] is None:
            ahrs.update_no_magnetometer(g[k], a[k])
        else:
            ahrs.update(g[k], a[k], m[k])
        out[k] = ahrs.get_quaternion()
    el = time.perf_counter() - t0
    return imu_log.quat_to_rot(out[:, [1, 2, 3, 0]]), el


FILTERS = [
    ('dcm robust (default)', run_dcm, dcm.DcmParams()),
    ('dcm thesis mode', run_dcm, dcm.DcmParams(mode='thesis')),
    ('ahrs.Mahony default', run_mahony, {}),
    ('ahrs.Mahony kP.5 kI.1', run_mahony, {'k_P': 0.5, 'k_I': 0.1}),
    ('ahrs.Madgwick default', run_madgwick, {}),
    ('ahrs.Madgwick b0.15', run_madgwick, {'gain': 0.15}),
    ('imufusion default', run_imufusion, {}),
    ('imufusion gain 3', run_imufusion, {'gain': 3.0}),
]
OURS = FILTERS[0][0]


def causes(log):
    """Figures behind the errors: accel magnitude, start-up vs in-flight gyro bias, accel
    direction against the truth's up."""
    out = {}
    an = np.linalg.norm(log.accel, axis=1)
    out['accel_norm_pct_1_50_99'] = [float(x) for x in np.percentile(an, [1, 50, 99])]
    out['accel_norm_std'] = float(an.std())
    st = imu_log.initial_state(log)
    dts = _dts(log)
    for k in range(len(log.t)):
        st = dcm.update(st, log.gyro[k], log.accel[k], None, dts[k],
                        dcm.DcmParams(use_mag=False))
        if not st.startup.open:
            break
    out['startup_bias_deg_s'] = [float(x) for x in np.degrees(dcm.gyro_bias(st))]
    out['startup_still_s'] = float(log.t[k] - log.t[0])
    rt = imu_log.quat_to_rot(log.q_true)
    # in-flight bias: gyro minus truth rate over 0.25 s steps
    step = max(1, int(round(0.25 / np.median(np.diff(log.t)))))
    idx = np.arange(0, len(log.t) - step, step)
    sel = log.t[idx] >= log.t[0] + SKIP_S
    w_true = []
    for i in idx[sel]:
        d = rt[i].T @ rt[i + step]
        ang = math.acos(max(-1.0, min(1.0, (np.trace(d) - 1) / 2)))
        ax = np.array([d[2, 1] - d[1, 2], d[0, 2] - d[2, 0], d[1, 0] - d[0, 1]])
        nrm = np.linalg.norm(ax)
        w_true.append(ax / nrm * ang / (log.t[i + step] - log.t[i]) if nrm > 1e-12 else
                      np.zeros(3))
    g_mean = np.array([log.gyro[i:i + step].mean(axis=0) for i in idx[sel]])
    out['flight_bias_deg_s'] = [float(x) for x in
                                np.degrees(np.median(g_mean - np.array(w_true), axis=0))]
    u = log.accel / an[:, None]
    fl = log.t >= log.t[0] + SKIP_S
    ang = np.degrees(np.arccos(np.clip(np.sum(u * rt[:, 2, :], axis=1), -1, 1)))
    out['accel_vs_true_up_rms_deg'] = float(np.sqrt(np.mean(ang[fl] ** 2)))
    # low-passed over 1 s: what remains is manoeuvre acceleration + accel misalignment
    k = max(1, int(round(1.0 / np.median(np.diff(log.t)))))
    ul = np.array([log.accel[max(0, i - k):i + 1].mean(axis=0) for i in range(0, len(u), 10)])
    ul /= np.linalg.norm(ul, axis=1)[:, None]
    up = rt[::10, 2, :]
    al = np.degrees(np.arccos(np.clip(np.sum(ul * up, axis=1), -1, 1)))
    out['accel_1s_vs_true_up_rms_deg'] = float(np.sqrt(np.mean(al[fl[::10]] ** 2)))
    cr = np.degrees(np.cross(ul, up))[fl[::10]].mean(axis=0)
    out['accel_1s_offset_mean_deg'] = float(np.linalg.norm(cr))
    return out


SPEED_PEERS = ('ahrs.Mahony default', 'ahrs.Madgwick default', 'imufusion default')


def speed(log, rounds=5):
    """Best-of-`rounds` samples/s of each filter, the filters interleaved round by round
    (bench_attitude.best_rates)."""
    return best_rates({fname: (lambda fn=fn, params=params: fn(log, params)[1])
                       for fname, fn, params in FILTERS}, len(log.t), rounds)


def sim_logs(seeds, duration):
    sys.path.insert(0, str(ROOT / 'bench'))
    import bench_attitude as ba
    logs = {}
    for kind in ('rig', 'rigc', 'free'):
        lg = []
        for s in seeds:
            if kind == 'free':
                d = ba.free_log(duration, seed=s)
            else:
                d = ba.rig_log(duration, seed=s,
                               accel_bias=ba.CAL_ACCEL_BIAS if kind == 'rigc' else None)
            lg.append(imu_log.ImuLog(f'{kind}{s}', d['t'], d['gyro'], d['accel'], d['mag'],
                                     d['q_true']))
        logs[kind] = lg
    return logs


def generator_logs(seeds, duration, rate=200.0):
    """Stand logs from an independent generator, ahrs.Sensors (NED world, FRD body, field in
    nT): 3 s still, then roll 20 deg at 0.13 Hz, pitch 15 deg at 0.17 Hz, yaw 30 +- 60 deg at
    0.05 Hz; its noise model (gyro 0.3 deg/s given, accelerometer |g| 1 %, field 0.5 %) and
    its own gyro bias (~1e-5 rad/s here); its field without declination (the truth heading
    is geographic; no filter here takes a declination). ahrs.Sensors' accelerometer is the
    gravity vector, body (level: +9.8 down): the specific force is its negative.
    imu_log.from_ned_frd converts (its frames: test_imu_log.py)."""
    from ahrs import QuaternionArray, Sensors
    from ahrs.utils import sensors as ahrs_sensors
    n = int(duration * rate)
    t = np.arange(n) / rate
    s = np.clip((t - 3.0) / 2.0, 0.0, 1.0)
    rpy = np.radians(np.stack([20.0 * s * np.sin(2 * np.pi * 0.13 * t),
                               15.0 * s * np.sin(2 * np.pi * 0.17 * t + 1.0),
                               30.0 + 60.0 * s * np.sin(2 * np.pi * 0.05 * t)], axis=1))
    b = ahrs_sensors.REFERENCE_MAGNETIC_VECTOR
    field = np.array([math.hypot(b[0], b[1]), 0.0, b[2]])
    logs = []
    for seed in seeds:
        gen = Sensors(quaternions=QuaternionArray(rpy=rpy), freq=rate, gyr_noise=0.3,
                      reference_magnetic_vector=field, rng=np.random.default_rng(seed))
        logs.append(imu_log.from_ned_frd(f'ahrs_stand{seed}', t, gen.gyroscopes,
                                         -gen.accelerometers, gen.magnetometers * 1e-9,
                                         gen.rotations))
    return logs


def disturbed_logs(logs, frac=0.3, t0=20.0, t1=40.0):
    """The logs with a body-fixed offset of frac x |field| along body x added to the
    magnetometer over [t0, t1) s (a constant disturbance: a motor current, iron nearby)."""
    out = []
    for lg in logs:
        mag = lg.mag.copy()
        b = float(np.linalg.norm(np.nanmean(mag, axis=0)))
        sel = (lg.t - lg.t[0] >= t0) & (lg.t - lg.t[0] < t1)
        mag[sel] += [frac * b, 0.0, 0.0]
        out.append(imu_log.ImuLog(lg.name + '_dist', lg.t, lg.gyro, lg.accel, mag, lg.q_true))
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--log', action='append', default=[], help='extra log file / folder')
    ap.add_argument('--no-sim', action='store_true',
                    help='skip the quad_sim and generator logs')
    ap.add_argument('--seeds', type=int, default=3, help='quad_sim logs per kind')
    ap.add_argument('--gen-seeds', type=int, default=20, help='generator logs')
    ap.add_argument('--duration', type=float, default=60.0)
    args = ap.parse_args()
    t_start = time.time()
    groups = {}
    if (EUROC / 'mav0').is_dir():
        groups['euroc'] = [imu_log.read_euroc(EUROC, 'euroc_v101')]
    else:
        print(f'(no {EUROC}: EuRoC log skipped)')
    for p in args.log:
        lg = imu_log.read(p)
        groups[lg.name] = [lg]
    if not args.no_sim:
        groups.update(sim_logs(list(range(args.seeds)), args.duration))
        groups['gen'] = generator_logs(list(range(args.gen_seeds)), args.duration)
        groups['gen_dist'] = disturbed_logs(groups['gen'][:5])
    results, per_log = {}, {}
    for gname, logs in groups.items():
        for fname, fn, params in FILTERS:
            rs = []
            for lg in logs:
                if lg.q_true is None:
                    continue
                r, el = fn(lg, params)
                res = imu_log.score(lg, r)
                res['samples_per_s'] = len(lg.t) / el
                rs.append(res)
            if rs:
                results[(gname, fname)] = {k: float(np.mean([r[k] for r in rs])) for k in rs[0]}
                head = np.array([r.get('total_deg', r['tilt_rms_deg']) for r in rs])
                per_log[(gname, fname)] = head
                results[(gname, fname)]['headline_se'] = \
                    float(head.std(ddof=1) / math.sqrt(len(head))) if len(head) > 1 else 0.0
    hdr = (f'{"log":10} {"filter":22} {"tilt":>6} {"ratio":>6} {"total":>6} {"ratio":>6} '
           f'{"+-se":>6} {"maxtilt":>7} {"samples/s":>10} {"ours/it":>7}')
    print('\nRMS errors [deg] after the first 5 s (sim logs: mean over seeds); ratio = '
          'filter / our default on the same log, same run; +-se: standard error over the '
          'seeds of total (tilt without magnetometer)')
    print(hdr)
    print('-' * len(hdr))
    for (gname, fname), r in results.items():
        o = results[(gname, OURS)]
        tot = r.get('total_deg')
        tot_s = f'{tot:6.3f} {tot / o["total_deg"]:6.2f}' if tot is not None else ' ' * 13
        print(f'{gname:10} {fname:22} {r["tilt_rms_deg"]:6.3f} '
              f'{r["tilt_rms_deg"] / o["tilt_rms_deg"]:6.2f} {tot_s} {r["headline_se"]:6.3f} '
              f'{r["tilt_max_deg"]:7.2f} '
              f'{r["samples_per_s"]:10.0f} {o["samples_per_s"] / r["samples_per_s"]:7.1f}')
    paired = {}
    print('\nour default - the best peer (lowest mean), paired over the same logs, mean +- '
          'standard error [deg]:')
    for gname in groups:
        peers = [(results[(g, f)].get('total_deg', results[(g, f)]['tilt_rms_deg']), f)
                 for (g, f) in results if g == gname and not f.startswith('dcm')]
        if not peers:
            continue
        best = min(peers)[1]
        d = per_log[(gname, OURS)] - per_log[(gname, best)]
        se = float(d.std(ddof=1) / math.sqrt(len(d))) if len(d) > 1 else float('nan')
        paired[gname] = {'best_peer': best, 'diff_deg': float(d.mean()), 'se_deg': se,
                         'logs': len(d)}
        print(f'  {gname:10} vs {best:22} {d.mean():+.4f} +- {se:.4f} ({len(d)} logs)')
    speed_logs = [next(iter(groups.values()))[0].crop(0.0, 20.0)]
    if 'rig' in groups and speed_logs[0].mag is None:
        speed_logs.append(groups['rig'][0].crop(0.0, 20.0))
    sps = {}
    for lg in speed_logs:
        sps[lg.name] = speed(lg)
        kind = '9-axis updates' if lg.mag is not None else 'no magnetometer: 6-axis updates'
        print(f'\nsamples/s, best of 5 interleaved rounds on {lg.name} ({kind}), and ratios:')
        print_rates(sps[lg.name], SPEED_PEERS)
    cause = {}
    for gname, logs in groups.items():
        if logs[0].q_true is not None:
            cause[gname] = causes(logs[0])
    print('\ncauses (first log of each kind):')
    for gname, c in cause.items():
        print(f'  {gname}: ' + ', '.join(
            f'{k} {np.round(v, 3).tolist() if isinstance(v, list) else round(v, 3)}'
            for k, v in c.items()))
    out = {'skip_s': SKIP_S, 'results': [{'log': g, 'filter': f, **r}
                                         for (g, f), r in results.items()],
           'paired_vs_best_peer': paired,
           'causes': cause, 'samples_per_s_best_of_5': sps, 'wall_s': time.time() - t_start}
    path = ROOT / 'out' / 'bench' / 'bench_attitude_real.json'
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=2))
    print(f'wrote {path} ({time.time() - t_start:.0f} s)')


if __name__ == '__main__':
    main()
