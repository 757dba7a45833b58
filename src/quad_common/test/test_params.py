import pytest
from quad_common.params import defaults, markdown, Param, yaml_text
import yaml

TABLE = (Param('rate', 200.0, 'sample rate', 'Hz', (1.0, 1000.0)),
         Param('count', 15, 'features at most', '', (1, 200)),
         Param('enabled', True, 'switch'),
         Param('mode', 'thesis', 'estimator'),
         Param('mount', [0.0, 0.0, 0.0], 'mount rotation', 'deg'))


def test_yaml_holds_every_default():
    doc = yaml.safe_load(yaml_text('my_node', TABLE, header='header line'))
    assert doc == {'/my_node': {'ros__parameters': defaults(TABLE)}}


def test_yaml_strings_that_look_like_other_types_are_quoted():
    table = tuple(Param(f'p{i}', v, 'a string') for i, v in enumerate(
        ['0', '12', '1e3', '0x1F', '1_000', 'true', 'No', 'null', '', 'map', 'gyro_model']))
    doc = yaml.safe_load(yaml_text('my_node', table))
    assert doc == {'/my_node': {'ros__parameters': defaults(table)}}
    assert "p0: '0'" in yaml_text('my_node', table)
    assert 'p9: map ' in yaml_text('my_node', table)        # plain where it is safe


def test_markdown_lists_every_parameter():
    md = markdown(TABLE)
    for p in TABLE:
        assert f'`{p.name}`' in md
    assert '1.0 … 1000.0' in md


def test_check_types_and_ranges():
    rate, count = TABLE[0], TABLE[1]
    assert rate.check(100) == 100.0
    with pytest.raises(ValueError, match='outside'):
        rate.check(0.5)
    with pytest.raises(ValueError, match='type'):
        count.check(True)
    with pytest.raises(ValueError, match='type'):
        count.check(1.5)


def test_contract_switch():
    from quad_common import contract as c
    assert c.switch_high([1500] * 6, c.RC_SOURCE)
    assert not c.switch_high([1499] * 6, c.RC_SOURCE)
    assert not c.switch_high([2000] * 4, c.RC_SOURCE)      # channel absent = low
