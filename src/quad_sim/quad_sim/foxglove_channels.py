"""The pure part of live_view: its parameters, ROS 2 message definitions for Foxglove
channels, QoS choice.

A Foxglove channel of a ROS 2 topic carries CDR payloads (message encoding "cdr") and a
schema of encoding "ros2msg": the topic type's .msg text followed by the text of every
message type it uses, each introduced by a separator line and `MSG: pkg/Type`, the way
foxglove_bridge and rosbag2/MCAP write it. The .msg texts come from a `load(pkg, name)`
callable (live_view reads them from the packages' installed share/<pkg>/msg/<name>.msg).
"""
import importlib
import os
import re

from ament_index_python.packages import get_package_share_directory, PackageNotFoundError
from quad_common.params import Param

SEPARATOR = '=' * 80

DEFAULT_TOPICS = [
    '/sim/ground_truth', '/imu/data', '/vslam/pose', '/vslam/status', '/controller/status',
    '/mavlink/status', '/camera/image_raw/compressed', '/vslam/debug_image/compressed',
    '/vslam/map', '/rc/in',
]

PRIMITIVES = frozenset((
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring',
))

_FIELD = re.compile(r'^\s*([A-Za-z][\w/]*)(<=\d+)?(\[[^\]]*\])?\s+([A-Za-z]\w*)')


def split_type(type_name):
    """'sensor_msgs/msg/Imu' (or 'sensor_msgs/Imu') → ('sensor_msgs', 'Imu')."""
    parts = type_name.split('/')
    if len(parts) == 3 and parts[1] == 'msg' and all(parts):
        return parts[0], parts[2]
    if len(parts) == 2 and all(parts):
        return parts[0], parts[1]
    raise ValueError(f'not a ROS 2 message type name: {type_name!r}')


def field_types(msg_text, pkg):
    """The non-primitive field types of a .msg text, as (pkg, name), in order of appearance.

    Constants (`uint8 X = 1`) and comments are skipped; a type without a package is of
    `pkg`; `Header` alone means std_msgs/Header (the rosidl rule)."""
    out = []
    for line in msg_text.splitlines():
        line = line.split('#', 1)[0]
        m = _FIELD.match(line)
        if m is None:
            continue
        rest = line[m.end():].lstrip()
        if rest.startswith('='):        # a constant
            continue
        base = m.group(1)
        if base in PRIMITIVES:
            continue
        if '/' in base:
            dep = split_type(base)
        elif base == 'Header':
            dep = ('std_msgs', 'Header')
        else:
            dep = (pkg, base)
        if dep not in out:
            out.append(dep)
    return out


def message_definition(type_name, load):
    """The full ros2msg definition of `type_name` (its text plus every dependency's).

    Dependencies are listed once each, depth first in order of first use (foxglove_bridge's
    and rosbag2's order). `load(pkg, name)` returns a .msg text; a missing one raises."""
    root = split_type(type_name)
    parts = [load(*root).rstrip('\n')]
    seen = {root}

    def visit(pkg, text):
        for dep in field_types(text, pkg):
            if dep in seen:
                continue
            seen.add(dep)
            dep_text = load(*dep).rstrip('\n')
            parts.append(f'{SEPARATOR}\nMSG: {dep[0]}/{dep[1]}\n{dep_text}')
            visit(dep[0], dep_text)

    visit(root[0], parts[0])
    return '\n'.join(parts) + '\n'


def ros_schema_name(type_name):
    """Schema name of a channel: the ROS 2 type as the graph names it ('pkg/msg/Name')."""
    pkg, name = split_type(type_name)
    return f'{pkg}/msg/{name}'


def choose_qos(offered):
    """(reliable, transient_local) for a subscription matching every publisher offered.

    `offered`: one (reliable, transient_local) pair of bools per publisher. Reliable only
    when every publisher is reliable (a reliable reader does not match a best-effort
    writer); transient local likewise. No publishers → best effort, volatile."""
    offered = list(offered)
    if not offered:
        return False, False
    return all(r for r, _ in offered), all(t for _, t in offered)


def parse_message_data(frame):
    """A Foxglove WebSocket binary MessageData frame → (subscription_id, log_time_ns, payload).

    Layout (ws-protocol, opcode 0x01): u8 opcode, u32 LE subscription id, u64 LE log time,
    then the payload. Raises ValueError for another opcode or a short frame."""
    if len(frame) < 13 or frame[0] != 0x01:
        raise ValueError('not a MessageData frame')
    sub_id = int.from_bytes(frame[1:5], 'little')
    log_time = int.from_bytes(frame[5:13], 'little')
    return sub_id, log_time, bytes(frame[13:])


def format_counts(counts):
    """'topic: n' lines of a {topic: count} dict, sorted by topic, for the shutdown log."""
    if not counts:
        return '(no topics)'
    width = max(len(t) for t in counts)
    return '\n'.join(f'  {t:<{width}}  {n}' for t, n in sorted(counts.items()))


def load_msg_text(pkg, name):
    """The installed .msg text of pkg/msg/name (share/<pkg>/msg/<name>.msg)."""
    try:
        share = get_package_share_directory(pkg)
    except PackageNotFoundError as e:
        raise LookupError(f'package {pkg} not found') from e
    path = os.path.join(share, 'msg', name + '.msg')
    try:
        with open(path) as f:
            return f.read()
    except OSError as e:
        raise LookupError(f'no message definition {path}') from e


def message_class(type_name):
    pkg, name = split_type(type_name)
    return getattr(importlib.import_module(f'{pkg}.msg'), name)


# live_view's parameters
LIVE_VIEW = (
    Param('host', '127.0.0.1', 'address the WebSocket server binds to (0.0.0.0 = every '
          'interface: anyone on the network can then read the topics)'),
    Param('port', 8765, 'WebSocket port; 0 = any free port (logged)', '', (0, 65535)),
    Param('topics', DEFAULT_TOPICS, 'ROS topics served as Foxglove channels'),
    Param('discovery_period', 1.0, 'look for topics not yet in the graph this often', 's',
          (0.05, 60.0)),
)
