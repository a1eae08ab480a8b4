"""Shared test set-up: a per-run cache for the generated scene maps, so tests never depend on a
user's ~/.cache and the three scenes are built once per run; and the order the test files are
handed to the pytest-xdist workers (pyproject's addopts: two; scripts/test.sh: three), longest first."""
import fcntl
import os
import sys
import tempfile

import pytest

# one cache per xdist worker: two processes building the same scene at once would write the same
# temporary .npz and PLY (mapping/scenes.py's cache is safe for one writer; servers a test starts
# inherit the variable and share their worker's cache)
_WORKER = os.environ.get("PYTEST_XDIST_WORKER", "")
os.environ.setdefault("CORRIDOR_CACHE_DIR", os.path.join(tempfile.gettempdir(),
                                                         "corridor-test-cache" + (f"-{_WORKER}" if _WORKER else "")))
os.environ.setdefault("MPLBACKEND", "Agg")

# Bytecode: with PYTHONDONTWRITEBYTECODE set (as on this project's CI machines), every process
# the suite starts (servers, their workers, the CLI, the built-in vehicle) compiled the project
# from source, and pytest re-wrote every test module's asserts on each run: 12 s of the inner
# loop's collection alone. The setting's point is a source tree without __pycache__ folders, so
# the bytecode goes to a cache folder under the temporary directory instead (PYTHONPYCACHEPREFIX,
# inherited by every child process).
if os.environ.pop("PYTHONDONTWRITEBYTECODE", None) is not None or sys.dont_write_bytecode:
    os.environ.setdefault("PYTHONPYCACHEPREFIX", os.path.join(tempfile.gettempdir(), "corridor-test-pycache"))
    sys.pycache_prefix = os.environ["PYTHONPYCACHEPREFIX"]
    sys.dont_write_bytecode = False

# Test files that take minutes (measured with --durations, see CONTRIBUTING.md), longest first.
# xdist's loadfile hands files to the workers in collection order; a long file collected last
# (test_ui_* sort last) would run alone at the end while the other workers idle.
LONG_FILES = (
    "test_px4_sitl.py",
    "test_px4_gps_denied.py",
    "test_px4_ctrl_c.py",
    "test_ui_operator.py",
    "test_deploy_wheel.py",
    "test_flight_clearance_gate.py",
    "test_ui_browser.py",
    "test_ui_live_and_hostile.py",
    "test_service_ray_cluster.py",
    "test_map_kinds_end_to_end.py",
    "test_cli_fly_extras.py",
    "test_flight_client_failures.py",
    "test_service_ray.py",
    "test_flight_sim_calibration.py",
)


def pytest_collection_modifyitems(items):
    """Long files first (in LONG_FILES' order), the rest as collected; tests keep their order
    within a file, so fixtures and the tests that build on earlier ones are unchanged.

    Each file is one xdist group (``--dist loadgroup``: a file runs whole on one worker, its
    module fixtures start once), except the real-PX4 files, which are one group together: they
    fly one file at a time on one worker. Each PX4 SIH takes about half a core with its module
    threads SCHED_FIFO; two files flying at once (the GPS-denied file flies two PX4s itself) put
    three PX4s on two cores, which ran them below real time and failed their starts."""
    rank = {name: i for i, name in enumerate(LONG_FILES)}
    items.sort(key=lambda item: rank.get(item.path.name, len(LONG_FILES)))  # stable sort
    for item in items:
        px4 = item.path.name.startswith("test_px4_")
        item.add_marker(pytest.mark.xdist_group("px4" if px4 else item.path.name))



class _Px4Room:
    """Under xdist, a real-PX4 test runs alone on the machine: PX4 SIH runs in real time, its
    module threads SCHED_FIFO, and beside a test file on another worker (a browser, a server
    planning) it fell below real time and failed its start. Every other test holds the room
    shared, a PX4 test holds it exclusive; a turnstile taken first lets a waiting PX4 test in as
    soon as the test in progress ends (no new shared holder slips past it). The room is held
    around the whole test protocol, so module fixtures set up and torn down inside it, and from
    one PX4 test to the next when they follow each other (a module's PX4 stays up between them)."""

    def __init__(self) -> None:
        self.files = None  # (turnstile, room) while held
        self.exclusive = False

    def enter(self, item) -> None:
        uid = os.environ.get("PYTEST_XDIST_TESTRUNUID")
        if not uid or self.files is not None:  # one process, or still held from the PX4 test before
            return
        base = os.path.join(tempfile.gettempdir(), f"corridor-tests-{uid}")
        turnstile, room = open(base + ".turnstile", "a"), open(base + ".room", "a")
        self.files, self.exclusive = (turnstile, room), _is_px4(item)
        fcntl.flock(turnstile, fcntl.LOCK_EX)
        fcntl.flock(room, fcntl.LOCK_EX if self.exclusive else fcntl.LOCK_SH)
        if not self.exclusive:
            fcntl.flock(turnstile, fcntl.LOCK_UN)

    def leave(self, nextitem) -> None:
        if self.files is None or (self.exclusive and nextitem is not None and _is_px4(nextitem)):
            return
        for f in reversed(self.files):
            fcntl.flock(f, fcntl.LOCK_UN)
            f.close()
        self.files = None


def _is_px4(item) -> bool:
    return item.get_closest_marker("px4") is not None


_ROOM = _Px4Room()


@pytest.hookimpl(hookwrapper=True, tryfirst=True)
def pytest_runtest_protocol(item, nextitem):
    """Outermost (tryfirst): the wait for the room is not part of any test's timeout (pytest-timeout
    times the protocol inside this wrapper), as a test on another worker may wait for the whole
    px4 group."""
    _ROOM.enter(item)
    yield  # pluggy hands the test's outcome (or its exception) to the caller, not to this generator
    _ROOM.leave(nextitem)


@pytest.fixture(scope="module")
def browser():
    """One headless chromium and its profile per browser test module (tests/_browser.py: each
    test opens its own tabs in it, ``browser.new_context``)."""
    from _browser import launch_browser

    with launch_browser() as b:
        yield b
