"""sim_node's parameters: the one table (pure Python) the node declares from.

`config/sim.yaml` and the parameter table of the package README are generated from SIM_PARAMS
(`python -m quad_sim.sim_params --yaml` / `--markdown`); a unit test compares them, so the
defaults cannot drift apart.
"""
import sys

from quad_common.params import markdown, Param, yaml_text

NODE = 'sim_node'
_I31 = 2 ** 31 - 1

SIM_PARAMS = (
    # time
    Param('time_mode', 'realtime', 'realtime or lockstep'),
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
CHOICES = {'time_mode': ('realtime', 'lockstep'), 'rig': ('free', 'gimbal', 'single_axis'),
           'single_axis': ('roll', 'pitch'), 'on_duration': ('exit', 'hold')}
LENGTHS = {'initial_position': 3, 'initial_rpy_deg': 3, 'camera_distortion': 5,
           'camera_mount_rpy_deg': 3, 'camera_mount_xyz': 3, 'room_bounds': 6}

YAML_HEADER = """sim_node parameters, every one with its default and unit. Generated from
quad_sim/sim_params.py (python -m quad_sim.sim_params --yaml > config/sim.yaml); a unit test
keeps the two equal.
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


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if argv == ['--yaml']:
        sys.stdout.write(yaml_text(NODE, SIM_PARAMS, YAML_HEADER))
    elif argv == ['--markdown']:
        sys.stdout.write(markdown(SIM_PARAMS))
    else:
        print('usage: python -m quad_sim.sim_params --yaml | --markdown', file=sys.stderr)
        return 2
    return 0


if __name__ == '__main__':
    sys.exit(main())
