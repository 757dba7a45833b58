"""ArduPilot SITL's external-physics protocol (SIM_JSON), pure Python: quad_sim as its physics.

ArduPilot started with ``--model JSON:<ip>`` sends, for every physics step, a binary servo
packet to UDP port 9002 and waits (lock step) for the reply of the state after that step:

* servo packet, little-endian: uint16 magic (18458: 16 channels; 29569: 32 channels with
  SERVO_32_ENABLE), uint16 frame_rate [Hz], uint32 frame_count, uint16 pwm[16 or 32] [us];
* state reply: one line of JSON between newlines, with ``timestamp`` (physics time [s]),
  ``imu.gyro`` (body rates, FRD [rad/s]), ``imu.accel_body`` (specific force, FRD [m/s^2]:
  (0, 0, -9.8) level at rest), ``position`` and ``velocity`` (NED from the origin [m], [m/s])
  and ``quaternion`` (FRD in NED, w-first).

ArduPilot derives its magnetometer, barometer and GPS from these; its IMU *is* the one sent,
so the gyro and accelerometer it sees come from quad_sim's sensor models.

RC input of SITL: a datagram of uint16 pulse widths [us] (8 or 16 channels) to UDP port 5501
(+10 per ``-I`` instance) is the RC receiver, as for a real vehicle's radio.

The frame changes are quad_common.frames; this module only packs and unpacks.
"""
import json
import math
import socket
import struct
from typing import NamedTuple, Tuple

import numpy as np
from quad_common import frames
from quad_sim.runner import CommandSource, OFF
from quad_sim.sensors import Imu

SERVO_MAGIC_16 = 18458
SERVO_MAGIC_32 = 29569
_HEADER = struct.Struct('<HHI')
JSON_PORT = 9002             # ArduPilot sends servo packets here
RC_IN_PORT = 5501            # SITL's RC receiver port (instance 0)


class ServoPacket(NamedTuple):
    frame_rate: int          # ArduPilot's physics rate SIM_RATE_HZ [Hz]
    frame_count: int         # increments per packet; back to 0 when SITL restarts
    pwm: Tuple[int, ...]     # servo outputs 1..16 (or 32) [us]


def parse_servo_packet(data):
    """ServoPacket from one datagram; ValueError with the reason for anything else."""
    if len(data) < _HEADER.size:
        raise ValueError(f'servo packet of {len(data)} bytes is shorter than its header')
    magic, rate, count = _HEADER.unpack_from(data)
    n = {SERVO_MAGIC_16: 16, SERVO_MAGIC_32: 32}.get(magic)
    if n is None:
        raise ValueError(f'servo packet magic {magic} is neither {SERVO_MAGIC_16} nor '
                         f'{SERVO_MAGIC_32}')
    size = _HEADER.size + 2 * n
    if len(data) != size:
        raise ValueError(f'servo packet of {len(data)} bytes, expected {size} for {n} channels')
    return ServoPacket(rate, count, struct.unpack_from(f'<{n}H', data, _HEADER.size))


def state_message(t, gyro_flu, accel_flu, p_enu, v_enu, q_enu_flu):
    """The JSON state reply (bytes, newline-framed) for the contract's ENU/FLU quantities.

    t: physics time [s]; gyro_flu [rad/s], accel_flu [m/s^2] in base_link; p_enu [m],
    v_enu [m/s] in map; q_enu_flu: attitude of base_link in map, w-first."""
    values = (t, *gyro_flu, *accel_flu, *p_enu, *v_enu, *q_enu_flu)
    if not all(math.isfinite(float(v)) for v in values):
        raise ValueError('non-finite value in the state for ArduPilot')
    msg = {
        'timestamp': float(t),
        'imu': {'gyro': [float(v) for v in frames.flu_to_frd(gyro_flu)],
                'accel_body': [float(v) for v in frames.flu_to_frd(accel_flu)]},
        'position': [float(v) for v in frames.enu_to_ned(p_enu)],
        'velocity': [float(v) for v in frames.enu_to_ned(v_enu)],
        'quaternion': [float(v) for v in frames.q_enu_flu_to_ned_frd(q_enu_flu)],
    }
    return ('\n' + json.dumps(msg, separators=(',', ':')) + '\n').encode()


def rc_packet(channels_us, n=16):
    """SITL RC-input datagram: `n` uint16 pulse widths; missing or zero channels -> 1500 us
    (sticks centred), except throttle (channel 3) -> 1000 us."""
    ch = [int(round(c)) for c in list(channels_us)[:n]]
    ch += [0] * (n - len(ch))
    ch = [c if c > 0 else (1000 if i == 2 else 1500) for i, c in enumerate(ch)]
    return struct.pack(f'<{n}H', *(min(max(c, 0), 65535) for c in ch))


class JsonLink:
    """The UDP side of the protocol: servo packets in, state replies out, RC to SITL.

    Replies go to the address the last servo packet came from (as ArduPilot expects); RC goes
    to the same host on `rc_port`. Malformed datagrams are counted (`bad`) and skipped; the
    reason of the first is kept in `last_error`.
    """

    def __init__(self, bind='0.0.0.0', port=JSON_PORT, rc_port=RC_IN_PORT):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind((bind, port))
        self.rc_port = rc_port
        self.peer = None
        self.bad = 0
        self.last_error = None

    def receive(self, timeout):
        """Next valid ServoPacket, or None after `timeout` seconds without one."""
        self.sock.settimeout(timeout)
        while True:
            try:
                data, addr = self.sock.recvfrom(512)
            except socket.timeout:
                return None
            try:
                pkt = parse_servo_packet(data)
            except ValueError as e:
                self.bad += 1
                self.last_error = str(e)
                continue
            self.peer = addr
            return pkt

    def reply(self, payload):
        if self.peer is not None:
            self.sock.sendto(payload, self.peer)

    def send_rc(self, channels_us):
        if self.peer is not None:
            self.sock.sendto(rc_packet(channels_us), (self.peer[0], self.rc_port))

    def close(self):
        self.sock.close()


class ArduPilotCommands(CommandSource):
    """quad_sim.runner command source: ArduPilot SITL drives the clock and the motors.

    Once per servo packet (ArduPilot's physics rate, 1200 Hz by default = one of quad_sim's
    ticks; a lower rate holds the packet for physics_rate / frame_rate ticks) it returns the
    servo outputs in the contract's rotor order, and before taking the next packet it replies
    with the state after the step: the IMU sample comes from quad_sim's sensor model (its own
    instance at ArduPilot's rate, same noise densities, seeded from `seed`), attitude,
    position and velocity from the rigid body. The scenario's RC goes to SITL's RC input at the
    sim's RC rate. Malformed packets are counted by the link and warned once; a silence longer
    than `timeout` is warned once (the loop keeps waiting: SITL may still be booting)."""

    def __init__(self, link, imu_noise, seed, timeout):
        self.link, self.noise, self.timeout = link, imu_noise, timeout
        self.seed = int(seed)
        self.imu = None
        self.hold = 0               # ticks the current packet still holds
        self.replied = True         # the state after the last packet went out
        self.last_count = None
        self.packets = 0

    def _state(self, sim):
        s = sim.quad.s
        gyro, accel = self.imu.sample(s[10:13], sim.specific_force())
        return state_message(sim.t, gyro, accel, s[0:3], s[3:6], s[6:10])

    def take(self, ns, imu_due):
        r = self.runner
        sim = r.sim
        if sim.due('rc'):
            self.link.send_rc(sim.rc_sample())
        if self.hold > 0:
            self.hold -= 1
            return None
        if not self.replied:
            self.link.reply(self._state(sim))
            self.replied = True
        waited = 0.0
        while not r.stopping.is_set():
            pkt = self.link.receive(0.2)
            if self.link.bad:
                r.sink.warn_once('ardupilot:bad', f'ArduPilot link: malformed datagram(s) '
                                 f'skipped ({self.link.last_error})')
            if pkt is not None:
                break
            waited += 0.2
            if waited >= self.timeout:
                r.sink.warn_once('ardupilot:silent', f'no servo packet from ArduPilot for '
                                 f'{self.timeout} s (SITL started with --model JSON:<this '
                                 f'host>, and connected on SERIAL0?); waiting')
        else:
            return None
        if self.last_count is not None and pkt.frame_count < self.last_count:
            r.sink.warn_once('ardupilot:restart', 'ArduPilot frame count went back: SITL '
                             'restarted; the vehicle state is kept')
        self.last_count = pkt.frame_count
        self.packets += 1
        rate = max(1, pkt.frame_rate)
        if self.imu is None:
            rng = np.random.default_rng(np.random.SeedSequence([self.seed, 9002]))
            self.imu = Imu(self.noise, rate, rng)
        self.hold = max(1, int(round(sim.rate / rate))) - 1
        self.replied = False
        pwm = frames.servo_to_rotors(pkt.pwm)
        if any(p == 0 for p in pwm):
            return OFF       # no output on a motor channel (before ArduPilot's motors start)
        return r.checked(ns, pwm, True)

    def stop(self):
        self.link.close()
