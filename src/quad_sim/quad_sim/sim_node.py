"""sim_node: the simulated vehicle on the contract topics (docs/CONTRACT.md).

Publishes /imu/data_raw, /imu/mag, /baro, /camera/image_raw + /camera/camera_info, /rc/in,
/sim/ground_truth and /clock; subscribes /motors/command (and /vslam/status in lockstep_vision).

The simulation runs in its own thread (quad_sim.runner.SimRunner, which decides everything:
see there); the executor thread only receives messages, so a lockstep wait wakes as soon as
the awaited message arrives. Time modes:
- realtime: paced by the wall clock times real_time_factor; the latest valid command is held.
- lockstep: after publishing the IMU sample stamped t_k the sim waits for a /motors/command
  with header.stamp == t_k (lockstep_wait_command), and with lockstep_vision for a
  /vslam/status with the frame's stamp before advancing past t_frame + vision_delay. A missing
  answer times out after lockstep_timeout wall seconds with a warning; the last safe command
  is reused.
Sim time starts at start_time (default 1000 s, so a zero stamp always means "unset").
With duration > 0 the sim stops at that simulated time: on_duration 'exit' ends the process
with code 0 (after exit_linger_s), 'hold' stops publishing and keeps the node alive.
Health is data: /diagnostics (diagnostic_msgs/DiagnosticArray, transient local) carries the
counters (lockstep timeouts, re-sent samples, rejected commands by kind) on every change and
once more, with finished = true, when the duration is reached.
Parameters: the table SIM_PARAMS in quad_sim/sim_params.py (sim_params.build makes the cores'
configuration of them). This node converts messages and is the runner's sink.
"""
import os
import signal
import sys

from ament_index_python.packages import get_package_share_directory
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from quad_common.node import declare, reliable, run, SENSOR_DATA, spin_node, WarnOnce
from quad_interfaces.msg import MotorCommand, RcChannels, VslamStatus
from quad_sim import conversions as cv
from quad_sim.runner import SimRunner
from quad_sim.sim_params import build, SIM_PARAMS
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, FluidPressure, Image, Imu, MagneticField


def _config_dir():
    try:
        return os.path.join(get_package_share_directory('quad_sim'), 'config')
    except Exception:   # not installed: fall back to the source tree
        return os.path.join(os.path.dirname(__file__), '..', 'config')


class SimNode(Node):
    def __init__(self):
        super().__init__('sim_node')
        setup = build(declare(self, SIM_PARAMS), _config_dir())
        self.sim = sim = setup.simulator()
        noise, imu_rate = setup.imu_noise, sim.imu.rate
        self.var = (noise.gyro_noise_density ** 2 * imu_rate,
                    noise.accel_noise_density ** 2 * imu_rate,
                    setup.config.mag_noise_t ** 2, setup.config.baro_noise_pa ** 2)
        self.cam_info = sim.camera.camera_info() if sim.camera is not None else None
        sd = SENSOR_DATA
        # With ArduPilot as the autopilot, IMU, RC, mag and baro come from it (bridge_node).
        own = () if setup.ardupilot else (
            ('/imu/data_raw', Imu, sd), ('/imu/mag', MagneticField, sd),
            ('/baro', FluidPressure, sd), ('/rc/in', RcChannels, reliable(10)))
        self.pubs = {topic: self.create_publisher(msg, topic, qos) for topic, msg, qos in (
            *own, ('/camera/image_raw', Image, sd), ('/camera/camera_info', CameraInfo, sd),
            # reliable with 1 s of history: a slow recorder or evaluator loses nothing
            ('/sim/ground_truth', Odometry, reliable(200)), ('/clock', Clock, reliable(10)),
            ('/diagnostics', DiagnosticArray, reliable(10, latched=True)))}
        self.warn_once = WarnOnce(self.get_logger())
        self.sim_failed = False
        self.runner = SimRunner(sim, setup.run, self, setup.command_source())
        self.create_subscription(MotorCommand, '/motors/command', self._on_command, reliable(10))
        if self.runner.wait_vision:
            self.create_subscription(VslamStatus, '/vslam/status', self._on_status, reliable(10))
        self.info(setup.summary(sim))
        self.runner.start()

    def _on_command(self, msg):
        self.runner.on_command(*cv.motor_command_from_msg(msg))

    def _on_status(self, msg):
        self.runner.on_status(cv.ns_from_time(msg.header.stamp))

    # -- the runner's sink (simulation thread) ------------------------------------------------
    def _pub(self, topic, msg):
        if topic in self.pubs:
            self.pubs[topic].publish(msg)

    def publish_clock(self, ns):
        self._pub('/clock', cv.clock_msg(ns))

    def publish_imu(self, gyro, accel, ns):
        self._pub('/imu/data_raw', cv.imu_msg(gyro, accel, ns, self.var[0], self.var[1]))

    def publish_frame(self, img, ns):
        self._pub('/camera/image_raw', cv.image_msg(img, ns))
        self._pub('/camera/camera_info', cv.camera_info_msg(self.cam_info, ns))

    def publish_mag(self, field, ns):
        self._pub('/imu/mag', cv.mag_msg(field, ns, self.var[2]))

    def publish_baro(self, pressure, ns):
        self._pub('/baro', cv.baro_msg(pressure, ns, self.var[3]))

    def publish_rc(self, channels, ns):
        self._pub('/rc/in', cv.rc_msg(channels, ns))

    def publish_ground_truth(self, gt, ns):
        self._pub('/sim/ground_truth', cv.odometry_msg(*gt, ns))

    def publish_diagnostics(self, stats, ns, finished):
        self._pub('/diagnostics', cv.diagnostics_msg(self.get_name(), stats, ns, finished))

    def publishers(self, topic):
        return self.count_publishers(topic)

    def subscribers(self, topic):
        return self.pubs[topic].get_subscription_count() if topic in self.pubs else 0

    def info(self, text):
        self.get_logger().info(text)

    def failed(self, exc):
        if self.context.ok():   # else shutting down: the publishers may already be gone
            self.get_logger().error(f'simulation thread failed: {exc!r}')
            self.sim_failed = True      # main() exits non-zero

    def destroy_node(self):
        self.runner.stop()
        return super().destroy_node()


def main(args=None):
    sys.setswitchinterval(0.001)   # let the receiving thread in quickly
    failed = []

    def make():
        # Signals must reach the main thread (rclpy's handler), not the simulation thread or
        # OpenCV's worker pool: block them while those threads are created (they inherit the
        # mask), then unblock.
        sigs = {signal.SIGINT, signal.SIGTERM}
        old_mask = signal.pthread_sigmask(signal.SIG_BLOCK, sigs)
        try:
            return SimNode()
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)

    def spin(node):
        exit_at_end = node.runner.config.on_duration == 'exit'
        try:
            spin_node(node, until=lambda: node.runner.finished and exit_at_end,
                      timeout_sec=0.05)
        finally:
            failed.append(node.sim_failed)

    code = run('sim_node', make, args=args, spin=spin)
    return 1 if code == 0 and any(failed) else code


if __name__ == '__main__':
    sys.exit(main())
