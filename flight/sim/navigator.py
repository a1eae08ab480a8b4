"""The built-in vehicle's navigator (PX4's ``navigator`` module, mission mode): which mission
item is current, when it is accepted (horizontal circle of param2 or ``NAV_ACC_RAD``, altitude
within ``NAV_MC_ALT_RAD``; several items in one cycle), holds (param1, reported at their end),
``DO_CHANGE_SPEED``, the takeoff PX4 inserts before the first item, mission landing and RTL.

Its output is the position ``Triplet`` (previous / current / next) the flight task flies, plus
the takeoff or landing work item in progress (``TakeoffState`` / ``LandState``).
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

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
    SUB_MISSION,
    SUB_RTL,
    SUB_TAKEOFF,
)

if TYPE_CHECKING:
    from flight.sim.model import Multicopter

Point = tuple[float, float, float]


@dataclass
class Triplet:
    """Navigator output: previous/current/next local NED points and what current is."""

    prev: tuple | None = None
    cur: tuple | None = None
    next: tuple | None = None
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


class Navigator:
    """Mission state and item acceptance of one vehicle ``v``."""

    def __init__(self, v: Multicopter):
        self.v = v
        self.items: list[dict] = []
        self.cur_seq = 0
        self.mission_finished = False
        self.trip = Triplet()
        self.cruise: float | None = None     # DO_CHANGE_SPEED's speed (None: MPC_XY_CRUISE)
        self.takeoff: TakeoffState | None = None
        self.landing: LandState | None = None
        self.pos_reached_t: float | None = None   # when the current item's position was reached (hold timer)

    # ---- items ----------------------------------------------------------------------------------
    def item_local(self, it: dict) -> Point:
        """Local NED of a position item (x/y 0/0 or NaN: here; relative frames: heights above home)."""
        v = self.v
        frame = it["frame"]
        if frame in INT_FRAMES:
            lat, lon = it["x"] * 1e-7, it["y"] * 1e-7
        else:
            lat, lon = float(it["x"]), float(it["y"])
        if (it["x"] == 0 and it["y"] == 0) or not (math.isfinite(lat) and math.isfinite(lon)):
            n, e = v.s.pos[0], v.s.pos[1]
        else:
            n, e = v.proj.project(lat, lon)
            n, e = float(n), float(e)
        z = float(it["z"])
        if frame in RELATIVE_FRAMES:
            d = v.home_local[2] - z
        else:
            d = -(z - v.origin.alt)
        return (n, e, d)

    def accept_radius(self, it: dict) -> float:
        r = float(it.get("param2", 0.0)) if it["command"] == NAV_WAYPOINT else 0.0
        return r if math.isfinite(r) and r > 1e-6 else self.v.p("NAV_ACC_RAD")

    def next_position_item(self, after: int) -> dict | None:
        for j in range(after + 1, len(self.items)):
            if self.items[j]["command"] in POSITION_CMDS:
                return self.items[j]
            if self.items[j]["command"] == NAV_RTL:
                return None
        return None

    def set_mission(self, items: list[dict]) -> None:
        self.items = [dict(it) for it in items]
        self.cur_seq = 0
        self.mission_finished = False
        self.v.emit("current", 0)

    # ---- triplet --------------------------------------------------------------------------------
    def set_triplet(self, prev, cur, nxt, kind: str, accept: float) -> None:
        self.trip = Triplet(prev, cur, nxt, kind, accept, self.trip.version + 1)

    def hold_here(self) -> None:
        sp = self.v.task.sp_pos
        here = (sp[0], sp[1], sp[2])
        self.takeoff = None
        self.landing = None
        self.set_triplet(here, here, here, "loiter", self.v.p("NAV_ACC_RAD"))

    def start_mission(self) -> None:
        self.mission_finished = False
        self.v.say("Executing Mission")
        self.set_mission_item()

    def return_home(self) -> None:
        """RTL: climb (or stay) to the return altitude, fly home; landing follows in ``update``."""
        v = self.v
        z = min(v.s.pos[2], v.home_local[2] - min(v.p("RTL_RETURN_ALT"), max(v.alt_rel, 0.0)))
        here = (v.s.pos[0], v.s.pos[1], z)
        home = (v.home_local[0], v.home_local[1], z)
        self.set_triplet(here, home, home, "position", v.p("NAV_ACC_RAD"))
        self.landing = None
        self.takeoff = None

    # ---- mission items --------------------------------------------------------------------------
    def _run_non_position_items(self) -> bool:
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
                self.v.rtl()
                return False
            break
        return True

    def set_mission_item(self) -> None:
        """Set up the current item (processing non-position items at once)."""
        v = self.v
        self.pos_reached_t = None
        if not self._run_non_position_items():
            return
        if self.cur_seq >= len(self.items):
            self.mission_end()
            return
        it = self.items[self.cur_seq]
        c = it["command"]
        target = self.item_local(it)
        if v.landed and c != NAV_TAKEOFF:
            # PX4 inserts a vertical takeoff before the first item when on the ground
            alt = max(v.p("MIS_TAKEOFF_ALT"), -(target[2] - v.home_local[2]))
            self.begin_takeoff(alt, (v.s.pos[0], v.s.pos[1]), seq=None)
            return
        if c == NAV_TAKEOFF:
            if v.landed or v.alt_rel < -(target[2] - v.home_local[2]) - v.p("NAV_MC_ALT_RAD"):
                self.begin_takeoff(-(target[2] - v.home_local[2]), (target[0], target[1]), seq=self.cur_seq)
                return
        if c == NAV_LAND:
            self.begin_mission_land(target)
            return
        prev = self.trip.cur if self.trip.cur is not None else tuple(v.s.pos)
        nxt = target
        hold = float(it["param1"]) if c in HOLD_CMDS and math.isfinite(it["param1"]) else 0.0
        if c == NAV_WAYPOINT and hold <= 0.0 and it.get("autocontinue", 1):
            n_it = self.next_position_item(self.cur_seq)
            if n_it is not None:
                nxt = self.item_local(n_it)
                if n_it["command"] == NAV_LAND:
                    nxt = (nxt[0], nxt[1], target[2])
        kind = "loiter" if c == NAV_LOITER_UNLIM else "position"
        self.set_triplet(prev, target, nxt, kind, self.accept_radius(it))

    def item_done(self) -> None:
        self.v.emit("reached", self.cur_seq)
        self.cur_seq += 1
        if self.cur_seq < len(self.items):
            self.v.emit("current", self.cur_seq)

    def land_item_done(self) -> None:
        """Landed on a NAV_LAND item: it is reached and the mission is over."""
        if self.cur_seq < len(self.items) and self.items[self.cur_seq]["command"] == NAV_LAND:
            self.v.emit("reached", self.cur_seq)
            self.mission_finished = True

    def mission_end(self) -> None:
        self.mission_finished = True
        self.cur_seq = max(len(self.items) - 1, 0)
        self.v.emit("current", self.cur_seq)
        self.v.say("Mission finished, loitering")
        here = self.trip.cur if self.trip.cur is not None else tuple(self.v.s.pos)
        self.set_triplet(here, here, here, "loiter", self.v.p("NAV_ACC_RAD"))

    # ---- takeoff / landing work items -------------------------------------------------------------
    def begin_takeoff(self, alt_rel: float, xy, seq: int | None) -> None:
        v = self.v
        target = (xy[0], xy[1], v.home_local[2] - alt_rel)
        self.takeoff = TakeoffState(target=target, seq=seq, alt=alt_rel, t0=v.s.t, lifted=not v.landed)
        self.set_triplet(tuple(v.s.pos), target, target, "takeoff", v.p("NAV_ACC_RAD"))
        v.say(f"Climb to {alt_rel:.1f} meters above home" if alt_rel % 1 else f"Climb to {int(alt_rel):d} meters above home")

    def begin_mission_land(self, target: Point) -> None:
        v = self.v
        dxy = math.hypot(target[0] - v.s.pos[0], target[1] - v.s.pos[1])
        if dxy > v.p("NAV_ACC_RAD"):
            z = v.s.pos[2]
            dest = (target[0], target[1], z)
            self.set_triplet(tuple(v.s.pos), dest, dest, "position", v.p("NAV_ACC_RAD"))
            self.landing = LandState((target[0], target[1]), mission=True, stage=LandStage.APPROACH)
        else:
            self.begin_land((target[0], target[1]), mission=True)

    def begin_land(self, xy, mission: bool = False) -> None:
        v = self.v
        v.ground_z = v.landing_ground(xy)
        self.takeoff = None
        self.landing = LandState((float(xy[0]), float(xy[1])), mission=mission, vz=max(v.s.vel[2], 0.0))
        v.landed_state = LANDING
        v.emit("landed_state")
        self.set_triplet(tuple(v.s.pos), (xy[0], xy[1], v.s.pos[2]), None, "land", v.p("NAV_ACC_RAD"))

    @property
    def descending(self) -> bool:
        return self.landing is not None and self.landing.stage is LandStage.DESCEND

    # ---- acceptance (every cycle) ---------------------------------------------------------------
    def update(self) -> None:
        """Check whether the current item (or takeoff / land stage) is done."""
        v = self.v
        if not v.armed:
            return
        if self.takeoff is not None and not self._takeoff_done():
            return
        if self.landing is not None:
            self._approach_land_position()
            return
        if v.sub_mode == SUB_RTL and v.main_mode == MODE_AUTO:
            self._rtl_arrived()
            return
        if not (v.main_mode == MODE_AUTO and v.sub_mode == SUB_MISSION) or self.mission_finished:
            return
        self._accept_items(v.s.t)

    def _takeoff_done(self) -> bool:
        """False while the takeoff climbs; at its altitude hand over to the next stage (True:
        go on checking the item that follows in the same cycle)."""
        v, tk = self.v, self.takeoff
        alt_acc = v.p("NAV_MC_ALT_RAD")
        if 0 < tk.alt < alt_acc:
            alt_acc = tk.alt / 2.0
        if not (v.alt_rel > tk.alt - alt_acc and tk.lifted):
            return False
        self.takeoff = None
        if v.sub_mode == SUB_TAKEOFF:
            v.main_mode, v.sub_mode = MODE_AUTO, SUB_LOITER
            v.emit("mode")
            tgt = tk.target
            self.set_triplet(tgt, tgt, tgt, "loiter", v.p("NAV_ACC_RAD"))
            return False
        if tk.seq is None:
            self.set_mission_item()
            return False
        # PX4: the takeoff item is then flown as a waypoint at the takeoff point
        tgt = tk.target
        it = self.items[tk.seq]
        nxt_it = self.next_position_item(tk.seq)
        nxt = self.item_local(nxt_it) if nxt_it is not None else tgt
        self.set_triplet(tuple(v.s.pos), tgt, nxt, "position", self.accept_radius(it))
        return True

    def _horizontal_distance_to_target(self) -> float:
        dest, pos = self.trip.cur, self.v.s.pos
        return math.hypot(dest[0] - pos[0], dest[1] - pos[1])

    def _approach_land_position(self) -> None:
        ld = self.landing
        if ld.stage is LandStage.APPROACH and self._horizontal_distance_to_target() <= self.v.p("NAV_ACC_RAD"):
            self.begin_land(ld.xy, mission=True)

    def _rtl_arrived(self) -> None:
        v = self.v
        if self.trip.cur is not None and self._horizontal_distance_to_target() <= v.p("NAV_ACC_RAD"):
            v.say("RTL: land at home")
            self.begin_land((v.home_local[0], v.home_local[1]))

    def _accept_items(self, t: float) -> None:
        """Several items may be accepted in one cycle (a riser inside NAV_MC_ALT_RAD)."""
        v = self.v
        for _ in range(len(self.items) + 1):
            if self.cur_seq >= len(self.items):
                return
            it = self.items[self.cur_seq]
            if it["command"] not in (NAV_WAYPOINT, NAV_TAKEOFF, NAV_LOITER_TIME):
                return
            tgt = self.trip.cur
            if self.pos_reached_t is None:
                dxy = math.hypot(tgt[0] - v.s.pos[0], tgt[1] - v.s.pos[1])
                dz = abs(tgt[2] - v.s.pos[2])
                if dxy <= self.trip.accept and dz <= v.p("NAV_MC_ALT_RAD"):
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
                self.hold_here()
                return
            self.set_mission_item()
            if self.takeoff is not None or self.landing is not None or self.mission_finished:
                return
