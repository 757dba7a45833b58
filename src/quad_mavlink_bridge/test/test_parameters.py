"""bridge_node's parameter table is the single source of config/bridge.yaml and the README table.

Run with QUAD_WRITE_PARAMS=1 to rewrite both files from the table after changing it.
"""
import os
import pathlib

import pytest
from quad_common.params import check_block, defaults, markdown, yaml_text

from quad_mavlink_bridge.link import mavlink
from quad_mavlink_bridge.parameters import (BRIDGE_NODE, MAV_COMP_ID_ONBOARD_COMPUTER,
                                            problems, YAML_HEADER)

PKG = pathlib.Path(__file__).resolve().parents[1]
CONFIG = PKG / 'config' / 'bridge.yaml'
README = PKG / 'README.md'
BEGIN = '<!-- parameters: written from quad_mavlink_bridge/parameters.py -->\n'
END = '<!-- end of parameters -->\n'
WRITE = os.environ.get('QUAD_WRITE_PARAMS') == '1'


def test_config_yaml_is_the_table():
    want = yaml_text('bridge_node', BRIDGE_NODE, YAML_HEADER)
    if WRITE:
        CONFIG.write_text(want)
    assert CONFIG.read_text() == want, \
        'config/bridge.yaml differs from the table: QUAD_WRITE_PARAMS=1 rewrites it'


def test_readme_table_is_the_table():
    problem = check_block(README, BEGIN, END, markdown(BRIDGE_NODE), WRITE)
    assert problem is None, problem + ' (QUAD_WRITE_PARAMS=1 rewrites it)'


def test_table_is_consistent():
    names = [p.name for p in BRIDGE_NODE]
    assert len(names) == len(set(names))
    for p in BRIDGE_NODE:
        assert p.check(p.default) == p.default, p.name  # every default in its range and type
        assert p.description and '|' not in p.description, p.name  # (a README cell)
    assert MAV_COMP_ID_ONBOARD_COMPUTER == mavlink.MAV_COMP_ID_ONBOARD_COMPUTER
    assert problems(defaults(BRIDGE_NODE)) == []


@pytest.mark.parametrize('name,value,text', [
    ('vision_message', 'odometry', 'vision_message must be one of'),
    ('imu_message', 'highres_imu', 'imu_message must be one of'),
    ('servo_to_rotor', [1, 1, 2, 3], 'servo_to_rotor must be 4 distinct'),
    ('servo_to_rotor', [1, 2, 3], 'servo_to_rotor must be 4 distinct'),
    ('servo_to_rotor', [0, 1, 2, 3], 'servo_to_rotor must be 4 distinct'),
])
def test_problems_name_the_parameter(name, value, text):
    p = dict(defaults(BRIDGE_NODE), **{name: value})
    (got_name, reason), = problems(p)
    assert got_name == name and text in reason
