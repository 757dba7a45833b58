"""TimeSync: boot time -> ROS time under jitter, drift and reboots (synthetic, seeded)."""
import numpy as np

from quad_mavlink_bridge.timesync import TimeSync, TimeSyncConfig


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
    # Reboot 2 s later: boot restarts at 0.
    boot2 = np.arange(0.0, 1.0, 0.01)
    flags = _run(sync, boot2, boot2 + 612.0)
    assert flags[0] and not any(flags[1:])
    assert abs(sync.offset - 612.0) < 1e-9
    assert sync.resets == 1


def test_long_outage_jump_resets_after_consecutive_samples():
    sync = TimeSync(TimeSyncConfig(max_latency=1.0, jump_samples=3))
    boot = np.arange(0.0, 5.0, 0.01)
    _run(sync, boot, boot + 10.0)
    # A single 3 s stall is ignored (estimate kept) ...
    assert not sync.update(5.0, 5.0 + 13.0)
    assert abs(sync.offset - 10.0) < 1e-9
    assert not sync.update(5.05, 5.05 + 10.001)  # normal again
    # ... but a persistent shift of +30 s (e.g. restarted with a larger boot time base
    # and an unnoticed gap) resets on the third sample.
    flags = [sync.update(b, b + 40.0) for b in (5.1, 5.2, 5.3)]
    assert flags == [False, False, True]
    assert abs(sync.offset - 40.0) < 1e-9


def test_unsynced_falls_back_to_receive_time():
    sync = TimeSync()
    assert sync.to_ros(1.0, rx_time=99.0) == 99.0
    assert sync.to_boot(5.0) is None
