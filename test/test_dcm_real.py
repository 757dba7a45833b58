"""dcm_node over DDS on the real EuRoC V1_01 flight IMU equals its core offline."""
import math
import os
import pathlib

from harness import RosGraph
import numpy as np
import pytest
from quad_attitude import conversions as cv
from quad_attitude import dcm, imu_log
from quad_common import rotations
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu

EUROC = pathlib.Path(__file__).resolve().parents[1] / '..' / 'shared' / 'data' / \
    'euroc_v101_micro'
# rest, start-up, take-off and 25 s of flight; QUAD_DCM_REAL_CROP_S=145 feeds the whole flight
CROP_S = float(os.environ.get('QUAD_DCM_REAL_CROP_S', '30'))
INIT_AVERAGE = 0.25   # dcm_node's init_average [s]
RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
OUT_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)


def _msg(t_ns, gyro, accel):
    m = Imu()
    m.header.stamp.sec = int(t_ns // 1_000_000_000)
    m.header.stamp.nanosec = int(t_ns % 1_000_000_000)
    m.header.frame_id = 'base_link'
    m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z = (float(v) for v in gyro)
    m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z = \
        (float(v) for v in accel)
    m.orientation_covariance[0] = -1.0
    return m


def _sec(stamp):
    return stamp.sec + stamp.nanosec * 1e-9      # as quad_common.node.stamp_to_s


def _offline(t, gyro, accel, params):
    """The core as dcm_node drives it: initial attitude from the mean accelerometer of the
    first INIT_AVERAGE s (up to and including the first sample at or past it), then one
    update per sample with dt from the stamps."""
    k0 = int(np.argmax(t - t[0] >= INIT_AVERAGE))
    st = dcm.initial_state(accel[:k0 + 1].mean(axis=0), None, params)
    out = {k0: st.r}
    for k in range(k0 + 1, len(t)):
        st = dcm.update(st, gyro[k].tolist(), accel[k].tolist(), None, t[k] - t[k - 1], params)
        out[k] = st.r
    return k0, out


@pytest.mark.skipif(not (EUROC / 'mav0').is_dir(), reason='no ../shared/data/euroc_v101_micro')
def test_dcm_node_on_real_flight_equals_core(tmp_path):
    log = imu_log.read_euroc(EUROC).crop(0.0, CROP_S)
    raw = np.loadtxt(EUROC / 'mav0' / 'imu0' / 'data.csv', delimiter=',', comments='#',
                     dtype=np.int64, usecols=0)
    t_ns = raw[:len(log.t)]
    msgs = [_msg(int(tn), g, a) for tn, g, a in zip(t_ns, log.gyro, log.accel)]
    t = np.array([_sec(m.header.stamp) for m in msgs])
    k0, ref = _offline(t, log.gyro, log.accel, dcm.DcmParams(use_mag=False))

    with RosGraph(tmp_path) as g:
        # reliable both ways: in lockstep nothing is lost, however loaded the machine
        node = g.start('quad_attitude', 'dcm_node', params={'use_mag': False, 'reliable': True})
        out = g.collect('/imu/data', Imu, qos=OUT_QOS)
        pub = g.publisher('/imu/data_raw', Imu, RELIABLE)
        assert g.wait_for_subscriber(pub, timeout=20.0), node.tail()
        assert g.wait_for_topic('/imu/data', timeout=20.0), node.tail()
        missing = 0
        for k, m in enumerate(msgs):
            pub.publish(m)
            if k >= k0:
                # lockstep: the next sample only once this one's estimate is back (the
                # timeout only bounds a hang; no timing is assumed)
                if not out.wait_for(k - k0 + 1 - missing, timeout=30.0):
                    missing += 1
        g.assert_running(node)
        g.stop(node)

    got = {round(_sec(m.header.stamp), 6): m.orientation for m in out.msgs}
    assert missing == 0, f'{missing} estimates not received'
    diffs, est, idx = [], [], []
    for k, r in ref.items():
        o = got.get(round(t[k], 6))
        if o is None:
            continue
        rn = rotations.to_rotation(rotations.normalize(cv.quat_wxyz(o)))
        rc = np.array(r).reshape(3, 3)
        c = (np.trace(rn.T @ rc) - 1.0) / 2.0
        diffs.append(math.degrees(math.acos(max(-1.0, min(1.0, c)))))
        est.append(rn)
        idx.append(k)
    assert len(idx) == len(ref)
    # the node is its core: same attitude on every stamp (float32-free path; 1e-4 deg slack
    # for the quaternion round trip)
    assert max(diffs) < 1e-4, max(diffs)
    idx = np.array(idx)
    sel = t[idx] >= t[0] + 5.0
    tilt_node = imu_log.tilt_error_deg(np.array(est)[sel], log.q_true[idx][sel])
    rc = np.array([np.array(ref[k]).reshape(3, 3) for k in idx])[sel]
    tilt_core = imu_log.tilt_error_deg(rc, log.q_true[idx][sel])
    rms_node = float(np.sqrt(np.mean(tilt_node ** 2)))
    rms_core = float(np.sqrt(np.mean(tilt_core ** 2)))
    print(f'EuRoC V1_01 0-{CROP_S:g} s, tilt RMS after 5 s: node {rms_node:.4f} deg, '
          f'core {rms_core:.4f} deg, {len(idx)} estimates, {missing} missing')
    assert rms_node == pytest.approx(rms_core, abs=1e-4)
    assert rms_core < 2.0
