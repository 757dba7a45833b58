"""sim_node's parameters: the one table (pure Python) the node declares from, and `build`,
which turns their values into the cores' configuration (vehicle, SimConfig, ImuNoise,
CameraParams, scenario, runner.RunConfig).

`config/sim.yaml` and the parameter table of the package README are written from SIM_PARAMS
by `shipped` (scripts/write_params.py rewrites them); a unit test compares them, so the
defaults cannot drift apart.
"""
from dataclasses import replace
import os
import pathlib
from typing import NamedTuple

from quad_common import frames
from quad_common.params import markdown, Param, Shipped, yaml_text
from quad_sim.camera import CameraParams
from quad_sim.params import load_vehicle, MotorParams, VehicleParams
from quad_sim.pilot import load_scenario, Scenario
from quad_sim.runner import RunConfig
from quad_sim.sensors import ImuNoise
from quad_sim.simulator import SimConfig, Simulator
import yaml

NODE = 'sim_node'
_I31 = 2 ** 31 - 1

SIM_PARAMS = (
    # time
    Param('time_mode', 'realtime', 'realtime, lockstep, or ardupilot: ArduPilot SITL '
          '(--model JSON) drives the clock and the motors over SIM_JSON, and the IMU, RC, mag '
          'and baro topics come from the autopilot through bridge_node'),
    Param('ardupilot_port', 9002, 'ardupilot: UDP port the servo packets come to', '',
          (1, 65535)),
    Param('ardupilot_rc_port', 5501, 'ardupilot: RC-input UDP port of SITL (5501 + 10 per -I '
          'instance), fed with the RC of the scenario', '', (1, 65535)),
    Param('ardupilot_timeout', 5.0, 'ardupilot: warn when no servo packet came for this long',
          's', (0.1, 600.0)),
    Param('real_time_factor', 1.0, 'realtime pacing: sim seconds per wall second', '',
          (0.01, 1000.0)),
    Param('lockstep_timeout', 1.0, 'wall time to wait for an answer in lockstep, then warn and '
          'go on', 's', (0.001, 60.0)),
    Param('lockstep_resend', 0.25, 'lockstep: re-publish an unanswered IMU sample after this '
          '(same stamp; 0 = never)', 's', (0.0, 60.0)),
    Param('lockstep_start_wait', 10.0, 'lockstep: wall time to wait at start for the awaited '
          'publishers (/motors/command, /vslam/status)', 's', (0.0, 600.0)),
    Param('start_subscribers', 0, 'wait (up to lockstep_start_wait) until /imu/data_raw has '
          'this many subscribers (and /sim/ground_truth one) before the first tick', '',
          (0, 100)),
    Param('lockstep_wait_command', True, 'lockstep waits for /motors/command per IMU sample'),
    Param('lockstep_vision', False, 'lockstep also waits for /vslam/status per camera frame'),
    Param('vision_delay', 0.1, 'modelled vision processing delay', 's', (0.0, 5.0)),
    Param('duration', 0.0, "stop at this sim time; 0 = the scenario's duration or forever", 's',
          (0.0, 1e6)),
    Param('on_duration', 'exit', 'at duration: exit (code 0) or hold (stop publishing)'),
    Param('exit_linger_s', 0.5, 'wall time to let subscribers drain before exit', 's',
          (0.0, 10.0)),
    Param('start_time', 1000.0, 'sim time of the first tick', 's', (0.0, 4e9)),
    Param('physics_rate_hz', 1200, 'RK4 rate (1200 keeps 200 Hz IMU and 60 Hz camera exact)',
          'Hz', (1000, 20000)),
    # scenario and vehicle
    Param('scenario_file', '', 'pilot/hand scenario YAML (relative: package config dir)'),
    Param('vehicle_file', '', 'vehicle YAML (empty: package config/vehicle.yaml)'),
    Param('motor_tau', -1.0, 'motor time constant; < 0 = from the vehicle file, 0 = thesis',
          's', (-1.0, 2.0)),
    Param('gyroscopic_term', True, 'rotor gyroscopic term J on/off'),
    Param('seed', 0, 'sensor noise seed', '', (0, _I31)),
    # rig
    Param('rig', 'gimbal', 'free, gimbal or single_axis'),
    Param('rig_limit_deg', 20.0, 'hard stops of gimbal / single-axis rig', 'deg', (0.1, 90.0)),
    Param('single_axis', 'pitch', 'free axis of the single-axis rig: roll or pitch'),
    Param('restitution', 0.0, 'hard-stop bounce coefficient', '', (0.0, 1.0)),
    Param('initial_position', [0.0, 0.0, 1.0], 'base_link in map at start (floor at z = 0)',
          'm'),
    Param('initial_rpy_deg', [0.0, 0.0, 0.0], 'initial ZYX Euler attitude', 'deg'),
    Param('ground_z', 0.0, 'floor height for the free rig', 'm', (-100.0, 100.0)),
    # commands
    Param('command_max_age', 0.1, 'realtime: commands older than this (sim) are stale', 's',
          (0.0, 10.0)),
    Param('command_timeout', 0.5, 'realtime: no valid command for this long -> motors off', 's',
          (0.0, 100.0)),
    # sensors
    Param('imu_rate_hz', 200.0, 'IMU rate', 'Hz', (1.0, 2000.0)),
    Param('mag_rate_hz', 50.0, 'magnetometer rate', 'Hz', (0.0, 1000.0)),
    Param('baro_rate_hz', 10.0, 'barometer rate', 'Hz', (0.0, 1000.0)),
    Param('rc_rate_hz', 50.0, 'RC rate', 'Hz', (0.0, 1000.0)),
    Param('ground_truth_rate_hz', 200.0, 'ground-truth rate', 'Hz', (0.0, 2000.0)),
    Param('gyro_noise_density', 3.0e-4, 'gyro white noise', 'rad/s/sqrt(Hz)', (0.0, 1.0)),
    Param('gyro_bias_init', 0.005, 'initial gyro bias std', 'rad/s', (0.0, 1.0)),
    Param('gyro_bias_walk', 2.0e-5, 'gyro bias random walk', 'rad/s^2/sqrt(Hz)', (0.0, 1.0)),
    Param('accel_noise_density', 3.0e-3, 'accel white noise', 'm/s^2/sqrt(Hz)', (0.0, 10.0)),
    Param('accel_bias_init', 0.05, 'initial accel bias std', 'm/s^2', (0.0, 10.0)),
    Param('accel_bias_walk', 1.0e-4, 'accel bias random walk', 'm/s^3/sqrt(Hz)', (0.0, 10.0)),
    Param('mag_field_t', 48e-6, 'Earth field magnitude', 'T', (0.0, 1e-3)),
    Param('mag_inclination_deg', 60.0, 'field dip below horizontal', 'deg', (-90.0, 90.0)),
    Param('mag_declination_deg', 0.0, 'magnetic declination', 'deg', (-180.0, 180.0)),
    Param('mag_noise_t', 0.3e-6, 'magnetometer noise per sample', 'T', (0.0, 1e-3)),
    Param('baro_ground_alt_m', 100.0, 'altitude of the map origin above MSL', 'm',
          (-500.0, 9000.0)),
    Param('baro_noise_pa', 2.0, 'barometer noise per sample', 'Pa', (0.0, 1000.0)),
    # camera
    Param('camera_enabled', True, 'render and publish camera images'),
    Param('camera_width', 640, 'image width', 'px', (16, 4096)),
    Param('camera_height', 480, 'image height', 'px', (16, 4096)),
    Param('camera_fx', 500.0, 'focal length x', 'px', (1.0, 1e5)),
    Param('camera_fy', 500.0, 'focal length y', 'px', (1.0, 1e5)),
    Param('camera_cx', -1.0, 'principal point x; < 0 = image centre (width - 1) / 2', 'px',
          (-1.0, 1e5)),
    Param('camera_cy', -1.0, 'principal point y; < 0 = image centre (height - 1) / 2', 'px',
          (-1.0, 1e5)),
    Param('camera_distortion', [0.0, 0.0, 0.0, 0.0, 0.0], 'plumb_bob k1 k2 p1 p2 k3'),
    Param('camera_rate_hz', 60.0, 'frame rate', 'Hz', (0.1, 1000.0)),
    Param('camera_exposure_s', 0.008, 'exposure (motion blur window)', 's', (0.0, 0.1)),
    Param('camera_noise_std', 2.0, 'pixel noise std', 'grey levels', (0.0, 50.0)),
    Param('camera_blur_max_samples', 5, 'max sub-frames for motion blur (1 = off)', '',
          (1, 32)),
    Param('camera_blur_px_per_sample', 1.0, 'image motion per extra blur sub-frame', 'px',
          (0.1, 100.0)),
    Param('camera_mount_rpy_deg', [0.0, 0.0, 0.0],
          'extra camera rotation about body x y z on top of forward-looking', 'deg'),
    Param('camera_mount_xyz', [0.0, 0.0, 0.0], 'camera centre in base_link', 'm'),
    Param('room_bounds', [-4.0, 4.0, -3.0, 3.0, 0.0, 3.0], 'room box x0 x1 y0 y1 z0 z1', 'm'),
    Param('room_seed', 1, 'room texture seed', '', (0, _I31)),
)

# string parameters with a fixed set of values; list parameters with a fixed length
CHOICES = {'time_mode': ('realtime', 'lockstep', 'ardupilot'),
           'rig': ('free', 'gimbal', 'single_axis'),
           'single_axis': ('roll', 'pitch'), 'on_duration': ('exit', 'hold')}
LENGTHS = {'initial_position': 3, 'initial_rpy_deg': 3, 'camera_distortion': 5,
           'camera_mount_rpy_deg': 3, 'camera_mount_xyz': 3, 'room_bounds': 6}

YAML_HEADER = """sim_node parameters, every one with its default and unit. Written from
quad_sim/sim_params.py by scripts/write_params.py; a unit test keeps the two equal.
Use: scripts/ros2run quad_sim sim_node --ros-args --params-file src/quad_sim/config/sim.yaml"""


def check(values):
    """ValueError unless the choice and list-length rules hold for {name: value}."""
    for name, allowed in CHOICES.items():
        if values[name] not in allowed:
            raise ValueError(f'parameter {name} must be one of {allowed}')
    for name, n in LENGTHS.items():
        if len(values[name]) != n:
            raise ValueError(f'parameter {name} needs {n} numbers')
    return values


class SimSetup(NamedTuple):
    """What sim_node builds from its parameters."""

    vehicle: VehicleParams
    motor: MotorParams
    config: SimConfig
    imu_noise: ImuNoise
    camera: CameraParams
    scenario: Scenario
    scenario_file: str      # as resolved ('' = none)
    time_mode: str
    run: RunConfig
    ardupilot: tuple = None     # time_mode ardupilot: (port, rc_port, timeout [s])

    def command_source(self):
        """The runner's command source: ArduPilot's servo packets, or None (the default,
        /motors/command)."""
        if self.ardupilot is None:
            return None
        from quad_sim.ardupilot_json import ArduPilotCommands, JsonLink
        port, rc_port, timeout = self.ardupilot
        return ArduPilotCommands(JsonLink(port=port, rc_port=rc_port), self.imu_noise,
                                 self.config.seed, timeout)

    def simulator(self):
        return Simulator(self.vehicle, self.motor, self.config, self.imu_noise, self.camera,
                         self.scenario)

    def summary(self, sim):
        """The start-up log line."""
        return (f'{NODE}: rig={self.config.rig} mode={self.time_mode} physics={sim.rate} Hz '
                f'imu={sim.imu.rate:.0f} Hz camera={"on" if sim.camera else "off"} '
                f'motor_tau={self.motor.tau} s seed={self.config.seed} '
                f'duration={self.run.duration} s scenario={self.scenario_file or "-"}')


def build(values, config_dir):
    """SimSetup of the declared parameter values {name: value} (lists may be arrays).

    Relative file names that do not exist as given are looked up in config_dir (the package's
    config/). ValueError for a broken rule (check) or an unreadable vehicle or scenario file."""
    v = check({k: list(x) if isinstance(x, (list, tuple)) or hasattr(x, 'tolist') else x
               for k, x in values.items()})

    def resolve(path):
        if not path or os.path.isabs(path) or os.path.exists(path):
            return path
        return os.path.join(config_dir, path)

    veh_file = resolve(v['vehicle_file']) or os.path.join(config_dir, 'vehicle.yaml')
    scen_file = resolve(v['scenario_file'])
    try:
        veh, mot = load_vehicle(veh_file if os.path.exists(veh_file) else None)
        scenario = load_scenario(scen_file, v['rig_limit_deg'])
    except (KeyError, OSError, yaml.YAMLError) as e:
        raise ValueError(f'{type(e).__name__}: {e}') from None
    if v['motor_tau'] >= 0.0:
        mot = replace(mot, tau=v['motor_tau'])
    veh = replace(veh, gyroscopic=v['gyroscopic_term'])
    ardupilot = v['time_mode'] == 'ardupilot'
    if ardupilot:   # the vehicle ArduPilot flies is built as its '+' frame: rotors reversed
        veh = replace(veh, spin=frames.ARDUCOPTER_PLUS_SPIN)
    cfg = SimConfig(
        physics_rate_hz=v['physics_rate_hz'], imu_rate_hz=v['imu_rate_hz'],
        mag_rate_hz=v['mag_rate_hz'], baro_rate_hz=v['baro_rate_hz'], rc_rate_hz=v['rc_rate_hz'],
        gt_rate_hz=v['ground_truth_rate_hz'], camera_enabled=v['camera_enabled'], rig=v['rig'],
        rig_limit_deg=v['rig_limit_deg'], single_axis=v['single_axis'],
        restitution=v['restitution'], initial_position=tuple(v['initial_position']),
        initial_rpy_deg=tuple(v['initial_rpy_deg']), ground_z=v['ground_z'], seed=v['seed'],
        room_seed=v['room_seed'], room_bounds=tuple(v['room_bounds']),
        mag_field_t=v['mag_field_t'], mag_inclination_deg=v['mag_inclination_deg'],
        mag_declination_deg=v['mag_declination_deg'], mag_noise_t=v['mag_noise_t'],
        baro_ground_alt_m=v['baro_ground_alt_m'], baro_noise_pa=v['baro_noise_pa'])
    noise = ImuNoise(v['gyro_noise_density'], v['gyro_bias_init'], v['gyro_bias_walk'],
                     v['accel_noise_density'], v['accel_bias_init'], v['accel_bias_walk'])
    w, h = v['camera_width'], v['camera_height']
    cam = CameraParams(
        width=w, height=h, fx=v['camera_fx'], fy=v['camera_fy'],
        cx=v['camera_cx'] if v['camera_cx'] >= 0 else (w - 1) / 2.0,
        cy=v['camera_cy'] if v['camera_cy'] >= 0 else (h - 1) / 2.0,
        dist=tuple(v['camera_distortion']), rate_hz=v['camera_rate_hz'],
        exposure_s=v['camera_exposure_s'], noise_std=v['camera_noise_std'],
        blur_max_samples=v['camera_blur_max_samples'],
        blur_px_per_sample=v['camera_blur_px_per_sample'],
        mount_rpy_deg=tuple(v['camera_mount_rpy_deg']), mount_xyz=tuple(v['camera_mount_xyz']))
    lockstep = v['time_mode'] in ('lockstep', 'ardupilot')   # ardupilot: it paces the loop
    run = RunConfig(
        start_ns=int(round(v['start_time'] * 1e9)),
        duration=v['duration'] if v['duration'] > 0 else scenario.duration,
        on_duration=v['on_duration'], exit_linger=v['exit_linger_s'], lockstep=lockstep,
        wait_command=lockstep and not ardupilot and v['lockstep_wait_command'],
        wait_vision=lockstep and not ardupilot and v['lockstep_vision'] and v['camera_enabled'],
        vision_delay=v['vision_delay'], timeout=v['lockstep_timeout'],
        resend=v['lockstep_resend'], start_wait=v['lockstep_start_wait'],
        start_subscribers=v['start_subscribers'], real_time_factor=v['real_time_factor'],
        command_max_age=v['command_max_age'], command_timeout=v['command_timeout'])
    return SimSetup(veh, mot, cfg, noise, cam, scenario, scen_file, v['time_mode'], run,
                    (v['ardupilot_port'], v['ardupilot_rc_port'], v['ardupilot_timeout'])
                    if ardupilot else None)


def shipped(pkg_dir):
    """config/sim.yaml and the README table of the package at pkg_dir (quad_common.params)."""
    pkg = pathlib.Path(pkg_dir)
    return Shipped(((pkg / 'config' / 'sim.yaml', yaml_text(NODE, SIM_PARAMS, YAML_HEADER)),),
                   pkg / 'README.md',
                   (('<!-- sim_params table: generated, do not edit by hand -->\n',
                     '<!-- end of sim_params table -->', markdown(SIM_PARAMS)),))
