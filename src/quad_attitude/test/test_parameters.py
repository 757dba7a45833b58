"""dcm_node's, controller_node's and autopilot_node's parameter tables are the single source
of their config files and README tables (scripts/write_params.py rewrites them)."""
import math
import pathlib

import pytest
from quad_attitude import controller as ctl
from quad_attitude import dcm
from quad_attitude.estimator import EstimatorConfig
from quad_attitude.parameters import (autopilot_config, AUTOPILOT_NODE, controller_config,
                                      CONTROLLER_NODE, dcm_config, DCM_NODE,
                                      orientation_covariance, shipped)
from quad_attitude.supervisor import SupervisorConfig
from quad_common.params import defaults, shipped_problems, WRITE_COMMAND

PKG = pathlib.Path(__file__).resolve().parents[1]


def test_config_files_and_readme_tables_are_the_tables():
    assert shipped_problems(shipped(PKG)) == [], f'run {WRITE_COMMAND}'


@pytest.mark.parametrize('table', [DCM_NODE, CONTROLLER_NODE, AUTOPILOT_NODE])
def test_table_is_consistent(table):
    names = [p.name for p in table]
    assert len(names) == len(set(names))
    for p in table:
        assert p.check(p.default) == p.default, p.name
        assert p.description and '|' not in p.description, p.name


def test_defaults_give_the_cores_defaults():
    cfg = dcm_config(defaults(DCM_NODE))
    assert cfg == EstimatorConfig()
    assert orientation_covariance(defaults(DCM_NODE))[8] == pytest.approx(0.05 ** 2)
    params, sup, problems = controller_config(defaults(CONTROLLER_NODE))
    assert problems == [] and sup == SupervisorConfig()
    assert params == ctl.ControllerParams()


def test_bad_values_named():
    with pytest.raises(ValueError, match='mode'):
        dcm_config(dict(defaults(DCM_NODE), mode='fast'))
    v = dict(defaults(CONTROLLER_NODE), yaw_mode='spin', rc_sign=[1.0], attitude_source='gps')
    params, sup, problems = controller_config(v)
    assert params.yaw_mode == 'heading' and params.rc_sign == (1.0, 1.0, 1.0)
    assert sup.source == 'rc' and len(problems) == 3
    v = dict(defaults(CONTROLLER_NODE), **{'roll.kp': 9.8, 'max_angle_deg': 30.0})
    params, _, _ = controller_config(v)
    assert params.gains['roll'].kp == 9.8 and params.max_angle == math.radians(30.0)
    assert dcm_config(dict(defaults(DCM_NODE), mode='thesis')).params.mode == 'thesis'
    assert dcm.MODES == ('robust', 'thesis')


def test_autopilot_rows_are_the_controllers():
    """The reference and supervisor rows of autopilot_node are controller_node's own; its
    defaults give the same reference and supervisor configuration."""
    ctl_rows = {p.name: p for p in CONTROLLER_NODE}
    shared = [p for p in AUTOPILOT_NODE if p.name in ctl_rows]
    assert len(shared) >= 15 and all(p == ctl_rows[p.name] for p in shared)
    params, sup, ap, problems = autopilot_config(defaults(AUTOPILOT_NODE))
    c_params, c_sup, _ = controller_config(defaults(CONTROLLER_NODE))
    assert sup == c_sup and params == c_params and not problems
    assert ap.correction_tau > 0
