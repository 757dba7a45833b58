"""TimeSync: boot time -> ROS time under jitter, drift and reboots (synthetic, seeded)."""
import numpy as np

from quad_mavlink_bridge.timesync import REBOOT, STEP, TimeSync, TimeSyncConfig


def _run(sync, boot, rx):
    flags = [sync.update(b, r) for b, r in zip(boot, rx)]
    return flags


def test_min_filter_rejects_jitter():
    rng = np.random.default_rng(1)
    offset = 1.7e9 + 0.123
    boot = np.arange(0, 20, 0.005) + 5.0  # 200 Hz, 20 s
    latency = 0.0005 + rng.exponential(0.004, boot.size)  # >= 0.5 ms, heavy tail
    latency[::97] += 0.08  # occasional 80 ms stalls
    sync = TimeSync()
    flags = _run(sync, boot, boot + offset + latency)
    assert not any(flags)
    # Estimate within 1 ms of the true offset plus the minimum latency.
    assert abs(sync.offset - (offset + 0.0005)) < 1e-3
    stamps = np.array([sync.to_ros(b) for b in boot[-200:]])
    assert np.max(np.abs(stamps - (boot[-200:] + offset))) < 1.5e-3
    assert abs(sync.to_boot(sync.to_ros(12.5)) - 12.5) < 1e-9


def test_follows_clock_drift():
    # Autopilot clock 50 ppm slow: the offset grows 50 us per second.
    rng = np.random.default_rng(2)
    t = np.arange(0, 60, 0.01)
    boot = t * (1 - 50e-6)
    rx = 1000.0 + t + 0.001 + rng.exponential(0.002, t.size)
    sync = TimeSync(TimeSyncConfig(window=5.0))
    _run(sync, boot, rx)
    true_now = 1000.0 + 0.001 + t[-1] - boot[-1]  # offset at the end + minimum latency
    # The window minimum lags the drift by at most drift * window = 0.25 ms.
    assert -0.35e-3 < sync.offset - true_now < 0.1e-3


def test_reboot_resets():
    sync = TimeSync()
    boot = np.arange(100.0, 110.0, 0.01)
    _run(sync, boot, boot + 500.0)
    assert abs(sync.offset - 500.0) < 1e-9
    # Reboot 2 s later: boot restarts at 0. The first sample is only a suspect (stamped on
    # its receive time), the second confirms the new clock.
    boot2 = np.arange(0.0, 1.0, 0.01)
    assert sync.update(boot2[0], boot2[0] + 612.0) is None
    assert sync.to_ros(boot2[0], boot2[0] + 612.0) == boot2[0] + 612.0
    flags = _run(sync, boot2[1:], boot2[1:] + 612.0)
    assert flags[0] == REBOOT and not any(flags[1:])
    assert abs(sync.offset - 612.0) < 1e-9
    assert sync.reboots == 1 and sync.steps == 0


def test_one_stale_sample_is_not_a_reboot():
    sync = TimeSync()
    boot = np.arange(10.0, 12.0, 0.01)
    _run(sync, boot, boot + 50.0)
    # A sample from a second earlier (reordered / stale timestamp), then the clock goes on.
    assert sync.update(11.0, 12.0 + 50.0) is None
    assert not any(_run(sync, boot + 2.0, boot + 52.0))
    assert sync.reboots == 0 and abs(sync.offset - 50.0) < 1e-9


def _stall_and_burst(stall=3.0, catch_up=4.0, hz=200.0):
    """Autopilot clock (boot) vs receive time: normal, then the autopilot stalls `stall` s
    (nothing sent), then sends its backlog as fast as it can while its clock catches up at
    `catch_up` x real time, then normal again; 1 ms latency throughout."""
    boot, rx = [], []
    t = np.arange(0.0, 5.0, 1 / hz)  # normal
    boot += list(t + 20.0)
    rx += list(t + 20.0 + 100.0 + 0.001)
    b0, r0 = boot[-1], rx[-1] + stall  # then silence for `stall` s
    # catch-up: boot advances catch_up/hz per sample while rx advances 1/hz
    n = int(stall / ((catch_up - 1) / hz)) + 1
    for k in range(1, n + 1):
        boot.append(b0 + k * catch_up / hz)
        rx.append(max(r0 + k / hz, boot[-1] + 100.0 + 0.001))
    t2 = np.arange(1, 1000) / hz
    boot += list(boot[-1] + t2)
    rx += list(rx[-1] + t2)
    return np.array(boot), np.array(rx)


def test_clock_stall_then_burst_is_neither_reboot_nor_step():
    # A loaded machine: a ~3 s stall, then a burst that catches up.
    boot, rx = _stall_and_burst(stall=3.0, catch_up=4.0)
    sync = TimeSync()
    flags = _run(sync, boot, rx)
    assert not any(flags), [f for f in flags if f]
    assert sync.reboots == 0 and sync.steps == 0
    assert abs(sync.offset - 100.001) < 1e-6  # back on the true offset
    # An instant burst (the whole backlog at once, the clock already caught up) too.
    boot, rx = _stall_and_burst(stall=3.0, catch_up=1000.0)
    sync = TimeSync()
    assert not any(_run(sync, boot, rx)) and sync.reboots == 0


def test_clock_that_stays_behind_is_re_anchored_not_a_reboot():
    sync = TimeSync(TimeSyncConfig(max_latency=1.0, step_samples=3, step_confirm=1.0))
    boot = np.arange(0.0, 5.0, 0.01)
    _run(sync, boot, boot + 10.0)
    # A single late sample (3 s stall) is ignored: the estimate is kept ...
    assert sync.update(5.0, 5.0 + 13.0) is None
    assert abs(sync.offset - 10.0) < 1e-9
    assert sync.update(5.05, 5.05 + 10.001) is None  # normal again
    # ... but a clock that stays 30 s behind (a stall it never made up, or a reboot unseen
    # during an outage) is re-anchored once it has stayed there for step_confirm.
    b = 5.1 + np.arange(0, 1.2, 0.1)
    flags = [sync.update(x, x + 40.0) for x in b]
    first = flags.index(STEP)
    assert b[first] - b[0] >= 1.0 - 1e-9 and not any(flags[:first]) \
        and not any(flags[first + 1:])
    assert abs(sync.offset - 40.0) < 1e-9 and abs(sync.last_step - 30.0) < 1e-9
    assert sync.reboots == 0 and sync.steps == 1


def test_restart_re_anchors_and_still_sees_a_reboot():
    sync = TimeSync()
    boot = np.arange(5.0, 8.0, 0.01)
    _run(sync, boot, boot + 100.0)
    # Reconnected to an autopilot restarted 1 s ago whose clock is near the old one: the
    # offset is learnt afresh from the first sample (no stamps in the past) ...
    sync.restart()
    assert sync.update(7.8, 109.0) is None and abs(sync.offset - 101.2) < 1e-9
    # ... and one restarted long enough ago to be behind by more than the tolerance is a
    # reboot (the newest boot time survives the restart).
    sync.restart()
    assert sync.update(1.0, 120.0) is None
    assert sync.update(1.01, 120.01) == REBOOT and sync.reboots == 1


def test_unsynced_falls_back_to_receive_time():
    sync = TimeSync()
    assert sync.to_ros(1.0, rx_time=99.0) == 99.0
    assert sync.to_boot(5.0) is None
