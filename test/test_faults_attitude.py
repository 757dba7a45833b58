"""Faults in the IMU and RC streams and a killed estimator, with the real executables.

One lockstep flight on the gimbal rig (sim_node, camera off) with dcm_node and
controller_node on the IMU attitude; sim_node's /imu/data_raw and /rc/in go through
fixtures/fault_relay.py, which injects on a fixed stamp schedule (sim seconds):

    6.000 - 6.006  gyro NaN                     7.500 - 8.000  IMU silent (0.5 s gap)
    6.500 - 6.506  gyro 100 rad/s, accel 1000   9.000 - 10.000 RC silent (1 s)
    7.000 - 7.006  a copy stamped 50 ms back    11.0 -         dcm_node SIGKILLed, restarted

Each fault must be detected (a record of the node's log on /rosout, the status topic), the
graph must keep running and recover; the figures the asserts use are the ones docs/FAULTS.md
reports. Everything is observed on messages with deadlines (no process output is read).
"""
import os
import sys
import time

from harness import RosGraph, wait_until
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from quad_interfaces.msg import ControllerStatus, MotorCommand
from rcl_interfaces.msg import Log
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu

sys.path.insert(0, os.path.join(os.path.dirname(__file__), 'fixtures'))
from fault_common import (BEST_EFFORT, errors_vs_truth, first_after,  # noqa: E402, I100
                          RELIABLE, start_relay, STATUS_QOS, t_of, truth_table,
                          wait_sim_time)

IMU_FAULTS = [{'kind': 'nan', 'from': 6.0, 'to': 6.006},
              {'kind': 'spike', 'from': 6.5, 'to': 6.506},
              {'kind': 'backwards', 'from': 7.0, 'to': 7.004},
              {'kind': 'drop', 'from': 7.5, 'to': 8.0}]
RC_LOST = (9.0, 10.0)
KILL_AT = 11.0
FAILSAFE_DISARM_S = 0.3
# /rosout as rcl publishes it (reliable, transient local, keep last 1000)
ROSOUT_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)
NODES = {'dcm': 'dcm_node', 'dcm2': 'dcm_node_restarted', 'ctl': 'controller_node',
         'sim': 'sim_node'}


@pytest.fixture(scope='module')
def flight(tmp_path_factory):
    tmp = tmp_path_factory.mktemp('faults_attitude')
    with RosGraph(tmp) as g:
        gt = g.collect('/sim/ground_truth', Odometry, qos=RELIABLE)
        est = g.collect('/imu/data', Imu, qos=BEST_EFFORT)
        cmds = g.collect('/motors/command', MotorCommand, qos=RELIABLE)
        status = g.collect('/controller/status', ControllerStatus, qos=STATUS_QOS)
        rosout = g.collect('/rosout', Log, qos=ROSOUT_QOS)
        relay = start_relay(g, [
            {'type': 'imu', 'src': '/fault/imu_raw', 'dst': '/imu/data_raw',
             'faults': IMU_FAULTS},
            {'type': 'rc', 'src': '/fault/rc_in', 'dst': '/rc/in',
             'faults': [{'kind': 'drop', 'from': RC_LOST[0], 'to': RC_LOST[1]}]}])
        dcm = g.start('quad_attitude', 'dcm_node', params={'use_sim_time': True})
        # default attitude_timeout (0.1 s): the controller answers each IMU sample after the
        # DCM's estimate for it, so under CPU load the estimate does not lag behind
        ctl = g.start('quad_attitude', 'controller_node', params={
            'use_sim_time': True, 'attitude_source': 'imu',
            'failsafe_disarm_s': FAILSAFE_DISARM_S})
        # the flight starts once this test's collectors have matched the nodes' publishers
        # (under load they matched up to 6.6 s into it: the samples before were lost to them)
        assert all(c.wait_matched() for c in (est, cmds, status)), 'an output never matched'
        sim = g.start('quad_sim', 'sim_node', params={
            'time_mode': 'lockstep', 'rig': 'gimbal', 'camera_enabled': False, 'seed': 3,
            'scenario_file': 'scenario_vision_hold.yaml', 'duration': 40.0,
            'lockstep_timeout': 0.04, 'lockstep_resend': 0.0},
            remap={'/imu/data_raw': '/fault/imu_raw', '/rc/in': '/fault/rc_in'})
        assert wait_sim_time(gt, KILL_AT, timeout=150.0, proc=sim), sim.tail()
        g.assert_running()
        # SIGKILL the estimator mid-flight, restart it after ~1 s wall
        g.kill(dcm)
        n_before = len(est)
        time.sleep(1.0)
        wall_restart = time.monotonic()
        dcm2 = g.start('quad_attitude', 'dcm_node', params={'use_sim_time': True},
                       name='dcm_node_restarted')
        assert est.wait_for(n_before + 400, timeout=60.0), dcm2.tail()
        # The last estimate of the killed dcm_node and the first of the new one: the two
        # sides of the largest gap in the estimate stamps after KILL_AT (taken from the
        # stamps, not from when this test process, which may lag, saw them).
        t = np.array(sorted({t_of(m) for m in est.msgs if t_of(m) >= KILL_AT - 0.5}))
        i = int(np.argmax(np.diff(t)))
        t_kill, t_back = float(t[i]), float(t[i + 1])
        # the controller arms again once it has discovered the new publisher (wall time),
        # then the flight goes on for 2 s
        assert status.wait_for(1, timeout=60.0, predicate=lambda s: s.armed
                               and t_of(s) > t_back), ctl.tail()
        t_on = min(t_of(s) for s in status.msgs if s.armed and t_of(s) > t_back)
        assert wait_sim_time(gt, t_on + 2.5, timeout=60.0, proc=sim)
        g.assert_running(sim, ctl, relay, dcm2)
        g.stop(sim)
        # the records the tests look for, each within a deadline (the flight is over: no
        # later record of these kinds can come)
        for node, text in (('dcm_node', 'gap of 0.50'), ('controller_node', 'gap of 0.50'),
                           ('controller_node', 'RC back: failsafe cleared'),
                           ('controller_node', 'no recent attitude estimate'),
                           ('dcm_node_restarted', 'attitude initialised')):
            assert wait_until(lambda: _records(rosout, node, text), 10.0), (node, text)
        with rosout._cond:
            records = list(rosout.msgs)
        logs = {k: '\n'.join(m.msg for m in records if m.name == n) for k, n in NODES.items()}
    gt_t, gt_rpy = truth_table(gt.msgs)
    return dict(gt_t=gt_t, gt_rpy=gt_rpy, est=list(est.msgs), cmds=list(cmds.msgs),
                status=list(status.msgs), status_wall=list(status.times), logs=logs,
                t_kill=t_kill, t_back=t_back, wall_restart=wall_restart)


def _records(rosout, node, text):
    with rosout._cond:
        return [m for m in rosout.msgs if m.name == node and text in m.msg]


def _log_count(log, text):
    """Records of one node (joined by logs[...]) containing text."""
    return log.count(text)


def test_imu_faults_detected_and_estimate_kept(flight):
    dcm_log, ctl_log = flight['logs']['dcm'], flight['logs']['ctl']
    # one clear line per fault kind in each consumer
    for text in ('non-finite gyro', 'absurd gyro magnitude', 'backwards stamp'):
        assert _log_count(dcm_log, text) == 1, (text, dcm_log)
    for text in ('non-finite gyro', 'absurd gyro magnitude', 'stamp step -0.050 s'):
        assert _log_count(ctl_log, text) == 1, (text, ctl_log)
    # the 0.5 s gap is named by both (a gap is logged per episode, not once per run)
    assert 'gap of 0.50' in dcm_log and 'gap of 0.50' in ctl_log, (dcm_log, ctl_log)
    # no estimate for a bad sample; every stamp strictly increasing
    est = [m for m in flight['est'] if t_of(m) < flight['t_kill']]
    stamps = np.array([t_of(m) for m in est])
    assert np.all(np.diff(stamps) > 0)
    for f in IMU_FAULTS:
        if f['kind'] in ('nan', 'spike'):
            assert not np.any((stamps >= f['from']) & (stamps < f['to'])), f
    # nothing published during the gap; output resumes with the first sample after it
    in_gap = (stamps > 7.5) & (stamps < 8.0)
    assert not in_gap.any()
    # (dcm_node publishes for the first sample after the gap; this best-effort collector
    # may miss one or two, so within 3 samples)
    assert 8.0 - 1e-6 <= stamps[stamps >= 8.0][0] <= 8.015 + 1e-6
    # single bad samples leave the estimate on the truth; after the 0.5 s gap (motion not
    # integrated) the error grows by the motion in the gap and the drift correction pulls it
    # back to the level before the faults within 2 s
    t, err = errors_vs_truth(est, flight['gt_t'], flight['gt_rpy'])
    before = err[(t > 4.0) & (t < 6.0), :2].max()
    assert before < 1.0, before
    assert err[(t >= 6.0) & (t < 7.5), :2].max() < before + 0.3
    assert err[(t >= 8.0) & (t < 9.0), :2].max() < 3.0
    assert err[(t >= 10.0) & (t < 11.0), :2].max() < before + 0.3
    peak = err[(t >= 8.0) & (t < 9.0), :2].max()
    back = next((x for x in t[(t >= 8.0) & (t < 11.0)]
                 if err[(t >= x) & (t < 11.0), :2].max() < before + 0.1), None)
    print(f'IMU faults: roll/pitch error before {before:.2f} deg, single bad samples '
          f'{err[(t >= 6.0) & (t < 7.5), :2].max():.2f} deg, after the 0.5 s gap peak '
          f'{peak:.2f} deg, back within 0.1 deg of before at '
          f'{"+%.2f s" % (back - 8.0) if back else "-"}, max in 10-11 s '
          f'{err[(t >= 10.0) & (t < 11.0), :2].max():.2f} deg')
    # every sample reaching the controller was answered (bad ones with the last command)
    cmd_t = {round(t_of(m), 6) for m in flight['cmds']}
    for f in IMU_FAULTS[:2]:
        assert round(f['from'], 6) in cmd_t
    # the vehicle stayed level (true attitude) while the IMU misbehaved
    gt_w = (flight['gt_t'] > 5.5) & (flight['gt_t'] < 9.0)
    assert np.abs(flight['gt_rpy'][gt_w, :2]).max() < 3.0


def test_rc_lost_failsafe_and_recovery(flight):
    st = [s for s in flight['status'] if 8.5 <= t_of(s) <= 11.0]
    lost, back = RC_LOST
    t_fs = first_after(st, lost, lambda s: s.rc_failsafe)
    assert t_fs is not None, 'no rc_failsafe in /controller/status'
    # detected rc_timeout (0.5 s) after the last RC message (50 Hz)
    assert 0.45 <= t_fs - lost <= 0.65, t_fs
    t_clear = first_after(st, t_fs, lambda s: not s.rc_failsafe)
    assert t_clear is not None and t_clear - back < 0.1, t_clear
    print(f'RC lost: failsafe {t_fs - lost:.3f} s after the last RC, cleared '
          f'{t_clear - back:.3f} s after RC returned')
    log = flight['logs']['ctl']
    assert log.count('RC lost') == 1 and log.count('RC back: failsafe cleared') == 1, log
    # during the failsafe: throttle capped at 1300 us (all rotors <= 1300 + attitude terms),
    # then after failsafe_disarm_s the motors stop; control resumes when RC returns
    cmds = [m for m in flight['cmds'] if t_fs <= t_of(m) < t_clear]
    capped = [m for m in cmds if m.armed and t_of(m) < t_fs + FAILSAFE_DISARM_S - 0.01]
    assert capped and max(int(np.mean(m.pwm_us)) for m in capped) <= 1302
    stopped = [m for m in cmds if t_of(m) > t_fs + FAILSAFE_DISARM_S + 0.01]
    assert stopped and all(not m.armed and list(m.pwm_us) == [1000] * 4 for m in stopped)
    # armed again at once
    after = [m for m in flight['cmds'] if back <= t_of(m) < back + 1.0]
    t_armed = next(t_of(m) for m in after if m.armed)
    assert t_armed - back < 0.1, t_armed
    armed = np.mean([m.armed for m in after])
    print(f'RC back: armed {t_armed - back:.3f} s after RC returned; armed fraction in the '
          f'next second {armed:.3f}')
    assert armed > 0.8
    assert 1380 <= np.mean(after[-1].pwm_us) <= 1420       # hover throttle again
    # the rig stayed level (failsafe reference is level)
    w = (flight['gt_t'] > lost) & (flight['gt_t'] < back + 1.0)
    assert np.abs(flight['gt_rpy'][w, :2]).max() < 3.0


def test_dcm_killed_and_restarted(flight):
    t_kill, t_back = flight['t_kill'], flight['t_back']
    st = flight['status']
    # without an attitude the controller stops the motors and says so
    t_off = first_after(st, t_kill, lambda s: not s.armed)
    assert t_off is not None and t_off - t_kill < 1.0
    assert 'no recent attitude estimate: motors stopped' in flight['logs']['ctl']
    # the restarted dcm_node initialises and the controller resumes with it
    assert 'attitude initialised' in flight['logs']['dcm2']
    # The controller resumes as soon as it has discovered the new publisher: in lockstep
    # the sim runs faster than real time meanwhile, so the wall time is the figure here.
    t_on = first_after(st, t_back, lambda s: s.armed)
    assert t_on is not None
    wall_on = next(w for s, w in zip(st, flight['status_wall']) if t_of(s) == t_on)
    print(f'dcm_node killed: motors stopped {t_off - t_kill:.3f} s sim after the kill; '
          f'restart: first estimate {t_back - flight["t_kill"]:.2f} s sim after the '
          f'kill; controller armed again {t_on - t_back:.2f} s sim / '
          f'{wall_on - flight["wall_restart"]:.2f} s wall after the restart')
    assert wall_on - flight['wall_restart'] < 15.0
    t, err = errors_vs_truth([m for m in flight['est'] if t_of(m) >= t_back],
                             flight['gt_t'], flight['gt_rpy'])
    assert err[t > t_back + 1.0, :2].max() < 2.0
    # once resumed it keeps flying (armed at hover throttle)
    cmds = [m for m in flight['cmds'] if t_on + 0.1 <= t_of(m) < t_on + 2.0]
    assert cmds and np.mean([m.armed for m in cmds]) > 0.98
