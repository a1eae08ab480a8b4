"""Flights starting at once in several threads of one process (the service runs each flight in a
thread; the px4 group flies two PX4s from two threads) each make a MAVSDK instance. Quieting
MAVSDK's logs on every start freed the previous log callback's C trampoline while another
thread's ``mavsdk_create`` logged through it: the process died of SIGSEGV in the px4 group
(2026-12-21), and the loop below, with the old per-start ``log_subscribe``, died in 3 of 3 runs.
It runs in a child process, so a crash is a failed test, not a dead test run."""
from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

pytestmark = pytest.mark.slow  # a child process making 400 MAVSDK instances

STARTS = textwrap.dedent("""
    import threading
    from flight.client import new_mavsdk

    barrier = threading.Barrier(2)

    def starts():
        for _ in range(200):
            barrier.wait()          # both threads make their instance at the same moment
            new_mavsdk().destroy()

    threads = [threading.Thread(target=starts) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    print("done")
""")


def test_two_threads_making_mavsdk_instances_at_once_do_not_crash_the_process():
    r = subprocess.run([sys.executable, "-c", STARTS], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and r.stdout.strip() == "done", (r.returncode, r.stderr[-2000:])
