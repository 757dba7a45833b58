"""Camera faults in a vision-in-the-loop flight, with the real executables.

sim_node (lockstep, lockstep_vision) flies the vision_hold scenario (RC channel 5 high: the
controller flies on /vslam/pose) with dcm_node, vslam_node (align_on_start) and
controller_node. The camera images pass through fixtures/fault_relay.py, which injects on a
stamp schedule (sim seconds) and answers sim_node's lockstep for the frames it swallows:

    6.0 - 8.0    camera stops (no images for 2 s), then resumes
    10.0 - 11.0  camera covered: black images (every feature lost)
    13.0 - 13.5  bad measurements: every image rolled down 8 px more than the one before
                 (a consistent false pitch motion, ~55 deg/s), then back to true images

A second, hand-moved flight turns the vehicle by 60 deg in 0.5 s (a sudden large rotation).
"""
import os
import re
import sys

from geometry_msgs.msg import PoseStamped
from harness import RosGraph
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from quad_interfaces.msg import ControllerStatus, VslamStatus
import yaml

sys.path.insert(0, os.path.join(os.path.dirname(__file__), 'fixtures'))
from fault_common import (errors_vs_truth, first_after, RELIABLE,  # noqa: E402, I100
                          start_relay, STATUS_QOS, t_of, truth_table, wait_sim_time)

STOP = (6.0, 8.0)
BLACK = (10.0, 11.0)
SHIFT = (13.0, 13.5)
END = 16.0
TRACKING, LOST = VslamStatus.TRACKING, VslamStatus.LOST

SIM = {'time_mode': 'lockstep', 'lockstep_wait_command': True, 'lockstep_vision': True,
       'vision_delay': 0.02, 'lockstep_timeout': 5.0, 'rig': 'gimbal', 'seed': 1}
# (a timed-out wait changes the flight: in a fresh-clone CI run the first frame's /vslam/status
# never came, 3 timeouts, and the error after LOST was 3.19 deg instead of this flight's 2.54;
# the frame had been published before the relay listened, which sim_node now waits for)


def _graph(g, sim_params, faults, controller=True, collectors=()):
    relay = start_relay(g, [{'type': 'image', 'src': '/fault/image_raw',
                             'dst': '/camera/image_raw', 'faults': faults}],
                        ack={'src': '/vslam/status', 'dst': '/fault/vslam_status'})
    g.start('quad_attitude', 'dcm_node', params={'use_sim_time': True})
    # aligned to the DCM at the first frame 1 s in, as the experiments do: which frame is
    # aligned then does not depend on when this node's /imu/data subscription matched (with
    # align_delay 0, the first frame after the first received estimate: a different attitude
    # from run to run, which the vision-in-the-loop flight carried to 1-3 deg after LOST)
    vs = g.start('quad_vslam', 'vslam_node', params={'use_sim_time': True,
                                                     'align_on_start': True, 'align_delay': 1.0})
    procs = [relay, vs]
    if controller:
        procs.append(g.start('quad_attitude', 'controller_node',
                             params={'use_sim_time': True, 'attitude_source': 'rc',
                                     'imu_sync_timeout': 0.5,
                                     # a pose used from t_frame + the sim's vision_delay on
                                     # (24 physics ticks), when the sim has waited for it:
                                     # the same flight on every run (scripts/graph.sh)
                                     'vision_delay': SIM['vision_delay']}))
    # start once dcm_node (and the controller) subscribe the IMU and this test the ground
    # truth: a reliable message published before the match is lost to it
    start = {'start_subscribers': 2 if controller else 1}
    # and once this test's collectors of the nodes' outputs have matched their publishers
    assert all(c.wait_matched() for c in collectors), 'an output was never matched'
    sim = g.start('quad_sim', 'sim_node', params={**SIM, **start, **sim_params},
                  remap={'/camera/image_raw': '/fault/image_raw',
                         '/vslam/status': '/fault/vslam_status'})
    return sim, procs


@pytest.fixture(scope='module')
def flight(tmp_path_factory):
    tmp = tmp_path_factory.mktemp('faults_vision')
    with RosGraph(tmp) as g:
        gt = g.collect('/sim/ground_truth', Odometry, qos=RELIABLE)
        poses = g.collect('/vslam/pose', PoseStamped, qos=RELIABLE)
        vst = g.collect('/vslam/status', VslamStatus, qos=RELIABLE)
        cst = g.collect('/controller/status', ControllerStatus, qos=STATUS_QOS)
        faults = [{'kind': 'drop', 'from': STOP[0], 'to': STOP[1]},
                  {'kind': 'black', 'from': BLACK[0], 'to': BLACK[1]},
                  {'kind': 'drift', 'from': SHIFT[0], 'to': SHIFT[1]}]
        sim, procs = _graph(g, {'scenario_file': 'scenario_vision_hold.yaml',
                                'duration': END}, faults, collectors=(poses, vst, cst))
        sim.popen.wait(240.0)
        assert sim.poll() == 0, sim.tail()
        g.assert_running(*procs)
        logs = {p.name: p.output() for p in procs}
        logs['sim'] = sim.output()
    gt_t, gt_rpy = truth_table(gt.msgs)
    return dict(gt_t=gt_t, gt_rpy=gt_rpy, poses=list(poses.msgs), vst=list(vst.msgs),
                cst=list(cst.msgs), logs=logs)


def _vision_err(f, t0, t1):
    t, err = errors_vs_truth([p for p in f['poses'] if t0 <= t_of(p) < t1], f['gt_t'],
                             f['gt_rpy'], pose=True)
    return t, err


def test_camera_stops_for_2s(flight):
    cst, vst = flight['cst'], flight['vst']
    # the controller flew on vision before the fault
    pre = [s for s in cst if 5.0 <= t_of(s) < STOP[0]]
    assert pre and all(s.source_active == ControllerStatus.SOURCE_VISION for s in pre)
    # no frame reaches V-SLAM during the stop
    assert not [s for s in vst if STOP[0] <= t_of(s) < STOP[1]]
    # stale after vision_timeout (0.3 s) of IMU stamps, falls back to the IMU and says so
    t_stale = first_after(cst, STOP[0], lambda s: s.vision_stale)
    assert t_stale is not None and 0.25 <= t_stale - STOP[0] <= 0.45, t_stale
    during = [s for s in cst if t_stale <= t_of(s) < STOP[1]]
    assert during and all(s.source_active == ControllerStatus.SOURCE_IMU
                          and s.source_requested == ControllerStatus.SOURCE_VISION
                          for s in during)
    log = flight['logs']['controller_node']
    assert log.count('vision pose stale (age') == 1, log
    assert 'falling back to the IMU attitude' in log and 'vision pose fresh again' in log
    # vision back: the controller uses it again, V-SLAM tracks with its attitude on the truth
    t_fresh = first_after(cst, STOP[1], lambda s: not s.vision_stale
                          and s.source_active == ControllerStatus.SOURCE_VISION)
    assert t_fresh is not None and t_fresh - STOP[1] < 0.2, t_fresh
    t_track = first_after(vst, STOP[1], lambda s: s.state == TRACKING)
    assert t_track is not None and t_track - STOP[1] < 1.0
    t, err = _vision_err(flight, STOP[1] + 0.5, BLACK[0])
    print(f'camera stop: stale {t_stale - STOP[0]:.3f} s after the last frame, vision again '
          f'{t_fresh - STOP[1]:.3f} s after it resumed, tracking at +{t_track - STOP[1]:.3f} s, '
          f'roll/pitch error afterwards max {err[:, :2].max():.2f} deg')
    assert err[:, :2].max() < 2.0
    # the vehicle stayed level through the fault
    w = (flight['gt_t'] >= STOP[0]) & (flight['gt_t'] < BLACK[0])
    assert np.abs(flight['gt_rpy'][w, :2]).max() < 3.0


def test_camera_covered_all_features_lost(flight):
    vst = flight['vst']
    black = [s for s in vst if BLACK[0] <= t_of(s) < BLACK[1]]
    assert black and all(s.features_matched == 0 for s in black[2:])
    t_lost = first_after(vst, BLACK[0], lambda s: s.state == LOST)
    assert t_lost is not None and t_lost < BLACK[1], 'V-SLAM never declared LOST'
    st = next(s for s in vst if t_of(s) == t_lost)
    before = next(s for s in reversed(vst) if t_of(s) < BLACK[0])
    assert st.reset_count > before.reset_count
    assert 'V-SLAM lost (all features lost); re-initialised with the IMU attitude' in \
        flight['logs']['vslam_node']
    t_track = first_after(vst, BLACK[1], lambda s: s.state == TRACKING)
    assert t_track is not None and t_track - BLACK[1] < 1.0
    t, err = _vision_err(flight, BLACK[1] + 0.5, SHIFT[0])
    # the figure is that of the lockstep flight only if no wait of the sim timed out
    timeouts = re.search(r'lockstep timeouts=(\d+)', flight['logs']['sim'])
    assert timeouts and timeouts.group(1) == '0', flight['logs']['sim'][-2000:]
    print(f'camera covered: LOST {t_lost - BLACK[0]:.3f} s after the first black frame, '
          f'tracking {t_track - BLACK[1]:.3f} s after the camera cleared, roll/pitch error '
          f'afterwards max {err[:, :2].max():.2f} deg')
    assert err[:, :2].max() < 3.0


def test_bad_measurements_controller_falls_back(flight):
    """Drifting images make V-SLAM follow a false motion; the controller must not follow it."""
    cst = [s for s in flight['cst'] if SHIFT[0] <= t_of(s) < END]
    t, err = _vision_err(flight, SHIFT[0] - 1.0, END)
    rp_err = err[:, :2].max(axis=1)
    # the attitude the controller flew on whenever it used vision: the newest pose
    used = [rp_err[np.searchsorted(t, t_of(s), side='right') - 1] for s in cst
            if s.source_active == ControllerStatus.SOURCE_VISION]
    worst = rp_err[t >= SHIFT[0]].max()
    t_off = first_after(cst, SHIFT[0], lambda s: s.source_active == ControllerStatus.SOURCE_IMU)
    gt_w = flight['gt_t'] >= SHIFT[0]
    tilt = np.abs(flight['gt_rpy'][gt_w, :2]).max()
    print(f'bad measurements: V-SLAM roll/pitch error up to {worst:.1f} deg; controller on the '
          f'IMU {"+%.3f s" % (t_off - SHIFT[0]) if t_off else "never"} after the first '
          f'shifted frame; worst vision error flown on {max(used):.1f} deg; vehicle tilt '
          f'max {tilt:.2f} deg')
    # never flown on a vision attitude further than the disagreement limit (15 deg) plus
    # the DCM's own error from the truth
    assert max(used) < 15.0 + 3.0, max(used)
    if worst > 18.0:
        assert t_off is not None
        st = next(s for s in cst if t_of(s) == t_off)
        assert st.source_requested == ControllerStatus.SOURCE_VISION and not st.vision_stale
        assert 'vision attitude disagrees with the IMU' in flight['logs']['controller_node']
    # The vehicle follows the false attitude until the disagreement limit, then levels: it is
    # never flown on a vision attitude more than the limit (15 deg) from the IMU's, so its
    # tilt stays below it. (Where within that bound it peaks depends on how fast V-SLAM
    # follows the false motion, which varies from run to run: 7-10 deg seen.)
    assert tilt < 15.0, tilt
    assert np.abs(flight['gt_rpy'][flight['gt_t'] >= END - 1.0, :2]).max() < 3.0


def test_bad_measurements_vslam_lost_and_clean_restart(flight):
    """Images rolled down 8 px more each frame for 0.5 s (a consistent false pitch motion):
    V-SLAM declares LOST by the end of it and restarts clean on the IMU attitude."""
    vst = flight['vst']
    t_lost = first_after(vst, SHIFT[0], lambda s: s.state == LOST)
    assert t_lost is not None and t_lost < SHIFT[1] + 0.5, 'V-SLAM never declared LOST'
    t_track = first_after(vst, SHIFT[1], lambda s: s.state == TRACKING)
    assert t_track is not None
    t, err = _vision_err(flight, SHIFT[1] + 1.0, END)
    assert err[:, :2].max() < 2.0


def test_sudden_large_rotation(tmp_path):
    """Hand-moved rig: 60 deg of yaw in 0.5 s; V-SLAM keeps or regains the attitude."""
    scen = tmp_path / 'scenario_flick.yaml'
    scen.write_text(yaml.safe_dump({
        'duration': 7.0,
        'rc': {'defaults': {1: 1500, 2: 1500, 3: 1000, 4: 1500, 5: 1000, 6: 1000}},
        # yaw = 30 (1 - cos(2 pi t)) deg on [3, 3.5): 0 -> 60 deg, peak 188 deg/s
        'hand': {'t0': 3.0, 'fade': 0.0, 'until': 3.5,
                 'yaw': [{'amplitude_deg': 30.0, 'freq_hz': 1.0, 'phase_deg': -90.0}]}}))
    with RosGraph(tmp_path) as g:
        gt = g.collect('/sim/ground_truth', Odometry, qos=RELIABLE)
        poses = g.collect('/vslam/pose', PoseStamped, qos=RELIABLE)
        vst = g.collect('/vslam/status', VslamStatus, qos=RELIABLE)
        sim, procs = _graph(g, {'scenario_file': str(scen), 'lockstep_wait_command': False},
                            [], controller=False, collectors=(poses, vst))
        assert wait_sim_time(gt, 6.9, timeout=120.0, proc=sim), sim.tail()
        sim.popen.wait(30.0)
        g.assert_running(*procs)
        log = procs[1].output()
    gt_t, gt_rpy = truth_table(gt.msgs)
    yaw = gt_rpy[:, 2]
    turn = yaw[gt_t > 4.0].mean() - yaw[gt_t < 3.0].mean()
    assert abs(turn) > 50.0, turn
    states = [(t_of(s), s.state) for s in vst.msgs]
    lost = [t for t, s in states if s == LOST and 3.0 <= t < 5.0]
    # Back to TRACKING within 1 s of the turn's end: the last status in [3.5, 5) that is not
    # TRACKING is before 4.5 s, and TRACKING ones follow. Counted on the statuses received:
    # /vslam/status is reliable keep-last 10 (docs/CONTRACT.md), so a test process that lags
    # by more than 10 frames misses some; their count is printed.
    window = [(t, s) for t, s in states if 3.5 <= t < 5.0]
    not_tracking = [t for t, s in window if s != TRACKING]
    t_back = max(not_tracking, default=3.5)
    t, err = errors_vs_truth([p for p in poses.msgs if t_of(p) >= 4.5], gt_t, gt_rpy,
                             pose=True)
    print(f'sudden rotation: LOST {len(lost)} times, {len(not_tracking)} of the '
          f'{len(window)} statuses received in [3.5, 5) s not TRACKING (of 90 sent), last '
          f'at +{t_back - 3.5:.3f} s after the turn, roll/pitch error from 1 s after '
          f'max {err[:, :2].max():.2f} deg, yaw {err[:, 2].max():.2f} deg')
    assert t_back - 3.5 < 1.0
    assert any(s == TRACKING and t > t_back for t, s in window)
    assert err[:, :2].max() < 2.0
    if lost:
        assert 'V-SLAM lost' in log
