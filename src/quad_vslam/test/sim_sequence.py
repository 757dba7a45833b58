"""Image + IMU sequences with ground truth from quad_sim's Simulator core (no ROS).

The attitude follows a scripted 'hand' trajectory (sums of sinusoids, quad_sim.pilot) with
the body pivoting about its centre of gravity; quad_sim renders the camera (motion blur over
the exposure, noise, distortion) and samples its IMU noise model at 200 Hz.

accel='rig': the accelerometer sees the rig's constraint force (gravity), as on the gimbal.
accel='thrust': free-flight specific force — thrust only, along body z, of the magnitude
that holds altitude at this attitude, g / (cos roll cos pitch) — through the same IMU noise
model, so an accelerometer-aided estimator cannot tell the tilt.
"""
from dataclasses import dataclass
import math

import numpy as np
from quad_common.rotations import to_rotation
from quad_sim.camera import CameraParams
from quad_sim.params import load_vehicle
from quad_sim.pilot import Scenario
from quad_sim.simulator import SimConfig, Simulator


@dataclass
class Sequence:
    name: str
    info: dict                  # CameraInfo fields (width, height, k, d)
    frame_t: np.ndarray         # frame stamps = mid-exposure [s]
    frame_ready: np.ndarray     # end of exposure, when a frame can be processed [s]
    frames: list                # mono8 images
    imu_t: np.ndarray           # [s]
    gyro: np.ndarray            # (N, 3) body [rad/s]
    accel: np.ndarray           # (N, 3) body [m/s^2]
    truth_q: np.ndarray         # (N, 4) w x y z at imu_t
    truth_w: np.ndarray         # (N, 3) true body rate [rad/s]
    gyro_bias: np.ndarray       # (N, 3) true gyro bias, body [rad/s]

    def truth_at(self, t):
        """Ground-truth w x y z at the IMU sample nearest to t."""
        k = int(np.clip(np.searchsorted(self.imu_t, t - 1e-9), 0, len(self.imu_t) - 1))
        if k > 0 and abs(self.imu_t[k - 1] - t) < abs(self.imu_t[k] - t):
            k -= 1
        return self.truth_q[k]


def make_sequence(name, hand, duration, accel='rig', seed=1, camera_rate=60.0,
                  rig_limit_deg=45.0, dist=(-0.12, 0.03, 0.0, 0.0, 0.0), frames=True):
    """Run the Simulator (motors off, hand-driven attitude) for `duration` s."""
    veh, mot = load_vehicle()
    cfg = SimConfig(rig='gimbal', rig_limit_deg=rig_limit_deg, seed=seed, room_seed=seed,
                    initial_position=(0.0, 0.0, 1.2), camera_enabled=frames)
    cam = CameraParams(rate_hz=camera_rate, dist=tuple(dist))
    sim = Simulator(veh, mot, cfg, cam_params=cam,
                    scenario=Scenario({'hand': hand}, rig_limit_deg))
    n_ticks = int(round(duration * sim.rate))
    ft, fr, imgs, it, gy, ac, tq, tw, gb = [], [], [], [], [], [], [], [], []
    for _ in range(n_ticks):
        sim.step()
        if sim.due('imu'):
            _, q, _, w = sim.ground_truth()
            gb.append(np.array(sim.imu.gyro_bias))
            if accel == 'thrust':
                r = to_rotation(q)
                g, a = sim.imu.sample(w, np.array([0.0, 0.0, veh.g / max(0.2, r[2, 2])]))
            else:
                g, a = sim.imu_sample()
            it.append(sim.t)
            gy.append(g)
            ac.append(a)
            tq.append(q)
            tw.append(w)
        if frames:
            tick = sim.frame_due()
            if tick is not None:
                ft.append(tick / sim.rate)
                fr.append(sim.t)
                imgs.append(sim.render_frame())
    info = sim.camera.camera_info() if frames else {}
    return Sequence(name, info, np.array(ft), np.array(fr), imgs, np.array(it), np.array(gy),
                    np.array(ac), np.array(tq), np.array(tw), np.array(gb))


def hand_spec(roll, pitch, yaw, t0=0.5, fade=1.0):
    """A quad_sim hand script from (amplitude_deg, freq_hz, phase_deg) lists per axis."""
    def terms(lst):
        return [{'amplitude_deg': a, 'freq_hz': f, 'phase_deg': p} for a, f, p in lst]
    return {'t0': t0, 'fade': fade, 'roll': terms(roll), 'pitch': terms(pitch),
            'yaw': terms(yaw)}


# the thesis's hand-moved gimbal experiment (scenario_hand_moved.yaml, faster yaw)
GIMBAL = hand_spec([(8.0, 0.13, 0), (4.0, 0.37, 0)], [(7.0, 0.17, 0), (4.0, 0.29, 0)],
                   [(30.0, 0.05, 0), (5.0, 0.3, 0)])
# aggressive manoeuvres: body rates up to about 300 deg/s
AGGRESSIVE = hand_spec([(11.0, 1.9, 0), (3.0, 4.3, 0)], [(9.0, 2.3, 0), (3.0, 3.7, 0)],
                       [(15.0, 0.9, 0)])


def peak_rate_deg(seq):
    return float(np.degrees(np.max(np.linalg.norm(seq.truth_w, axis=1))))


def camera_model(seq):
    from quad_vslam.camera_model import CameraModel
    i = seq.info
    return CameraModel.from_camera_info(i['width'], i['height'], i['k'], i['d'])


def rad(deg):
    return math.radians(deg)
