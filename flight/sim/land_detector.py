"""The built-in vehicle's land detector and auto-disarm (PX4's ``land_detector`` and
commander's ``COM_DISARM_LAND`` / ``COM_DISARM_PRFLT``).

``update(state, status, descending, takeoff_active) -> Detection`` each cycle: it sets the landed
state in the vehicle status and says what the vehicle must do about it (the navigator's NAV_LAND
item is reached; disarm, and why)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from flight.sim.vocabulary import IN_AIR, ON_GROUND, TAKING_OFF

if TYPE_CHECKING:
    from flight.sim.params import ParamStore
    from flight.sim.topics import EventQueue, VehicleState, VehicleStatus

# touchdown to "Landing detected" took ~3.4 s in the recordings
LAND_DETECT_S = 3.4
ON_GROUND_TOLERANCE_M = 0.02
IN_AIR_ALT_M = 0.5             # the takeoff state becomes "in air" above this height


@dataclass(frozen=True)
class Detection:
    """What a cycle of the land detector found."""

    landed: bool = False           # "Landing detected" this cycle
    disarm: str | None = None      # disarm now, with this text


class LandDetector:
    def __init__(self, params: ParamStore, events: EventQueue):
        self.params = params
        self.events = events
        self.touchdown_t: float | None = None   # first contact while landing
        self.landed_t: float | None = None      # "Landing detected"

    def update(self, s: VehicleState, status: VehicleStatus, descending: bool, takeoff_active: bool) -> Detection:
        """``descending``: the navigator lands (descend stage); ``takeoff_active``: a takeoff is under way."""
        if not status.armed:
            return Detection()
        if descending:
            return self._detect_landing(s, status)
        if not takeoff_active and status.landed and status.arm_t is not None:
            return self._preflight_disarm(s, status.arm_t)
        return Detection()

    def _detect_landing(self, s: VehicleState, status: VehicleStatus) -> Detection:
        on_ground = s.pos[2] >= status.ground_z - ON_GROUND_TOLERANCE_M
        if on_ground and self.touchdown_t is None:
            self.touchdown_t = s.t
        landed = False
        if self.touchdown_t is not None and self.landed_t is None and s.t - self.touchdown_t >= LAND_DETECT_S:
            self.landed_t = s.t
            status.landed = True
            status.landed_state = ON_GROUND
            self.events.emit("landed_state")
            self.events.say("Landing detected")
            landed = True
        if self.landed_t is not None and s.t - self.landed_t >= self.params["COM_DISARM_LAND"] > 0:
            self.touchdown_t = self.landed_t = None
            return Detection(landed, "Disarmed by landing")
        return Detection(landed)

    def _preflight_disarm(self, s: VehicleState, arm_t: float) -> Detection:
        if self.params["COM_DISARM_PRFLT"] > 0 and s.t - arm_t > self.params["COM_DISARM_PRFLT"]:
            return Detection(disarm="Disarmed by auto preflight disarming")
        return Detection()

    def update_in_air(self, s: VehicleState, status: VehicleStatus, takeoff_active: bool) -> None:
        """Takeoff -> in air once clear of the ground and the takeoff is over."""
        if status.armed and not status.landed and status.landed_state == TAKING_OFF and \
                status.alt_rel(s) > IN_AIR_ALT_M and not takeoff_active:
            status.landed_state = IN_AIR
            self.events.emit("landed_state")
