"""sim_node's one parameter table: the shipped YAML, the README and the core defaults agree."""
import pathlib

import pytest
from quad_common.params import defaults, shipped_problems, WRITE_COMMAND
from quad_sim.camera import CameraParams
from quad_sim.sensors import ImuNoise
from quad_sim.sim_params import check, CHOICES, LENGTHS, shipped, SIM_PARAMS
from quad_sim.simulator import SimConfig

PKG = pathlib.Path(__file__).resolve().parents[1]


def test_config_yaml_and_readme_table_are_the_table():
    assert shipped_problems(shipped(PKG)) == [], f'run {WRITE_COMMAND}'


def test_names_unique_and_defaults_in_range():
    names = [p.name for p in SIM_PARAMS]
    assert len(names) == len(set(names))
    for p in SIM_PARAMS:
        if p.range is not None:
            p.check(p.default)
    d = defaults(SIM_PARAMS)
    assert set(CHOICES) <= set(d) and set(LENGTHS) <= set(d)
    check(d)
    for name, n in LENGTHS.items():
        bad = dict(d, **{name: [0.0] * (n + 1)})
        with pytest.raises(ValueError, match=name):
            check(bad)
    with pytest.raises(ValueError, match='rig'):
        check(dict(d, rig='tripod'))


# sim_node parameter -> (core dataclass, field): the node's defaults are the core's defaults
CORE = {
    'physics_rate_hz': (SimConfig, 'physics_rate_hz'), 'imu_rate_hz': (SimConfig, 'imu_rate_hz'),
    'mag_rate_hz': (SimConfig, 'mag_rate_hz'), 'baro_rate_hz': (SimConfig, 'baro_rate_hz'),
    'rc_rate_hz': (SimConfig, 'rc_rate_hz'), 'ground_truth_rate_hz': (SimConfig, 'gt_rate_hz'),
    'camera_enabled': (SimConfig, 'camera_enabled'), 'rig': (SimConfig, 'rig'),
    'rig_limit_deg': (SimConfig, 'rig_limit_deg'), 'single_axis': (SimConfig, 'single_axis'),
    'restitution': (SimConfig, 'restitution'),
    'initial_position': (SimConfig, 'initial_position'),
    'initial_rpy_deg': (SimConfig, 'initial_rpy_deg'), 'ground_z': (SimConfig, 'ground_z'),
    'seed': (SimConfig, 'seed'), 'room_seed': (SimConfig, 'room_seed'),
    'room_bounds': (SimConfig, 'room_bounds'), 'mag_field_t': (SimConfig, 'mag_field_t'),
    'mag_inclination_deg': (SimConfig, 'mag_inclination_deg'),
    'mag_declination_deg': (SimConfig, 'mag_declination_deg'),
    'mag_noise_t': (SimConfig, 'mag_noise_t'),
    'baro_ground_alt_m': (SimConfig, 'baro_ground_alt_m'),
    'baro_noise_pa': (SimConfig, 'baro_noise_pa'),
    'gyro_noise_density': (ImuNoise, 'gyro_noise_density'),
    'gyro_bias_init': (ImuNoise, 'gyro_bias_init'), 'gyro_bias_walk': (ImuNoise, 'gyro_bias_walk'),
    'accel_noise_density': (ImuNoise, 'accel_noise_density'),
    'accel_bias_init': (ImuNoise, 'accel_bias_init'),
    'accel_bias_walk': (ImuNoise, 'accel_bias_walk'),
    'camera_width': (CameraParams, 'width'), 'camera_height': (CameraParams, 'height'),
    'camera_fx': (CameraParams, 'fx'), 'camera_fy': (CameraParams, 'fy'),
    'camera_distortion': (CameraParams, 'dist'), 'camera_rate_hz': (CameraParams, 'rate_hz'),
    'camera_exposure_s': (CameraParams, 'exposure_s'),
    'camera_noise_std': (CameraParams, 'noise_std'),
    'camera_blur_max_samples': (CameraParams, 'blur_max_samples'),
    'camera_blur_px_per_sample': (CameraParams, 'blur_px_per_sample'),
    'camera_mount_rpy_deg': (CameraParams, 'mount_rpy_deg'),
    'camera_mount_xyz': (CameraParams, 'mount_xyz'),
}


def test_node_defaults_are_the_core_defaults():
    d = defaults(SIM_PARAMS)
    for name, (cls, field) in CORE.items():
        core = getattr(cls(), field)
        value = d[name]
        if isinstance(core, tuple):
            core = list(core)
        assert value == core, (name, value, core)
    # principal point: -1 means the image centre, which is the core's default
    cam = CameraParams()
    assert d['camera_cx'] < 0 and cam.cx == (cam.width - 1) / 2.0
    assert d['camera_cy'] < 0 and cam.cy == (cam.height - 1) / 2.0
