"""dcm_node's and controller_node's parameters, one table each (pure Python: no rclpy).

Each node declares its parameters from its table (quad_common.node.declare) and builds its
core's configuration with `dcm_config` / `controller_config`; `config/dcm.yaml`,
`config/controller.yaml` and the parameter tables of the package README are written from the
tables, by `shipped` (scripts/write_params.py rewrites them; test/test_parameters.py fails when
they differ). Defaults come from the cores' dataclasses.
"""
import math
import pathlib

from quad_common.params import defaults, markdown, Param, Shipped, yaml_text

from . import controller as ctl
from . import dcm
from .autopilot import AutopilotConfig
from .estimator import EstimatorConfig
from .supervisor import SOURCES, SupervisorConfig

_D = dcm.DcmParams()
_E = EstimatorConfig()
GAIN = (0.0, 100.0)     # DCM PI gains [rad/s per rad, rad/s^2 per rad]
ROBUST = 'robust: '

DCM_NODE = (
    Param('kp_rp', _D.kp_rp, 'roll/pitch P gain', 'rad/s per rad', GAIN),
    Param('ki_rp', _D.ki_rp, 'roll/pitch I gain (gyro bias estimate)', 'rad/s^2 per rad', GAIN),
    Param('kp_yaw', _D.kp_yaw, 'magnetometer yaw P gain', 'rad/s per rad', GAIN),
    Param('ki_yaw', _D.ki_yaw, 'magnetometer yaw I gain', 'rad/s^2 per rad', GAIN),
    Param('accel_lpf_tau', _D.accel_lpf_tau, 'accelerometer low-pass time constant, 0 = off',
          's', (0.0, 10.0)),
    Param('accel_weight_band', _D.accel_weight_band,
          'deviation abs(1 - norm(a)/g) at which the accelerometer weight reaches 0', '',
          (0.01, 10.0)),
    Param('gravity', _D.gravity, 'gravity magnitude', 'm/s^2', (1.0, 20.0)),
    Param('integral_limit', _D.integral_limit, 'max gyro bias estimate per axis', 'rad/s',
          (0.0, 10.0)),
    Param('declination', _D.declination,
          'magnetic declination, east positive; 0: magnetic north = ENU +y', 'rad',
          (-math.pi, math.pi)),
    Param('use_mag', _D.use_mag, 'use the magnetometer for yaw'),
    Param('second_order', _D.second_order,
          'second-order kinematic update (false = thesis eq. 3.32)'),
    Param('mode', _D.mode, "drift correction: 'robust' or 'thesis' (eq. 3.32-3.49, fixed PI "
          'gains)'),
    Param('startup_time', _D.startup_time,
          ROBUST + 'start-up phase (gyro bias averaged while still)', 's', (0.0, 60.0)),
    Param('kp_startup', _D.kp_startup, ROBUST + 'roll/pitch P gain in the start-up phase',
          'rad/s per rad', GAIN),
    Param('still_rate', _D.still_rate,
          ROBUST + 'low-passed gyro deviation that ends the still average', 'rad/s',
          (0.0, 10.0)),
    Param('kp_min', _D.kp_min, ROBUST + 'roll/pitch P gain at zero accelerometer trust',
          'rad/s per rad', GAIN),
    Param('accel_noise', _D.accel_noise, ROBUST + 'RMS of norm(a)/g - 1 that halves the '
          'accelerometer trust', '', (1e-6, 10.0)),
    Param('accel_error_ref', _D.accel_error_ref,
          ROBUST + 'roll/pitch disagreement RMS that halves the trust', 'rad', (1e-6, 10.0)),
    Param('trust_tau', _D.trust_tau, ROBUST + 'time constant of the trust statistics', 's',
          (1e-3, 100.0)),
    Param('ki_rate_band', _D.ki_rate_band,
          ROBUST + 'body rate at which the bias integral stops', 'rad/s', (1e-6, 100.0)),
    Param('k_align', _D.k_align, ROBUST + 'accelerometer misalignment adaptation gain, 0 = off',
          '1/rad', (0.0, 1000.0)),
    Param('align_info_half', _D.align_info_half,
          ROBUST + 'trusted excitation (integral of w omega^2 dt) at which the misalignment '
          'gain has halved, 0 = constant gain', 'rad^2/s', (0.0, 1000.0)),
    Param('align_limit', _D.align_limit,
          ROBUST + 'max accelerometer misalignment estimate per axis', 'rad', (0.0, 0.5)),
    Param('align_significance', _D.align_significance,
          ROBUST + 'misalignment estimate applied per axis as d^2 / (d^2 + this * V), V the '
          "sum of its squared increments (a noise walk's variance); 0 = all applied", '',
          (0.0, 1e6)),
    Param('mag_error_ref', _D.mag_error_ref,
          ROBUST + 'deviation of the field from its start-up reference (norm(m) / norm(m_ref) '
          '- 1 and the vertical component of the unit field, low-passed over 0.1 s) that '
          'halves the magnetometer trust', '',
          (1e-6, 10.0)),
    Param('max_dt', _E.max_dt, 'longer stamp gaps are not integrated', 's', (0.001, 10.0)),
    Param('mag_timeout', _E.mag_timeout, 'magnetometer samples older than this are not used',
          's', (0.0, 10.0)),
    Param('init_average', _E.init_average,
          'average this long of samples for the initial attitude', 's', (0.0, 10.0)),
    Param('init_mag_wait', _E.init_mag_wait,
          'wait this long for a magnetometer sample before initialising without one', 's',
          (0.0, 60.0)),
    Param('reset_on_backwards_jump', _E.reset_jump,
          'a stamp this far backwards is a time reset: re-initialise', 's', (0.0, 1e6)),
    Param('orientation_stddev_rp', 0.02,
          'reported roll/pitch standard deviation (orientation_covariance)', 'rad', (0.0, 10.0)),
    Param('orientation_stddev_yaw', 0.05, 'reported yaw standard deviation', 'rad',
          (0.0, 10.0)),
    Param('gyro_limit', _E.gyro_limit, 'gyro magnitudes above this are rejected', 'rad/s',
          (0.0, 1e3)),
    Param('accel_limit', _E.accel_limit, 'accel magnitudes above this are rejected', 'm/s^2',
          (0.0, 1e4)),
    Param('mag_limit', _E.mag_limit, 'magnetic field magnitudes above this are rejected', 'T',
          (0.0, 1.0)),
    Param('reliable', False,
          'reliable QoS on /imu/data_raw, /imu/mag and /imu/data (lockstep replay)'),
)

DCM_YAML_HEADER = """dcm_node parameters (quad_attitude; DCM estimator, thesis section 3.2),
written from the table in quad_attitude/parameters.py (edit it there, then rewrite this file
with scripts/write_params.py). Use with:
  scripts/ros2run quad_attitude dcm_node --ros-args \\
    --params-file src/quad_attitude/config/dcm.yaml"""

_DCM_CORE = tuple(f for f in dcm.DcmParams.__dataclass_fields__)
_ESTIMATOR = {'max_dt': 'max_dt', 'mag_timeout': 'mag_timeout', 'init_average': 'init_average',
              'init_mag_wait': 'init_mag_wait', 'reset_on_backwards_jump': 'reset_jump',
              'gyro_limit': 'gyro_limit', 'accel_limit': 'accel_limit',
              'mag_limit': 'mag_limit'}


def dcm_config(values):
    """EstimatorConfig of dcm_node's parameter values; ValueError names a bad `mode`."""
    if values['mode'] not in dcm.MODES:
        raise ValueError(f"parameter mode = {values['mode']!r} must be one of "
                         f"{', '.join(dcm.MODES)}")
    params = dcm.DcmParams(**{k: values[k] for k in _DCM_CORE})
    return EstimatorConfig(params=params, **{v: values[k] for k, v in _ESTIMATOR.items()})


def orientation_covariance(values):
    """Row-major 3x3 orientation covariance reported on /imu/data [rad^2]."""
    rp, y = values['orientation_stddev_rp'] ** 2, values['orientation_stddev_yaw'] ** 2
    return [rp, 0.0, 0.0, 0.0, rp, 0.0, 0.0, 0.0, y]


# -- controller_node ---------------------------------------------------------------------
_V = ctl.VehicleParams()
_C = ctl.ControllerParams()
_S = SupervisorConfig()
K = (0.0, 1e3)


def _axis(axis):
    g = ctl.TABLE_34[axis]
    return (
        Param(f'{axis}.kp', g.kp, f'{axis} angle gain Kp', '1/s', K),
        Param(f'{axis}.ki', g.ki, f'{axis} integral gain Ki', '1/s^2', K),
        Param(f'{axis}.kd', g.kd, f'{axis} rate gain Kd', 'N s/rad', K),
        Param(f'{axis}.i_limit', g.i_limit, f'{axis} clamp of Ki*integral', 'rad/s', K),
        Param(f'{axis}.rate_limit', g.rate_limit, f'{axis} rate command clamp', 'rad/s', K),
        Param(f'{axis}.u_limit', g.u_limit, f'{axis} output clamp (force-equivalent torque)',
              'N', K))


CONTROLLER_NODE = _axis('roll') + _axis('pitch') + _axis('yaw') + (
    Param('b', _V.b, 'thrust coefficient', 'N/rpm^2', (0.0, 1.0)),
    Param('d', _V.d, 'drag coefficient', 'N m/rpm^2', (0.0, 1.0)),
    Param('arm', _V.arm, 'arm length', 'm', (0.0, 10.0)),
    Param('motor_map_slope', _V.map_slope, 'motor map Omega = slope PWM + offset (Table 3.1 '
          'fit)', 'rpm/us', (0.0, 1e3)),
    Param('motor_map_offset', _V.map_offset, 'motor map offset', 'rpm', (-1e5, 1e5)),
    Param('pwm_min', _V.pwm_min, 'stopped pulse', 'us'),
    Param('pwm_idle', _V.pwm_idle, 'lowest armed pulse', 'us'),
    Param('pwm_max', _V.pwm_max, 'highest pulse', 'us'),
    Param('rpm_max', _V.rpm_max, 'rotor speed limit', 'rpm', (0.0, 1e5)),
    Param('yaw_mode', _C.yaw_mode, "'heading' (absolute heading reference) or 'rate'"),
    Param('rc_sign', list(_C.rc_sign), 'stick signs roll, pitch, yaw (+1 / -1)'),
    Param('max_angle_deg', math.degrees(_C.max_angle),
          'roll/pitch reference at full stick (500 us)', 'deg', (0.0, 90.0)),
    Param('yaw_max_angle_deg', math.degrees(_C.yaw_max_angle),
          'heading mode: yaw reference at full stick', 'deg', (0.0, 180.0)),
    Param('yaw_center_deg', math.degrees(_C.yaw_center),
          'heading mode: yaw reference at centred stick', 'deg', (-180.0, 180.0)),
    Param('yaw_rate_max_deg', math.degrees(_C.yaw_rate_max),
          'rate mode: yaw rate at full stick', 'deg/s', (0.0, 1e3)),
    Param('throttle_cutoff_us', _C.throttle_cutoff_us,
          'throttle at or below this: disarmed, motors at pwm_min', 'us', (900.0, 2000.0)),
    Param('attitude_source', _S.source, "'rc' (channel 5 >= 1500 us = vision), 'imu' or "
          "'vision'"),
    Param('vision_timeout', _S.vision_timeout,
          'vision pose older than this (imu stamp - pose stamp) is stale', 's', (0.0, 10.0)),
    Param('vision_max_disagreement_deg', _S.vision_max_disagreement_deg,
          'vision roll or pitch further than this from the IMU attitude is not used; '
          '0 = no check', 'deg', (0.0, 180.0)),
    Param('vision_sustained_disagreement_deg', _S.vision_sustained_disagreement_deg,
          'vision roll or pitch further than this from the IMU attitude for '
          'vision_sustained_s is not used either (a filter locked onto a wrong attitude); '
          '0 = no check', 'deg', (0.0, 180.0)),
    Param('vision_sustained_s', _S.vision_sustained_s,
          'see vision_sustained_disagreement_deg', 's', (0.0, 10.0)),
    Param('vision_agree_s', _S.vision_agree_s,
          'after a disagreement, vision is used again once it agrees for this long', 's',
          (0.0, 10.0)),
    Param('rc_timeout', _S.rc_timeout, 'no /rc/in for this long (stamp time): failsafe', 's',
          (0.0, 10.0)),
    Param('attitude_timeout', _S.attitude_timeout,
          'IMU attitude older than this: motors stopped', 's', (0.0, 10.0)),
    Param('failsafe_throttle_us', _S.failsafe_throttle_us, 'throttle limit during RC failsafe',
          'us', (1000.0, 2000.0)),
    Param('failsafe_disarm_s', _S.failsafe_disarm_s,
          'RC failsafe lasting this long stops the motors', 's', (0.0, 1e3)),
    Param('max_dt', _S.max_dt, 'longer gaps between IMU samples are not integrated', 's',
          (0.0, 10.0)),
    Param('imu_sync_timeout', 0.02,
          'wait at most this long (wall clock) for the /imu/data sample of a raw sample '
          'before answering it with the latest attitude; 0 = no wait', 's', (0.0, 10.0)),
    Param('status_rate_hz', 10.0, 'status publication rate', 'Hz', (0.1, 100.0)),
    Param('vision_delay', 0.0, 'a /vslam/pose is used from the first IMU sample stamped more '
          'than this after it; in lockstep the vision_delay of sim_node (by then the sim '
          'has waited for the frame), 0 = as poses come', 's', (0.0, 5.0)),
)

CONTROLLER_YAML_HEADER = """controller_node parameters (quad_attitude; two-loop PID, thesis
Table 3.4 gains), written from the table in quad_attitude/parameters.py (edit it there,
then rewrite this file
with scripts/write_params.py). Use with:
  scripts/ros2run quad_attitude controller_node --ros-args \\
    --params-file src/quad_attitude/config/controller.yaml
Per-axis gains: rate_cmd = kp e + ki integral(e), u = kd (rate_cmd - omega); u is a
force-equivalent torque input [N] (torque = arm * u). config/gains_table33.yaml and
config/gains_table34.yaml hold the two thesis gain sets alone."""


def controller_config(values):
    """(ControllerParams, SupervisorConfig, problems) of controller_node's parameter values.

    A bad yaw_mode, rc_sign or attitude_source is replaced by its default (the node logs
    each problem as an error and keeps running)."""
    problems = []
    yaw_mode = values['yaw_mode']
    if yaw_mode not in ('heading', 'rate'):
        problems.append(f"yaw_mode {yaw_mode!r} unknown: using 'heading'")
        yaw_mode = 'heading'
    sign = list(values['rc_sign'])
    if len(sign) != 3:
        problems.append('rc_sign needs 3 entries: using [1, 1, 1]')
        sign = [1.0, 1.0, 1.0]
    source = values['attitude_source']
    if source not in SOURCES:
        problems.append(f'attitude_source {source!r} unknown: using rc')
        source = 'rc'
    gains = {axis: ctl.AxisGains(**{k: values[f'{axis}.{k}'] for k in
                                    ('kp', 'ki', 'kd', 'i_limit', 'rate_limit', 'u_limit')})
             for axis in ctl.AXES}
    vehicle = ctl.VehicleParams(
        b=values['b'], d=values['d'], arm=values['arm'], map_slope=values['motor_map_slope'],
        map_offset=values['motor_map_offset'], pwm_min=values['pwm_min'],
        pwm_idle=values['pwm_idle'], pwm_max=values['pwm_max'], rpm_max=values['rpm_max'])
    params = ctl.ControllerParams(
        gains=gains, vehicle=vehicle, max_angle=math.radians(values['max_angle_deg']),
        yaw_mode=yaw_mode, yaw_max_angle=math.radians(values['yaw_max_angle_deg']),
        yaw_center=math.radians(values['yaw_center_deg']),
        yaw_rate_max=math.radians(values['yaw_rate_max_deg']),
        rc_sign=tuple(float(s) for s in sign),
        throttle_cutoff_us=values['throttle_cutoff_us'])
    sup = SupervisorConfig(
        source=source, vision_timeout=values['vision_timeout'],
        vision_max_disagreement_deg=values['vision_max_disagreement_deg'],
        vision_sustained_disagreement_deg=values['vision_sustained_disagreement_deg'],
        vision_sustained_s=values['vision_sustained_s'],
        vision_agree_s=values['vision_agree_s'], rc_timeout=values['rc_timeout'],
        attitude_timeout=values['attitude_timeout'],
        failsafe_throttle_us=values['failsafe_throttle_us'],
        failsafe_disarm_s=values['failsafe_disarm_s'], max_dt=values['max_dt'],
        pwm_min=values['pwm_min'])
    return params, sup, problems


# autopilot_node: the reference and supervisor rows of controller_node, and its own.
_AUTOPILOT_SHARED = ('yaw_mode', 'rc_sign', 'max_angle_deg', 'yaw_max_angle_deg', 'yaw_center_deg',
                     'yaw_rate_max_deg', 'throttle_cutoff_us', 'attitude_source',
                     'vision_timeout', 'vision_max_disagreement_deg',
                     'vision_sustained_disagreement_deg', 'vision_sustained_s', 'vision_agree_s',
                     'rc_timeout', 'attitude_timeout', 'failsafe_throttle_us',
                     'failsafe_disarm_s', 'max_dt', 'status_rate_hz')
_A = AutopilotConfig()
AUTOPILOT_NODE = tuple(p for p in CONTROLLER_NODE if p.name in _AUTOPILOT_SHARED) + (
    Param('correction_tau', _A.correction_tau, 'low-pass time constant of the vision - '
          'autopilot attitude difference folded into the target', 's', (1e-3, 100.0)),
    Param('max_correction_deg', _A.max_correction_deg, 'a larger vision - autopilot '
          'difference is not folded in', 'deg', (0.0, 90.0)),
    Param('max_pair_gap', _A.max_pair_gap, 'autopilot attitudes further than this from a '
          'vision stamp are not paired with it', 's', (1e-3, 1.0)),
    Param('on_vision_loss', 'stabilize', 'vision requested (ch 5) but stale or disagreeing: '
          'stabilize = no targets (the setpoint_fallback_mode of bridge_node, STABILIZE: the '
          'autopilot on its own attitude and the sticks of the pilot), imu = targets on the '
          'own attitude of the autopilot'),
    Param('target_topic', '/bridge_node/attitude_target', 'attitude target out '
          '(geometry_msgs/QuaternionStamped, base_link in map)'),
    Param('thrust_topic', '/bridge_node/thrust_target', 'thrust target out (std_msgs/Float32, '
          '0..1; ArduPilot: climb rate, 0.5 = hold)'),
)

AUTOPILOT_YAML_HEADER = """autopilot_node parameters (quad_attitude; the stable-mode outer loop for
an autopilot that holds attitude itself: GUIDED_NOGPS attitude + thrust targets through
bridge_node), written from the table in quad_attitude/parameters.py (edit it there, then
rewrite this file
with scripts/write_params.py). Use with:
  scripts/ros2run quad_attitude autopilot_node --ros-args \\
    --params-file src/quad_attitude/config/autopilot.yaml"""


def autopilot_config(values):
    """(ControllerParams, SupervisorConfig, AutopilotConfig, problems) of autopilot_node's
    parameter values (controller_node's defaults for the rows it does not have)."""
    params, sup, problems = controller_config({**defaults(CONTROLLER_NODE), **values})
    if values['on_vision_loss'] not in ('stabilize', 'imu'):
        loss = values['on_vision_loss']
        problems.append(f'on_vision_loss {loss!r} unknown: using stabilize')
    ap = AutopilotConfig(correction_tau=values['correction_tau'],
                         max_correction_deg=values['max_correction_deg'],
                         max_pair_gap=values['max_pair_gap'],
                         stop_on_vision_loss=values['on_vision_loss'] != 'imu')
    return params, sup, ap, problems


def shipped(pkg_dir):
    """The config files and README tables of the package at pkg_dir (quad_common.params)."""
    pkg = pathlib.Path(pkg_dir)
    nodes = (('dcm_node', DCM_NODE, DCM_YAML_HEADER, 'dcm.yaml'),
             ('controller_node', CONTROLLER_NODE, CONTROLLER_YAML_HEADER, 'controller.yaml'),
             ('autopilot_node', AUTOPILOT_NODE, AUTOPILOT_YAML_HEADER, 'autopilot.yaml'))
    return Shipped(
        tuple((pkg / 'config' / f, yaml_text(n, t, h)) for n, t, h, f in nodes),
        pkg / 'README.md',
        tuple((f'<!-- {n} parameters: written from quad_attitude/parameters.py -->\n',
               f'<!-- end of {n} parameters -->\n', markdown(t)) for n, t, _, _ in nodes))
