"""A land command (the page's Stop) during the takeoff's spool-up / thrust ramp, before lift-off,
lands and disarms the built-in vehicle. It used to freeze at the ramp's height (9 cm) in land
mode, never touch its ground, and the flight failed after 90 s with "vehicle did not land within
90 s of the land command" (the page's Stop test on a real-time server, stopped at t = 3.4 s).
Driven on the vehicle model's own clock: deterministic on any machine."""
from __future__ import annotations

from flight.geo import GeoPoint
from flight.sim.model import Multicopter
from flight.sim.vocabulary import ON_GROUND

HOME = GeoPoint(47.397742, 8.545594, 489.4)


def _run(v: Multicopter, seconds: float) -> None:
    for _ in range(int(round(seconds / v.dt))):
        v.step()


def test_a_land_during_the_takeoff_ramp_lands_and_disarms():
    v = Multicopter(HOME)
    assert v.arm()[0] and v.takeoff(2.0)
    _run(v, 2.5)                                    # in the ramp: lifted a few centimetres, not airborne
    assert v.nav.takeoff is not None and not v.nav.takeoff.lifted and -v.state.pos[2] > 0.02, v.state.pos
    assert v.land()
    _run(v, 15.0)                                   # land detector 3.4 s, then COM_DISARM_LAND
    assert -v.state.pos[2] < 0.02, v.state.pos             # on its ground again
    assert v.status.landed_state == ON_GROUND and not v.status.armed
