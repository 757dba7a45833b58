"""The real autopilot in the loop: ArduCopter SITL flies quad_sim's vehicle (SIM_JSON).

sim_node (time_mode ardupilot, gimbal rig, no camera) is ArduPilot's physics in lock step;
bridge_node links to the firmware; autopilot_node sends GUIDED_NOGPS attitude + thrust
targets on the autopilot's own attitude (the IMU source); `arm` puts it in GUIDED_NOGPS and
arms it. The vehicle must then hold the RC reference (level, then a yaw step) in the truth,
/sim/ground_truth: the loop is closed through the firmware's EKF, rate loops and mixer. RC
channel 6 high (vision-computer shutdown) stops the targets: bridge_node puts the autopilot
in STABILIZE (setpoint_fallback_mode) and back in GUIDED_NOGPS when they come again.
Skipped like test_bridge_ardupilot.py where there is no SITL binary or no private network
namespace. Measured on message stamps; every wait is a predicate with a deadline.
"""
import math
import os
import pathlib

from harness import RosGraph, wait_exit, wait_until
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from quad_interfaces.msg import ControllerStatus, LinkStatus
from rclpy.qos import DurabilityPolicy, QoSProfile
from scipy.spatial.transform import Rotation
from test_bridge_ardupilot import _skip_reason, COPTER_PARM, HOME, ROOT, SITL

pytestmark = pytest.mark.skipif(_skip_reason() is not None, reason=str(_skip_reason()))

SCENARIO = """duration: 58.0
rc:
  defaults: {1: 1500, 2: 1500, 3: 1000, 4: 1500, 5: 1000, 6: 1000}
  segments:
    - {ch: 3, type: ramp, t0: 28.0, t1: 29.0, from: 1000, to: 1400}
    - {ch: 4, type: step, t0: 38.0, value: 1600}
    - {ch: 6, type: step, t0: 51.0, until: 53.0, value: 1900}
"""
HOLD = (32.0, 38.0)        # [s sim] level reference held
STEP_END = (45.0, 50.0)    # [s sim] yaw reference +18 deg (heading mode: 0.2 of 90 deg)
SHUTDOWN = (51.0, 53.0)    # [s sim] RC channel 6 high
END = 57.5
START = 1000.0             # [s] sim_node start_time: the stamp of sim time 0


def test_ardupilot_flies_quad_sim_on_attitude_targets(tmp_path):
    scen = pathlib.Path(tmp_path) / 'scenario.yaml'
    scen.write_text(SCENARIO)
    parm = pathlib.Path(tmp_path) / 'test.parm'
    parm.write_text('GUID_OPTIONS 8\n')    # thrust as thrust: the gimbal cannot climb
    wd = pathlib.Path(tmp_path) / 'sitl'
    wd.mkdir()
    cfg = ROOT / 'src'
    parms = ','.join(str(p) for p in (
        COPTER_PARM, cfg / 'quad_mavlink_bridge' / 'config' / 'contract_rc.parm',
        cfg / 'quad_sim' / 'config' / 'ardupilot_vehicle.parm', parm))
    with RosGraph(tmp_path) as g:
        truth = g.collect('/sim/ground_truth', Odometry, qos=1000)
        latched = QoSProfile(depth=1000, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        status = g.collect('/controller/status', ControllerStatus, qos=latched)
        link = g.collect('/mavlink/status', LinkStatus, qos=latched)
        sim = g.start('quad_sim', 'sim_node', params={
            'time_mode': 'ardupilot', 'rig': 'gimbal', 'camera_enabled': False,
            'scenario_file': str(scen), 'on_duration': 'hold', 'seed': 3, 'start_time': START})
        apn = g.start('quad_attitude', 'autopilot_node', params={
            'use_sim_time': True, 'attitude_source': 'imu'})
        sitl = g.start_cmd(['env', '-C', str(wd), str(SITL), '--model', 'JSON:127.0.0.1',
                            '--speedup', '1', '-I0', '--home', HOME, '-w', '--defaults', parms],
                           'arducopter')
        bridge = g.start('quad_mavlink_bridge', 'bridge_node', params={
            'use_sim_time': True, 'connection_url': 'tcp:127.0.0.1:5760',
            'mode': 'GUIDED_NOGPS', 'attitude_target_enabled': True, 'vision_enabled': False,
            'setpoint_fallback_mode': 'STABILIZE'})
        try:
            arm = g.start('quad_mavlink_bridge', 'arm', '--timeout', '150', params={
                'use_sim_time': True})
            assert wait_exit(arm, 160.0) == 0, 'the autopilot was not armed'
            # Times from the sim's own start, not from the first sample received: the
            # harness may match /sim/ground_truth a moment after the sim started publishing.
            t0 = START

            def sim_time():
                m = truth.msgs[-1] if truth.msgs else None
                return 0.0 if m is None else m.header.stamp.sec + m.header.stamp.nanosec * 1e-9

            assert wait_until(lambda: sim_time() - t0 >= END, 400.0), \
                f'sim reached only {sim_time() - t0:.1f} s'
        finally:
            for p in (bridge, apn):
                g.stop(p)
            g.stop(sitl, timeout=5.0, expect_code=None)
            g.stop(sim, expect_code=None)
    with truth._cond:
        msgs = list(truth.msgs)
    t = np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in msgs]) - t0
    q = np.array([[m.pose.pose.orientation.x, m.pose.pose.orientation.y,
                   m.pose.pose.orientation.z, m.pose.pose.orientation.w] for m in msgs])
    ypr = Rotation.from_quat(q).as_euler('ZYX', degrees=True)
    hold = (t >= HOLD[0]) & (t < HOLD[1])
    step = (t >= STEP_END[0]) & (t < STEP_END[1])
    rp_rms = np.sqrt(np.mean(ypr[hold][:, 1:] ** 2, axis=0))
    yaw_err = ypr[step][:, 0] - 18.0
    print(f'ArduPilot on quad_sim: roll/pitch RMS while level {rp_rms.round(3)} deg, yaw '
          f'after the +18 deg step {np.mean(ypr[step][:, 0]):.2f} deg (RMS error '
          f'{math.sqrt(np.mean(yaw_err ** 2)):.2f})')
    assert hold.sum() > 500 and step.sum() > 500
    assert np.all(rp_rms < 1.5), 'the autopilot does not hold the level reference'
    assert math.sqrt(np.mean(yaw_err ** 2)) < 3.0, 'the yaw step is not followed'
    with status._cond:
        st = list(status.msgs)
    assert st and st[-1].armed and not st[-1].rc_failsafe
    assert math.degrees(st[-1].reference.z) == pytest.approx(18.0, abs=0.5)
    assert os.path.isdir(wd / 'logs')     # the firmware ran in its own directory
    # the shutdown: STABILIZE while channel 6 is high, GUIDED_NOGPS again after it
    with link._cond:
        modes = [(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 - t0, m.mode)
                 for m in link.msgs if m.armed]
    print('modes while armed:', [(round(t, 2), m) for t, m in modes][-6:])
    fell_back = [t for t, m in modes if m == 'STABILIZE' and SHUTDOWN[0] < t < SHUTDOWN[1] + 1]
    back = [t for t, m in modes if m == 'GUIDED_NOGPS' and t > SHUTDOWN[1]]
    assert fell_back, 'no STABILIZE after channel 6 went high'
    assert back and back[0] > fell_back[0], 'not back in GUIDED_NOGPS after channel 6'
