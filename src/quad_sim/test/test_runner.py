"""SimRunner without DDS: a recording sink stands in for sim_node (and answers like its peers)."""
import math
import threading
import time

import numpy as np
import pytest
from quad_sim.camera import CameraParams
from quad_sim.params import load_vehicle
from quad_sim.runner import (CommandSource, LatestCommand, LockstepCommands, OFF, RunConfig,
                             SimRunner)
from quad_sim.sim_params import build
from quad_sim.simulator import SimConfig, Simulator

T0 = 1000 * 10 ** 9
HOVER = [1395, 1395, 1395, 1395]


def make_sim(camera=False, seed=0):
    veh, mot = load_vehicle()
    cam = CameraParams(width=64, height=48, fx=50.0, fy=50.0, cx=31.5, cy=23.5)
    return Simulator(veh, mot, SimConfig(camera_enabled=camera, seed=seed), cam_params=cam)


class Sink:
    """Records what the runner publishes; on_imu / on_frame(sink, ...) play the peers."""

    def __init__(self, on_imu=None, on_frame=None, publishers=1, camera_subscribers=1):
        self.on_imu, self.on_frame, self.n_publishers = on_imu, on_frame, publishers
        self.n_camera_subscribers = camera_subscribers      # the vision peer listens
        self.runner = None
        self.clock, self.imu, self.frames, self.gt, self.diags = [], [], [], [], []
        self.counts = dict.fromkeys(('mag', 'baro', 'rc'), 0)
        self.warnings = []      # (key, sim tick) of every warn_once call
        self.infos, self.errors = [], []

    def publish_clock(self, ns):
        self.clock.append(ns)

    def publish_imu(self, gyro, accel, ns):
        self.imu.append(ns)
        if self.on_imu:
            self.on_imu(self, gyro, ns)

    def publish_frame(self, img, ns):
        assert img.shape == (48, 64)
        self.frames.append(ns)
        if self.on_frame:
            self.on_frame(self, ns)

    def publish_mag(self, field, ns):
        self.counts['mag'] += 1

    def publish_baro(self, pa, ns):
        self.counts['baro'] += 1

    def publish_rc(self, channels, ns):
        self.counts['rc'] += 1

    def publish_ground_truth(self, gt, ns):
        self.gt.append((ns, np.array(gt[0]), np.array(gt[1])))

    def publish_diagnostics(self, stats, ns, finished):
        self.diags.append((dict(stats), ns, finished))

    def publishers(self, topic):
        return self.n_publishers

    def subscribers(self, topic):
        return self.n_camera_subscribers if topic == '/camera/image_raw' else 0

    def info(self, text):
        self.infos.append(text)

    def warn_once(self, key, text):
        self.warnings.append((key, self.runner.sim.tick))

    def failed(self, exc):
        self.errors.append(exc)

    def keys(self):
        return {k for k, _ in self.warnings}


def wait_until(predicate, timeout=20.0):
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.005)
    return True


def runner_for(sink, sim=None, source=None, **cfg):
    cfg.setdefault('on_duration', 'hold')
    r = SimRunner(sim or make_sim(), RunConfig(**cfg), sink, source)
    sink.runner = r
    return r


def record_commands(sim):
    """sim.set_command / motors_off calls as (tick, pwm or 'off')."""
    calls = []
    set_command, motors_off = sim.set_command, sim.motors_off
    sim.set_command = lambda pwm, armed=True: (calls.append((sim.tick, list(pwm))),
                                               set_command(pwm, armed))
    sim.motors_off = lambda: (calls.append((sim.tick, 'off')), motors_off())
    return calls


def wobble(ns, gyro):
    """A controller that feeds the noisy gyro back (so the trajectory depends on the noise)."""
    d = 60 * math.sin(2 * math.pi * 1.3 * (ns - T0) * 1e-9)
    u = -400.0 * gyro[1] + d
    return [int(round(1395 - u)), 1395, int(round(1395 + u)), 1395]


LOCKSTEP = dict(lockstep=True, wait_command=True, timeout=30.0, resend=0.0)


def test_lockstep_applies_each_answer_at_its_sample_like_the_plain_loop():
    def answer(sink, gyro, ns):
        sink.runner.on_command(ns, wobble(ns, gyro), True)

    sim = make_sim(seed=3)
    calls = record_commands(sim)
    sink = Sink(on_imu=answer)
    r = runner_for(sink, sim, duration=0.25, **LOCKSTEP)
    assert isinstance(r.source, LockstepCommands)
    r.run()
    assert r.finished and not sink.errors
    n = int(0.25 * 200)
    assert len(sink.imu) == n and len(calls) == n
    assert [t for t, _ in calls] == [6 * k for k in range(n)]     # at the sample's own tick
    st = sink.diags[-1][0]
    assert st['timeouts'] == 0 and st['resent'] == 0 and st['rejected'] == 0
    assert st['steps'] == 300 and sink.diags[-1][2]
    # the same vehicle stepped by hand: bit-identical ground truth
    ref = make_sim(seed=3)
    truth = []
    for _ in range(300):
        if ref.due('gt'):
            truth.append(ref.ground_truth())
        if ref.due('imu'):
            gyro, _ = ref.imu_sample()
            ref.set_command(wobble(T0 + ref.tick_ns(), gyro))
        ref.step()
    assert len(truth) == len(sink.gt) == n
    for (ns, p, q), (p_ref, q_ref, _, _) in zip(sink.gt, truth):
        assert np.array_equal(p, p_ref) and np.array_equal(q, q_ref)
    assert np.abs(np.array([q for _, _, q in sink.gt])[:, 1:3]).max() > 1e-4   # it moved


def test_lockstep_rejected_and_unmatched_answers_keep_the_held_command():
    def answer(sink, gyro, ns):
        k = len(sink.imu)
        sink.runner.on_command(ns + 1, [1500] * 4, True)        # answers no pending sample
        sink.runner.on_command(ns, [2500, 1500, 1500, 1500] if k == 3 else HOVER, True)

    sim = make_sim()
    calls = record_commands(sim)
    sink = Sink(on_imu=answer)
    runner_for(sink, sim, duration=0.05, **LOCKSTEP).run()
    st = sink.diags[-1][0]
    assert st['rejected'] == 1 and st['rejected_outside'] == 1 and st['timeouts'] == 0
    assert [t for t, _ in calls] == [0, 6, 18, 24, 30, 36, 42, 48, 54]   # not 12
    assert {'cmd:unmatched', 'cmd:outside'} <= sink.keys()
    # a counter changed: the diagnostics went out at the next IMU sample, not only at the end
    assert [d[0]['rejected'] for d in sink.diags] == [0, 1, 1]


def test_lockstep_timeout_reuses_the_last_safe_command():
    def answer(sink, gyro, ns):
        if len(sink.imu) == 1:
            sink.runner.on_command(ns, HOVER, True)

    sim = make_sim()
    calls = record_commands(sim)
    sink = Sink(on_imu=answer)
    cfg = dict(LOCKSTEP, timeout=0.01)
    runner_for(sink, sim, duration=0.05, **cfg).run()
    st = sink.diags[-1][0]
    assert st['timeouts'] == 9 and st['command_timeouts'] == 9 and st['vision_timeouts'] == 0
    assert calls == [(0, HOVER)] and sim.rpm_cmd[0] > 0     # held, not turned off
    assert ('lockstep:timeout', 6) in sink.warnings


def test_lockstep_resends_an_unanswered_sample_with_its_stamp():
    def answer_the_repeat(sink, gyro, ns):
        if sink.imu.count(ns) == 2:
            sink.runner.on_command(ns, HOVER, True)

    sink = Sink(on_imu=answer_the_repeat)
    cfg = dict(LOCKSTEP, resend=0.005)
    runner_for(sink, duration=0.05, **cfg).run()
    st = sink.diags[-1][0]
    assert st['resent'] == 10 and st['timeouts'] == 0
    assert sink.imu == [T0 + k * 5_000_000 for k in range(10) for _ in range(2)]


def test_command_checks_count_rejections_by_kind():
    sink = Sink()
    r = runner_for(sink, command_max_age=0.1)     # realtime, not started: sim time = T0
    assert isinstance(r.source, LatestCommand)
    ok = (T0 + 50_000_000, HOVER, True)
    for stamp, pwm, armed in (
            (T0 - 200_000_000, HOVER, True), (T0 - 300_000_000, HOVER, True),   # stale
            (T0 + 200_000_000, HOVER, True),                                    # future
            (T0, [1500, 2100, 1500, 1500], True), (T0, [1500, 900, 1500, 1500], True),
            (T0, [math.nan] * 4, True), (T0, [1500] * 3, True), (T0, None, True),
            (T0, [math.nan] * 4, False),        # disarmed: stops the rotors, usable
            ok):
        r.on_command(stamp, pwm, armed)
    st = r.stats
    assert (st['rejected_stale'], st['rejected_future'], st['rejected_outside'],
            st['rejected_nan'], st['rejected_entries'], st['rejected_other']) == (2, 1, 2, 1, 1, 1)
    assert st['rejected'] == 8
    assert sink.keys() == {'cmd:stale', 'cmd:future', 'cmd:outside', 'cmd:NaN', 'cmd:entries',
                           'cmd:other'}
    assert r.source.take(T0, True) == (HOVER, True)     # the newest valid one
    assert r.source.take(T0, True) is None
    # lockstep does not judge stamps by sim time
    r = runner_for(Sink(), lockstep=True, wait_command=False)
    assert r.checked(T0 - 10 ** 10, HOVER, True) == (HOVER, True) and r.stats['rejected'] == 0


def test_realtime_without_commands_for_command_timeout_turns_the_motors_off():
    def command_once(sink, gyro, ns):
        if len(sink.imu) == 1:
            sink.runner.on_command(ns, [1500] * 4, True)
        elif len(sink.imu) == 2:
            sink.runner.on_command(ns - 10 ** 9, [1500] * 4, True)     # stale: ignored

    sim = make_sim()
    calls = record_commands(sim)
    sink = Sink(on_imu=command_once)
    runner_for(sink, sim, duration=0.3, command_timeout=0.1, real_time_factor=1000.0).run()
    # 0.1 s after the command's stamp (tick 0) is tick 120; off once it is exceeded
    assert calls == [(0, [1500] * 4), (121, 'off')]
    assert sim.rpm_cmd == (0.0, 0.0, 0.0, 0.0)
    assert ('cmd:timeout', 121) in sink.warnings and sink.diags[-1][0]['rejected_stale'] == 1


def test_vision_wait_times_out_once_at_frame_plus_delay():
    skip = 2

    def status(sink, ns):
        if len(sink.frames) - 1 != skip:
            sink.runner.on_status(ns)

    sim = make_sim(camera=True)
    sink = Sink(on_frame=status)
    r = runner_for(sink, sim, duration=0.2, lockstep=True, wait_command=False,
                   wait_vision=True, vision_delay=0.05, timeout=0.05)
    r.run()
    st = sink.diags[-1][0]
    assert len(sink.frames) >= 10
    assert st['timeouts'] == 1 and st['vision_timeouts'] == 1
    assert st['last_vision_timeout_ns'] == sink.frames[skip]
    ft = next(k for k in range(300) if T0 + sim.tick_ns(k) == sink.frames[skip])
    assert ('lockstep:vision', ft + 60) in sink.warnings     # waited at t_frame + delay


def test_vision_wait_starts_once_the_camera_has_a_subscriber():
    """lockstep_vision: the first frame waits for a /camera/image_raw subscriber (up to
    start_wait), since a frame nobody receives gets no /vslam/status and its wait times out."""
    sim = make_sim(camera=True)
    sink = Sink(on_frame=lambda sink, ns: sink.runner.on_status(ns), camera_subscribers=0)
    t0 = time.monotonic()
    r = runner_for(sink, sim, duration=0.05, lockstep=True, wait_command=False,
                   wait_vision=True, vision_delay=0.05, timeout=0.05, start_wait=0.3)
    r.run()
    assert time.monotonic() - t0 >= 0.3
    assert any(k == 'start:subs/camera/image_raw' for k, _ in sink.warnings), sink.warnings
    sink = Sink(on_frame=lambda sink, ns: sink.runner.on_status(ns))    # one listens
    r = runner_for(sink, make_sim(camera=True), duration=0.05, lockstep=True, wait_command=False,
                   wait_vision=True, vision_delay=0.05, timeout=0.05, start_wait=0.3)
    r.run()
    assert not any(k.startswith('start:subs') for k, _ in sink.warnings), sink.warnings


def test_duration_end_publishes_the_last_clock_and_finished_counters():
    sink = Sink()
    r = runner_for(sink, duration=0.1, lockstep=True, wait_command=False)
    r.run()
    assert r.finished and r.stats['steps'] == 120
    assert len(sink.imu) == 20 and len(sink.gt) == 20 and sink.counts == {
        'mag': 5, 'baro': 1, 'rc': 5}
    assert sink.clock[-1] == T0 + 100_000_000 and sink.clock[-2] == T0 + 95_000_000
    assert [d[2] for d in sink.diags] == [False, True] and sink.diags[-1][1] == T0 + 10 ** 8
    assert any('duration 0.100 s reached' in t for t in sink.infos)


def test_stop_wakes_a_lockstep_wait_and_counts_nothing():
    sink = Sink()
    r = runner_for(sink, **LOCKSTEP)        # nobody answers, 30 s timeout, no duration
    r.start()
    assert wait_until(lambda: sink.imu)
    r.stop()
    assert wait_until(lambda: r.finished)
    assert r.stats['timeouts'] == 0 and not sink.errors
    assert not any(d[2] for d in sink.diags)


def test_a_failing_sink_is_reported_and_ends_the_loop():
    def broken(sink, gyro, ns):
        raise RuntimeError('publisher gone')

    sink = Sink(on_imu=broken)
    r = runner_for(sink, duration=1.0)
    r.run()
    assert r.finished and [str(e) for e in sink.errors] == ['publisher gone']


def test_a_blocking_source_drives_the_loop_step_by_step():
    """The extension point: a source that blocks per step for the next command (as one for
    ArduPilot SITL's SIM_JSON would, on its UDP socket)."""

    class Scripted(CommandSource):
        def __init__(self):
            self.queue, self.cond, self.seen = [], threading.Condition(), []

        def take(self, ns, imu_due):
            with self.cond:
                assert self.cond.wait_for(lambda: self.queue, timeout=10.0)
                self.seen.append((ns, self.runner.sim.tick))
                return self.queue.pop(0)

    sim = make_sim()
    calls = record_commands(sim)
    source = Scripted()
    sink = Sink()
    r = runner_for(sink, sim, source=source, duration=0.01, lockstep=True)
    r.start()
    for k in range(12):
        with source.cond:
            source.queue.append(OFF if k == 11 else ([1000 + k] * 4, True))
            source.cond.notify_all()
    assert wait_until(lambda: r.finished)
    r.stop()
    assert not sink.errors
    assert source.seen == [(T0 + sim.tick_ns(k), k) for k in range(12)]
    assert calls == [(k, [1000 + k] * 4) for k in range(11)] + [(11, 'off')]


def test_build_makes_the_cores_configuration(tmp_path):
    from quad_common.params import defaults
    from quad_sim.sim_params import SIM_PARAMS
    config_dir = str(tmp_path)
    (tmp_path / 'hand.yaml').write_text('duration: 3.5\n')
    values = dict(defaults(SIM_PARAMS), time_mode='lockstep', lockstep_vision=True,
                  scenario_file='hand.yaml', camera_cx=10.0, motor_tau=0.0,
                  initial_position=np.array([1.0, 2.0, 3.0]))
    s = build(values, config_dir)
    assert s.scenario_file == str(tmp_path / 'hand.yaml') and s.run.duration == 3.5
    assert s.config.initial_position == (1.0, 2.0, 3.0) and s.motor.tau == 0.0
    assert s.camera.cx == 10.0 and s.camera.cy == 239.5
    assert s.run.lockstep and s.run.wait_command and s.run.wait_vision
    assert s.run.start_ns == T0 and s.run.command_max_age == 0.1
    s = build(dict(values, camera_enabled=False, time_mode='realtime', duration=2.0), config_dir)
    assert not (s.run.lockstep or s.run.wait_command or s.run.wait_vision)
    assert s.run.duration == 2.0
    (tmp_path / 'bad.yaml').write_text('duration: [oops\n')
    with pytest.raises(ValueError, match='YAMLError|ScannerError|ParserError'):
        build(dict(values, scenario_file='bad.yaml'), config_dir)
    with pytest.raises(ValueError, match='FileNotFoundError'):
        build(dict(values, scenario_file='missing.yaml'), config_dir)
