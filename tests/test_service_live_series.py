"""The live series of a running flight (``GET /flights/{id}/series``) from a followed tlog
(service.flight_series): asked again and again while the log grows, by two pages at once, the
answer is the one computed afresh from the whole log; the follower goes when the flight ends."""
import json
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from service import flight_series as fs

SCENE2 = Path(__file__).resolve().parent.parent / "missions" / "flights" / "scene2"
PLAN = {"result": json.loads((SCENE2 / "path.json").read_text()), "map_id": "scene2"}


class _Store:
    def get_plan(self, _plan_id):
        return PLAN


class _Maps:
    def load(self, map_id):
        raise KeyError(map_id)  # the live series works without the map


@pytest.fixture
def followers(monkeypatch):
    f = fs._Followers(kept=4)
    monkeypatch.setattr(fs, "_FOLLOWERS", f)
    return f


def _fresh(row, monkeypatch):
    """The series as the first read of a new server process computes it."""
    with monkeypatch.context() as m:
        m.setattr(fs, "_FOLLOWERS", fs._Followers(kept=4))
        return fs.series(row, _Store(), _Maps(), 60)


def test_live_series_of_a_growing_tlog_is_the_fresh_one(followers, monkeypatch, tmp_path):
    data = (SCENE2 / "flight.tlog").read_bytes()
    tlog = tmp_path / "flight.tlog"
    row = {"id": "f1", "status": "running", "out_dir": str(tmp_path), "plan_id": "p1", "request": {}}
    tlog.write_bytes(b"")
    at, notes = 0, []
    with ThreadPoolExecutor(2) as pool:
        for cut in (len(data) // 5 + 3, len(data) // 2 + 1, 3 * len(data) // 4, len(data)):  # cuts inside records
            with tlog.open("ab") as f:
                f.write(data[at:cut])
            at = cut
            two = list(pool.map(lambda _: fs.series(row, _Store(), _Maps(), 60), range(2)))  # two pages at once
            want = _fresh(row, monkeypatch)
            assert two[0] == want and two[1] == want
            notes.append(want.note)
    assert notes[-1].startswith("live") and len(want.flown) == 60
    assert list(followers._by_path) == [tlog]  # one follower for the flight, kept between reads
    fs.series({**row, "status": "cancelled"}, _Store(), _Maps(), 60)
    assert not followers._by_path  # dropped when the flight ended
