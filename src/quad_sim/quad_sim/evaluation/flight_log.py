"""Read the topics the evaluation needs from a rosbag2 bag into numpy arrays (no rclpy)."""
from dataclasses import dataclass, field
import pathlib
import sys

import numpy as np
from quad_common.stamps import header_s
from rosbags.highlevel import AnyReader

from .metrics import Series
from ..bag.common import BagError, ensure_type, make_typestore
from ..bag.messages import quat_of

TOPICS = {
    'truth': '/sim/ground_truth',
    'dcm': '/imu/data',
    'vslam': '/vslam/pose',
    'vslam_status': '/vslam/status',
    'controller': '/controller/status',
    'rc': '/rc/in',
    'motors': '/motors/command',
    'autopilot': '/mavlink/attitude',
}


@dataclass
class FlightLog:
    name: str
    truth: Series = None
    truth_pos: np.ndarray = None
    estimates: dict = field(default_factory=dict)      # name -> Series
    positions: dict = field(default_factory=dict)      # name -> (N, 3)
    status: dict = field(default_factory=dict)         # VslamStatus fields -> arrays
    controller: dict = field(default_factory=dict)     # ControllerStatus fields -> arrays
    rc_t: np.ndarray = None
    rc: np.ndarray = None
    motors_t: np.ndarray = None
    receive_delay: dict = field(default_factory=dict)  # topic -> (bag time − stamp) [s]


def read_flight(path, name=None, progress=True):
    """FlightLog of a bag; BagError on a bag that cannot be read."""
    path = pathlib.Path(path)
    name = name or path.name
    store = make_typestore()
    rows = {k: [] for k in TOPICS}
    delays = {k: [] for k in TOPICS}
    try:
        reader = AnyReader([path], default_typestore=store)
        reader.open()
    except Exception as exc:
        raise BagError(f'{path}: cannot open bag: {type(exc).__name__}: {exc}') from None
    try:
        wanted = {v: k for k, v in TOPICS.items()}
        conns = [c for c in reader.connections if c.topic in wanted]
        for c in conns:
            ensure_type(store, c.msgtype)
        total = sum(c.msgcount for c in conns) or 1
        done = 0
        tty = sys.stderr.isatty()
        cr = '\r' if tty else ''
        for conn, ts, raw in reader.messages(connections=conns):
            key = wanted[conn.topic]
            msg = reader.deserialize(raw, conn.msgtype)
            rows[key].append(msg)
            delays[key].append(ts * 1e-9 - header_s(msg))
            done += 1
            if progress and done % 5000 == 0:
                end = '' if tty else '\n'
                sys.stderr.write(f'{cr}[evaluate] {path}: {100 * done / total:5.1f} %{end}')
                sys.stderr.flush()
        if progress and total > 5000:
            sys.stderr.write(f'{cr}[evaluate] {path}: 100.0 %\n')
    except BagError:
        raise
    except Exception as exc:
        raise BagError(f'{path}: corrupt bag data: {type(exc).__name__}: {exc}') from None
    finally:
        reader.close()

    log = FlightLog(name)
    if rows['truth']:
        log.truth = Series([header_s(m) for m in rows['truth']],
                           [quat_of(m.pose.pose.orientation) for m in rows['truth']])
        log.truth_pos = np.array([(m.pose.pose.position.x, m.pose.pose.position.y,
                                   m.pose.pose.position.z) for m in rows['truth']])
    for key in ('dcm', 'autopilot'):
        if rows[key]:
            log.estimates[key] = Series([header_s(m) for m in rows[key]],
                                        [quat_of(m.orientation) for m in rows[key]])
    if rows['vslam']:
        log.estimates['vslam'] = Series([header_s(m) for m in rows['vslam']],
                                        [quat_of(m.pose.orientation) for m in rows['vslam']])
        log.positions['vslam'] = np.array([(m.pose.position.x, m.pose.position.y,
                                            m.pose.position.z) for m in rows['vslam']])
    if rows['vslam_status']:
        fields = ('state', 'features_in_map', 'features_predicted', 'features_matched',
                  'features_added', 'features_removed', 'mean_nis', 'processing_time_ms',
                  'latency_ms', 'frames_dropped', 'reset_count')
        log.status = {f: np.array([getattr(m, f) for m in rows['vslam_status']], float)
                      for f in fields}
        log.status['t'] = np.array([header_s(m) for m in rows['vslam_status']])
    # a status published before the controller's first IMU sample carries no flight time
    # (stamp 0 under use_sim_time before /clock): not part of the flight
    c = [m for m in rows['controller'] if header_s(m) > 0.0]
    if c:
        log.controller = {
            't': np.array([header_s(m) for m in c]),
            'reference_deg': np.degrees([(m.reference.x, m.reference.y, m.reference.z)
                                         for m in c]),
            'source_active': np.array([m.source_active for m in c]),
            'vision_stale': np.array([m.vision_stale for m in c]),
            'armed': np.array([m.armed for m in c]),
        }
    if rows['rc']:
        log.rc_t = np.array([header_s(m) for m in rows['rc']])
        width = max(len(m.channels_us) for m in rows['rc'])
        log.rc = np.array([list(m.channels_us) + [0] * (width - len(m.channels_us))
                           for m in rows['rc']], float)
    if rows['motors']:
        log.motors_t = np.array([header_s(m) for m in rows['motors']])
    log.receive_delay = {k: np.array(v) for k, v in delays.items() if v}
    return log
