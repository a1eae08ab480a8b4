"""The built-in vehicle's land detector and auto-disarm (PX4's ``land_detector`` and
commander's ``COM_DISARM_LAND`` / ``COM_DISARM_PRFLT``)."""
from __future__ import annotations

from typing import TYPE_CHECKING

from flight.sim.vocabulary import IN_AIR, ON_GROUND, TAKING_OFF

if TYPE_CHECKING:
    from flight.sim.model import Multicopter

# touchdown to "Landing detected" took ~3.4 s in the recordings
LAND_DETECT_S = 3.4
ON_GROUND_TOLERANCE_M = 0.02
IN_AIR_ALT_M = 0.5             # the takeoff state becomes "in air" above this height


class LandDetector:
    def __init__(self, v: Multicopter):
        self.v = v
        self.touchdown_t: float | None = None   # first contact while landing
        self.landed_t: float | None = None      # "Landing detected"

    def update(self) -> None:
        v = self.v
        if not v.armed:
            return
        if v.nav.descending:
            self._detect_landing()
        elif v.nav.takeoff is None and v.landed and v.arm_t is not None:
            self._preflight_disarm()

    def _detect_landing(self) -> None:
        v, s = self.v, self.v.s
        on_ground = s.pos[2] >= v.ground_z - ON_GROUND_TOLERANCE_M
        if on_ground and self.touchdown_t is None:
            self.touchdown_t = s.t
        if self.touchdown_t is not None and self.landed_t is None and s.t - self.touchdown_t >= LAND_DETECT_S:
            self.landed_t = s.t
            v.landed = True
            v.landed_state = ON_GROUND
            v.emit("landed_state")
            v.say("Landing detected")
            if v.nav.landing.mission:
                v.nav.land_item_done()
        if self.landed_t is not None and s.t - self.landed_t >= v.p("COM_DISARM_LAND") > 0:
            self.touchdown_t = self.landed_t = None
            v.disarm_now("Disarmed by landing")

    def _preflight_disarm(self) -> None:
        v = self.v
        if v.p("COM_DISARM_PRFLT") > 0 and v.s.t - v.arm_t > v.p("COM_DISARM_PRFLT"):
            v.disarm_now("Disarmed by auto preflight disarming")

    def update_in_air(self) -> None:
        """Takeoff -> in air once clear of the ground and the takeoff is over."""
        v = self.v
        if v.armed and not v.landed and v.landed_state == TAKING_OFF and v.alt_rel > IN_AIR_ALT_M and v.nav.takeoff is None:
            v.landed_state = IN_AIR
            v.emit("landed_state")
