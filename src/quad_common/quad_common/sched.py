"""CPU scheduling of a node's process (pure Python, Linux; no rclpy).

On a 2-core companion computer the vision path shares its cores with the recorder, the
estimators and whatever else runs. At the normal priority a frame waits behind them; at a nice
value below 0 it still yields to every normal process that wakes up (the kernel's fair
scheduler gives a woken task its turn); under SCHED_FIFO it runs until it waits again, ahead of
every normal process (bench/README.md, bench_graph.py). The kernel keeps 5 % of each period for the
normal processes (/proc/sys/kernel/sched_rt_runtime_us), so a runaway real-time thread cannot
stall the machine. Both need CAP_SYS_NICE, or RLIMIT_RTPRIO / RLIMIT_NICE limits that allow
them (/etc/security/limits.conf: `USER - rtprio 10`, `USER - nice -10`).
"""
import os


def thread_ids():
    """The ids of this process's threads (Linux: /proc/self/task)."""
    return [int(t) for t in os.listdir('/proc/self/task')]


def nice_of(tid=0):
    """Nice value of a thread (0: the calling one)."""
    return os.getpriority(os.PRIO_PROCESS, tid)


def fifo_priority_of(tid=0):
    """SCHED_FIFO priority of a thread, 0 when it is not under SCHED_FIFO."""
    if os.sched_getscheduler(tid) != os.SCHED_FIFO:
        return 0
    return os.sched_getparam(tid).sched_priority


def _each_thread(apply):
    """apply(tid) for every thread; None, or the OSError of the first refusal (a higher
    priority is refused for all threads alike, so then none is changed)."""
    for tid in thread_ids():
        try:
            apply(tid)
        except ProcessLookupError:
            continue                 # the thread ended meanwhile
        except OSError as e:
            return e
    return None


def renice_threads(nice):
    """Every thread of this process at nice value `nice`; threads started later inherit it
    from the thread that starts them. None, or the refusal's OSError."""
    return _each_thread(lambda tid: os.setpriority(os.PRIO_PROCESS, tid, nice))


def fifo_threads(priority):
    """Every thread of this process under SCHED_FIFO at `priority` (1..99); threads started
    later inherit it. None, or the refusal's OSError."""
    param = os.sched_param(priority)
    return _each_thread(lambda tid: os.sched_setscheduler(tid, os.SCHED_FIFO, param))
