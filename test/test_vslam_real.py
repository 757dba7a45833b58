"""dcm_node and vslam_node over DDS on a real MAV's sensors, scored against motion capture.

The shared EuRoC V1_01 folder is imported with bag_import (the first 5 s: all 95 frames),
replayed by scripts/replay.sh (bag_play in lockstep with V-SLAM, the camera→body mount from
the params file bag_import writes) and evaluated; the figures come from report.json.
"""
import json
import pathlib

from harness import run_script
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
DATA = ROOT.parent / 'shared' / 'data' / 'euroc_v101_micro'

pytestmark = pytest.mark.skipif(not (DATA / 'mav0' / 'cam0' / 'sensor.yaml').is_file(),
                                reason=f'EuRoC micro data not found at {DATA}')


def run(args, timeout):
    return run_script(args, ROOT, timeout)


def test_replay_of_the_real_flight_scores_vslam_and_dcm_against_mocap(tmp_path):
    bag = tmp_path / 'v101'
    params = tmp_path / 'v101_replay.yaml'
    run([ROOT / 'scripts' / 'ros2run', 'quad_sim', 'bag_import', DATA, '-o', bag,
         '--duration', '5', '--params-out', params, '--quiet'], timeout=120)
    assert 'camera_mount_rpy_deg' in params.read_text()
    # vslam_node aligns to the IMU attitude at 1.0 s; replay.sh's statistics start at 1.5 s
    run([ROOT / 'scripts' / 'replay.sh', bag, '--params', params, '--out', tmp_path,
         '--name', 'euroc'], timeout=600)
    rep = json.loads((tmp_path / 'report.json').read_text())['experiments']['euroc']
    v = rep['estimators']['vslam']
    d = rep['estimators']['dcm']
    assert v['tracking']['lost_frames'] == 0
    assert v['tracking']['tracking_fraction'] > 0.95
    log = (tmp_path / 'euroc' / 'logs' / 'vslam_node.log').read_text()[-2000:]
    assert v['tracking']['frames'] == 95, log     # every frame answered (lockstep)
    # The camera turns 0.1–0.2° here: attitude changes, not only the IMU's at alignment.
    for axis in ('roll', 'pitch', 'yaw'):
        assert v['vs_truth_aligned'][axis]['rms_deg'] < 0.3, (axis, v['vs_truth_aligned'])
        assert d['vs_truth_aligned'][axis]['rms_deg'] < 3.0, (axis, d['vs_truth_aligned'])
    # Tilt: V-SLAM took the IMU's attitude at alignment, so both carry its tilt error; the
    # vehicle stands pitched about 20° nose down, an estimate that stayed level would fail.
    for axis in ('roll', 'pitch'):
        assert v['vs_truth'][axis]['rms_deg'] < 3.0, (axis, v['vs_truth'])
        assert d['vs_truth'][axis]['rms_deg'] < 3.0, (axis, d['vs_truth'])
