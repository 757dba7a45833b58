"""Benchmark of the quad_sim core against rotorpy (same vehicle) and a ray-casting renderer.

1. Accuracy: a 10 s closed-loop attitude manoeuvre (roll/pitch sinusoids up to 15 deg, yaw
   steps; the same PD controller at 200 Hz feeding both simulators the same rotor-speed
   commands) on the thesis vehicle with the 0.05 s motor lag, J term off in both (rotorpy has
   no rotor gyroscopic term). Attitude difference = angle of q_ours^-1 q_rotorpy.
2. Speed: physics + IMU at 1 kHz without camera, ours vs rotorpy (default integrator and the
   tight-tolerance one used for the accuracy run), in simulated seconds per wall second.
3. Camera: frames/s of the 640x480 mono8 renderer (still, with motion blur, with distortion)
   vs a per-pixel numpy ray caster, and the grey-level difference between the two images.

Run: source scripts/env.sh && python bench/bench_sim.py [--quick]
Writes out/bench/bench_sim.json.
"""
from dataclasses import replace
import json
import math
import pathlib
import sys
import time

import cv2
import numpy as np
from quad_common.rotations import angle_between, from_xyzw, to_euler_rpy
from quad_sim.camera import Camera, CameraParams, Room
from quad_sim.dynamics import Quadrotor
from quad_sim.motors import command_to_rpm, rpm_to_pwm
from quad_sim.params import hover_rpm, MotorParams, RPM_TO_RAD_S, VehicleParams
from quad_sim.pilot import HandScript
from quad_sim.simulator import SimConfig, Simulator
from rotorpy.sensors.imu import Imu as RpImu
from rotorpy.vehicles.multirotor import Multirotor

ROOT = pathlib.Path(__file__).resolve().parents[1]
VEH = replace(VehicleParams(), gyroscopic=False)
MOT = MotorParams()
TIGHT = {'method': 'RK45', 'rtol': 1e-10, 'atol': 1e-12}


def rotorpy_params(veh, mot):
    k = (1.0 / RPM_TO_RAD_S) ** 2        # per rpm^2 -> per (rad/s)^2
    ln = veh.l
    return {
        'mass': veh.mass, 'Ixx': veh.Ixx, 'Iyy': veh.Iyy, 'Izz': veh.Izz,
        'Ixy': 0.0, 'Iyz': 0.0, 'Ixz': 0.0, 'num_rotors': 4, 'rotor_radius': 0.127,
        'rotor_pos': {'r1': np.array([ln, 0, 0]), 'r2': np.array([0, -ln, 0]),
                      'r3': np.array([-ln, 0, 0]), 'r4': np.array([0, ln, 0])},
        # M_yaw = dir * k_m * w^2: U4 = d(-O1^2 + O2^2 - O3^2 + O4^2)
        'rotor_directions': np.array([-1, 1, -1, 1]),
        'rI': np.zeros(3), 'c_Dx': 0.0, 'c_Dy': 0.0, 'c_Dz': 0.0,
        'k_eta': veh.b * k, 'k_m': veh.d * k, 'k_d': 0.0, 'k_z': 0.0, 'k_h': 0.0,
        'k_flap': 0.0, 'tau_m': mot.tau, 'rotor_speed_min': 0.0,
        'rotor_speed_max': mot.rpm_max * RPM_TO_RAD_S, 'motor_noise_std': 0.0}


class Pd:
    """Attitude PD + mixer: returns ESC pulse widths [us] (the same for both simulators)."""

    def __init__(self, veh):
        self.veh = veh
        b, d, ln = veh.b, veh.d, veh.l
        m = np.array([[b, b, b, b], [0, -ln * b, 0, ln * b], [-ln * b, 0, ln * b, 0],
                      [-d, d, -d, d]])
        self.mix = np.linalg.inv(m)
        self.inertia = np.array([veh.Ixx, veh.Iyy, veh.Izz])

    def __call__(self, t, q, w):
        ref = np.array([math.radians(15) * math.sin(2 * math.pi * 0.4 * t),
                        math.radians(10) * math.sin(2 * math.pi * 0.25 * t + 1.0),
                        math.radians(30) * (1.0 if 3.0 <= t < 7.0 else 0.0)])
        att = np.array(to_euler_rpy(q))           # q: w, x, y, z
        err = ref - att
        err[2] = (err[2] + math.pi) % (2 * math.pi) - math.pi
        tau = self.inertia * (60.0 * err - 12.0 * np.asarray(w))
        thrust = self.veh.mass * self.veh.g / max(0.5, math.cos(att[0]) * math.cos(att[1]))
        o2 = self.mix @ np.array([thrust, *tau])
        rpm = np.sqrt(np.clip(o2, 0.0, None))
        return rpm_to_pwm(rpm, MOT)


def accuracy(seconds=10.0, dt=1e-3, ctrl_every=5):
    ours = Quadrotor(VEH, MOT, 'free')
    h = hover_rpm(VEH)
    ours.reset(p=(0, 0, 10), rpm=(h,) * 4)
    rp = Multirotor(rotorpy_params(VEH, MOT), control_abstraction='cmd_motor_speeds',
                    aero=False, integrator_kwargs=TIGHT)
    state = {'x': np.array([0.0, 0, 10]), 'v': np.zeros(3), 'q': np.array([0.0, 0, 0, 1]),
             'w': np.zeros(3), 'wind': np.zeros(3), 'rotor_speeds': np.full(4, h * RPM_TO_RAD_S)}
    ctrl = Pd(VEH)
    n = int(round(seconds / dt))
    err_max, err_rms, peak_att = 0.0, 0.0, 0.0
    cmd = None
    for k in range(n):
        t = k * dt
        if k % ctrl_every == 0:
            # same controller, each on its own state (closed loop in both simulators)
            pwm_o = ctrl(t, ours.q, ours.w)
            pwm_r = ctrl(t, from_xyzw(state['q']), state['w'])     # rotorpy: x, y, z, w
            rpm_o = command_to_rpm(pwm_o, True, MOT)
            cmd = {'cmd_motor_speeds': np.array(command_to_rpm(pwm_r, True, MOT))
                   * RPM_TO_RAD_S}
        ours.step(rpm_o, dt)
        state = rp.step(state, cmd, dt)
        e = math.degrees(angle_between(ours.q, from_xyzw(state['q'])))
        err_max = max(err_max, e)
        err_rms += e * e
        peak_att = max(peak_att, max(abs(a) for a in to_euler_rpy(ours.q)[:2]))
    return {'max_err_deg': err_max, 'rms_err_deg': math.sqrt(err_rms / n),
            'peak_roll_pitch_deg': math.degrees(peak_att),
            'final_yaw_deg': math.degrees(to_euler_rpy(ours.q)[2])}


def best_of(fn, *args, repeats=3):
    """Best of `repeats` runs: the machine is shared, the best run is the least disturbed."""
    return max(fn(*args) for _ in range(repeats))


def j_effect(seconds=10.0, dt=1e-3, ctrl_every=5):
    """Same manoeuvre, quad_sim with the rotor gyroscopic term on vs off (information)."""
    h = hover_rpm(VEH)
    quads = [Quadrotor(replace(VEH, gyroscopic=g), MOT, 'free') for g in (False, True)]
    for q in quads:
        q.reset(p=(0, 0, 10), rpm=(h,) * 4)
    ctrl = Pd(VEH)
    worst = 0.0
    rpms = [None, None]
    for k in range(int(round(seconds / dt))):
        if k % ctrl_every == 0:
            rpms = [command_to_rpm(ctrl(k * dt, q.q, q.w), True, MOT) for q in quads]
        for q, r in zip(quads, rpms):
            q.step(r, dt)
        worst = max(worst, math.degrees(angle_between(quads[0].q, quads[1].q)))
    return worst


def speed_ours(seconds, imu_rate):
    cfg = SimConfig(physics_rate_hz=1000, imu_rate_hz=imu_rate, camera_enabled=False,
                    rig='free', initial_position=(0, 0, 10.0))
    sim = Simulator(VEH, MOT, cfg)
    h = hover_rpm(VEH)
    sim.quad.rpm = [h] * 4
    sim.set_command(list(rpm_to_pwm([h + 5, h, h, h], MOT)))
    n = int(seconds * 1000)
    t0 = time.perf_counter()
    for _ in range(n):
        if sim.due('imu'):
            sim.imu_sample()
        sim.step()
    return seconds / (time.perf_counter() - t0)


def speed_rotorpy(seconds, integrator, dt=1e-3):
    rp = Multirotor(rotorpy_params(VEH, MOT), control_abstraction='cmd_motor_speeds',
                    aero=False, integrator_kwargs=integrator)
    imu = RpImu(sampling_rate=int(round(1.0 / dt)))
    h = hover_rpm(VEH) * RPM_TO_RAD_S
    state = {'x': np.array([0.0, 0, 10]), 'v': np.zeros(3), 'q': np.array([0.0, 0, 0, 1]),
             'w': np.zeros(3), 'wind': np.zeros(3), 'rotor_speeds': np.full(4, h)}
    cmd = {'cmd_motor_speeds': np.array([h + 0.5, h, h, h])}
    n = int(round(seconds / dt))
    t0 = time.perf_counter()
    for _ in range(n):
        sd = rp.statedot(state, cmd, dt)          # what rotorpy's simulate() feeds its IMU
        imu.measurement(state, sd, with_noise=True)
        state = rp.step(state, cmd, dt)
    return seconds / (time.perf_counter() - t0)


def raycast(room, k, r_wc, c, w, h):
    """Reference renderer: per-pixel ray / box intersection and bilinear texture lookup."""
    uu, vv = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    rays = np.stack([(uu - k[0, 2]) / k[0, 0], (vv - k[1, 2]) / k[1, 1], np.ones_like(uu)], -1)
    d = rays @ r_wc.T
    x0, x1, y0, y1, z0, z1 = room.bounds
    with np.errstate(divide='ignore', invalid='ignore'):
        tx = np.where(d[..., 0] > 0, (x1 - c[0]) / d[..., 0], (x0 - c[0]) / d[..., 0])
        ty = np.where(d[..., 1] > 0, (y1 - c[1]) / d[..., 1], (y0 - c[1]) / d[..., 1])
        tz = np.where(d[..., 2] > 0, (z1 - c[2]) / d[..., 2], (z0 - c[2]) / d[..., 2])
    ts = np.stack([np.where(np.isfinite(a) & (a > 0), a, np.inf) for a in (tx, ty, tz)], -1)
    axis = np.argmin(ts, -1)
    t = np.min(ts, -1)
    p = c + d * t[..., None]
    out = np.zeros((h, w), np.uint8)
    s = room.px_per_m
    for surf in room.surfaces:
        n = np.cross(surf.e1, surf.e2)
        ax = int(np.argmax(np.abs(n)))
        on = (axis == ax) & (np.abs(p[..., ax] - surf.origin[ax]) < 1e-6)
        if not on.any():
            continue
        rel = p - surf.origin
        mu = (rel @ surf.e1 * s - 0.5).astype(np.float32)
        mv = (rel @ surf.e2 * s - 0.5).astype(np.float32)
        img = cv2.remap(surf.texture, mu, mv, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        out[on] = img[on]
    return out


def camera_bench(frames):
    room = Room()
    hand = HandScript({'t0': 0.0, 'fade': 0.5,
                       'roll': [{'amplitude_deg': 12, 'freq_hz': 0.3}],
                       'pitch': [{'amplitude_deg': 10, 'freq_hz': 0.45}],
                       'yaw_rate_deg_s': 40.0})
    times = np.arange(frames) / 60.0 + 1.0
    res = {}
    for label, params in (('still', CameraParams(noise_std=2.0, blur_max_samples=1)),
                          ('blur', CameraParams(noise_std=2.0)),
                          ('distortion', CameraParams(noise_std=2.0, blur_max_samples=1,
                                                      dist=(-0.25, 0.08, 0.0, 0.0, 0.0)))):
        cam = Camera(params, room, seed=1)
        poses = []
        for t in times:
            sub = [hand.attitude(t + dt)[0] for dt in np.linspace(-0.004, 0.004, 9)]
            poses.append([cam.camera_pose((0.3, -0.2, 1.1), q) for q in sub])
        best = math.inf
        for _ in range(2):          # best of two passes (shared machine)
            t0 = time.perf_counter()
            for ps in poses:
                cam.render(ps if label == 'blur' else [ps[4]])
            best = min(best, time.perf_counter() - t0)
        res[label] = frames / best
        if label == 'blur':
            res['blur_mean_subframes'] = float(np.mean(
                [cam.blur_samples(ps[0], ps[-1]) for ps in poses]))
    cam = Camera(CameraParams(noise_std=0.0), room)
    n_ref = max(3, frames // 40)
    diffs = []
    t0 = time.perf_counter()
    for t in times[:n_ref]:
        r_wc, c = cam.camera_pose((0.3, -0.2, 1.1), hand.attitude(t)[0])
        ref = raycast(room, cam.p.K, r_wc, c, 640, 480)
        diffs.append(np.abs(ref.astype(float) - cam.render_pose(r_wc, c)))
    res['raycast'] = n_ref / (time.perf_counter() - t0)
    dd = np.concatenate([d.ravel() for d in diffs])
    res['diff_mean'] = float(dd.mean())
    res['diff_p99'] = float(np.percentile(dd, 99))
    return res


def main():
    quick = '--quick' in sys.argv
    secs = 1.0 if quick else 3.0
    print('quad_sim benchmark (thesis vehicle, motor tau 0.05 s, J off in both)')
    acc = accuracy(10.0)
    print(f'\n1. attitude agreement with rotorpy over a 10 s manoeuvre '
          f'(peak roll/pitch {acc["peak_roll_pitch_deg"]:.1f} deg, yaw step 30 deg):')
    print(f'   max {acc["max_err_deg"]:.2e} deg   rms {acc["rms_err_deg"]:.2e} deg   '
          f'(goal <= 0.01 deg)')
    j_deg = j_effect(10.0)
    print(f'   (information: quad_sim with vs without the J term on the same manoeuvre differ '
          f'by up to {j_deg:.3f} deg)')
    acc['j_term_effect_max_deg'] = j_deg
    ours1k = best_of(speed_ours, secs, 1000.0)
    ours200 = best_of(speed_ours, secs, 200.0)
    rp_def = best_of(speed_rotorpy, secs / 3, None)
    rp_tight = best_of(speed_rotorpy, secs / 6, TIGHT)
    rp_100 = best_of(speed_rotorpy, secs, None, 1e-2)
    print('\n2. physics 1 kHz + IMU, no camera [sim s / wall s]:')
    print(f'   {"":34s} {"x real time":>12s} {"ratio":>8s}')
    rows = [('quad_sim, IMU every step (1 kHz)', ours1k), ('quad_sim, IMU 200 Hz', ours200),
            ('rotorpy, default RK45', rp_def), ('rotorpy, RK45 rtol 1e-10', rp_tight),
            ('(rotorpy at 100 Hz steps, info)', rp_100)]
    for name, v in rows:
        print(f'   {name:34s} {v:12.1f} {v / rp_def:8.2f}')
    print(f'   goal >= 30x; quad_sim / rotorpy(default) = {ours1k / rp_def:.1f} '
          '(rotorpy pays ~1 ms of solve_ivp overhead per step whatever the step size)')
    cam = camera_bench(60 if quick else 300)
    print('\n3. camera 640x480 mono8 [frames/s]:')
    for k in ('still', 'blur', 'distortion', 'raycast'):
        print(f'   {k:34s} {cam[k]:8.1f} {cam[k] / cam["raycast"]:8.1f}x raycast')
    print(f'   (blur: {cam["blur_mean_subframes"]:.1f} sub-frames per frame on average for this '
          'hand motion, 8 ms exposure)')
    print(f'   homography vs ray-cast image: mean |diff| {cam["diff_mean"]:.2f}, '
          f'p99 {cam["diff_p99"]:.1f} grey levels; goal >= 200 fps')
    out = ROOT / 'out' / 'bench'
    out.mkdir(parents=True, exist_ok=True)
    result = {'accuracy': acc, 'speed_x_real_time': dict(rows), 'camera': cam}
    (out / 'bench_sim.json').write_text(json.dumps(result, indent=2))
    print(f'\nwrote {out / "bench_sim.json"}')


if __name__ == '__main__':
    main()
