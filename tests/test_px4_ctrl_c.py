"""The ``px4`` group: the stop path through ``corridor fly`` on a real PX4 SITL SIH in real time
(Ctrl-C mid-mission lands and writes the partial flight's report). Skips without
``CORRIDOR_PX4_SITL``."""
from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from _px4 import PX4_MARKS, plan_scene2

from flight.px4_sitl import PX4_SITL_ENV, px4_sitl_dir

ROOT = Path(__file__).resolve().parents[1]

pytestmark = PX4_MARKS


@pytest.fixture(scope="module")
def scene_plan():
    return plan_scene2()


def test_ctrl_c_in_corridor_fly_lands_and_reports_the_partial_flight(scene_plan, tmp_path):
    plan = tmp_path / "path.json"
    plan.write_text(json.dumps(scene_plan))
    out = tmp_path / "out"
    env = {**os.environ, PX4_SITL_ENV: str(px4_sitl_dir())}
    proc = subprocess.Popen([sys.executable, "-m", "cli.main", "fly", str(plan), "--vehicle", "px4-sitl", "--out",
                             str(out)], cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    # mid-mission: past the first corridor waypoint (item 3: about 28 m flown on scene 2)
    progressed = re.compile(r"mission: ([3-9]|\d\d)/|reached item ([3-9]|\d\d) ")
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(proc.stderr), daemon=True)
    reader.start()
    deadline = time.monotonic() + 180
    while time.monotonic() < deadline and not any(progressed.search(ln) for ln in lines):
        assert proc.poll() is None, "".join(lines[-20:])
        time.sleep(0.5)
    assert any(progressed.search(ln) for ln in lines), "".join(lines[-20:])
    proc.send_signal(signal.SIGINT)
    stdout, _ = proc.communicate(timeout=180)
    reader.join(5)
    assert proc.returncode == 0, "".join(lines[-20:])
    rep = json.loads((out / "report.json").read_text())
    assert rep["aborted"] and not rep["completed"] and rep["end"].startswith("stopped")
    assert not rep["inspection_points_reached"]          # it stopped before the end
    assert rep["flown_length_m"] > 5.0
    assert "Landing" in (out / "px4.log").read_text() or "land" in " ".join(rep["flight"]["statustext"]).lower()
    assert "stopped by request" in stdout
