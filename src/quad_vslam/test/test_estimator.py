"""VslamEstimator: the V-SLAM's life cycle without DDS (early frames, alignment to the IMU
attitude of a frame's own stamp, frames waiting for the gyro, drop counting, bad frames, LOST
and filter failures). The filter is a stand-in that records what it is asked, so each
decision is checked on its own; the real filters are tested in test_filter.py and
test_gyro_filter.py, the node over DDS in test/test_quad_vslam_nodes.py."""
import numpy as np
import pytest

from quad_vslam import quaternion as quat
from quad_vslam import slam
from quad_vslam.estimator import EstimatorConfig, VslamEstimator

W, H = 64, 48


class Camera:
    width, height = W, H


class StubFilter:
    """Records calls; feed_frame returns TRACKING (or what `next_state` says, or raises
    `next_error`); the attitude is q_map_W ⊗ (a fixed body rotation)."""

    def __init__(self):
        self.camera = Camera()
        self.fed, self.imu, self.resets = [], [], []
        self.q_map_W = quat.IDENTITY.copy()
        self.q_body = quat.from_euler_rpy(0.1, 0.0, 0.0)
        self.next_state, self.next_error = slam.TRACKING, None
        self.reset_count = 0
        self.lost_reason = 'divergence'

    def attitude(self):
        return quat.normalize(quat.mul(self.q_map_W, self.q_body))

    def align(self, q):
        self.q_map_W = quat.mul(quat.normalize(q), quat.conj(self.q_body))

    def realign(self, q_then, q):
        c = quat.mul(quat.normalize(q), quat.conj(quat.normalize(q_then)))
        self.q_map_W = quat.normalize(quat.mul(c, self.q_map_W))
        return c

    def reset(self, q=None):
        self.resets.append(q)
        self.reset_count += 1

    def feed_frame(self, t, image, debug=False):
        if self.next_error is not None:
            err, self.next_error = self.next_error, None
            raise err
        self.fed.append(t)
        state, self.next_state = self.next_state, slam.TRACKING
        return slam.FrameResult(t, state, self.attitude(), np.zeros(3), np.eye(6) * 1e-4)

    def add_imu(self, t, gyro):
        if not np.all(np.isfinite(gyro)):
            raise ValueError('gyro sample needs 3 finite values and a finite time')
        self.imu.append(t)
        return ('fast', t)

    def fast_pose(self):
        return ('fast', self.imu[-1])


class Est(VslamEstimator):
    def make_filter(self, model):
        return StubFilter()


def image(h=H, w=W):
    return np.zeros((h, w), np.uint8)


def started(**kw):
    e = Est(EstimatorConfig(**kw))
    assert e.on_camera_info(0.0, 'cam', None) == []
    return e


def stamps(outputs):
    return [o.tag for o in outputs]


def test_frames_before_the_camera_info_are_processed_with_it_and_older_ones_dropped():
    e = Est(EstimatorConfig())
    for k in range(5):
        assert e.on_image(k * 0.5, image(), 0, k * 0.5) == []
    assert e.on_image(2.0, image(), 0, 'again') == []       # the same frame sent again
    ev = e.take_events()
    assert sum(x.once == 'noinfo' for x in ev) == 5          # logged once by the node (key)
    out = e.on_camera_info(2.5, 'cam', None)
    assert stamps(out) == [1.5, 2.0]            # within EARLY_SPAN_S of the camera info
    assert e.frames_dropped == 3 and e.frames == 2
    assert '2 frame(s) received before the camera info processed with it, 3 older dropped' \
        in [x.text for x in e.take_events()]


def test_at_most_early_frames_are_kept_for_the_camera_info():
    e = Est(EstimatorConfig())
    n = VslamEstimator.EARLY_FRAMES + 4
    for k in range(n):
        e.on_image(k * 0.01, image(), 0, k)
    assert stamps(e.on_camera_info(0.3, 'cam', None)) == list(range(4, n))
    assert e.frames_dropped == 4


def test_a_changed_calibration_makes_a_new_filter_and_the_same_one_nothing():
    e = started()
    first = e.vslam
    assert e.on_camera_info(1.0, 'cam', None) == [] and e.vslam is first
    e.on_camera_info(1.0, 'cam2', None)
    assert e.vslam is not first and e.resets == 1
    assert any('calibration changed' in x.text for x in e.take_events())


def test_the_aligned_frame_waits_for_the_imu_attitude_of_its_own_stamp():
    e = started(align_on_start=True, align_delay=0.1)
    q_imu = quat.from_euler_rpy(0.0, 0.2, 1.0)
    e.on_imu(0.0, quat.IDENTITY)
    assert stamps(e.on_image(0.00, image(), 0, 'f0')) == ['f0']     # before align_delay
    out = e.on_image(0.10, image(), 0, 'f1')        # aligned: held for /imu/data at 0.10
    assert out == [] and not e.aligned
    assert e.on_imu(0.05, quat.IDENTITY) == []      # not yet at its stamp
    e.on_imu(0.09, q_imu)                           # the nearest to 0.10 ...
    out = e.on_imu(0.12, quat.IDENTITY)             # ... once one at or after it came
    assert stamps(out) == ['f1'] and e.aligned
    np.testing.assert_allclose(quat.normalize(out[0].result.q_map_body), q_imu, atol=1e-12)
    np.testing.assert_allclose(e.vslam.attitude(), q_imu, atol=1e-12)
    # aligned once: later frames are published at once
    assert stamps(e.on_image(0.2, image(), 0, 'f2')) == ['f2']


def test_a_held_frame_is_published_unaligned_when_the_next_frame_comes_first():
    e = started(align_on_start=True)
    e.on_imu(0.0, quat.IDENTITY)
    assert e.on_image(0.1, image(), 0, 'f1') == []
    assert stamps(e.on_image(0.2, image(), 0, 'f2')) == ['f1', 'f2']


def test_the_imu_attitude_is_checked():
    e = started()
    assert e.on_imu(0.0, [2.0, 0.0, 0.0, 0.0]) == [] and e.imu_q is None
    assert e.take_events()[0].once == 'imu_bad'
    e.on_imu(0.1, [1.02, 0.0, 0.0, 0.0])      # within 10 %: normalised
    np.testing.assert_allclose(e.imu_q, quat.IDENTITY)


def test_gyro_model_frames_wait_for_the_samples_up_to_their_stamp():
    e = started(motion_model='gyro')
    assert e.on_image(0.0, image(), 0, 'f0') and \
        e.take_events()[0].once == 'no_raw'          # no gyro yet: processed at once
    fp, out = e.on_imu_raw(0.005, np.zeros(3))
    assert fp == ('fast', 0.005) and out == []
    assert e.on_image(0.030, image(), 0, 'f1') == []    # samples up to 0.030 on their way
    assert e.on_image(0.031, image(), 0, 'f2') == []    # a newer frame replaces the waiting one
    assert e.frames_dropped == 1
    assert e.on_imu_raw(0.005, np.zeros(3)) == (None, [])       # re-published: ignored
    assert e.on_imu_raw(0.020, np.zeros(3))[1] == []
    fp, out = e.on_imu_raw(0.035, np.zeros(3))
    assert stamps(out) == ['f2'] and fp == ('fast', 0.035)
    assert e.vslam.fed == [0.0, 0.031]
    with pytest.raises(ValueError):
        e.on_imu_raw(0.04, [np.nan, 0.0, 0.0])
    # an IMU that lags more than IMU_STALL_S does not hold the images
    assert stamps(e.on_image(0.035 + VslamEstimator.IMU_STALL_S + 0.01, image(), 0, 'f3'))
    assert any(x.once == 'raw_stall' for x in e.take_events())


def test_drops_are_counted_from_sequence_numbers_else_from_stamp_gaps():
    e = started()
    for seq, t in ((10, 0.0), (11, 0.033), (14, 0.1)):
        e.on_image(t, image(), seq, t)
    assert e.frames_dropped == 2 and e.last_seq == 14
    e = started()
    for t in (0.0, 0.033, 0.066, 0.165, 0.198):      # one 3-period gap: 2 frames lost
        e.on_image(t, image(), 0, t)
    assert e.frames_dropped == 2


def test_bad_frames_are_skipped_and_counted():
    e = started()
    assert e.on_image(0.0, image(H + 1, W), 0, 'big') == []
    assert e.on_image(0.1, image(), 0, 'ok')
    assert e.on_image(0.1, image(), 0, 'same stamp') == []
    assert e.on_image(0.05, image(), 0, 'older') == []
    e.vslam.next_error = ValueError('frame time is not after the filter time')
    assert e.on_image(0.2, image(), 0, 'refused') == []
    assert e.frames_skipped == 4 and e.frames == 1
    keys = [x.once for x in e.take_events()]
    assert keys.count('stamp') == 2 and ('size', (H + 1, W)) in keys


def test_lost_restarts_from_the_imu_attitude_refined_to_the_frame_stamp():
    e = started()
    q_late = quat.from_euler_rpy(0.0, 0.0, 0.5)
    q_own = quat.from_euler_rpy(0.0, 0.0, 0.6)
    e.on_imu(0.9, q_late)
    e.vslam.next_state = slam.LOST
    out = e.on_image(1.0, image(), 0, 'lost')
    assert out[0].result.state == slam.LOST
    np.testing.assert_allclose(e.vslam.attitude(), q_late, atol=1e-12)     # at once
    e.on_imu(1.0, q_own)                             # the frame's own IMU attitude
    np.testing.assert_allclose(e.vslam.attitude(), q_own, atol=1e-12)
    assert any(x.text == 'V-SLAM lost (divergence); re-initialised with the IMU attitude'
               for x in e.take_events())


def test_a_filter_failure_reinitialises_it_and_loses_only_that_frame():
    e = started()
    q = quat.from_euler_rpy(0.0, 0.1, 0.0)
    e.on_imu(0.95, q)
    e.vslam.next_error = RuntimeError('singular matrix')
    assert e.on_image(1.0, image(), 0, 'boom') == []
    assert len(e.vslam.resets) == 1
    np.testing.assert_allclose(e.vslam.resets[0], q)
    assert [x.level for x in e.take_events()] == ['error']
    assert stamps(e.on_image(1.1, image(), 0, 'next')) == ['next']


def test_services_reset_and_align():
    e = Est(EstimatorConfig())
    assert e.reset()[:2] == (False, 'no camera info yet')
    assert e.align_to_imu() == (False, 'no camera info yet')
    e.on_camera_info(0.0, 'cam', None)
    assert e.align_to_imu() == (False, 'no /imu/data orientation received')
    q = quat.from_euler_rpy(0.0, 0.0, 0.3)
    e.on_imu(0.0, q)
    ok, text = e.align_to_imu()
    assert ok and text.endswith('yaw 17.2 deg') and e.aligned
    np.testing.assert_allclose(e.vslam.attitude(), q, atol=1e-12)
    assert e.reset()[:2] == (True, 'filter re-initialised with the IMU attitude')


def test_an_unknown_motion_model_is_refused():
    with pytest.raises(ValueError, match='motion_model'):
        EstimatorConfig(motion_model='magic')
