"""CPU priority of a node's process (pure Python, Linux; no rclpy).

On a 2-core companion computer the vision path shares its cores with the recorder, the
estimators and whatever else runs: at the default priority a frame waits behind them
(bench/README.md, issue 17). A nice value below 0 is the CFS weight the vision path gets
over normal processes; it needs CAP_SYS_NICE or an RLIMIT_NICE that allows it
(/etc/security/limits.conf: `USER - nice -10`).
"""
import os


def thread_ids():
    """The ids of this process's threads (Linux: /proc/self/task)."""
    return [int(t) for t in os.listdir('/proc/self/task')]


def nice_of(tid=0):
    """CFS nice value of a thread (0: the calling one)."""
    return os.getpriority(os.PRIO_PROCESS, tid)


def renice_threads(nice):
    """Set every thread of this process to nice value `nice`; threads started later inherit
    it from the thread that starts them. Returns None, or the OSError of the refusal (then
    no thread is changed: a higher priority is refused for all alike)."""
    for tid in thread_ids():
        try:
            os.setpriority(os.PRIO_PROCESS, tid, nice)
        except ProcessLookupError:
            continue                 # the thread ended meanwhile
        except OSError as e:
            return e
    return None
