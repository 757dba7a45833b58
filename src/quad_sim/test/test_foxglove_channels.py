"""quad_sim.foxglove_channels: ros2msg definitions, QoS choice, MessageData frames."""
import json
import pathlib

from geometry_msgs.msg import PoseStamped, Vector3
from mcap_ros2._dynamic import generate_dynamic
import pytest
from quad_interfaces.msg import VslamStatus
from quad_sim import foxglove_channels as fc
from rclpy.serialization import serialize_message
from sensor_msgs.msg import Imu

LAYOUT = pathlib.Path(__file__).resolve().parents[3] / 'docs' / 'foxglove_layout.json'

FAKE = {
    ('a', 'Top'): ('# comment Header\nuint8 MODE = 1  # a constant\nHeader header\n'
                   'Inner[] inners\nb/Other[<=3] others\nstring<=10 name\nint32[4] v\n'
                   'Inner again\n'),
    ('a', 'Inner'): 'b/Other o\nfloat64 x 0.5\n',
    ('b', 'Other'): 'std_msgs/Header h\n',
    ('std_msgs', 'Header'): 'builtin_interfaces/Time stamp\nstring frame_id\n',
    ('builtin_interfaces', 'Time'): 'int32 sec\nuint32 nanosec\n',
}


def _fake(pkg, name):
    return FAKE[(pkg, name)]


def test_split_type():
    assert fc.split_type('sensor_msgs/msg/Imu') == ('sensor_msgs', 'Imu')
    assert fc.split_type('sensor_msgs/Imu') == ('sensor_msgs', 'Imu')
    assert fc.ros_schema_name('sensor_msgs/Imu') == 'sensor_msgs/msg/Imu'
    for bad in ('Imu', 'sensor_msgs/srv/X/Y', 'a//b', 'pkg/srv/Name'):
        with pytest.raises(ValueError):
            fc.split_type(bad)


def test_field_types_skips_primitives_constants_comments():
    assert fc.field_types(FAKE[('a', 'Top')], 'a') == [
        ('std_msgs', 'Header'), ('a', 'Inner'), ('b', 'Other')]
    assert fc.field_types(FAKE[('a', 'Inner')], 'a') == [('b', 'Other')]


def test_definition_lists_each_dependency_once_depth_first():
    text = fc.message_definition('a/msg/Top', _fake)
    blocks = text.split(fc.SEPARATOR + '\n')
    assert blocks[0] == FAKE[('a', 'Top')]
    names = [b.splitlines()[0] for b in blocks[1:]]
    assert names == ['MSG: std_msgs/Header', 'MSG: builtin_interfaces/Time', 'MSG: a/Inner',
                     'MSG: b/Other']
    assert blocks[3] == 'MSG: a/Inner\n' + FAKE[('a', 'Inner')]


def test_missing_definition_raises():
    with pytest.raises(KeyError):
        fc.message_definition('a/msg/Nope', _fake)


@pytest.mark.parametrize('type_name, msg', [
    ('sensor_msgs/msg/Imu', Imu(linear_acceleration=Vector3(x=1.5, y=-2.0, z=9.81))),
    ('geometry_msgs/msg/PoseStamped', PoseStamped()),
    ('quad_interfaces/msg/VslamStatus', VslamStatus(state=1, features_in_map=12,
                                                    mean_nis=1.25, reset_count=3)),
])
def test_installed_definition_decodes_rclpy_cdr(type_name, msg):
    """A ROS 2 CDR decoder built only from our schema text reads rclpy's bytes back."""
    msg.header.frame_id = 'map'
    msg.header.stamp.sec = 17
    msg.header.stamp.nanosec = 250
    if type_name.endswith('PoseStamped'):
        msg.pose.orientation.w = 0.5
        msg.pose.orientation.x = 0.5
    text = fc.message_definition(type_name, fc.load_msg_text)
    decode = generate_dynamic(fc.ros_schema_name(type_name), text)[
        fc.ros_schema_name(type_name)]
    got = decode(serialize_message(msg))
    assert got.header.frame_id == 'map'
    assert (got.header.stamp.sec, got.header.stamp.nanosec) == (17, 250)
    if type_name.endswith('Imu'):
        assert got.linear_acceleration.z == pytest.approx(9.81)
        assert got.linear_acceleration.x == pytest.approx(1.5)
    elif type_name.endswith('VslamStatus'):
        assert (got.state, got.features_in_map, got.reset_count) == (1, 12, 3)
        assert got.mean_nis == pytest.approx(1.25)
    else:
        assert got.pose.orientation.w == pytest.approx(0.5)


def test_choose_qos():
    assert fc.choose_qos([]) == (False, False)
    assert fc.choose_qos([(True, False)]) == (True, False)
    assert fc.choose_qos([(True, True), (True, False)]) == (True, False)
    assert fc.choose_qos([(True, True), (False, False)]) == (False, False)
    assert fc.choose_qos([(True, True)]) == (True, True)


def test_parse_message_data():
    frame = bytes([1]) + (7).to_bytes(4, 'little') + (123456789).to_bytes(8, 'little') + b'xy'
    assert fc.parse_message_data(frame) == (7, 123456789, b'xy')
    with pytest.raises(ValueError):
        fc.parse_message_data(bytes([2]) + frame[1:])
    with pytest.raises(ValueError):
        fc.parse_message_data(frame[:12])


def test_format_counts():
    assert fc.format_counts({}) == '(no topics)'
    assert fc.format_counts({'/b': 2, '/a': 10}).splitlines() == ['  /a  10', '  /b  2']


def test_layout_uses_served_topics():
    """docs/foxglove_layout.json only names topics live_view serves by default."""
    layout = json.loads(LAYOUT.read_text())
    configs = layout['configById']
    topics = set()
    for key, cfg in configs.items():
        for path in cfg.get('paths', []):
            topics.add('/' + path['value'].split('/', 1)[1].split('.', 1)[0])
        for k in ('topicPath', 'imageTopic'):
            if k in cfg:
                topics.add(cfg[k].split('.', 1)[0])
        if cfg.get('imageMode', {}).get('imageTopic'):
            topics.add(cfg['imageMode']['imageTopic'])
        for t in cfg.get('topics', {}):
            topics.add(t)
    assert topics <= set(fc.DEFAULT_TOPICS), topics - set(fc.DEFAULT_TOPICS)
    for t in ('/vslam/debug_image/compressed', '/vslam/map', '/vslam/status',
              '/controller/status', '/mavlink/status', '/vslam/pose', '/imu/data',
              '/sim/ground_truth'):
        assert t in topics
    assert set(_leaves(layout['layout'])) == set(configs)     # every panel has a config


def _leaves(node):
    if isinstance(node, str):
        return [node]
    return _leaves(node['first']) + _leaves(node['second'])
