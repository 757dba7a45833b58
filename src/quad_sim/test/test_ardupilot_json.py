"""quad_sim.ardupilot_json: the SIM_JSON packets, and a fake ArduPilot driving the runner."""
from dataclasses import replace
import json
import math
import socket
import struct

import numpy as np
import pytest
from quad_common import contract, frames
from quad_common import rotations as rot
from quad_sim import ardupilot_json as aj
from quad_sim.params import hover_pwm, load_vehicle
from quad_sim.runner import RunConfig, SimRunner
from quad_sim.sensors import ImuNoise
from quad_sim.simulator import SimConfig, Simulator


def _servo(pwm, count=0, rate=1200, magic=aj.SERVO_MAGIC_16, n=16):
    pwm = list(pwm) + [0] * (n - len(pwm))
    return struct.pack(f'<HHI{n}H', magic, rate, count, *pwm)


def test_servo_packet_parsed_and_bad_ones_refused():
    pkt = aj.parse_servo_packet(_servo([1100, 1200, 1300, 1400], count=7))
    assert pkt.frame_rate == 1200 and pkt.frame_count == 7
    assert pkt.pwm[:4] == (1100, 1200, 1300, 1400)
    assert len(aj.parse_servo_packet(_servo([1500], magic=aj.SERVO_MAGIC_32, n=32)).pwm) == 32
    for bad, word in ((b'\x00' * 3, 'shorter'), (_servo([1500], magic=1234), 'magic'),
                      (_servo([1500])[:-2], 'expected')):
        with pytest.raises(ValueError, match=word):
            aj.parse_servo_packet(bad)


def test_state_message_is_ned_frd():
    # Nose east in ENU (identity) = yaw 90 deg in NED; 1 m up = -1 m down; rolling right.
    msg = aj.state_message(12.5, (0.1, 0.2, 0.3), (0.0, 0.0, 9.81), (1.0, 2.0, 3.0),
                           (0.5, 0.0, -1.0), rot.IDENTITY)
    assert msg.startswith(b'\n') and msg.endswith(b'\n')
    d = json.loads(msg)
    assert d['timestamp'] == 12.5
    np.testing.assert_allclose(d['imu']['gyro'], [0.1, -0.2, -0.3])
    np.testing.assert_allclose(d['imu']['accel_body'], [0.0, 0.0, -9.81])
    np.testing.assert_allclose(d['position'], [2.0, 1.0, -3.0])
    np.testing.assert_allclose(d['velocity'], [0.0, 0.5, 1.0])
    rpy = rot.to_euler_rpy(d['quaternion'])
    np.testing.assert_allclose(rpy, [0.0, 0.0, math.pi / 2], atol=1e-12)
    with pytest.raises(ValueError):
        aj.state_message(float('nan'), (0, 0, 0), (0, 0, 9.8), (0, 0, 0), (0, 0, 0),
                         rot.IDENTITY)


def test_rc_packet():
    ch = struct.unpack('<16H', aj.rc_packet([1400, 1600, 1200, 1500, 1900, 1000]))
    assert ch[:6] == (1400, 1600, 1200, 1500, 1900, 1000) and ch[6:] == (1500,) * 10
    assert struct.unpack('<16H', aj.rc_packet([]))[2] == 1000      # throttle low by default


class _Sink:
    def __init__(self):
        self.warnings = {}
        self.gt = []

    def __getattr__(self, name):       # publish_*: nothing to publish in this test
        return lambda *a, **k: None

    def publish_ground_truth(self, gt, ns):
        self.gt.append((ns, gt))

    def publishers(self, topic):
        return 0

    def subscribers(self, topic):
        return 0

    def warn_once(self, key, text):
        self.warnings.setdefault(key, text)


def test_fake_ardupilot_drives_the_vehicle_in_lock_step():
    """A stand-in for SITL sends hover PWM for one second and checks every reply: quad_sim steps
    exactly once per packet (timestamps 1/1200 s apart), and a level vehicle on the floor
    reports -g on the FRD z axis and the attitude NED yaw 90 deg."""
    veh, mot = load_vehicle(None)
    veh = replace(veh, spin=frames.ARDUCOPTER_PLUS_SPIN)
    sim = Simulator(veh, mot, SimConfig(camera_enabled=False, rig='free',
                                        initial_position=(0.0, 0.0, 0.0), ground_z=0.0),
                    ImuNoise(0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    link = aj.JsonLink('127.0.0.1', port=0, rc_port=0)
    port = link.sock.getsockname()[1]
    rc_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rc_sock.bind(('127.0.0.1', 0))
    link.rc_port = rc_sock.getsockname()[1]
    source = aj.ArduPilotCommands(link, ImuNoise(0.0, 0.0, 0.0, 0.0, 0.0, 0.0), 0, 5.0)
    sink = _Sink()
    runner = SimRunner(sim, RunConfig(lockstep=True, wait_command=False, duration=2.0,
                                      on_duration='hold'), sink, source)
    ap = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    ap.settimeout(5.0)
    hover = int(round(hover_pwm(veh, mot)))
    replies = []
    runner.start()
    try:
        # servo 1 right, 2 left, 3 front, 4 back: the front motor slightly faster
        for k in range(1200):
            pwm = [hover, hover, hover + (40 if k >= 600 else 0), hover]
            ap.sendto(_servo(pwm, count=k), ('127.0.0.1', port))
            replies.append(json.loads(ap.recv(4096)))
    finally:
        runner.stop()
        ap.close()
        rc_sock.close()
    t = np.array([r['timestamp'] for r in replies])
    np.testing.assert_allclose(np.diff(t), 1.0 / 1200, atol=1e-12)
    np.testing.assert_allclose(replies[0]['imu']['accel_body'], [0, 0, -veh.g], atol=1e-9)
    assert math.degrees(rot.to_euler_rpy(replies[0]['quaternion'])[2]) == pytest.approx(90.0)
    # the front rotor (contract ROTOR_FRONT) got ArduCopter's motor 3: the nose pitches up,
    # which in NED/FRD is a positive pitch
    assert sim.rpm_cmd[contract.ROTOR_FRONT] > sim.rpm_cmd[contract.ROTOR_REAR]
    assert rot.to_euler_rpy(replies[-1]['quaternion'])[1] > math.radians(1.0)
    assert link.bad == 0 and not sink.warnings
