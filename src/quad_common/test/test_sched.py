"""quad_common.sched: every thread reniced, later threads inherit, a refusal leaves all as
they were; node.set_nice logs the refusal once with its remedy. The cases that change
priorities run in a child process (a priority changed in the test runner would stay)."""
import os
import subprocess
import sys
import textwrap

import pytest

PRE = ('import os, threading\n'
       'from quad_common import sched\n'
       'stop = threading.Event()\n'
       'threading.Thread(target=stop.wait, daemon=True).start()\n')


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
        print(base, sorted({sched.nice_of(t) for t in sched.thread_ids()}), seen)
    """)
    base, rest = out.split(' ', 1)
    assert rest.strip() == f'[{int(base) + 5}] [{int(base) + 5}]'


@pytest.mark.skipif(os.geteuid() != 0, reason='needs root to drop to an unprivileged user')
def test_a_refused_priority_changes_no_thread():
    out = run_child("""
        os.setgid(65534); os.setuid(65534)       # nobody: no CAP_SYS_NICE
        base = sched.nice_of()
        err = sched.renice_threads(base - 5)
        print(type(err).__name__, sorted({sched.nice_of(t) for t in sched.thread_ids()}) == [base])
    """)
    assert out.split() == ['PermissionError', 'True']


def test_set_nice_warns_once_with_the_remedy(monkeypatch):
    from quad_common import node as qnode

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

    calls = []

    def refuse(which, tid, nice):
        calls.append(tid)
        raise PermissionError(1, 'Operation not permitted')
    monkeypatch.setattr(os, 'setpriority', refuse)
    n = FakeNode()
    assert qnode.set_nice(n, -10) is False
    assert len(calls) == 1                       # the first refusal ends the attempt
    (level, text), = n.log.lines
    assert level == 'warning'
    assert 'nice -10 refused (Operation not permitted)' in text and 'CAP_SYS_NICE' in text
