"""``corridor fly``/``replay`` for operators and CI: JUnit XML of the checks (``--junit``), the
tqdm progress bar and ``--quiet``, and flying a QGroundControl ``.plan`` as it is."""
from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from cli.fly_extras import progress_printer
from cli.main import main

pytestmark = pytest.mark.slow  # the inner loop (-m "not slow") leaves out what starts servers, vehicles or replays flights

PX4 = Path(__file__).resolve().parents[1] / "missions" / "flights" / "px4-sih" / "zigzag_1p5_repeat"


def _junit(path: Path) -> tuple[ET.Element, dict[str, str | None]]:
    root = ET.parse(path).getroot()
    suite = root.find("testsuite")
    cases = {tc.get("name"): (tc.find("failure").get("message") if tc.find("failure") is not None else None)
             for tc in suite.findall("testcase")}
    return suite, cases


def test_replay_junit_marks_the_failed_threshold(tmp_path, capsys):
    code = main(["replay", str(PX4 / "flight.tlog"), "--plan", str(PX4 / "mission_items.json"), "--max-xte", "1.0",
                 "--junit", str(tmp_path / "r.xml"), "--json"])
    rep = json.loads(capsys.readouterr().out)
    assert code == 1 and not rep["passed"]
    suite, cases = _junit(tmp_path / "r.xml")
    assert int(suite.get("tests")) == len(cases) and int(suite.get("failures")) >= 1
    assert "exceeds 1.0 m" in cases["max cross-track error <= 1.0 m"]
    assert cases["inspection points reached"] is None and cases["mission complete"] is None
    # every failure the replay printed is in the XML
    assert all(any(f in (m or "") for m in cases.values()) for f in rep["failures"])


def test_progress_bar_and_quiet(capsys):
    class A:
        quiet = False
        json = False

    p = progress_printer(A())
    p({"event": "vehicle", "url": "udp://x", "speedup": 10, "noise": 0})
    for seq in (1, 2, 3):
        p({"event": "reached", "seq": seq, "of": 5, "t": 2.5 * seq})
    p.close()
    err = capsys.readouterr().err
    assert "built-in vehicle (speed-up 10, noise 0) on udp://x" in err and "mission: 3/6 items" in err and "t=7.5 s" in err
    A.quiet = True
    q = progress_printer(A())
    q({"event": "reached", "seq": 1, "of": 5, "t": 1.0})
    q.close()
    assert capsys.readouterr().err == ""


@pytest.mark.timeout(300)
def test_fly_a_plan_file_quiet_with_junit(tmp_path, capsys):
    doc = {"format": "corridor-path/1", "scene": "scene2", "waypoints": [[2, 1.75, 1.5], [6, 1.75, 1.5], [10, 1.75, 1.6]],
           "fixed_index": [0, 2]}
    (tmp_path / "p.json").write_text(json.dumps(doc))
    assert main(["mission", "export", str(tmp_path / "p.json"), "--format", "plan", "--home", "47.0,8.0,400",
                 "-o", str(tmp_path / "m.plan")]) == 0
    capsys.readouterr()
    code = main(["fly", str(tmp_path / "m.plan"), "--speedup", "20", "--quiet", "--strict", "--json",
                 "--junit", str(tmp_path / "f.xml"), "--out", str(tmp_path / "fly")])
    out, err = capsys.readouterr()
    rep = json.loads(out)
    assert "mission:" not in err  # --quiet: no bar
    assert rep["flight"]["source_file"].endswith("m.plan") and rep["flight"]["builtin_vehicle"]
    assert rep["flight"]["home"]["lat"] == pytest.approx(47.0)  # the built-in vehicle started at the file's home
    assert rep["inspection_points_reached"], rep["inspection_points_missed"]
    assert code == (0 if rep["targets"]["all_met"] else 1)
    suite, cases = _junit(tmp_path / "f.xml")
    tg = rep["targets"]
    assert set(cases) == {"mission completed", "inspection points reached", f"max cross-track error <= {tg['max_xte_limit_m']} m",
                          f"RMS cross-track error <= {tg['rms_xte_limit_m']} m"}  # no map: no clearance case
    assert cases["inspection points reached"] is None and cases["mission completed"] is None
    n_fail = int(suite.get("failures"))
    assert n_fail == sum(1 for m in cases.values() if m) and (n_fail == 0) == tg["all_met"]
    for f in ("report.json", "track.csv", "flight.tlog", "report.png"):
        assert (tmp_path / "fly" / f).is_file()
