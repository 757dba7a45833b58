"""live_view: serve chosen ROS topics to Foxglove over its WebSocket protocol (foxglove-sdk).

Every topic of `topics` becomes a Foxglove channel once it is in the ROS graph (re-checked
every `discovery_period` s, so topics that appear later are served too): message encoding
"cdr", schema encoding "ros2msg" with the type's full message definition, and as payload the
serialized CDR bytes exactly as received (a raw subscription: nothing is deserialized).
Connect Foxglove to ws://<host>:<port> ("Open connection" → Foxglove WebSocket) and load
docs/foxglove_layout.json. Per-topic message counts are logged at shutdown.
"""
import sys
import time

import foxglove
from quad_common import node as qnode
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

from . import foxglove_channels as fc


class LiveView(Node):

    def __init__(self):
        super().__init__('live_view')
        p = qnode.declare(self, fc.LIVE_VIEW)
        self.wanted = [str(t) for t in p['topics'] if str(t)]
        self._warn_once = qnode.WarnOnce(self.get_logger())
        self.fg_context = foxglove.Context()
        try:
            self.server = foxglove.start_server(name='quad-vision live_view', host=p['host'],
                                                port=int(p['port']), context=self.fg_context)
        except Exception as e:      # bind failures come as the SDK's own exception type
            raise ValueError(f'cannot serve on {p["host"]}:{p["port"]}: {e}') from e
        self.port = self.server.port
        self.channels = {}          # topic → foxglove.Channel
        self.subs = {}              # topic → rclpy subscription
        self.counts = {t: 0 for t in self.wanted}
        self.types = {}
        self.get_logger().info(f'serving {len(self.wanted)} topics on '
                               f'ws://{p["host"]}:{self.port} (foxglove.sdk.v1)')
        self._discover()
        self.timer = self.create_timer(float(p['discovery_period']), self._discover)

    def _discover(self):
        missing = [t for t in self.wanted if t not in self.subs]
        if not missing:
            return
        graph = dict(self.get_topic_names_and_types())
        for topic in missing:
            types = graph.get(topic)
            if not types:
                continue
            if len(types) > 1:
                self._warn_once(('types', topic), f'{topic} has several types {types}; '
                                f'serving it as {types[0]}')
            self._serve(topic, types[0])

    def _qos(self, topic):
        offered = []
        for info in self.get_publishers_info_by_topic(topic):
            q = info.qos_profile
            offered.append((q.reliability == ReliabilityPolicy.RELIABLE,
                            q.durability == DurabilityPolicy.TRANSIENT_LOCAL))
        reliable, latched = fc.choose_qos(offered)
        if reliable:
            return qnode.reliable(1 if latched else 10, latched=latched)
        return qnode.sensor_data(10)

    def _serve(self, topic, type_name):
        try:
            cls = fc.message_class(type_name)
            definition = fc.message_definition(type_name, fc.load_msg_text)
        except (LookupError, ValueError, ImportError, AttributeError) as e:
            self._warn_once(('schema', topic), f'{topic} ({type_name}) not served: {e}')
            self.subs[topic] = None         # do not retry every period
            self.types[topic] = f'{type_name}, not served'
            return
        schema = foxglove.Schema(name=fc.ros_schema_name(type_name), encoding='ros2msg',
                                 data=definition.encode())
        channel = foxglove.Channel(topic, schema=schema, message_encoding='cdr',
                                   context=self.fg_context)
        self.channels[topic] = channel
        self.types[topic] = type_name

        def forward(data, topic=topic, channel=channel):
            self.counts[topic] += 1
            channel.log(data, log_time=time.time_ns())

        self.subs[topic] = self.create_subscription(cls, topic, forward, self._qos(topic),
                                                    raw=True)
        self.get_logger().info(f'channel {topic} ({type_name})')

    def destroy_node(self):
        lines = fc.format_counts({f'{t} ({self.types.get(t, "not in graph")})': n
                                  for t, n in self.counts.items()})
        self.get_logger().info(f'messages received per topic:\n{lines}')
        try:
            self.server.stop()
        except Exception as e:     # already stopped: nothing else to release
            self.get_logger().debug(f'server stop: {e}')
        for ch in self.channels.values():
            ch.close()
        return super().destroy_node()


def main(args=None):
    return qnode.run('live_view', LiveView, args)


if __name__ == '__main__':
    sys.exit(main())
