"""The built-in vehicle's navigator (PX4's ``navigator`` module, mission mode): which mission
item is current, when it is accepted (horizontal circle of param2 or ``NAV_ACC_RAD``, altitude
within ``NAV_MC_ALT_RAD``; several items in one cycle), holds (param1, reported at their end),
``DO_CHANGE_SPEED``, the takeoff PX4 inserts before the first item, mission landing and RTL.

Its output, ``update(state, status) -> NavigatorOutput``, is the position ``Triplet`` (previous /
current / next) the flight task flies, plus the takeoff or landing work item in progress
(``TakeoffState`` / ``LandState``) and the cruise speed. It holds its configuration (parameters,
the map projection, the event queue); the vehicle's state and status come with every call.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from flight.sim.topics import EventQueue, VehicleState, VehicleStatus
from flight.sim.vocabulary import (
    DO_CHANGE_SPEED,
    DO_SET_HOME,
    HOLD_CMDS,
    INT_FRAMES,
    LANDING,
    MODE_AUTO,
    NAV_LAND,
    NAV_LOITER_TIME,
    NAV_LOITER_UNLIM,
    NAV_RTL,
    NAV_TAKEOFF,
    NAV_WAYPOINT,
    POSITION_CMDS,
    RELATIVE_FRAMES,
    SUB_LOITER,
    SUB_RTL,
    SUB_TAKEOFF,
)

if TYPE_CHECKING:
    from flight.geo import GeoPoint, MapProjection
    from flight.sim.params import ParamStore

Point = tuple[float, float, float]


@dataclass
class Triplet:
    """Navigator output: previous/current/next local NED points and what current is."""

    prev: Point | None = None
    cur: Point | None = None
    next: Point | None = None
    kind: str = "idle"           # idle | takeoff | position | loiter | land
    accept: float = 2.0
    version: int = 0


@dataclass
class TakeoffState:
    """A vertical takeoff in progress (a takeoff item, the one PX4 inserts, or a command)."""

    target: Point
    seq: int | None              # the takeoff item, None if inserted or commanded
    alt: float                   # metres above home
    t0: float                    # vehicle time it began
    lifted: bool                 # off the ground (spool-up and thrust ramp over)
    vz: float = 0.0              # climb speed of the setpoint (up positive)


class LandStage(enum.Enum):
    APPROACH = "approach"        # flying level to the land position (a NAV_LAND item away from here)
    DESCEND = "descend"          # descending on the land position


@dataclass
class LandState:
    xy: tuple[float, float]
    mission: bool                # a NAV_LAND item (reported reached when landed)
    stage: LandStage = LandStage.DESCEND
    vz: float = 0.0              # descent speed of the setpoint (down positive)


@dataclass
class NavigatorOutput:
    """What the flight task and the control read from the navigator each cycle."""

    triplet: Triplet
    takeoff: TakeoffState | None
    landing: LandState | None
    cruise: float | None          # DO_CHANGE_SPEED's speed (None: MPC_XY_CRUISE)


class Navigator:
    """Mission state and item acceptance of one vehicle."""

    def __init__(self, params: ParamStore, events: EventQueue, proj: MapProjection, origin: GeoPoint):
        self.params = params
        self.events = events
        self.proj = proj
        self.origin = origin
        self.items: list[dict[str, Any]] = []
        self.cur_seq = 0
        self.mission_finished = False
        self.trip = Triplet()
        self.cruise: float | None = None     # DO_CHANGE_SPEED's speed (None: MPC_XY_CRUISE)
        self.takeoff: TakeoffState | None = None
        self.landing: LandState | None = None
        self.pos_reached_t: float | None = None   # when the current item's position was reached (hold timer)

    @property
    def output(self) -> NavigatorOutput:
        return NavigatorOutput(self.trip, self.takeoff, self.landing, self.cruise)

    # ---- items ----------------------------------------------------------------------------------
    def item_local(self, it: dict[str, Any], state: VehicleState, status: VehicleStatus) -> Point:
        """Local NED of a position item (x/y 0/0 or NaN: here; relative frames: heights above home)."""
        frame = it["frame"]
        if frame in INT_FRAMES:
            lat, lon = it["x"] * 1e-7, it["y"] * 1e-7
        else:
            lat, lon = float(it["x"]), float(it["y"])
        if (it["x"] == 0 and it["y"] == 0) or not (math.isfinite(lat) and math.isfinite(lon)):
            n, e = state.pos[0], state.pos[1]
        else:
            pn, pe = self.proj.project(lat, lon)
            n, e = float(pn), float(pe)
        z = float(it["z"])
        if frame in RELATIVE_FRAMES:
            d = status.home_local[2] - z
        else:
            d = -(z - self.origin.alt)
        return (n, e, d)

    def accept_radius(self, it: dict[str, Any]) -> float:
        r = float(it.get("param2", 0.0)) if it["command"] == NAV_WAYPOINT else 0.0
        return r if math.isfinite(r) and r > 1e-6 else self.params["NAV_ACC_RAD"]

    def next_position_item(self, after: int) -> dict[str, Any] | None:
        for j in range(after + 1, len(self.items)):
            if self.items[j]["command"] in POSITION_CMDS:
                return self.items[j]
            if self.items[j]["command"] == NAV_RTL:
                return None
        return None

    def set_mission(self, items: list[dict[str, Any]]) -> None:
        self.items = [dict(it) for it in items]
        self.cur_seq = 0
        self.mission_finished = False
        self.events.emit("current", 0)

    def set_current(self, seq: int) -> bool:
        """MISSION_SET_CURRENT (False: no such item); the caller sets the item up when flying."""
        if not 0 <= seq < len(self.items):
            return False
        self.cur_seq = seq
        self.mission_finished = False
        self.events.emit("current", seq)
        return True

    # ---- triplet --------------------------------------------------------------------------------
    def set_triplet(self, prev: Point | None, cur: Point | None, nxt: Point | None, kind: str, accept: float) -> None:
        self.trip = Triplet(prev, cur, nxt, kind, accept, self.trip.version + 1)

    def hold_here(self, setpoint_pos: list[float]) -> None:
        """Loiter at the current position setpoint (where the vehicle is being held now)."""
        here = (setpoint_pos[0], setpoint_pos[1], setpoint_pos[2])
        self.takeoff = None
        self.landing = None
        self.set_triplet(here, here, here, "loiter", self.params["NAV_ACC_RAD"])

    def clear(self) -> None:
        """Disarmed: no work item, nothing to fly."""
        self.takeoff = None
        self.landing = None
        self.trip = Triplet(kind="idle")

    def start_mission(self, state: VehicleState, status: VehicleStatus) -> None:
        self.mission_finished = False
        self.events.say("Executing Mission")
        self.set_mission_item(state, status)

    def start_rtl(self, state: VehicleState, status: VehicleStatus) -> bool:
        """RTL mode (a command or a NAV_RTL item); False when disarmed or on the ground."""
        if not status.armed or status.landed:
            return False
        status.main_mode, status.sub_mode = MODE_AUTO, SUB_RTL
        self.events.emit("mode")
        self.events.say(f"RTL: start return at {round(max(status.alt_rel(state), 0.0)):d} m above home")
        self.return_home(state, status)
        return True

    def return_home(self, state: VehicleState, status: VehicleStatus) -> None:
        """RTL: climb (or stay) to the return altitude, fly home; landing follows in ``update``."""
        z = min(state.pos[2], status.home_local[2] - min(self.params["RTL_RETURN_ALT"], max(status.alt_rel(state), 0.0)))
        here = (state.pos[0], state.pos[1], z)
        home = (status.home_local[0], status.home_local[1], z)
        self.set_triplet(here, home, home, "position", self.params["NAV_ACC_RAD"])
        self.landing = None
        self.takeoff = None

    # ---- mission items --------------------------------------------------------------------------
    def _run_non_position_items(self, state: VehicleState, status: VehicleStatus) -> bool:
        """Process the speed / home / RTL items at the current index; False if RTL took over."""
        while self.cur_seq < len(self.items):
            it = self.items[self.cur_seq]
            c = it["command"]
            if c == DO_CHANGE_SPEED:
                if it["param2"] > 0:
                    self.cruise = float(it["param2"])
                self.item_done()
                continue
            if c == DO_SET_HOME:
                self.item_done()
                continue
            if c == NAV_RTL:
                self.start_rtl(state, status)
                return False
            break
        return True

    def set_mission_item(self, state: VehicleState, status: VehicleStatus) -> None:
        """Set up the current item (processing non-position items at once)."""
        self.pos_reached_t = None
        if not self._run_non_position_items(state, status):
            return
        if self.cur_seq >= len(self.items):
            self.mission_end(state)
            return
        it = self.items[self.cur_seq]
        c = it["command"]
        target = self.item_local(it, state, status)
        home_z = status.home_local[2]
        if status.landed and c != NAV_TAKEOFF:
            # PX4 inserts a vertical takeoff before the first item when on the ground
            alt = max(self.params["MIS_TAKEOFF_ALT"], -(target[2] - home_z))
            self.begin_takeoff(alt, (state.pos[0], state.pos[1]), None, state, status)
            return
        if c == NAV_TAKEOFF:
            if status.landed or status.alt_rel(state) < -(target[2] - home_z) - self.params["NAV_MC_ALT_RAD"]:
                self.begin_takeoff(-(target[2] - home_z), (target[0], target[1]), self.cur_seq, state, status)
                return
        if c == NAV_LAND:
            self.begin_mission_land(target, state, status)
            return
        prev = self.trip.cur if self.trip.cur is not None else _point(state.pos)
        nxt = target
        hold = float(it["param1"]) if c in HOLD_CMDS and math.isfinite(it["param1"]) else 0.0
        if c == NAV_WAYPOINT and hold <= 0.0 and it.get("autocontinue", 1):
            n_it = self.next_position_item(self.cur_seq)
            if n_it is not None:
                nxt = self.item_local(n_it, state, status)
                if n_it["command"] == NAV_LAND:
                    nxt = (nxt[0], nxt[1], target[2])
        kind = "loiter" if c == NAV_LOITER_UNLIM else "position"
        self.set_triplet(prev, target, nxt, kind, self.accept_radius(it))

    def item_done(self) -> None:
        self.events.emit("reached", self.cur_seq)
        self.cur_seq += 1
        if self.cur_seq < len(self.items):
            self.events.emit("current", self.cur_seq)

    def on_landed(self) -> None:
        """The land detector saw the landing: on a NAV_LAND item it is reached and the mission is over."""
        if self.landing is None or not self.landing.mission:
            return
        if self.cur_seq < len(self.items) and self.items[self.cur_seq]["command"] == NAV_LAND:
            self.events.emit("reached", self.cur_seq)
            self.mission_finished = True

    def mission_end(self, state: VehicleState) -> None:
        self.mission_finished = True
        self.cur_seq = max(len(self.items) - 1, 0)
        self.events.emit("current", self.cur_seq)
        self.events.say("Mission finished, loitering")
        here = self.trip.cur if self.trip.cur is not None else _point(state.pos)
        self.set_triplet(here, here, here, "loiter", self.params["NAV_ACC_RAD"])

    # ---- takeoff / landing work items -------------------------------------------------------------
    def begin_takeoff(self, alt_rel: float, xy: tuple[float, float], seq: int | None, state: VehicleState, status: VehicleStatus) -> None:
        """A vertical takeoff to ``alt_rel`` above home over ``xy``; ``seq`` the takeoff item
        (None: inserted before the first item, or commanded)."""
        target = (xy[0], xy[1], status.home_local[2] - alt_rel)
        self.takeoff = TakeoffState(target=target, seq=seq, alt=alt_rel, t0=state.t, lifted=not status.landed)
        self.set_triplet(_point(state.pos), target, target, "takeoff", self.params["NAV_ACC_RAD"])
        self.events.say(f"Climb to {alt_rel:.1f} meters above home" if alt_rel % 1
                        else f"Climb to {int(alt_rel):d} meters above home")

    def begin_mission_land(self, target: Point, state: VehicleState, status: VehicleStatus) -> None:
        dxy = math.hypot(target[0] - state.pos[0], target[1] - state.pos[1])
        if dxy > self.params["NAV_ACC_RAD"]:
            z = state.pos[2]
            dest = (target[0], target[1], z)
            self.set_triplet(_point(state.pos), dest, dest, "position", self.params["NAV_ACC_RAD"])
            self.landing = LandState((target[0], target[1]), mission=True, stage=LandStage.APPROACH)
        else:
            self.begin_land((target[0], target[1]), state, status, mission=True)

    @staticmethod
    def _landing_ground(xy: tuple[float, float], status: VehicleStatus) -> float:  # noqa: ARG004 (SIH's ground is flat: xy kept for a terrain)
        """Local NED down of the ground where the vehicle lands: like PX4 SIH, the vehicle has no
        terrain, its ground is a flat plane at the home altitude everywhere (a NAV_LAND item's
        altitude is ignored, as PX4 lands on its land detector)."""
        return status.home_local[2]

    def begin_land(self, xy: tuple[float, float], state: VehicleState, status: VehicleStatus, mission: bool = False) -> None:
        status.ground_z = self._landing_ground(xy, status)
        self.takeoff = None
        self.landing = LandState((float(xy[0]), float(xy[1])), mission=mission, vz=max(state.vel[2], 0.0))
        status.landed_state = LANDING
        self.events.emit("landed_state")
        self.set_triplet(_point(state.pos), (xy[0], xy[1], state.pos[2]), None, "land", self.params["NAV_ACC_RAD"])

    @property
    def descending(self) -> bool:
        return self.landing is not None and self.landing.stage is LandStage.DESCEND

    # ---- acceptance (every cycle) ---------------------------------------------------------------
    def update(self, state: VehicleState, status: VehicleStatus, setpoint_pos: list[float]) -> NavigatorOutput:
        """Check whether the current item (or takeoff / land stage) is done; this cycle's output.
        ``setpoint_pos`` (the last cycle's) is where an item without autocontinue holds."""
        self._update(state, status, setpoint_pos)
        return self.output

    def _update(self, state: VehicleState, status: VehicleStatus, setpoint_pos: list[float]) -> None:
        if not status.armed:
            return
        if self.takeoff is not None and not self._takeoff_done(self.takeoff, state, status):
            return
        if self.landing is not None:
            self._approach_land_position(self.landing, state, status)
            return
        if status.sub_mode == SUB_RTL and status.main_mode == MODE_AUTO:
            self._rtl_arrived(state, status)
            return
        if not status.in_mission_mode or self.mission_finished:
            return
        self._accept_items(state, status, setpoint_pos)

    def _takeoff_done(self, tk: TakeoffState, state: VehicleState, status: VehicleStatus) -> bool:
        """False while the takeoff climbs; at its altitude hand over to the next stage (True:
        go on checking the item that follows in the same cycle)."""
        alt_acc = self.params["NAV_MC_ALT_RAD"]
        if 0 < tk.alt < alt_acc:
            alt_acc = tk.alt / 2.0
        if not (status.alt_rel(state) > tk.alt - alt_acc and tk.lifted):
            return False
        self.takeoff = None
        if status.sub_mode == SUB_TAKEOFF:
            status.main_mode, status.sub_mode = MODE_AUTO, SUB_LOITER
            self.events.emit("mode")
            tgt = tk.target
            self.set_triplet(tgt, tgt, tgt, "loiter", self.params["NAV_ACC_RAD"])
            return False
        if tk.seq is None:
            self.set_mission_item(state, status)
            return False
        # PX4: the takeoff item is then flown as a waypoint at the takeoff point
        tgt = tk.target
        it = self.items[tk.seq]
        nxt_it = self.next_position_item(tk.seq)
        nxt = self.item_local(nxt_it, state, status) if nxt_it is not None else tgt
        self.set_triplet(_point(state.pos), tgt, nxt, "position", self.accept_radius(it))
        return True

    def _horizontal_distance_to(self, dest: Point, state: VehicleState) -> float:
        return math.hypot(dest[0] - state.pos[0], dest[1] - state.pos[1])

    def _approach_land_position(self, ld: LandState, state: VehicleState, status: VehicleStatus) -> None:
        dest = self.trip.cur
        if ld.stage is LandStage.APPROACH and dest is not None and \
                self._horizontal_distance_to(dest, state) <= self.params["NAV_ACC_RAD"]:
            self.begin_land(ld.xy, state, status, mission=True)

    def _rtl_arrived(self, state: VehicleState, status: VehicleStatus) -> None:
        dest = self.trip.cur
        if dest is not None and self._horizontal_distance_to(dest, state) <= self.params["NAV_ACC_RAD"]:
            self.events.say("RTL: land at home")
            self.begin_land((status.home_local[0], status.home_local[1]), state, status)

    def _accept_items(self, state: VehicleState, status: VehicleStatus, setpoint_pos: list[float]) -> None:
        """Several items may be accepted in one cycle (a riser inside NAV_MC_ALT_RAD)."""
        t = state.t
        for _ in range(len(self.items) + 1):
            if self.cur_seq >= len(self.items):
                return
            it = self.items[self.cur_seq]
            if it["command"] not in (NAV_WAYPOINT, NAV_TAKEOFF, NAV_LOITER_TIME):
                return
            tgt = self.trip.cur
            if tgt is None:
                return
            if self.pos_reached_t is None:
                dxy = math.hypot(tgt[0] - state.pos[0], tgt[1] - state.pos[1])
                dz = abs(tgt[2] - state.pos[2])
                if dxy <= self.trip.accept and dz <= self.params["NAV_MC_ALT_RAD"]:
                    self.pos_reached_t = t
                else:
                    return
            hold = float(it["param1"]) if it["command"] in HOLD_CMDS else 0.0
            if not math.isfinite(hold):
                hold = 0.0
            if t - self.pos_reached_t + 1e-9 < hold:
                return
            self.item_done()
            if not it.get("autocontinue", 1):
                self.hold_here(setpoint_pos)
                return
            self.set_mission_item(state, status)
            if self.takeoff is not None or self.landing is not None or self.mission_finished:
                return


def _point(pos: list[float]) -> Point:
    return (pos[0], pos[1], pos[2])
