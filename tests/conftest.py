"""Shared test set-up: a per-run cache for the generated scene maps, so tests never depend on a
user's ~/.cache and the three scenes are built once per run; and the order the test files are
handed to the two pytest-xdist workers (pyproject's addopts), longest first."""
import os
import tempfile

import pytest

# one cache per xdist worker: two processes building the same scene at once would write the same
# temporary .npz and PLY (mapping/scenes.py's cache is safe for one writer; servers a test starts
# inherit the variable and share their worker's cache)
_WORKER = os.environ.get("PYTEST_XDIST_WORKER", "")
os.environ.setdefault("CORRIDOR_CACHE_DIR", os.path.join(tempfile.gettempdir(),
                                                         "corridor-test-cache" + (f"-{_WORKER}" if _WORKER else "")))
os.environ.setdefault("MPLBACKEND", "Agg")

# Test files that take minutes (measured with --durations, see CONTRIBUTING.md), longest first.
# xdist's loadfile hands files to the workers in collection order; a long file collected last
# (test_ui_* sort last) would run alone at the end while the other worker idles.
LONG_FILES = (
    "test_px4_sitl.py",
    "test_px4_gps_denied.py",
    "test_px4_ctrl_c.py",
    "test_ui_operator.py",
    "test_deploy_wheel.py",
    "test_flight_clearance_gate.py",
    "test_ui_browser.py",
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



@pytest.fixture(scope="module")
def browser():
    """One headless chromium per browser test module (tests/_browser.py)."""
    from _browser import launch_browser

    with launch_browser() as b:
        yield b
