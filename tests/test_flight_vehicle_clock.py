"""The vehicle's clock against the wall clock (flight.recorder.TrackRecorder.clock_rate): a PX4
SITL starved of CPU (five real-time PX4s on two cores) ran at 0.3x real time and its start failed
on a parameter TIMEOUT that did not say why; the error and the report now carry the rate."""
from __future__ import annotations

import pytest

from flight import recorder as rec_mod
from flight.recorder import TrackRecorder


def _fed(rate: float, seconds: float, monkeypatch, hz: float = 20.0, slow_from: float | None = None,
         slow_rate: float = 1.0) -> TrackRecorder:
    """A recorder fed LOCAL_POSITION_NED at ``hz`` wall time, the vehicle's clock advancing at ``rate``
    (``slow_rate`` from wall second ``slow_from`` on)."""
    r = TrackRecorder([])
    wall, boot = 100.0, 5.0
    clock = {"now": wall}
    monkeypatch.setattr(rec_mod.time, "monotonic", lambda: clock["now"])
    for k in range(int(seconds * hz)):
        clock["now"] = wall + k / hz
        speed = slow_rate if slow_from is not None and k / hz >= slow_from else rate
        boot += speed / hz
        r.on("LOCAL_POSITION_NED", {"time_boot_ms": boot * 1000.0, "x": 0.0, "y": 0.0, "z": 0.0,
                                    "vx": 0.0, "vy": 0.0, "vz": 0.0})
    return r


@pytest.mark.parametrize("rate", [1.0, 0.3, 10.0])
def test_clock_rate_is_vehicle_time_per_wall_time(rate, monkeypatch):
    r = _fed(rate, 30.0, monkeypatch)
    assert r.clock_rate() == pytest.approx(rate, rel=0.01)
    assert r.slowest_clock() == pytest.approx(rate, rel=0.01)


def test_a_slow_stretch_shows_in_the_slowest_window_not_the_last(monkeypatch):
    r = _fed(1.0, 60.0, monkeypatch, slow_from=20.0, slow_rate=0.3)
    assert r.clock_rate() == pytest.approx(0.3, rel=0.02)
    r = _fed(0.3, 60.0, monkeypatch, slow_from=30.0, slow_rate=1.0)
    assert r.clock_rate() == pytest.approx(1.0, rel=0.02)
    assert r.slowest_clock() == pytest.approx(0.3, rel=0.02)


def test_too_short_a_record_has_no_rate(monkeypatch):
    r = _fed(1.0, 2.0, monkeypatch)
    assert r.clock_rate() is None and r.slowest_clock() is None
