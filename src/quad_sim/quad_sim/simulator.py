"""The whole simulated vehicle on an integer tick clock: dynamics, motors, sensors, camera, pilot.

Time is counted in physics ticks (tick k at t = k / physics_rate_hz seconds after the start), so
event times never drift: every sensor fires on the ticks that are multiples of its period in
ticks. A camera frame has the stamp of its mid-exposure tick; it is rendered (and returned) once
the exposure has ended, i.e. exposure/2 later, from the poses recorded during the exposure.
"""
from collections import deque
from dataclasses import dataclass
import math

import numpy as np
from quad_common.rotations import from_euler_rpy, to_rotation
from quad_sim.camera import Camera, CameraParams, Room
from quad_sim.dynamics import Quadrotor
from quad_sim.motors import command_to_rpm
from quad_sim.pilot import Scenario
from quad_sim.sensors import Barometer, earth_field_enu, Imu, ImuNoise, Magnetometer


@dataclass
class SimConfig:
    physics_rate_hz: int = 1200          # RK4 step rate [Hz] (1200 = lcm-friendly for 200/60)
    imu_rate_hz: float = 200.0           # [Hz]
    mag_rate_hz: float = 50.0            # [Hz]
    baro_rate_hz: float = 10.0           # [Hz] (thesis slow loop)
    rc_rate_hz: float = 50.0             # [Hz] (20 ms RC frame)
    gt_rate_hz: float = 200.0            # ground-truth publication rate [Hz]
    camera_enabled: bool = True
    rig: str = 'gimbal'                  # free | gimbal | single_axis
    rig_limit_deg: float = 20.0          # hard stops of the rigs [deg]
    single_axis: str = 'pitch'           # free axis of the single-axis rig
    restitution: float = 0.0             # hard-stop bounce [-]
    initial_position: tuple = (0.0, 0.0, 1.0)    # base_link in map [m]
    initial_rpy_deg: tuple = (0.0, 0.0, 0.0)     # ZYX Euler [deg]
    ground_z: float = 0.0                # floor height for the free rig [m]
    seed: int = 0                        # sensor noise seed
    room_seed: int = 1                   # texture seed
    room_bounds: tuple = (-4.0, 4.0, -3.0, 3.0, 0.0, 3.0)   # x0 x1 y0 y1 z0 z1 [m]
    mag_field_t: float = 48e-6           # Earth field magnitude [T]
    mag_inclination_deg: float = 60.0    # dip below horizontal [deg]
    mag_declination_deg: float = 0.0     # [deg]
    mag_noise_t: float = 0.3e-6          # [T] per sample
    baro_ground_alt_m: float = 100.0     # altitude of the map origin above MSL [m]
    baro_noise_pa: float = 2.0           # [Pa] per sample


def _every(physics_rate, rate):
    return max(1, int(round(physics_rate / rate))) if rate > 0 else 0


class Simulator:
    def __init__(self, veh, mot, cfg=None, imu_noise=None, cam_params=None, scenario=None,
                 room=None):
        self.cfg = cfg = cfg or SimConfig()
        self.veh, self.mot = veh, mot
        self.rate = int(cfg.physics_rate_hz)
        if self.rate < 1000:
            raise ValueError('physics_rate_hz must be >= 1000')
        self.dt = 1.0 / self.rate
        self.every = {k: _every(self.rate, r) for k, r in (
            ('imu', cfg.imu_rate_hz), ('mag', cfg.mag_rate_hz), ('baro', cfg.baro_rate_hz),
            ('rc', cfg.rc_rate_hz), ('gt', cfg.gt_rate_hz))}
        ss = np.random.SeedSequence(int(cfg.seed))
        r_imu, r_mag, r_baro, r_cam = (np.random.default_rng(s) for s in ss.spawn(4))
        self.quad = Quadrotor(veh, mot, cfg.rig, cfg.rig_limit_deg, cfg.single_axis,
                              ground_z=cfg.ground_z if cfg.rig == 'free' else None,
                              restitution=cfg.restitution)
        q0 = from_euler_rpy(*(math.radians(a) for a in cfg.initial_rpy_deg))
        self.quad.reset(p=cfg.initial_position, q=q0)
        self.imu = Imu(imu_noise or ImuNoise(), self.rate / self.every['imu'], r_imu)
        self.mag = Magnetometer(earth_field_enu(cfg.mag_field_t, cfg.mag_inclination_deg,
                                                cfg.mag_declination_deg), cfg.mag_noise_t, r_mag)
        self.baro = Barometer(cfg.baro_ground_alt_m, cfg.baro_noise_pa, r_baro)
        self.scenario = scenario or Scenario()
        if self.scenario.hand is not None:
            self.scenario.hand.yaw0 = math.radians(cfg.initial_rpy_deg[2])
        self.camera = None
        if cfg.camera_enabled:
            cam_params = cam_params or CameraParams()
            room = room or Room(cfg.room_bounds, seed=cfg.room_seed)
            self.camera = Camera(cam_params, room, seed=int(r_cam.integers(2 ** 31)))
            self.every['cam'] = _every(self.rate, cam_params.rate_hz)
            self._half_exp = int(round(0.5 * cam_params.exposure_s * self.rate))
            self._poses = deque(maxlen=2 * self._half_exp + 1)
        self.tick = 0
        self.rpm_cmd = (0.0, 0.0, 0.0, 0.0)
        self._apply_hand()
        self._record_pose()

    # -- inputs -------------------------------------------------------------------------------
    def set_command(self, pwm4, armed=True):
        """Hold ESC pulse widths [us] from now on (already validated by the caller)."""
        self.rpm_cmd = command_to_rpm(pwm4, armed, self.mot)

    def motors_off(self):
        self.rpm_cmd = (0.0, 0.0, 0.0, 0.0)

    # -- clock --------------------------------------------------------------------------------
    @property
    def t(self):
        """Simulated time since the start [s]."""
        return self.tick / self.rate

    def tick_ns(self, tick=None):
        """Nanoseconds since the start of tick `tick` (default: now), exact integer."""
        tick = self.tick if tick is None else tick
        return (tick * 1_000_000_000) // self.rate

    def due(self, name, tick=None):
        tick = self.tick if tick is None else tick
        e = self.every.get(name, 0)
        return e > 0 and tick % e == 0

    # -- stepping -----------------------------------------------------------------------------
    def step(self):
        """Advance one physics tick with the held command."""
        self.quad.step(self.rpm_cmd, self.dt)
        self.tick += 1
        self._apply_hand()
        self._record_pose()

    def _apply_hand(self):
        hand = self.scenario.hand
        if hand is not None and hand.active(self.t):
            q, w, _ = hand.attitude(self.t)
            self.quad.set_attitude(q, w)

    def _hand_active(self):
        hand = self.scenario.hand
        return hand is not None and hand.active(self.t)

    def _record_pose(self):
        if self.camera is not None:
            s = self.quad.s
            self._poses.append((s[0:3], s[6:10]))

    # -- outputs ------------------------------------------------------------------------------
    def specific_force(self):
        """What an accelerometer at the CG reads now, base_link [m/s^2] (noise-free)."""
        return self.quad.specific_force(kinematic=self._hand_active())

    def imu_sample(self):
        """(gyro [rad/s], accel [m/s^2]) in base_link at the current tick."""
        return self.imu.sample(self.quad.s[10:13], self.specific_force())

    def mag_sample(self):
        return self.mag.sample(self.quad.s[6:10])

    def baro_sample(self):
        return self.baro.sample(self.quad.s[2])

    def rc_sample(self):
        return self.scenario.rc.channels(self.t)

    def ground_truth(self):
        """(p [m] map, q w x y z, v_body [m/s], w_body [rad/s])."""
        s = self.quad.s
        q = np.array(s[6:10])
        v_body = to_rotation(q).T @ np.array(s[3:6])
        return np.array(s[0:3]), q, v_body, np.array(s[10:13])

    def frame_due(self):
        """Tick of the frame whose exposure ends now, or None."""
        if self.camera is None:
            return None
        ft = self.tick - self._half_exp
        if ft >= 0 and ft % self.every['cam'] == 0:
            return ft
        return None

    def render_frame(self):
        """mono8 image for the frame whose exposure just ended (call when frame_due())."""
        poses = [self.camera.camera_pose(p, q) for p, q in self._poses]
        return self.camera.render(poses)
