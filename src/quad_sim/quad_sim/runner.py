"""The simulation loop around a Simulator (pure Python, no rclpy): what sim_node runs.

`SimRunner(sim, config, sink)` steps the Simulator tick by tick in its own thread, hands every
sample to `sink` (the node: it converts and publishes) and decides everything in between:

- Time: sim time is `start_ns` + the tick clock. Without `lockstep` the loop is paced by the
  wall clock times `real_time_factor`; in lockstep only the waits below set the pace.
- Commands come from a command source (below). `on_command(stamp_ns, pwm, armed)` (the node's
  /motors/command callback) checks a command first: one without four entries, armed with a
  pulse outside 1000..2000 us or NaN, or (not lockstep) stamped more than `command_max_age`
  behind or ahead of sim time is rejected, counted by kind (`rejected_outside/_nan/_entries/
  _stale/_future/_other`), warned once per kind, and the source hears "rejected" (the held
  command stays: motors off if none).
- lockstep + `wait_command` (LockstepCommands): after publishing the IMU sample stamped t_k
  the loop waits for the command stamped t_k; an unanswered sample is re-published
  (`resend`, same stamp) and after `timeout` wall seconds the last safe command is reused
  (warned once, counted in `timeouts` and `command_timeouts`). A command that answers no
  pending sample is ignored (warned once).
- otherwise (LatestCommand): the newest valid command is applied at the next tick; without
  lockstep, no valid command for `command_timeout` sim seconds turns the motors off.
- `wait_vision`: before passing t_frame + `vision_delay` the loop waits (`timeout`) for
  `on_status(t_frame)` (/vslam/status); a missing one is counted in `timeouts`,
  `vision_timeouts` and `last_vision_timeout_ns` and warned once.
- Start: the publishers a wait needs (sink.publishers(topic)) and `start_subscribers` on
  /imu/data_raw (and one on /sim/ground_truth, with wait_vision one on /camera/image_raw;
  sink.subscribers(topic)) are awaited up to
  `start_wait` wall seconds.
- End: at `duration` (sim seconds, 0 = never) the last /clock and the counters with
  finished = true go out; with on_duration 'exit' the loop lingers `exit_linger` wall seconds
  and `finished` becomes true (the node then exits).
- Counters (STATS) go to sink.publish_diagnostics whenever one other than steps and frames
  changed (checked at every IMU sample), and once more at the end.

The sink is any object with publish_clock(ns), publish_imu(gyro, accel, ns),
publish_frame(img, ns), publish_mag(field, ns), publish_baro(pa, ns), publish_rc(channels, ns),
publish_ground_truth((p, q, v_body, w_body), ns), publish_diagnostics(stats, ns, finished),
publishers(topic) / subscribers(topic) -> int, info(text), warn_once(key, text) and
failed(exc) (the loop raised).

Extension point, command sources: a CommandSource is asked once per tick, after that tick's
samples went out and before the step, for the command to hold (`take(ns, imu_due)`), and may
block there for it. LockstepCommands is the example that blocks (for the /motors/command
answering each IMU sample); a source for ArduPilot SITL's SIM_JSON protocol
(quad_sim.ardupilot_json) would do the same over UDP: in take() at each IMU sample reply with
the state at ns (runner.imu, the sample just published, and runner.sim.ground_truth()), then
block for the next servo packet and return its motor outputs, so ArduPilot drives the clock
(run it with lockstep = True: no wall-clock pacing; stop() must end the blocking receive).
Pass it as SimRunner(sim, config, sink, source); its `awaits` may be empty.
"""
from dataclasses import dataclass
import math
import signal
import threading
import time

from quad_sim.motors import check_command

# the runner's counters, in the order /diagnostics lists them (quad_sim.conversions)
STATS = ('steps', 'frames', 'timeouts', 'command_timeouts', 'vision_timeouts',
         'last_vision_timeout_ns', 'resent', 'rejected', 'rejected_outside', 'rejected_nan',
         'rejected_entries', 'rejected_stale', 'rejected_future', 'rejected_other')
REJECT_KINDS = ('outside', 'NaN', 'entries', 'stale', 'future')  # words of the reasons
OFF = 'off'         # a command source's answer: motors off
_TIMEOUT = object()


@dataclass
class RunConfig:
    start_ns: int = 1000 * 10 ** 9   # sim time of tick 0 [ns]
    duration: float = 0.0            # stop at this sim time [s]; 0 = never
    on_duration: str = 'exit'        # exit: linger, then finished; hold: finished at once
    exit_linger: float = 0.5         # [s wall]
    lockstep: bool = False           # no wall-clock pacing, no command age / timeout checks
    wait_command: bool = True        # lockstep: wait for the command of every IMU sample
    wait_vision: bool = False        # lockstep: wait for the status of every camera frame
    vision_delay: float = 0.1        # modelled vision processing delay [s sim]
    timeout: float = 1.0             # lockstep: wait this long for an answer [s wall]
    resend: float = 0.25             # lockstep: re-publish unanswered samples [s wall]; 0 = no
    start_wait: float = 10.0         # wait at start for publishers / subscribers [s wall]
    start_subscribers: int = 0       # /imu/data_raw subscribers to wait for at start
    real_time_factor: float = 1.0    # realtime: sim seconds per wall second
    command_max_age: float = 0.1     # realtime: stale / future beyond this [s sim]
    command_timeout: float = 0.5     # realtime: no valid command this long -> motors off [s sim]


class CommandSource:
    """Where the motor commands come from (see the module docstring). The runner calls, in its
    thread: expect(ns) just before the IMU sample stamped ns goes out, take(ns, imu_due) once
    per tick (may block; returns (pwm, armed) to hold from now on, OFF, or None = keep the held
    command) and, from others, put(stamp_ns, command) for a checked command (None: rejected)
    and stop() (wake up, shutting down). `awaits`: the publishers to wait for at start."""

    awaits = ()
    runner = None

    def attach(self, runner):
        self.runner = runner

    def expect(self, ns):
        pass

    def take(self, ns, imu_due):
        return None

    def put(self, stamp_ns, command):
        pass

    def stop(self):
        pass


class LockstepCommands(CommandSource):
    """Lockstep on /motors/command: one answer per IMU sample, stamped with the sample."""

    awaits = ('/motors/command',)

    def __init__(self, timeout, resend):
        self.timeout, self.resend = timeout, resend
        self._answers = {}      # IMU stamp ns -> (pwm, armed) or None (rejected)
        self._awaited = None

    def expect(self, ns):
        with self.runner.cond:
            self._awaited = ns
            self._answers.clear()

    def put(self, stamp_ns, command):
        r = self.runner
        with r.cond:
            if stamp_ns != self._awaited:
                if command is not None:
                    r.sink.warn_once('cmd:unmatched', f'/motors/command stamp '
                                     f'{stamp_ns * 1e-9:.6f} s answers no pending IMU sample '
                                     '(late or wrong stamp); ignored')
                return
            self._answers[stamp_ns] = command
            r.cond.notify_all()

    def take(self, ns, imu_due):
        if not imu_due:
            return None
        r = self.runner
        now = time.monotonic()
        deadline = now + self.timeout
        resend = now + self.resend if self.resend > 0 else math.inf
        with r.cond:
            while ns not in self._answers and not r.stopping.is_set():
                now = time.monotonic()
                if now >= deadline:
                    break
                if now >= resend:
                    # the best-effort sample may have been lost: send it again, same stamp
                    r.sink.publish_imu(*r.imu)
                    r.stats['resent'] += 1
                    resend = now + self.resend
                r.cond.wait(min(deadline, resend) - now)
            answer = self._answers.pop(ns, _TIMEOUT)
            self._awaited = None
        if answer is not _TIMEOUT:
            return answer
        if not r.stopping.is_set():
            r.stats['timeouts'] += 1
            r.stats['command_timeouts'] += 1
            r.sink.warn_once('lockstep:timeout',
                             f'lockstep: no /motors/command for IMU stamp {ns * 1e-9:.6f} s '
                             f'within {self.timeout} s; reusing the last safe command')
        return None


class LatestCommand(CommandSource):
    """The newest valid command, applied at the next tick; none for `timeout_ns` (None = no
    limit) after the last one (by its stamp) -> motors off."""

    def __init__(self, timeout_ns=None):
        self.timeout_ns = timeout_ns
        self._latest = None     # (stamp ns, (pwm, armed))
        self._safe_ns = None    # stamp of the command held

    def put(self, stamp_ns, command):
        if command is not None:
            with self.runner.cond:
                self._latest = (stamp_ns, command)
                self.runner.cond.notify_all()

    def take(self, ns, imu_due):
        with self.runner.cond:
            latest, self._latest = self._latest, None
        if latest is not None:
            self._safe_ns = latest[0]
            return latest[1]
        if (self.timeout_ns is not None and self._safe_ns is not None
                and ns - self._safe_ns > self.timeout_ns):
            self.runner.sink.warn_once('cmd:timeout', f'no valid /motors/command for more than '
                                       f'{self.timeout_ns * 1e-9:.2f} s; motors off')
            self._safe_ns = None
            return OFF
        return None


def default_source(config):
    """The /motors/command source the config asks for."""
    if config.lockstep and config.wait_command:
        return LockstepCommands(config.timeout, config.resend)
    return LatestCommand(None if config.lockstep else int(config.command_timeout * 1e9))


class SimRunner:
    """Runs `sim` (a quad_sim.simulator.Simulator) by `config` (RunConfig) into `sink`."""

    def __init__(self, sim, config, sink, source=None):
        self.sim, self.config, self.sink = sim, config, sink
        self.source = source if source is not None else default_source(config)
        self.wait_vision = config.wait_vision and sim.camera is not None
        self.vision_delay_ticks = int(round(config.vision_delay * sim.rate))
        self.max_age_ns = int(config.command_max_age * 1e9)
        self.cond = threading.Condition()
        self.stopping = threading.Event()
        self.stats = dict.fromkeys(STATS, 0)
        self.imu = None             # (gyro, accel, ns) of the last IMU sample
        self.finished = False
        self._status = set()        # wait_vision: frame stamps answered
        self._published_stats = None
        self._thread = None
        self.source.attach(self)

    # -- inputs (any thread) ------------------------------------------------------------------
    def checked(self, stamp_ns, pwm, armed):
        """(pwm, armed) if the command is usable, else None (counted and warned once)."""
        reason = check_command(pwm, armed)
        now = self.config.start_ns + self.sim.tick_ns()
        if reason is None and not self.config.lockstep:
            if stamp_ns < now - self.max_age_ns:
                reason = (f'stale: stamp {stamp_ns * 1e-9:.3f} s is more than '
                          f'{self.max_age_ns * 1e-9:.3f} s behind sim time {now * 1e-9:.3f} s')
            elif stamp_ns > now + self.max_age_ns:
                reason = (f'stamp {stamp_ns * 1e-9:.3f} s is in the future '
                          f'(sim {now * 1e-9:.3f} s)')
        if reason is None:
            return (pwm, armed)
        self.stats['rejected'] += 1
        kind = next((k for k in REJECT_KINDS if k in reason), 'other')
        self.stats['rejected_' + kind.lower()] += 1
        self.sink.warn_once('cmd:' + kind, f'/motors/command rejected ({reason}); keeping the '
                            'previous safe command (motors off if none)')
        return None

    def on_command(self, stamp_ns, pwm, armed):
        self.source.put(stamp_ns, self.checked(stamp_ns, pwm, armed))

    def on_status(self, stamp_ns):
        with self.cond:
            self._status.add(stamp_ns)
            self.cond.notify_all()

    # -- thread -------------------------------------------------------------------------------
    def start(self):
        self._thread = threading.Thread(target=self._thread_main, daemon=True)
        self._thread.start()

    def _thread_main(self):
        # signals belong to the main thread (rclpy's handler)
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
        self.run()

    def stop(self):
        self.stopping.set()
        self.source.stop()
        with self.cond:
            self.cond.notify_all()
        if self._thread is not None:
            self._thread.join(2.0)

    def run(self):
        """The loop, in the calling thread; `finished` when it ends, whatever the reason."""
        try:
            self._loop()
        except Exception as e:
            if not self.stopping.is_set():
                self.sink.failed(e)
        finally:
            self.finished = True

    # -- the loop -----------------------------------------------------------------------------
    def _wait_for_peers(self):
        cfg, sink = self.config, self.sink
        topics = self.source.awaits + (('/vslam/status',) if self.wait_vision else ())
        deadline = time.monotonic() + cfg.start_wait
        for topic in topics:
            while (sink.publishers(topic) == 0 and time.monotonic() < deadline
                   and not self.stopping.is_set()):
                time.sleep(0.02)
            if sink.publishers(topic) == 0:
                sink.warn_once('start:' + topic, f'lockstep: no publisher on {topic} after '
                               f'{cfg.start_wait} s; starting anyway')
        # Subscribers that must see the very first sample (the estimators and a recorder):
        # start_subscribers on /imu/data_raw, and then at least one on /sim/ground_truth.
        # With lockstep_vision, also one on /camera/image_raw: a frame published before the
        # vision pipeline listens is lost, and the wait for its /vslam/status times out (a
        # wall-time event that changes the flight).
        need = cfg.start_subscribers
        waits = [('/imu/data_raw', need), ('/sim/ground_truth', min(need, 1))]
        if self.wait_vision:
            waits.append(('/camera/image_raw', 1))
        for topic, n in waits:
            while (sink.subscribers(topic) < n and time.monotonic() < deadline
                   and not self.stopping.is_set()):
                time.sleep(0.02)
            if sink.subscribers(topic) < n:
                sink.warn_once('start:subs' + topic, f'{topic}: {sink.subscribers(topic)} of '
                               f'{n} subscribers after {cfg.start_wait} s; starting anyway')
        if topics or need:
            time.sleep(0.3)   # let the matching complete on the other side too

    def _loop(self):
        sim, cfg, sink, source, stats = self.sim, self.config, self.sink, self.source, self.stats
        self._wait_for_peers()
        t0 = cfg.start_ns
        end_tick = int(round(cfg.duration * sim.rate)) if cfg.duration > 0 else None
        wall0 = time.monotonic()
        pending_frames = []         # (tick to wait at, frame stamp ns)
        every_imu = sim.every['imu']
        while not self.stopping.is_set():
            tick = sim.tick
            if end_tick is not None and tick >= end_tick:
                break
            ns = t0 + sim.tick_ns()
            ft = sim.frame_due()
            if ft is not None:
                fns = t0 + sim.tick_ns(ft)
                sink.publish_frame(sim.render_frame(), fns)
                stats['frames'] += 1
                if self.wait_vision:
                    pending_frames.append((ft + self.vision_delay_ticks, fns))
            imu_due = tick % every_imu == 0
            if imu_due:
                sink.publish_clock(ns)
                source.expect(ns)
                gyro, accel = sim.imu_sample()
                self.imu = (gyro, accel, ns)
                sink.publish_imu(gyro, accel, ns)
            if sim.due('mag'):
                sink.publish_mag(sim.mag_sample(), ns)
            if sim.due('baro'):
                sink.publish_baro(sim.baro_sample(), ns)
            if sim.due('rc'):
                sink.publish_rc(sim.rc_sample(), ns)
            if sim.due('gt'):
                sink.publish_ground_truth(sim.ground_truth(), ns)
            if imu_due:
                self._publish_stats(ns)
            command = source.take(ns, imu_due)
            if command is OFF:
                sim.motors_off()
            elif command is not None:
                sim.set_command(*command)
            while pending_frames and pending_frames[0][0] <= tick:
                self._wait_status(pending_frames.pop(0)[1])
            sim.step()
            stats['steps'] += 1
            if not cfg.lockstep:
                lag = wall0 + sim.t / cfg.real_time_factor - time.monotonic()
                if lag > 0.0005:
                    time.sleep(lag)
        if self.stopping.is_set():
            return
        end_ns = t0 + sim.tick_ns()
        sink.publish_clock(end_ns)
        self._publish_stats(end_ns, finished=True)
        wall = time.monotonic() - wall0
        sink.info(f'duration {cfg.duration:.3f} s reached after {wall:.2f} s wall '
                  f'({sim.t / max(wall, 1e-9):.1f}x real time); frames={stats["frames"]} '
                  f'lockstep timeouts={stats["timeouts"]} resent={stats["resent"]} '
                  f'rejected={stats["rejected"]}')
        if cfg.on_duration == 'exit':
            time.sleep(cfg.exit_linger)

    def _wait_status(self, fns):
        deadline = time.monotonic() + self.config.timeout
        with self.cond:
            while fns not in self._status and not self.stopping.is_set():
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                self.cond.wait(left)
            found = fns in self._status
            self._status = {s for s in self._status if s > fns}
        if not found and not self.stopping.is_set():
            self.stats['timeouts'] += 1
            self.stats['vision_timeouts'] += 1
            self.stats['last_vision_timeout_ns'] = fns
            self.sink.warn_once('lockstep:vision', f'lockstep_vision: no /vslam/status for '
                                f'frame {fns * 1e-9:.6f} s within {self.config.timeout} s; '
                                'continuing')

    def _publish_stats(self, ns, finished=False):
        """The counters when one changed (steps and frames do not count), or at the end."""
        key = {k: v for k, v in self.stats.items() if k not in ('steps', 'frames')}
        if key == self._published_stats and not finished:
            return
        self._published_stats = key
        self.sink.publish_diagnostics(self.stats, ns, finished)
