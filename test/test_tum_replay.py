"""A TUM RGB-D sequence (real hand-held rotation, motion capture, no gyroscope) imported with
bag_import, replayed through dcm_node + vslam_node by scripts/replay.sh and scored as
relative attitude against the motion capture.

Without a gyro dcm_node refuses every sample (one log line) and publishes nothing: V-SLAM runs
on the images alone in its own world. With bag_import's synthetic gyro dcm_node runs and
V-SLAM aligns to it.
"""
import json
import pathlib

from harness import run_script
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
DATA = ROOT.parent / 'shared' / 'data' / 'tum_fr1_rpy_first_half'
DURATION = 4.0          # [s] of frames (120)

pytestmark = pytest.mark.skipif(not (DATA / 'rgb.txt').is_file(),
                                reason=f'TUM data not found at {DATA}')


def run(args, timeout):
    return run_script(args, ROOT, timeout)


def replay(tmp_path, *import_args):
    bag = tmp_path / 'bag'
    params = tmp_path / 'bag_replay.yaml'
    run([ROOT / 'scripts' / 'ros2run', 'quad_sim', 'bag_import', DATA, '-o', bag,
         '--duration', DURATION, '--quiet', *import_args], timeout=120)
    run([ROOT / 'scripts' / 'replay.sh', bag, '--params', params, '--out', tmp_path,
         '--name', 'tum'], timeout=600)
    rep = json.loads((tmp_path / 'report.json').read_text())['experiments']['tum']
    return rep, tmp_path / 'tum' / 'logs'


def test_replay_without_gyro_scores_vslam_by_relative_attitude(tmp_path):
    rep, logs = replay(tmp_path)
    assert set(rep['estimators']) == {'vslam'}          # dcm_node published nothing
    dcm_log = (logs / 'dcm_node.log').read_text()
    assert dcm_log.count('no gyro in the samples') == 1, dcm_log[-2000:]
    v = rep['estimators']['vslam']
    tr = v['tracking']
    assert tr['frames'] == 121
    # started on the motion-blurred first frame: with no LOST and no reset, INITIALIZING is
    # only the start, so this share of TRACKING frames means TRACKING within 0.5 s (15
    # frames); measured 99.2 %
    assert tr['lost_frames'] == 0 and tr['resets'] == 0, tr
    assert tr['tracking_fraction'] >= 1.0 - 15 / 121, tr
    r = v['relative_attitude']
    assert r['n'] == v['vs_truth']['roll']['n'] > 70
    # real fast hand-held rotation (up to 98°, blur): measured 3.7° RMS, 6.7° max
    assert 0.0 < r['rms_deg'] < 6.0 and r['max_deg'] < 10.0, r
    assert len(r['mount_rpy_deg']) == 3 and pathlib.Path(r['plot']).is_file()
    assert 'Relative attitude vs truth' in (tmp_path / 'summary.md').read_text()


def test_replay_with_synthetic_gyro_runs_dcm_and_aligns_vslam(tmp_path):
    rep, logs = replay(tmp_path, '--synthetic-gyro')
    assert set(rep['estimators']) == {'vslam', 'dcm'}
    assert 'attitude aligned to /imu/data' in (logs / 'vslam_node.log').read_text()
    d = rep['estimators']['dcm']
    # gyro from the truth plus 0.5°/s bias and noise, accelerometer real: the DCM's own
    # error is small; its tilt is the accelerometer's against the motion-capture world
    assert d['relative_attitude']['rms_deg'] < 3.0, d['relative_attitude']
    for axis in ('roll', 'pitch'):
        assert d['vs_truth'][axis]['rms_deg'] < 8.0, (axis, d['vs_truth'])
    assert rep['estimators']['vslam']['relative_attitude']['rms_deg'] < 10.0
