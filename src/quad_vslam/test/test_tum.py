"""The default filter on a real camera turning fast, against motion capture.

TUM RGB-D freiburg1_rpy, its first 12 s (../shared/data/tum_fr1_rpy_first_half): a Kinect
colour camera turned by hand over a desk, up to ~180 °/s, with motion blur and rolling
shutter; 640×480 at 30 Hz. Scored as the relative attitude (estimate and truth both taken
relative to their first scored frame, the constant camera→mocap rotation solved from the
data: quad_common.relative_attitude). The truth has a floor of its own of about 1–2° (its
stamps and the images' differ by some 20–30 ms, at up to 3°/frame).
"""
import os

import cv2
import numpy as np
import pytest
from quad_common import relative_attitude
from quad_common import tum
from quad_vslam import image_rotation
from quad_vslam import quaternion as quat
from quad_vslam import slam
from quad_vslam.camera_model import CameraModel

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(
    os.path.abspath(__file__)))))
DATA = os.path.join(os.path.dirname(ROOT), 'shared', 'data', 'tum_fr1_rpy_first_half')
FPS = 30.0

pytestmark = pytest.mark.skipif(not os.path.isfile(os.path.join(DATA, 'rgb.txt')),
                                reason='tum_fr1_rpy_first_half not present')


@pytest.fixture(scope='module')
def seq():
    s = tum.load(DATA)
    (fx, fy, cx, cy), dist = tum.FREIBURG['freiburg1']
    images = [cv2.imread(p, cv2.IMREAD_GRAYSCALE) for p in s.frame_paths]
    h, w = images[0].shape
    return {'t': s.frame_t - s.frame_t[0], 'images': images,
            'truth': s.truth_at(s.frame_t),
            'camera': CameraModel(w, h, fx, fy, cx, cy, np.asarray(dist, float))}


def run(seq, k0, k1=None, before=(), cfg=None):
    """A fresh default filter fed `before` (images at 30 Hz ending one frame before frame
    k0), then frames k0..k1; returns (t, states, q_map_body (NaN when LOST)) of frames
    k0..k1 only."""
    k1 = len(seq['t']) if k1 is None else k1
    v = slam.Vslam(seq['camera'], cfg or slam.VslamConfig())
    t = seq['t'][k0:k1]
    for j, image in enumerate(before):
        v.feed_frame(t[0] - (len(before) - j) / FPS, image)
    states, q = [], []
    for tk, image in zip(t, seq['images'][k0:k1]):
        r = v.feed_frame(tk, image)
        states.append(r.state)
        q.append(r.q_map_body if r.state != slam.LOST else np.full(4, np.nan))
    return t, np.array(states), np.array(q)


def first_tracking(t, states):
    """Seconds from the first frame to the first TRACKING frame (inf if never)."""
    k = np.flatnonzero(states == slam.TRACKING)
    return t[k[0]] - t[0] if len(k) else np.inf


def score(seq, k0, q, states):
    """Relative attitude error over the frames from the first TRACKING one."""
    k = int(np.argmax(states == slam.TRACKING))
    e = relative_attitude.error(q[k:], seq['truth'][k0 + k:k0 + len(q)])
    return e, states[k:]


@pytest.mark.parametrize('start, rms, mx', [(0.0, 5.0, 9.5), (5.0, 3.5, 6.5)])
def test_tracks_fast_hand_held_rotation_from_a_start(seq, start, rms, mx):
    """From the motion-blurred first frame (the map built there is searched for in vain and
    rebuilt) and from a start in mid-motion (~100 °/s): TRACKING within 0.5 s, never LOST,
    the relative attitude within a few degrees to the end (measured 4.1° RMS / 8.4° max and
    2.6° / 4.7°, TRACKING on the second frame)."""
    k0 = int(np.searchsorted(seq['t'], start - 1e-9))
    t, states, q = run(seq, k0)
    assert first_tracking(t, states) <= 0.5
    assert slam.LOST not in states
    e, _ = score(seq, k0, q, states)
    assert e.n >= 0.99 * len(t) - 15
    assert e.rms_deg < rms and e.max_deg < mx, (e.rms_deg, e.max_deg)


@pytest.mark.parametrize('start', ['covered', 'dark'])
def test_starts_within_half_a_second_of_a_usable_frame(seq, start):
    """A lens covered for half a second (black frames: no map can be built on them), or a
    dark start (the first half second at 1/8 of the light: corners and NCC do not depend on
    the gain), then the real frames from 3 s on: TRACKING within 0.5 s of the first real
    (uncovered, or dark) frame, and the attitude right over the next 3 s."""
    k0 = int(np.searchsorted(seq['t'], 3.0 - 1e-9))
    n = int(3.0 * FPS)
    if start == 'covered':
        before = [np.zeros_like(seq['images'][0])] * 15
        t, states, q = run(seq, k0, k0 + n, before=before)
    else:
        dark = [(im // 8).astype(np.uint8) for im in seq['images'][k0:k0 + 15]]
        t, states, q = run(seq, k0 + 15, k0 + n, before=dark)
        k0 += 15
    assert first_tracking(t, states) <= 0.5
    assert slam.LOST not in states
    e, _ = score(seq, k0, q, states)
    assert e.rms_deg < 5.0 and e.max_deg < 9.0, (e.rms_deg, e.max_deg)


def test_image_rotation_matches_the_motion_capture_between_frames(seq):
    """The whole-image rotation between real frames two apart (up to 10° turned, blurred),
    from identity (no prediction), against the mocap's relative rotation: measured median
    0.33°, 95th percentile 0.78°, max 1.0° (the truth's own timing floor included)."""
    al = image_rotation.ImageRotation(seq['camera'])
    truth = seq['truth']
    err, turn = [], []
    small = [al.small(im) for im in seq['images'][::2]]
    for k in range(1, len(small)):
        a, b = 2 * (k - 1), 2 * k
        # the current camera in the previous one
        R_true = quat.to_rotation(quat.mul(quat.conj(truth[a]), truth[b]))
        est = al.estimate(small[k - 1], small[k])
        assert est is not None and est.residual < 0.5
        d = quat.from_rotation(est.R.T @ R_true)
        err.append(np.degrees(np.linalg.norm(quat.to_rotvec(d))))
        turn.append(np.degrees(np.linalg.norm(quat.to_rotvec(quat.from_rotation(R_true)))))
    err = np.array(err)
    assert max(turn) > 8.0                      # the sequence does turn fast
    assert np.median(err) < 0.5 and np.percentile(err, 95) < 1.5, \
        (np.median(err), np.percentile(err, 95), err.max())
    # a covered lens has nothing to align
    assert al.small(np.zeros_like(seq['images'][0])) is None
