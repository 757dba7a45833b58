"""sim_node: the simulated vehicle on the contract topics (docs/CONTRACT.md).

Publishes /imu/data_raw, /imu/mag, /baro, /camera/image_raw + /camera/camera_info, /rc/in,
/sim/ground_truth and /clock; subscribes /motors/command (and /vslam/status in lockstep_vision).

The simulation runs in its own thread; the executor thread only receives messages, so a
lockstep wait wakes as soon as the awaited message arrives. Time modes:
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
Parameters: the table SIM_PARAMS in quad_sim/sim_params.py.
"""
from dataclasses import replace
import math
import os
import signal
import sys
import threading
import time

from ament_index_python.packages import get_package_share_directory
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from quad_common.node import declare, reliable, run, SENSOR_DATA, WarnOnce
from quad_interfaces.msg import MotorCommand, RcChannels, VslamStatus
from quad_sim import conversions as cv
from quad_sim.camera import CameraParams
from quad_sim.motors import check_command
from quad_sim.params import load_vehicle
from quad_sim.pilot import load_scenario
from quad_sim.sensors import ImuNoise
from quad_sim.sim_params import check, SIM_PARAMS
from quad_sim.simulator import SimConfig, Simulator
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, FluidPressure, Image, Imu, MagneticField
import yaml


def _share_config(name):
    try:
        return os.path.join(get_package_share_directory('quad_sim'), 'config', name)
    except Exception:   # not installed: fall back to the source tree
        return os.path.join(os.path.dirname(__file__), '..', 'config', name)


def _resolve(path):
    if not path or os.path.isabs(path) or os.path.exists(path):
        return path
    return _share_config(path)


class SimNode(Node):
    def __init__(self):
        super().__init__('sim_node')
        self._declare_all()
        g = self._get
        veh_file = _resolve(g('vehicle_file')) or _share_config('vehicle.yaml')
        veh, mot = load_vehicle(veh_file if os.path.exists(veh_file) else None)
        if g('motor_tau') >= 0.0:
            mot = replace(mot, tau=g('motor_tau'))
        veh = replace(veh, gyroscopic=g('gyroscopic_term'))
        self.mot = mot
        cfg = SimConfig(
            physics_rate_hz=g('physics_rate_hz'), imu_rate_hz=g('imu_rate_hz'),
            mag_rate_hz=g('mag_rate_hz'), baro_rate_hz=g('baro_rate_hz'),
            rc_rate_hz=g('rc_rate_hz'), gt_rate_hz=g('ground_truth_rate_hz'),
            camera_enabled=g('camera_enabled'), rig=g('rig'), rig_limit_deg=g('rig_limit_deg'),
            single_axis=g('single_axis'), restitution=g('restitution'),
            initial_position=tuple(g('initial_position')),
            initial_rpy_deg=tuple(g('initial_rpy_deg')), ground_z=g('ground_z'),
            seed=g('seed'), room_seed=g('room_seed'), room_bounds=tuple(g('room_bounds')),
            mag_field_t=g('mag_field_t'), mag_inclination_deg=g('mag_inclination_deg'),
            mag_declination_deg=g('mag_declination_deg'), mag_noise_t=g('mag_noise_t'),
            baro_ground_alt_m=g('baro_ground_alt_m'), baro_noise_pa=g('baro_noise_pa'))
        noise = ImuNoise(g('gyro_noise_density'), g('gyro_bias_init'), g('gyro_bias_walk'),
                         g('accel_noise_density'), g('accel_bias_init'), g('accel_bias_walk'))
        w, h = g('camera_width'), g('camera_height')
        cx = g('camera_cx') if g('camera_cx') >= 0 else (w - 1) / 2.0
        cy = g('camera_cy') if g('camera_cy') >= 0 else (h - 1) / 2.0
        cam = CameraParams(width=w, height=h, fx=g('camera_fx'), fy=g('camera_fy'), cx=cx,
                           cy=cy, dist=tuple(g('camera_distortion')),
                           rate_hz=g('camera_rate_hz'), exposure_s=g('camera_exposure_s'),
                           noise_std=g('camera_noise_std'),
                           blur_max_samples=g('camera_blur_max_samples'),
                           blur_px_per_sample=g('camera_blur_px_per_sample'),
                           mount_rpy_deg=tuple(g('camera_mount_rpy_deg')),
                           mount_xyz=tuple(g('camera_mount_xyz')))
        scen_file = _resolve(g('scenario_file'))
        scenario = load_scenario(scen_file, cfg.rig_limit_deg)
        self.sim = Simulator(veh, mot, cfg, noise, cam, scenario)
        self.duration = g('duration') if g('duration') > 0 else scenario.duration
        self.lockstep = g('time_mode') == 'lockstep'
        self.wait_cmd = self.lockstep and g('lockstep_wait_command')
        self.wait_vision = self.lockstep and g('lockstep_vision') and self.sim.camera is not None
        self.vision_delay_ticks = int(round(g('vision_delay') * self.sim.rate))
        self.timeout = g('lockstep_timeout')
        self.resend = g('lockstep_resend')
        self.start_wait = g('lockstep_start_wait')
        self.start_subscribers = g('start_subscribers')
        self.rtf = g('real_time_factor')
        self.max_age_ns = int(g('command_max_age') * 1e9)
        self.cmd_timeout_ns = int(g('command_timeout') * 1e9)
        self.on_duration = g('on_duration')
        self.linger = g('exit_linger_s')
        self.t0_ns = int(round(g('start_time') * 1e9))
        imu_rate = self.sim.rate / self.sim.every['imu']
        self.gyro_var = (noise.gyro_noise_density ** 2) * imu_rate
        self.accel_var = (noise.accel_noise_density ** 2) * imu_rate
        self.mag_var = cfg.mag_noise_t ** 2
        self.baro_var = cfg.baro_noise_pa ** 2

        sd = SENSOR_DATA
        self.pub_imu = self.create_publisher(Imu, '/imu/data_raw', sd)
        self.pub_mag = self.create_publisher(MagneticField, '/imu/mag', sd)
        self.pub_baro = self.create_publisher(FluidPressure, '/baro', sd)
        self.pub_img = self.create_publisher(Image, '/camera/image_raw', sd)
        self.pub_info = self.create_publisher(CameraInfo, '/camera/camera_info', sd)
        self.pub_rc = self.create_publisher(RcChannels, '/rc/in', reliable(10))
        # reliable with 1 s of history: a slow recorder or evaluator loses nothing
        self.pub_gt = self.create_publisher(Odometry, '/sim/ground_truth', reliable(200))
        self.pub_clock = self.create_publisher(Clock, '/clock', reliable(10))
        self.pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics',
                                              reliable(10, latched=True))
        self.create_subscription(MotorCommand, '/motors/command', self._on_command, reliable(10))
        if self.wait_vision:
            self.create_subscription(VslamStatus, '/vslam/status', self._on_status, reliable(10))
        if self.sim.camera is not None:
            self.cam_info = self.sim.camera.camera_info()

        self._cond = threading.Condition()
        self._answers = {}          # lockstep: IMU stamp ns -> (pwm, armed) or None (rejected)
        self._status = set()        # lockstep_vision: frame stamps answered
        self._latest = None         # realtime: (stamp ns, pwm, armed)
        self._safe = None           # last accepted command (pwm, armed)
        self._safe_ns = None
        self._awaited = None
        self._warn_once = WarnOnce(self.get_logger())
        self.finished = False
        self._stop = threading.Event()
        self.stats = dict.fromkeys(cv.SIM_STATS, 0)
        self._published_stats = None
        self.get_logger().info(
            f'sim_node: rig={cfg.rig} mode={g("time_mode")} physics={self.sim.rate} Hz '
            f'imu={imu_rate:.0f} Hz camera={"on" if self.sim.camera else "off"} '
            f'motor_tau={mot.tau} s seed={cfg.seed} duration={self.duration} s '
            f'scenario={scen_file or "-"}')
        self._thread = threading.Thread(target=self._run_guarded, daemon=True)
        self._thread.start()

    # -- parameters ---------------------------------------------------------------------------
    def _declare_all(self):
        """Declare SIM_PARAMS (quad_sim/sim_params.py, the one table) and check its rules."""
        values = declare(self, SIM_PARAMS)
        self._params = check({k: list(v) if isinstance(v, (list, tuple)) or hasattr(v, 'tolist')
                              else v for k, v in values.items()})

    def _get(self, name):
        return self._params[name]

    # -- subscriptions (executor thread) ------------------------------------------------------
    def _on_command(self, msg):
        stamp, pwm, armed = cv.motor_command_from_msg(msg)
        reason = check_command(pwm, armed)
        now = self.t0_ns + self.sim.tick_ns()
        if reason is None and not self.lockstep:
            if stamp < now - self.max_age_ns:
                reason = (f'stale: stamp {stamp * 1e-9:.3f} s is more than '
                          f'{self.max_age_ns * 1e-9:.3f} s behind sim time {now * 1e-9:.3f} s')
            elif stamp > now + self.max_age_ns:
                reason = f'stamp {stamp * 1e-9:.3f} s is in the future (sim {now * 1e-9:.3f} s)'
        if reason is not None:
            self.stats['rejected'] += 1
            kind = next((k for k in ('outside', 'NaN', 'entries', 'stale', 'future')
                         if k in reason), 'other')
            self.stats['rejected_' + kind.lower()] += 1
            self._warn_once('cmd:' + kind,
                            f'/motors/command rejected ({reason}); keeping the previous safe '
                            'command (motors off if none)')
        with self._cond:
            if self.wait_cmd:
                if stamp != self._awaited:
                    if reason is None:
                        self._warn_once('cmd:unmatched',
                                        f'/motors/command stamp {stamp * 1e-9:.6f} s answers '
                                        'no pending IMU sample (late or wrong stamp); ignored')
                    return
                self._answers[stamp] = None if reason else (pwm, armed)
            elif reason is None:
                self._latest = (stamp, pwm, armed)
            self._cond.notify_all()

    def _on_status(self, msg):
        with self._cond:
            self._status.add(cv.ns_from_time(msg.header.stamp))
            self._cond.notify_all()

    # -- simulation thread --------------------------------------------------------------------
    def _run_guarded(self):
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
        try:
            self._run()
        except Exception as e:
            if self._stop.is_set() or not self.context.ok():
                return      # shutting down: publishers may already be gone
            self.get_logger().error(f'simulation thread failed: {e!r}')
            self.failed = True      # main() exits non-zero
        finally:
            self.finished = True

    def _apply(self, pwm, armed, stamp):
        self._safe = (pwm, armed)
        self._safe_ns = stamp
        self.sim.set_command(pwm, armed)

    def _wait_for_peers(self):
        topics = (['/motors/command'] if self.wait_cmd else []) + (
            ['/vslam/status'] if self.wait_vision else [])
        deadline = time.monotonic() + self.start_wait
        for topic in topics:
            while (self.count_publishers(topic) == 0 and time.monotonic() < deadline
                   and not self._stop.is_set()):
                time.sleep(0.02)
            if self.count_publishers(topic) == 0:
                self._warn_once('start:' + topic, f'lockstep: no publisher on {topic} after '
                                f'{self.start_wait} s; starting anyway')
        # Subscribers that must see the very first sample (the estimators and a recorder):
        # start_subscribers on /imu/data_raw, and then at least one on /sim/ground_truth.
        need = self.start_subscribers
        for pub, topic, n in ((self.pub_imu, '/imu/data_raw', need),
                              (self.pub_gt, '/sim/ground_truth', min(need, 1))):
            while (pub.get_subscription_count() < n and time.monotonic() < deadline
                   and not self._stop.is_set()):
                time.sleep(0.02)
            if pub.get_subscription_count() < n:
                self._warn_once('start:subs' + topic, f'{topic}: {pub.get_subscription_count()}'
                                f' of {n} subscribers after {self.start_wait} s; starting '
                                'anyway')
        if topics or self.start_subscribers:
            time.sleep(0.3)   # let the matching complete on the other side too

    def _run(self):
        sim = self.sim
        self._wait_for_peers()
        end_tick = (int(round(self.duration * sim.rate)) if self.duration > 0 else None)
        wall0 = time.monotonic()
        pending_frames = []
        every_imu = sim.every['imu']
        while not self._stop.is_set():
            tick = sim.tick
            if end_tick is not None and tick >= end_tick:
                break
            ns = self.t0_ns + sim.tick_ns()
            ft = sim.frame_due()
            if ft is not None:
                fns = self.t0_ns + sim.tick_ns(ft)
                img = sim.render_frame()
                self.pub_img.publish(cv.image_msg(img, fns))
                self.pub_info.publish(cv.camera_info_msg(self.cam_info, fns))
                self.stats['frames'] += 1
                if self.wait_vision:
                    pending_frames.append((ft + self.vision_delay_ticks, fns))
            imu_due = tick % every_imu == 0
            if imu_due:
                self.pub_clock.publish(cv.clock_msg(ns))
                if self.wait_cmd:
                    with self._cond:
                        self._awaited = ns
                        self._answers.clear()
                gyro, accel = sim.imu_sample()
                self._imu_msg = cv.imu_msg(gyro, accel, ns, self.gyro_var, self.accel_var)
                self.pub_imu.publish(self._imu_msg)
            if sim.due('mag'):
                self.pub_mag.publish(cv.mag_msg(sim.mag_sample(), ns, self.mag_var))
            if sim.due('baro'):
                self.pub_baro.publish(cv.baro_msg(sim.baro_sample(), ns, self.baro_var))
            if sim.due('rc'):
                self.pub_rc.publish(cv.rc_msg(sim.rc_sample(), ns))
            if sim.due('gt'):
                self.pub_gt.publish(cv.odometry_msg(*sim.ground_truth(), ns))
            if imu_due:
                self._publish_stats(ns)
            if imu_due and self.wait_cmd:
                self._wait_command(ns)
            elif not self.wait_cmd:
                self._realtime_command(ns)
            while pending_frames and pending_frames[0][0] <= tick:
                self._wait_status(pending_frames.pop(0)[1])
            sim.step()
            self.stats['steps'] += 1
            if not self.lockstep:
                lag = wall0 + sim.t / self.rtf - time.monotonic()
                if lag > 0.0005:
                    time.sleep(lag)
        if self._stop.is_set():
            return
        self.pub_clock.publish(cv.clock_msg(self.t0_ns + sim.tick_ns()))
        self._publish_stats(self.t0_ns + sim.tick_ns(), finished=True)
        wall = time.monotonic() - wall0
        self.get_logger().info(
            f'duration {self.duration:.3f} s reached after {wall:.2f} s wall '
            f'({sim.t / max(wall, 1e-9):.1f}x real time); frames={self.stats["frames"]} '
            f'lockstep timeouts={self.stats["timeouts"]} resent={self.stats["resent"]} '
            f'rejected={self.stats["rejected"]}')
        if self.on_duration == 'exit':
            time.sleep(self.linger)

    def _wait_command(self, ns):
        now = time.monotonic()
        deadline = now + self.timeout
        resend = now + self.resend if self.resend > 0 else math.inf
        with self._cond:
            while ns not in self._answers and not self._stop.is_set():
                now = time.monotonic()
                if now >= deadline:
                    break
                if now >= resend:
                    # the best-effort sample may have been lost: send it again, same stamp
                    self.pub_imu.publish(self._imu_msg)
                    self.stats['resent'] += 1
                    resend = now + self.resend
                self._cond.wait(min(deadline, resend) - now)
            ans = self._answers.pop(ns, 'timeout')
            self._awaited = None
        if ans == 'timeout':
            if self._stop.is_set():
                return
            self.stats['timeouts'] += 1
            self.stats['command_timeouts'] += 1
            self._warn_once('lockstep:timeout',
                            f'lockstep: no /motors/command for IMU stamp {ns * 1e-9:.6f} s '
                            f'within {self.timeout} s; reusing the last safe command')
        elif ans is not None:
            self._apply(ans[0], ans[1], ns)

    def _realtime_command(self, ns):
        latest = self._latest
        if latest is not None:
            self._latest = None
            self._apply(latest[1], latest[2], latest[0])
        elif (not self.lockstep and self._safe_ns is not None
              and ns - self._safe_ns > self.cmd_timeout_ns):
            self._warn_once('cmd:timeout', f'no valid /motors/command for more than '
                            f'{self.cmd_timeout_ns * 1e-9:.2f} s; motors off')
            self._safe_ns = None
            self._safe = None
            self.sim.motors_off()

    def _wait_status(self, fns):
        deadline = time.monotonic() + self.timeout
        with self._cond:
            while fns not in self._status and not self._stop.is_set():
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                self._cond.wait(left)
            found = fns in self._status
            self._status.discard(fns)
            self._status = {s for s in self._status if s > fns}
        if not found and not self._stop.is_set():
            self.stats['timeouts'] += 1
            self.stats['vision_timeouts'] += 1
            self.stats['last_vision_timeout_ns'] = fns
            self._warn_once('lockstep:vision',
                            f'lockstep_vision: no /vslam/status for frame {fns * 1e-9:.6f} s '
                            f'within {self.timeout} s; continuing')

    def _publish_stats(self, ns, finished=False):
        """/diagnostics when a counter changed (steps and frames do not count), or at the end."""
        key = {k: v for k, v in self.stats.items() if k not in ('steps', 'frames')}
        if key == self._published_stats and not finished:
            return
        self._published_stats = key
        self.pub_diag.publish(cv.diagnostics_msg(self.get_name(), self.stats, ns, finished))

    def shutdown(self):
        self._stop.set()
        with self._cond:
            self._cond.notify_all()
        self._thread.join(2.0)

    def destroy_node(self):
        self.shutdown()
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
        except (KeyError, OSError, yaml.YAMLError) as e:    # vehicle or scenario file
            raise ValueError(f'{type(e).__name__}: {e}') from None
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)

    def spin(node):
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        try:
            while rclpy.ok() and not (node.finished and node.on_duration == 'exit'):
                executor.spin_once(timeout_sec=0.05)
        finally:
            failed.append(getattr(node, 'failed', False))

    code = run('sim_node', make, args=args, spin=spin)
    return 1 if code == 0 and any(failed) else code


if __name__ == '__main__':
    sys.exit(main())
