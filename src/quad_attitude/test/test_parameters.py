"""dcm_node's and controller_node's parameter tables are the single source of their config
files and README tables. Run with QUAD_WRITE_PARAMS=1 to rewrite both after changing a table.
"""
import math
import os
import pathlib

import pytest
from quad_attitude import controller as ctl
from quad_attitude import dcm
from quad_attitude.estimator import EstimatorConfig
from quad_attitude.parameters import (autopilot_config, AUTOPILOT_NODE, AUTOPILOT_YAML_HEADER,
                                      controller_config, CONTROLLER_NODE,
                                      CONTROLLER_YAML_HEADER, dcm_config, DCM_NODE,
                                      DCM_YAML_HEADER, orientation_covariance)
from quad_attitude.supervisor import SupervisorConfig
from quad_common.params import check_block, defaults, markdown, yaml_text

PKG = pathlib.Path(__file__).resolve().parents[1]
README = PKG / 'README.md'
WRITE = os.environ.get('QUAD_WRITE_PARAMS') == '1'
NODES = [('dcm_node', DCM_NODE, DCM_YAML_HEADER, 'dcm.yaml'),
         ('controller_node', CONTROLLER_NODE, CONTROLLER_YAML_HEADER, 'controller.yaml'),
         ('autopilot_node', AUTOPILOT_NODE, AUTOPILOT_YAML_HEADER, 'autopilot.yaml')]


def _markers(node):
    return (f'<!-- {node} parameters: written from quad_attitude/parameters.py -->\n',
            f'<!-- end of {node} parameters -->\n')


@pytest.mark.parametrize('node,table,header,file', NODES)
def test_config_yaml_is_the_table(node, table, header, file):
    path = PKG / 'config' / file
    want = yaml_text(node, table, header)
    if WRITE:
        path.write_text(want)
    assert path.read_text() == want, \
        f'config/{file} differs from the table: QUAD_WRITE_PARAMS=1 rewrites it'


@pytest.mark.parametrize('node,table,header,file', NODES)
def test_readme_table_is_the_table(node, table, header, file):
    begin, end = _markers(node)
    problem = check_block(README, begin, end, markdown(table), WRITE)
    assert problem is None, problem + ' (QUAD_WRITE_PARAMS=1 rewrites it)'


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
