"""quad_common.sched: every thread reniced or put under SCHED_FIFO, later threads inherit, a
refusal leaves all as they were; node.set_priority falls back from SCHED_FIFO to nice and logs
each refusal once with its remedy. The cases that change priorities run in a child process
(a priority changed in the test runner would stay)."""
import os
import subprocess
import sys
import textwrap

import pytest

PRE = ('import os, threading\n'
       'from quad_common import sched\n'
       'stop = threading.Event()\n'
       'threading.Thread(target=stop.wait, daemon=True).start()\n'
       # a thread just joined may still be listed in /proc/self/task while the kernel ends it
       'def of_each_thread(f):\n'
       '    out = set()\n'
       '    for tid in sched.thread_ids():\n'
       '        try:\n'
       '            out.add(f(tid))\n'
       '        except ProcessLookupError:\n'
       '            pass\n'
       '    return sorted(out)\n')


def run_child(body):
    code = PRE + textwrap.dedent(body) + '\nstop.set()\n'
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    return out.stdout


def test_every_thread_and_later_ones_get_the_nice_value():
    out = run_child("""
        base = sched.nice_of()
        assert len(sched.thread_ids()) >= 2
        assert sched.renice_threads(base + 5) is None
        seen = []
        after = threading.Thread(target=lambda: seen.append(sched.nice_of()))
        after.start(); after.join()
        print(base, of_each_thread(sched.nice_of), seen)
    """)
    base, rest = out.split(' ', 1)
    assert rest.strip() == f'[{int(base) + 5}] [{int(base) + 5}]'


ROOT_ONLY = pytest.mark.skipif(os.geteuid() != 0, reason='needs root (CAP_SYS_NICE, and to '
                               'drop to an unprivileged user)')


@ROOT_ONLY
def test_every_thread_and_later_ones_run_under_sched_fifo():
    out = run_child("""
        assert sched.fifo_priority_of() == 0
        assert sched.fifo_threads(3) is None
        seen = []
        after = threading.Thread(target=lambda: seen.append(sched.fifo_priority_of()))
        after.start(); after.join()
        print(of_each_thread(sched.fifo_priority_of), seen)
    """)
    assert out.strip() == '[3] [3]'


@ROOT_ONLY
def test_a_refused_priority_changes_no_thread():
    out = run_child("""
        os.setgid(65534); os.setuid(65534)       # nobody: no CAP_SYS_NICE, no rtprio limit
        base = sched.nice_of()
        print(type(sched.renice_threads(base - 5)).__name__,
              type(sched.fifo_threads(3)).__name__,
              of_each_thread(lambda t: (sched.nice_of(t), sched.fifo_priority_of(t)))
              == [(base, 0)])
    """)
    assert out.split() == ['PermissionError', 'PermissionError', 'True']


def _fake_node():
    class Log:
        def __init__(self):
            self.lines = []

        def info(self, text):
            self.lines.append(('info', text))

        def warning(self, text):
            self.lines.append(('warning', text))

    class FakeNode:
        log = Log()

        def get_logger(self):
            return self.log
    return FakeNode()


def _refuse(calls):
    def refuse(*args):
        calls.append(args)
        raise PermissionError(1, 'Operation not permitted')
    return refuse


def test_set_priority_falls_back_to_nice_and_names_each_remedy(monkeypatch):
    from quad_common import node as qnode
    fifo, nice = [], []
    monkeypatch.setattr(os, 'sched_setscheduler', _refuse(fifo))
    monkeypatch.setattr(os, 'setpriority', lambda *args: nice.append(args))
    n = _fake_node()
    assert qnode.set_priority(n, 10, -10) == ('nice', -10)
    assert len(fifo) == 1                        # the first refusal ends the attempt
    assert nice and {a[2] for a in nice} == {-10}          # every thread
    (level, text), (level2, text2) = n.log.lines
    assert level == 'warning' and 'SCHED_FIFO priority 10 refused' in text \
        and 'rtprio 10' in text
    assert level2 == 'info' and text2 == 'running at nice -10'


def test_set_priority_refused_twice_keeps_the_priority_it_has(monkeypatch):
    from quad_common import node as qnode
    monkeypatch.setattr(os, 'sched_setscheduler', _refuse([]))
    monkeypatch.setattr(os, 'setpriority', _refuse([]))
    n = _fake_node()
    assert qnode.set_priority(n, 10, -10) is None
    assert [lv for lv, _ in n.log.lines] == ['warning', 'warning']
    assert 'nice -10 refused (Operation not permitted)' in n.log.lines[1][1]
    n = _fake_node()
    assert qnode.set_priority(n, 0, 0) is None   # rt_priority 0: no SCHED_FIFO attempt
    assert len(n.log.lines) == 1 and 'nice 0 refused' in n.log.lines[0][1]
