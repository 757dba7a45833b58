"""Short versions of the thesis experiments, run by scripts/experiment.sh with the real graph.

Each run is lockstep, so the asserted figures do not depend on machine load. Thresholds are
looser than the full-length goals (the runs are short and start with the filters converging)
but every one of them fails on a broken estimator or controller.
"""
import json
import pathlib

import harness
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]


def run_script(args, timeout):
    return harness.run_script(args, ROOT, timeout)


@pytest.fixture(scope='module')
def runs(tmp_path_factory):
    out = tmp_path_factory.mktemp('experiments')
    run_script([str(ROOT / 'scripts' / 'experiment.sh'), 'hand_moved', '--out', str(out),
                '--duration', '12'], timeout=600)
    # 16 s: spin-up, hold, and the first RC yaw step (at 12 s) with 4 s to settle
    run_script([str(ROOT / 'scripts' / 'experiment.sh'), 'vision_hold', '--out', str(out),
                '--duration', '16'], timeout=900)
    return out


def report(out):
    return json.loads((out / 'report.json').read_text())['experiments']


def test_hand_moved_estimates(runs):
    rep = report(runs)['hand_moved']
    v = rep['estimators']['vslam']
    d = rep['estimators']['dcm']
    # The filter's own error (its initial alignment to the IMU removed): the goals.
    for axis, goal in (('roll', 0.3), ('pitch', 0.3), ('yaw', 0.5)):
        assert v['vs_truth_aligned'][axis]['rms_deg'] < goal, (axis, v['vs_truth_aligned'])
    # Raw: V-SLAM inherits the DCM's attitude at alignment, whose tilt error is the
    # accelerometer bias (0.8° in roll with this seed), so both stay within the IMU's error.
    for axis in ('roll', 'pitch', 'yaw'):
        assert v['vs_truth'][axis]['rms_deg'] < 1.5, (axis, v['vs_truth'])
        assert d['vs_truth'][axis]['rms_deg'] < 1.5, (axis, d['vs_truth'])
    assert v['tracking']['tracking_fraction'] > 0.95
    assert v['tracking']['lost_frames'] <= 3
    assert v['rate_hz'] > 55.0  # every 60 Hz frame processed (lockstep)
    # The hand moves the vehicle by about ±10°: estimates that stood still would fail above.
    assert (runs / 'plots' / 'hand_moved_attitude.png').stat().st_size > 10000
    tum = (runs / 'tum' / 'hand_moved_vslam.tum').read_text().splitlines()
    assert len(tum) == v['samples'] and len(tum[0].split()) == 8


def test_vision_hold_control(runs):
    rep = report(runs)['vision_hold']
    c = rep['control']
    assert c['vision_source_fraction'] > 0.8
    for axis in ('roll', 'pitch'):
        assert c['settled'][axis]['rms_deg'] < 1.5, (axis, c['settled'])
    yaw_steps = [s for s in c['steps'] if s['axis'] == 'yaw']
    assert yaw_steps, c['steps']
    for s in yaw_steps:
        assert s['final_error_deg'] < 3.0, s


def test_replay_reproduces_estimates(runs):
    res = run_script([str(ROOT / 'scripts' / 'replay.sh'), str(runs / 'hand_moved' / 'bag'),
                      '--out', str(runs), '--skip', '1.0'], timeout=600)   # as the live run
    exps = report(runs)
    live = exps['hand_moved']['estimators']
    replay = exps['hand_moved_replay']['estimators']
    # Every frame processed again (bag_play in lockstep with V-SLAM), every IMU sample used.
    logs = runs / 'hand_moved_replay' / 'logs'
    why = [ln for ln in (res.stdout + res.stderr).splitlines() if 'bag_play' in ln][-3:] + \
        (logs / 'vslam_node.log').read_text().splitlines()[-12:]
    assert replay['vslam']['samples'] == live['vslam']['samples'], '\n'.join(why)
    assert abs(replay['dcm']['samples'] - live['dcm']['samples']) <= 2
    for est, tol in (('vslam', 0.1), ('dcm', 0.1)):
        for axis in ('roll', 'pitch', 'yaw'):
            a = live[est]['vs_truth'][axis]['rms_deg']
            b = replay[est]['vs_truth'][axis]['rms_deg']
            assert abs(a - b) <= tol, (est, axis, a, b)
