"""Gyro-aided V-SLAM on short quad_sim sequences with ground truth: aggressive motion, late
frames with and without latency compensation, injected outlier matches with 1-point RANSAC."""
import numpy as np
import pytest

from quad_sim.evaluation import metrics
from quad_vslam import gyro_slam
from quad_vslam import quaternion as quat
from quad_vslam import slam

from outliers import OutlierInjector  # noqa: I100
import sim_sequence as ss


@pytest.fixture(scope='module')
def aggressive():
    return ss.make_sequence('aggressive', ss.AGGRESSIVE, 3.0, 'thrust', seed=2)


@pytest.fixture(scope='module')
def gimbal():
    return ss.make_sequence('gimbal', ss.GIMBAL, 3.0, 'rig', seed=1)


def _events(seq, delay):
    ev = [(t, 1, 'imu', k) for k, t in enumerate(seq.imu_t)]
    ev += [(t + delay, 0, 'frame', j) for j, t in enumerate(seq.frame_ready)
           if t + delay < seq.imu_t[-1]]
    return [(e[2], e[3]) for e in sorted(ev)]


def _rms_rp(t, q_wxyz, seq, t_min=1.0):
    _, e = metrics.attitude_errors(metrics.Series(t, q_wxyz),
                                   metrics.Series(seq.imu_t, seq.truth_q), t_min=t_min)
    st = metrics.axis_stats(e)
    return max(st['roll']['rms_deg'], st['pitch']['rms_deg'])


def _run_gyro(seq, delay=0.0, allow_lost=False, **kw):
    """The gyro-aided filter with RANSAC and coarse-to-fine search unless kw says otherwise."""
    v = gyro_slam.GyroVslam(ss.camera_model(seq), slam.VslamConfig(),
                            gyro_slam.GyroConfig(**{'ransac': True, 'coarse_to_fine': True,
                                                    **kw}))
    pub_t, pub_q = [], []
    for kind, k in _events(seq, delay):
        if kind == 'imu':
            fp = v.add_imu(seq.imu_t[k], seq.gyro[k])
            if k == 0:
                v.align(seq.truth_q[0])
                fp = v.fast_pose()
            pub_t.append(fp.t)
            pub_q.append(fp.q_map_body)
        else:
            res = v.feed_frame(seq.frame_t[k], seq.frames[k])
            assert allow_lost or res.state != slam.LOST
    return v, _rms_rp(pub_t, pub_q, seq)


def test_sequences_are_what_the_cases_need(aggressive, gimbal):
    assert 250.0 < ss.peak_rate_deg(aggressive) < 350.0
    # thrust-only accelerometer: the tilt is invisible to it (always along body z)
    acc = aggressive.accel
    assert np.max(np.abs(acc[:, :2])) < 0.5          # bias + noise only on x, y
    assert np.max(acc[:, 2]) > 1.02 * 9.81          # thrust grows with the tilt
    assert len(gimbal.frames) == pytest.approx(180, abs=2)


def test_gyro_aided_tracks_aggressive_motion_and_compensates_delay(aggressive):
    v, rms0 = _run_gyro(aggressive)
    assert rms0 < 0.5                                  # issue goal: <= 0.5 deg roll/pitch
    # 50 ms late frames: compensated stays as good; applying them on arrival does not
    _, rms_c = _run_gyro(aggressive, 0.05, latency_compensation=True)
    _, rms_u = _run_gyro(aggressive, 0.05, allow_lost=True, latency_compensation=False)
    assert rms_c < 0.5
    assert rms_u > 2.0 * rms_c
    # the thesis filter's constant-velocity guess cannot follow 300 deg/s with 60 Hz frames
    th = slam.Vslam(ss.camera_model(aggressive))
    th.align(aggressive.truth_at(aggressive.frame_t[0]))
    qs = [th.feed_frame(t, img).q_map_body
          for t, img in zip(aggressive.frame_t, aggressive.frames)]
    assert _rms_rp(aggressive.frame_t, qs, aggressive) > 2.0 * rms0


def test_gyro_bias_is_estimated(gimbal):
    v, rms = _run_gyro(gimbal)
    assert rms < 0.2
    b_true = gimbal.gyro_bias[-1]
    # the initial bias draw (5 mrad/s per axis) is reduced
    assert np.linalg.norm(v.gyro_bias_body() - b_true) < 0.5 * np.linalg.norm(b_true)


def test_one_point_ransac_rejects_injected_outliers(gimbal):
    def run(robust):
        cfg = gyro_slam.GyroConfig(ransac=True, coarse_to_fine=False)
        v = (gyro_slam.RobustVslam(ss.camera_model(gimbal), slam.VslamConfig(), cfg) if robust
             else slam.Vslam(ss.camera_model(gimbal)))
        inj = OutlierInjector(v, 0.2, seed=7)
        v.align(gimbal.truth_at(gimbal.frame_t[0]))
        qs = [v.feed_frame(t, img).q_map_body
              for t, img in zip(gimbal.frame_t, gimbal.frames)]
        return v, inj, _rms_rp(gimbal.frame_t, qs, gimbal)
    v0, inj0, rms_plain = run(False)
    v1, inj1, rms_ransac = run(True)
    assert inj1.passed > 50                          # outliers the gate let through
    assert v1.policy.ransac_rejected >= 0.8 * inj1.passed
    assert v1.policy.ransac_rejected <= 1.2 * inj1.passed   # and few good matches lost
    assert rms_ransac < 0.1
    assert rms_ransac < rms_plain


def test_imu_input_validation_leaves_the_filter_untouched():
    cam = ss.camera_model(type('S', (), {'info': {'width': 320, 'height': 240,
                                                  'k': [250, 0, 160, 0, 250, 120, 0, 0, 1],
                                                  'd': [0, 0, 0, 0, 0]}})())
    v = gyro_slam.GyroVslam(cam)
    v.add_imu(0.0, [0.0, 0.0, 1.0])
    fp = v.add_imu(0.1, [0.0, 0.0, 1.0])
    q = fp.q_map_body
    # 1 rad/s about body z for 0.1 s, minus nothing (bias starts at zero)
    assert quat.angle_between(q, quat.from_rotvec([0.0, 0.0, 0.1])) < 1e-9
    for bad in ([np.nan, 0.0, 0.0], [1.0, 2.0]):
        with pytest.raises(ValueError):
            v.add_imu(0.2, bad)
    with pytest.raises(ValueError):
        v.add_imu(0.1, [0.0, 0.0, 0.0])              # not after the previous sample
    assert quat.angle_between(v.fast_pose().q_map_body, q) < 1e-12
    # align sets the current attitude; reset keeps it
    q_imu = quat.from_euler_rpy(0.2, -0.1, 0.5)
    v.align(q_imu)
    assert quat.angle_between(v.fast_pose().q_map_body, q_imu) < 1e-12
    v.reset()
    assert quat.angle_between(v.fast_pose().q_map_body, q_imu) < 1e-9
