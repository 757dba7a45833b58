"""live_view (Foxglove WebSocket server) and image_compress, as real executables.

A small stdlib WebSocket client (RFC 6455; `websockets` is not in the venv) speaks the
Foxglove protocol to live_view: serverInfo and advertise (text), subscribe, MessageData
(binary) whose CDR payload must decode to what the harness published.
"""
import base64
import json
import os
import re
import socket
import struct
import time

import cv2
from geometry_msgs.msg import PoseStamped
from harness import RosGraph, wait_until
import numpy as np
from quad_common.node import SENSOR_DATA
from quad_interfaces.msg import VslamStatus
from quad_sim.foxglove_channels import parse_message_data
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import CompressedImage, Image

SUBPROTOCOL = 'foxglove.sdk.v1'


class WsClient:
    """Minimal blocking WebSocket client: text/binary frames, masked sends, pings answered."""

    def __init__(self, host, port, subprotocol=SUBPROTOCOL, timeout=10.0):
        self.sock = socket.create_connection((host, port), timeout=timeout)
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall((f'GET / HTTP/1.1\r\nHost: {host}:{port}\r\nUpgrade: websocket\r\n'
                           f'Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n'
                           f'Sec-WebSocket-Version: 13\r\n'
                           f'Sec-WebSocket-Protocol: {subprotocol}\r\n\r\n').encode())
        head = b''
        while b'\r\n\r\n' not in head:
            chunk = self.sock.recv(4096)
            if not chunk:
                raise ConnectionError(f'handshake: connection closed after {head!r}')
            head += chunk
        head, self.buf = head.split(b'\r\n\r\n', 1)
        lines = head.decode(errors='replace').split('\r\n')
        self.status = lines[0]
        self.headers = {k.strip().lower(): v.strip()
                        for k, v in (ln.split(':', 1) for ln in lines[1:] if ':' in ln)}

    def _read(self, n):
        while len(self.buf) < n:
            chunk = self.sock.recv(65536)
            if not chunk:
                raise ConnectionError('connection closed')
            self.buf += chunk
        out, self.buf = self.buf[:n], self.buf[n:]
        return out

    def send(self, payload, opcode=0x1):
        if isinstance(payload, str):
            payload = payload.encode()
        n = len(payload)
        head = bytes([0x80 | opcode])
        if n < 126:
            head += bytes([0x80 | n])
        elif n < 65536:
            head += bytes([0x80 | 126]) + struct.pack('>H', n)
        else:
            head += bytes([0x80 | 127]) + struct.pack('>Q', n)
        mask = os.urandom(4)
        body = bytes(b ^ mask[i % 4] for i, b in enumerate(payload))
        self.sock.sendall(head + mask + body)

    def send_json(self, obj):
        self.send(json.dumps(obj))

    def recv(self, deadline):
        """Next data message (opcode, payload): 1 = text (str), 2 = binary (bytes)."""
        parts, first_op = [], None
        while True:
            self.sock.settimeout(max(0.01, deadline - time.monotonic()))
            b0, b1 = self._read(2)
            op, n = b0 & 0x0F, b1 & 0x7F
            if n == 126:
                n = struct.unpack('>H', self._read(2))[0]
            elif n == 127:
                n = struct.unpack('>Q', self._read(8))[0]
            mask = self._read(4) if b1 & 0x80 else None
            data = self._read(n)
            if mask:
                data = bytes(b ^ mask[i % 4] for i, b in enumerate(data))
            if op == 0x9:               # ping → pong
                self.send(data, 0xA)
                continue
            if op == 0xA:
                continue
            if op == 0x8:
                raise ConnectionError(f'server closed: {data!r}')
            if op != 0x0:
                first_op = op
            parts.append(data)
            if b0 & 0x80:
                payload = b''.join(parts)
                return first_op, payload.decode() if first_op == 0x1 else payload

    def close(self):
        try:
            self.send(b'\x03\xe8', 0x8)
        except OSError:
            pass
        self.sock.close()


class FoxgloveSession:
    """Channels advertised by the server and the MessageData received, per topic."""

    def __init__(self, client):
        self.client = client
        self.server_info = None
        self.channels = {}          # topic → advertised channel dict
        self.sub_topic = {}         # subscription id → topic
        self.messages = {}          # topic → [payload bytes]
        self.next_sub = 1

    def pump(self, until, timeout):
        """Handle frames until `until()` is true; False at the deadline."""
        deadline = time.monotonic() + timeout
        while not until():
            if time.monotonic() >= deadline:
                return False
            try:
                op, payload = self.client.recv(deadline)
            except socket.timeout:
                continue
            if op == 0x1:
                msg = json.loads(payload)
                if msg['op'] == 'serverInfo':
                    self.server_info = msg
                elif msg['op'] == 'advertise':
                    for ch in msg['channels']:
                        self.channels[ch['topic']] = ch
                elif msg['op'] == 'unadvertise':
                    for cid in msg['channelIds']:
                        self.channels = {t: c for t, c in self.channels.items()
                                         if c['id'] != cid}
            elif op == 0x2 and payload[0] == 0x01:
                sub_id, _, data = parse_message_data(payload)
                self.messages.setdefault(self.sub_topic[sub_id], []).append(data)
        return True

    def subscribe(self, *topics):
        subs = []
        for t in topics:
            sid = self.next_sub
            self.next_sub += 1
            self.sub_topic[sid] = t
            subs.append({'id': sid, 'channelId': self.channels[t]['id']})
        self.client.send_json({'op': 'subscribe', 'subscriptions': subs})


def _port_of(proc, timeout=20.0):
    found = []

    def seen():
        m = re.search(r'ws://[\d.]+:(\d+)', proc.output())
        if m:
            found.append(int(m.group(1)))
        return bool(found) or proc.poll() is not None
    wait_until(seen, timeout)
    assert found, f'live_view did not report its port\n{proc.tail()}'
    return found[0]


def _pose(i):
    m = PoseStamped()
    m.header.frame_id = 'map'
    m.header.stamp.sec = 100 + i
    m.header.stamp.nanosec = 5000 * i
    m.pose.position.x = 0.25 * i
    m.pose.position.y = -1.5
    m.pose.orientation.z = 0.6
    m.pose.orientation.w = 0.8
    return m


def _status(i):
    return VslamStatus(state=VslamStatus.TRACKING, features_in_map=10 + i, features_matched=i,
                       mean_nis=0.5 * i, frames_dropped=2, reset_count=1)


def test_live_view_serves_cdr_with_ros2msg_schemas(tmp_path):
    with RosGraph(tmp_path) as g:
        pub_pose = g.publisher('/vslam/pose', PoseStamped)
        pub_status = g.publisher('/vslam/status', VslamStatus)
        lv = g.start('quad_sim', 'live_view',
                     params={'port': 0, 'topics': ['/vslam/pose', '/vslam/status', '/later'],
                             'discovery_period': 0.2})
        port = _port_of(lv)
        client = WsClient('127.0.0.1', port)
        try:
            assert ' 101 ' in client.status, client.status
            assert client.headers.get('sec-websocket-protocol') == SUBPROTOCOL
            s = FoxgloveSession(client)
            assert s.pump(lambda: s.server_info is not None and
                          {'/vslam/pose', '/vslam/status'} <= set(s.channels), 20.0), \
                f'advertised: {sorted(s.channels)}\n{lv.tail()}'
            assert '/later' not in s.channels           # not in the graph: not advertised
            pose_ch = s.channels['/vslam/pose']
            assert pose_ch['encoding'] == 'cdr'
            assert pose_ch['schemaEncoding'] == 'ros2msg'
            assert pose_ch['schemaName'] == 'geometry_msgs/msg/PoseStamped'
            schema = pose_ch['schema']
            assert schema.startswith('# A Pose with reference coordinate frame and timestamp')
            for dep in ('std_msgs/Header', 'builtin_interfaces/Time', 'geometry_msgs/Pose',
                        'geometry_msgs/Point', 'geometry_msgs/Quaternion'):
                assert f'\nMSG: {dep}\n' in schema, dep
            st_ch = s.channels['/vslam/status']
            assert st_ch['schemaName'] == 'quad_interfaces/msg/VslamStatus'
            assert 'uint32 frames_dropped' in st_ch['schema']

            s.subscribe('/vslam/pose', '/vslam/status')
            # live_view's subscription exists before advertising; keep publishing (new
            # messages each round) until the client has received some of each
            sent_pose, sent_status = [], []

            def got_both():
                return (len(s.messages.get('/vslam/pose', [])) >= 3
                        and len(s.messages.get('/vslam/status', [])) >= 3)
            deadline = time.monotonic() + 20.0
            while not got_both() and time.monotonic() < deadline:
                i = len(sent_pose)
                sent_pose.append(_pose(i))
                sent_status.append(_status(i))
                pub_pose.publish(sent_pose[-1])
                pub_status.publish(sent_status[-1])
                s.pump(got_both, 0.1)
            assert got_both(), f'{ {t: len(v) for t, v in s.messages.items()} }\n{lv.tail()}'

            poses = [deserialize_message(b, PoseStamped) for b in s.messages['/vslam/pose']]
            statuses = [deserialize_message(b, VslamStatus)
                        for b in s.messages['/vslam/status']]
            for got in poses:
                assert got in sent_pose, got        # decoded content equals one we sent
            for got in statuses:
                assert got in sent_status, got
            stamps = [p.header.stamp.sec for p in poses]
            assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)

            # a topic appearing later is advertised by the periodic re-check
            pub_later = g.publisher('/later', VslamStatus)
            assert s.pump(lambda: '/later' in s.channels, 15.0), lv.tail()
            assert s.channels['/later']['schemaName'] == 'quad_interfaces/msg/VslamStatus'
            del pub_later
        finally:
            client.close()
        g.stop(lv)
        out = lv.output()
        assert 'messages received per topic' in out
        m = re.search(r'/vslam/pose \(geometry_msgs/msg/PoseStamped\)\s+(\d+)', out)
        assert m and int(m.group(1)) >= 3, out[-2000:]


def test_live_view_rejects_busy_port(tmp_path):
    with socket.socket() as busy:
        busy.bind(('127.0.0.1', 0))
        busy.listen(1)
        port = busy.getsockname()[1]
        with RosGraph(tmp_path) as g:
            lv = g.start('quad_sim', 'live_view', params={'port': port})
            assert wait_until(lambda: lv.poll() is not None, 20.0), lv.tail()
            assert lv.poll() == 2 and 'cannot serve' in lv.output(), lv.tail()


def _mono(h=120, w=160, shift=0):
    y, x = np.mgrid[0:h, 0:w]
    return (128 + 80 * np.sin((x + shift) / 9.0) * np.cos(y / 11.0)).astype(np.uint8)


def _image_msg(img, i, encoding='mono8'):
    m = Image()
    m.header.frame_id = 'camera'
    m.header.stamp.sec = 50
    m.header.stamp.nanosec = 1000 + i
    m.height, m.width = img.shape[:2]
    m.encoding = encoding
    m.step = img.shape[1] * (1 if img.ndim == 2 else 3)
    m.data = img.tobytes()
    return m


def test_image_compress_mono8_and_bad_images(tmp_path):
    with RosGraph(tmp_path) as g:
        pub = g.publisher('/vslam/debug_image', Image, qos=SENSOR_DATA)
        ic = g.start('quad_vslam', 'image_compress',
                     params={'topic': '/vslam/debug_image', 'jpeg_quality': 90})
        col = g.collect('/vslam/debug_image/compressed', CompressedImage, qos=SENSOR_DATA)
        assert g.wait_for_subscriber(pub, timeout=20.0), ic.tail()
        # a bad image first (data shorter than step x height), then good ones: the node
        # drops the bad one, warns once and keeps compressing
        bad = _image_msg(_mono(), 999)
        bad.data = bytes(100)
        sent = {}
        deadline = time.monotonic() + 20.0
        i = 0
        while len(col) < 3 and time.monotonic() < deadline:
            pub.publish(bad)
            img = _mono(shift=i)
            sent[1000 + i] = img
            pub.publish(_image_msg(img, i))
            i += 1
            col.wait_for(3, timeout=0.1)
        assert len(col) >= 3, ic.tail()
        for msg in col.msgs:
            assert msg.format == 'mono8; jpeg compressed mono8'
            assert msg.header.frame_id == 'camera' and msg.header.stamp.sec == 50
            assert msg.header.stamp.nanosec in sent        # the bad one never comes out
            back = cv2.imdecode(np.frombuffer(bytes(msg.data), np.uint8), cv2.IMREAD_GRAYSCALE)
            orig = sent[msg.header.stamp.nanosec]
            assert back.shape == orig.shape
            err = np.abs(back.astype(int) - orig)
            assert err.mean() < 2.0 and err.max() < 40, (err.mean(), err.max())
        g.assert_running(ic)
        g.stop(ic)
        out = ic.output()
        assert out.count('image dropped') == 1, out
