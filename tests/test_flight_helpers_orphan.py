"""The flight's helper processes (the odometry feed, the built-in vehicle, PX4 itself) end with
the flight that started them: a feed left behind by a killed flight kept its PX4 instance's port,
and the next PX4 flight on that instance failed to start its feed ("Address already in use"); a
PX4 left behind by a crashed test run kept its ports while its instance lock was free again."""
from __future__ import annotations

import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from flight.tied_process import popen_tied

ROOT = Path(__file__).resolve().parents[1]


def test_the_feed_ends_when_its_parent_is_killed(tmp_path):
    # a parent process that starts the feed (as a flight does) and is then killed with SIGKILL
    parent = subprocess.Popen(
        [sys.executable, "-c",
         "import subprocess, sys, time; "
         f"p = subprocess.Popen([sys.executable, '-m', 'flight.odometry', '--instance', '7', '--model', '{{}}', "
         f"'--state', '{tmp_path}/state', '--ready', '{tmp_path}/ready', '--record-only', "
         "'--parent-pid', str(__import__('os').getpid())]); "
         "print(p.pid, flush=True); time.sleep(600)"],
        cwd=ROOT, stdout=subprocess.PIPE, text=True)
    feed_pid = int(parent.stdout.readline())
    deadline = time.monotonic() + 60
    while not (tmp_path / "ready").exists():
        assert time.monotonic() < deadline, "the feed did not start"
        time.sleep(0.1)
    parent.kill()
    parent.wait()
    _wait_gone(feed_pid, "the feed outlived its killed parent", 20)


def _wait_gone(pid: int, what: str, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while Path(f"/proc/{pid}").exists() and "Z" not in _state(pid):
        assert time.monotonic() < deadline, what
        time.sleep(0.2)


def _state(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(") ")[1][0]
    except (OSError, IndexError):
        return "Z"


@pytest.mark.slow  # over 2 s: out of the inner loop (CONTRIBUTING, "Adding a test")
def test_the_built_in_vehicle_ends_when_its_parent_is_killed():
    parent = subprocess.Popen(
        [sys.executable, "-c",
         "import subprocess, sys, time; "
         "p = subprocess.Popen([sys.executable, '-m', 'flight.sim', '--port', '0', '--gcs-port', '9', "
         "'--parent-pid', str(__import__('os').getpid())], stdout=subprocess.DEVNULL); "
         "print(p.pid, flush=True); time.sleep(600)"],
        cwd=ROOT, stdout=subprocess.PIPE, text=True)
    sim_pid = int(parent.stdout.readline())
    parent.kill()           # at once: a vehicle still starting must notice too
    parent.wait()
    _wait_gone(sim_pid, "the built-in vehicle outlived its killed parent", 60)


def test_a_tied_process_ends_when_its_parent_is_killed():
    # as a flight starts PX4 (flight.px4_sitl): from a pool thread that ends before the process does
    parent = subprocess.Popen(
        [sys.executable, "-c",
         "import threading, time; from flight.tied_process import popen_tied; out = []; "
         "t = threading.Thread(target=lambda: out.append(popen_tied(['sleep', '600'], start_new_session=True))); "
         "t.start(); t.join(); print(out[0].pid, flush=True); time.sleep(600)"],
        cwd=ROOT, stdout=subprocess.PIPE, text=True)
    child_pid = int(parent.stdout.readline())
    assert _state(child_pid) != "Z", "the tied child did not outlive the thread that started it"
    parent.kill()
    parent.wait()
    _wait_gone(child_pid, "the tied child outlived its killed parent", 20)


def test_a_tied_process_outlives_the_thread_that_started_it():
    """PR_SET_PDEATHSIG fires when the forking *thread* ends: a child forked from the flight's own
    (short-lived) thread would be killed as soon as that thread returned, mid-flight."""
    started: list[subprocess.Popen[bytes]] = []
    t = threading.Thread(target=lambda: started.append(popen_tied(["sleep", "600"])))
    t.start()
    t.join()
    proc = started[0]
    try:
        with pytest.raises(subprocess.TimeoutExpired):
            proc.wait(timeout=2.0)  # bounds the check: a child killed with its thread is gone in milliseconds
    finally:
        proc.kill()
        proc.wait()
