"""bridge_node's parameter table is the single source of config/bridge.yaml and the README table
(scripts/write_params.py rewrites them)."""
import pathlib

import pytest
from quad_common.params import defaults, shipped_problems, WRITE_COMMAND

from quad_mavlink_bridge.link import mavlink
from quad_mavlink_bridge.parameters import (BRIDGE_NODE, MAV_COMP_ID_ONBOARD_COMPUTER,
                                            problems, shipped)

PKG = pathlib.Path(__file__).resolve().parents[1]


def test_config_yaml_and_readme_table_are_the_table():
    assert shipped_problems(shipped(PKG)) == [], f'run {WRITE_COMMAND}'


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
