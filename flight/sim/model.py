"""The built-in vehicle's multicopter: PX4-like navigator (mission mode), trajectory generator
and position control, stepped at a fixed ``dt`` of simulated time. No I/O here: the MAVLink
server (``flight.sim.server``) feeds it commands and reads its state, and the calibration
benchmark can run it directly.

What is modelled (each point was checked against the PX4 SITL recordings):

* navigator: takeoff item (accepted at takeoff altitude - ``NAV_MC_ALT_RAD``; then flown as a
  waypoint at the takeoff point, as PX4 does), ``DO_CHANGE_SPEED``, waypoints accepted in a
  horizontal circle (param2, else ``NAV_ACC_RAD``) with the altitude within ``NAV_MC_ALT_RAD``,
  several items accepted in one cycle (risers inside ``NAV_MC_ALT_RAD``), holds (param1; the
  reached message comes at the end of the hold), ``NAV_LAND``, ``NAV_LOITER_UNLIM``, "mission
  finished, loitering", land and RTL commands, landing at ``MPC_LAND_SPEED`` with crawl near
  the ground, land detection and auto-disarm (``COM_DISARM_LAND``), preflight auto-disarm;
* flight task: PX4 FlightTaskAuto's internal waypoints (target behind / previous in front /
  off track, relative to the acceptance radius; the off-track test is 3-D against the target
  altitude, as in the recorded PX4 build, so a riser or the climb after takeoff is flown
  vertically first) and the jerk-limited ``PositionSmoother``;
* takeoff as PX4's: spool-up, takeoff ramp, then a climb whose speed is limited by the
  distance left (fitted to the recordings: ``TAKEOFF_*`` constants below);
* position control with PX4's default gains and a short actuator lag; optional wind gusts and
  estimator-like noise (an Ornstein-Uhlenbeck acceleration disturbance per axis; level 1 is
  calibrated on the recordings' vehicle-vs-setpoint statistics, see ``Noise``).
"""
from __future__ import annotations

import math
import random
from dataclasses import dataclass, field

from flight.geo import GeoPoint, MapProjection
from flight.sim.params import ParamStore
from flight.sim.smoothing import PositionSmoother, max_speed_from_distance

# MAVLink commands / frames the navigator understands
NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TIME, NAV_RTL, NAV_LAND, NAV_TAKEOFF = 16, 17, 19, 20, 21, 22
DO_CHANGE_SPEED, DO_SET_HOME, DO_JUMP = 178, 179, 177
POSITION_CMDS = {NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TIME, NAV_LAND, NAV_TAKEOFF}
SUPPORTED_CMDS = POSITION_CMDS | {NAV_RTL, DO_CHANGE_SPEED, DO_SET_HOME}
GLOBAL_FRAMES = {0, 3, 5, 6}
RELATIVE_FRAMES = {3, 6}

# Takeoff, fitted to the four recordings (arm -> takeoff accepted in 7.3-8.2 s): the vehicle
# leaves the ground after spool-up + ramp, accelerates at TAKEOFF_ACCEL and brakes towards
# the takeoff altitude as if its vertical acceleration were TAKEOFF_BRAKE_FACTOR * the ramp's.
TAKEOFF_ACCEL = 0.6
TAKEOFF_CLIMB_FACTOR = 0.4     # climb speed during takeoff = this * MPC_TKO_SPEED
TAKEOFF_BRAKE_FACTOR = 0.5
TAKEOFF_LIFT_HEIGHT = 0.2      # metres gained during the ramp (ground effect, thrust ramp)
# Land detector: touchdown to "Landing detected" took ~3.4 s in the recordings.
LAND_DETECT_S = 3.4
LAND_CRAWL_ALT = 1.0
LAND_CRAWL_SPEED = 0.35
ACTUATOR_TAU = 0.05
# The SIH vehicle follows PX4's setpoint about 0.2-0.25 s late (0.3 m behind at 1.3 m/s in
# zigzag_1p5); this lag is what makes PX4's trajectory generator stretch its time
# (MPC_XY_ERR_MAX) and cut corners more than its setpoint. Fitted on corner_5p0_stock and
# dense_curve_2p0 (the flights whose timing is not dominated by noise, see
# ``flight.sim.calibration``): 0.25 s.
TRACKING_DELAY_S = 0.25
G = 9.80665

# PX4 custom modes (main, sub)
MODE_MANUAL, MODE_POSCTL, MODE_AUTO = 1, 3, 4
SUB_READY, SUB_TAKEOFF, SUB_LOITER, SUB_MISSION, SUB_RTL, SUB_LAND = 1, 2, 3, 4, 5, 6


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
class Event:
    kind: str                    # statustext | reached | current | landed | armed | mode | home
    value: object = None
    severity: int = 6


@dataclass
class Noise:
    """Disturbance model: ``level`` 1.0 is SIH-like, 0 is off.

    An Ornstein-Uhlenbeck acceleration disturbance per axis (standard deviation ``sigma_*``,
    correlation time ``tau_*``), scaled by ``level``. Level 1 is calibrated on what the PX4 SIH
    recordings show for the vehicle (EKF position) against PX4's own setpoint, waypoint legs
    (16 seeds per flight, offline; PX4 figures in brackets):

    * horizontal RMS 0.32-0.33 m (0.31-0.43), per axis 0.22-0.24 m (0.22-0.31), max 0.63-0.78 m
      (0.75-1.05); error correlation time 2.8-3.2 s (2.6-3.4 s) in the slow flights;
    * vertical RMS 0.14-0.16 m (0.14-0.16), max 0.26-0.38 m (0.29-0.41); correlation time
      3.8-4.4 s (3.0-6.0 s);
    * deviation from the planned path (3-D RMS / max): stairs_1p0 0.30 / 0.74 m (0.29 / 0.68),
      zigzag_1p5 0.38 / 1.30 m (0.37 / 1.02; median max 0.88 m: seed 10 of 16 misses a 0.3 m
      circle and makes a 6.4 m excursion, as PX4 did, 5.1 m, in zigzag_1p5_repeat);
    * a 1 m/s corridor flight (scene 1, default profile, 8 seeds): 3-D cross-track RMS 0.29 m,
      max 0.70 m (worst 0.93 m), like stairs_1p0's 0.29 / 0.68 m (before: 0.32 / 0.82, worst
      1.11 m).

    The slow wander (seconds, not a fast jitter) is what PX4's 0.3 m acceptance circles and its
    3-D off-track re-planning react to; it sets the mission durations of zigzag_1p5 and
    stairs_1p0 (see ``flight.sim.calibration``). Before this calibration level 1 was
    ``tau_s`` 2, ``sigma_xy`` 0.55, ``sigma_z`` 0.8 (correlation 2.2-2.6 s, stairs deviation
    0.33 / 0.84 m).
    """

    level: float = 0.0
    seed: int = 0
    wind_ne: tuple[float, float] = (0.0, 0.0)   # steady wind push, m/s^2 equivalent
    tau_s: float = 3.0                          # horizontal correlation time
    sigma_xy: float = 0.47                      # m/s^2 at level 1
    sigma_z: float = 0.7
    tau_z_s: float | None = 5.0                 # vertical correlation time (None: tau_s)


@dataclass
class VehicleState:
    t: float = 0.0
    pos: list = field(default_factory=lambda: [0.0, 0.0, 0.0])
    vel: list = field(default_factory=lambda: [0.0, 0.0, 0.0])
    acc: list = field(default_factory=lambda: [0.0, 0.0, 0.0])
    yaw: float = 0.0


class Multicopter:
    """One vehicle: call ``step()`` every ``dt`` simulated seconds."""

    def __init__(self, home: GeoPoint, params: ParamStore | None = None, dt: float = 0.02, noise: Noise | None = None):
        self.params = params or ParamStore()
        self.home = home
        self.origin = home
        self.proj = MapProjection(home.lat, home.lon)
        self.dt = float(dt)
        self.noise = noise or Noise()
        self._rng = random.Random(self.noise.seed)
        self._dist = [0.0, 0.0, 0.0]
        self.s = VehicleState()
        self.home_local = (0.0, 0.0, 0.0)
        self.armed = False
        self.landed = True
        self.landed_state = 1     # MAV_LANDED_STATE_ON_GROUND
        self.main_mode, self.sub_mode = MODE_AUTO, SUB_LOITER
        self.items: list[dict] = []
        self.cur_seq = 0
        self.seq_reached = -1
        self.mission_finished = False
        self.events: list[Event] = []
        self.trip = Triplet()
        self.smoother = PositionSmoother()
        self.sp_pos = [0.0, 0.0, 0.0]
        self.sp_vel = [0.0, 0.0, 0.0]
        self.sp_acc = [0.0, 0.0, 0.0]
        self._z_pos_ctrl = True
        self.cruise = None
        self._arm_t = None
        self._takeoff = None          # dict while a vertical takeoff work item runs
        self._pos_reached_t = None    # time the current item's position was reached (hold timer)
        self._land = None             # dict while landing
        self._touchdown_t = None
        self._landed_t = None
        self._internal = None         # (prev, target, next) of the flight task
        self._ft_state = None
        self._ft_version = -1
        self._in_air_reported = False
        self.takeoff_detected = False
        self._sp_hist: list = []      # recent setpoints: the vehicle follows them TRACKING_DELAY_S late
        self.ground_z = 0.0           # local NED down of the ground under the vehicle while landing / landed

    # ---- helpers ------------------------------------------------------------------------------
    def p(self, name: str) -> float:
        return float(self.params[name])

    def emit(self, kind: str, value=None, severity: int = 6) -> None:
        self.events.append(Event(kind, value, severity))

    def say(self, text: str, severity: int = 6) -> None:
        self.emit("statustext", text, severity)

    @property
    def alt_rel(self) -> float:
        return -(self.s.pos[2] - self.home_local[2])

    def item_local(self, it: dict) -> tuple[float, float, float]:
        """Local NED of a position item (x/y 0/0 or NaN: here; frame 3/6 heights above home)."""
        frame = it["frame"]
        if frame in (5, 6):
            lat, lon = it["x"] * 1e-7, it["y"] * 1e-7
        else:
            lat, lon = float(it["x"]), float(it["y"])
        if (it["x"] == 0 and it["y"] == 0) or not (math.isfinite(lat) and math.isfinite(lon)):
            n, e = self.s.pos[0], self.s.pos[1]
        else:
            n, e = self.proj.project(lat, lon)
            n, e = float(n), float(e)
        z = float(it["z"])
        if frame in RELATIVE_FRAMES:
            d = self.home_local[2] - z
        else:
            d = -(z - self.origin.alt)
        return (n, e, d)

    def accept_radius(self, it: dict) -> float:
        r = float(it.get("param2", 0.0)) if it["command"] == NAV_WAYPOINT else 0.0
        return r if math.isfinite(r) and r > 1e-6 else self.p("NAV_ACC_RAD")

    def global_position(self) -> tuple[float, float, float]:
        lat, lon = self.proj.reproject(self.s.pos[0], self.s.pos[1])
        return float(lat), float(lon), self.origin.alt - self.s.pos[2]

    # ---- mission management ----------------------------------------------------------------
    def set_mission(self, items: list[dict]) -> None:
        self.items = [dict(it) for it in items]
        self.cur_seq = 0
        self.seq_reached = -1
        self.mission_finished = False
        self.emit("current", 0)
        if self.main_mode == MODE_AUTO and self.sub_mode == SUB_MISSION and not self.landed:
            self._set_mission_item()

    def set_current(self, seq: int) -> bool:
        if not 0 <= seq < len(self.items):
            return False
        self.cur_seq = seq
        self.mission_finished = False
        self.emit("current", seq)
        if self.sub_mode == SUB_MISSION and self.main_mode == MODE_AUTO and self.armed:
            self._set_mission_item()
        return True

    # ---- commands -----------------------------------------------------------------------------
    def arm(self) -> tuple[bool, str]:
        if self.armed:
            return True, ""
        if not self.landed:
            return False, "Arming denied: vehicle is in the air"
        self.armed = True
        self._arm_t = self.s.t
        self.takeoff_detected = False
        # PX4 sets home again at arming
        self.home_local = (self.s.pos[0], self.s.pos[1], self.s.pos[2])
        self.ground_z = self.s.pos[2]
        lat, lon, alt = self.global_position()
        self.home = GeoPoint(lat, lon, alt)
        self.emit("home")
        self.emit("armed", True)
        self.say("Armed by external command")
        if self.sub_mode == SUB_MISSION and self.main_mode == MODE_AUTO:
            self._start_mission()
        return True, ""

    def disarm(self, force: bool = False) -> tuple[bool, str]:
        if not self.armed:
            return True, ""
        if not self.landed and not force:
            return False, "Disarming denied: not landed"
        self._disarm("Disarmed by external command")
        return True, ""

    def _disarm(self, text: str) -> None:
        self.armed = False
        self._takeoff = None
        self._land = None
        self.trip = Triplet(kind="idle")
        self.emit("armed", False)
        self.say(text)
        self.main_mode, self.sub_mode = MODE_AUTO, SUB_LOITER
        self.emit("mode")
        for i in range(3):
            self.s.vel[i] = self.s.acc[i] = 0.0

    def set_mode(self, main: int, sub: int) -> bool:
        if main == MODE_AUTO and sub == SUB_MISSION:
            if self.main_mode == MODE_AUTO and self.sub_mode == SUB_MISSION:
                return True          # already flying it (a retransmitted command must not restart the item)
            if not self.items:
                self.say("Mission rejected: no mission", 4)
                return False
            self.main_mode, self.sub_mode = main, sub
            self.emit("mode")
            if self.armed:
                self._start_mission()
            return True
        if main == MODE_AUTO and sub == SUB_LOITER:
            self.main_mode, self.sub_mode = main, sub
            self.emit("mode")
            if not self.landed:
                self._hold_here()
            return True
        if main == MODE_AUTO and sub == SUB_LAND:
            return self.land()
        if main == MODE_AUTO and sub == SUB_RTL:
            return self.rtl()
        if main == MODE_AUTO and sub == SUB_TAKEOFF:
            return self.takeoff(None)
        if main in (MODE_POSCTL, 2):  # position / altitude: hold where we are
            self.main_mode, self.sub_mode = main, 0
            self.emit("mode")
            if not self.landed:
                self._hold_here()
            return True
        return False

    def start_mission(self, first: int | None = None) -> bool:
        if first is not None and 0 <= first < len(self.items):
            self.cur_seq = first
        return self.set_mode(MODE_AUTO, SUB_MISSION)

    def takeoff(self, alt_rel: float | None) -> bool:
        if not self.armed:
            return False
        a = float(alt_rel) if alt_rel is not None and math.isfinite(alt_rel) else self.p("MIS_TAKEOFF_ALT")
        self.main_mode, self.sub_mode = MODE_AUTO, SUB_TAKEOFF
        self.emit("mode")
        self._begin_takeoff(a, (self.s.pos[0], self.s.pos[1]), seq=None)
        return True

    def land(self) -> bool:
        if not self.armed:
            return False
        self.main_mode, self.sub_mode = MODE_AUTO, SUB_LAND
        self.emit("mode")
        self.say("Landing at current position")
        self._begin_land((self.s.pos[0], self.s.pos[1]))
        return True

    def rtl(self) -> bool:
        if not self.armed or self.landed:
            return False
        self.main_mode, self.sub_mode = MODE_AUTO, SUB_RTL
        self.emit("mode")
        self.say("RTL: start return at %d m above home" % round(max(self.alt_rel, 0.0)))
        z = min(self.s.pos[2], self.home_local[2] - min(self.p("RTL_RETURN_ALT"), max(self.alt_rel, 0.0)))
        here = (self.s.pos[0], self.s.pos[1], z)
        home = (self.home_local[0], self.home_local[1], z)
        self._rtl_stage = "return"
        self._set_triplet(here, home, home, "position", self.p("NAV_ACC_RAD"))
        self._land = None
        self._takeoff = None
        return True

    # ---- navigator ----------------------------------------------------------------------------
    def _set_triplet(self, prev, cur, nxt, kind, accept) -> None:
        self.trip = Triplet(prev, cur, nxt, kind, accept, self.trip.version + 1)

    def _hold_here(self) -> None:
        here = (self.sp_pos[0], self.sp_pos[1], self.sp_pos[2])
        self._takeoff = None
        self._land = None
        self._set_triplet(here, here, here, "loiter", self.p("NAV_ACC_RAD"))

    def _start_mission(self) -> None:
        self.mission_finished = False
        self.say("Executing Mission")
        self._set_mission_item()

    def _next_position_item(self, after: int):
        for j in range(after + 1, len(self.items)):
            if self.items[j]["command"] in POSITION_CMDS:
                return self.items[j]
            if self.items[j]["command"] == NAV_RTL:
                return None
        return None

    def _set_mission_item(self) -> None:
        """Set up the current item (processing non-position items at once)."""
        self._pos_reached_t = None
        while self.cur_seq < len(self.items):
            it = self.items[self.cur_seq]
            c = it["command"]
            if c == DO_CHANGE_SPEED:
                if it["param2"] > 0:
                    self.cruise = float(it["param2"])
                self._item_done()
                continue
            if c == DO_SET_HOME:
                self._item_done()
                continue
            if c == NAV_RTL:
                self.rtl()
                return
            break
        if self.cur_seq >= len(self.items):
            self._mission_end()
            return
        it = self.items[self.cur_seq]
        c = it["command"]
        target = self.item_local(it)
        if self.landed and c != NAV_TAKEOFF:
            # PX4 inserts a vertical takeoff before the first item when on the ground
            alt = max(self.p("MIS_TAKEOFF_ALT"), -(target[2] - self.home_local[2]))
            self._begin_takeoff(alt, (self.s.pos[0], self.s.pos[1]), seq=None, then_item=True)
            return
        if c == NAV_TAKEOFF:
            if self.landed or self.alt_rel < -(target[2] - self.home_local[2]) - self.p("NAV_MC_ALT_RAD"):
                self._begin_takeoff(-(target[2] - self.home_local[2]), (target[0], target[1]), seq=self.cur_seq)
                return
        if c == NAV_LAND:
            self._begin_mission_land(target)
            return
        prev = self.trip.cur if self.trip.cur is not None else tuple(self.s.pos)
        nxt = target
        hold = float(it["param1"]) if c in (NAV_WAYPOINT, NAV_LOITER_TIME) and math.isfinite(it["param1"]) else 0.0
        if c == NAV_WAYPOINT and hold <= 0.0 and it.get("autocontinue", 1):
            n_it = self._next_position_item(self.cur_seq)
            if n_it is not None:
                nxt = self.item_local(n_it)
                if n_it["command"] == NAV_LAND:
                    nxt = (nxt[0], nxt[1], target[2])
        kind = "loiter" if c == NAV_LOITER_UNLIM else "position"
        self._set_triplet(prev, target, nxt, kind, self.accept_radius(it))

    def _item_done(self) -> None:
        self.seq_reached = self.cur_seq
        self.emit("reached", self.cur_seq)
        self.cur_seq += 1
        if self.cur_seq < len(self.items):
            self.emit("current", self.cur_seq)

    def _mission_end(self) -> None:
        self.mission_finished = True
        self.cur_seq = max(len(self.items) - 1, 0)
        self.emit("current", self.cur_seq)
        self.say("Mission finished, loitering")
        here = self.trip.cur if self.trip.cur is not None else tuple(self.s.pos)
        self._set_triplet(here, here, here, "loiter", self.p("NAV_ACC_RAD"))

    def _begin_takeoff(self, alt_rel: float, xy, seq, then_item: bool = False) -> None:
        target = (xy[0], xy[1], self.home_local[2] - alt_rel)
        self._takeoff = {"target": target, "seq": seq, "then_item": then_item, "alt": alt_rel,
                         "t0": self.s.t, "vz": 0.0, "lifted": not self.landed}
        self._set_triplet(tuple(self.s.pos), target, target, "takeoff", self.p("NAV_ACC_RAD"))
        self.say("Climb to %.1f meters above home" % alt_rel if alt_rel % 1 else "Climb to %d meters above home" % alt_rel)

    def _begin_mission_land(self, target) -> None:
        dxy = math.hypot(target[0] - self.s.pos[0], target[1] - self.s.pos[1])
        if dxy > self.p("NAV_ACC_RAD"):
            z = self.s.pos[2]
            dest = (target[0], target[1], z)
            self._set_triplet(tuple(self.s.pos), dest, dest, "position", self.p("NAV_ACC_RAD"))
            self._land = {"pending": (target[0], target[1]), "mission": True}
        else:
            self._begin_land((target[0], target[1]), mission=True)

    def landing_ground(self, xy) -> float:
        """Local NED down of the ground where the vehicle lands: like PX4 SIH, the vehicle has no
        terrain, its ground is a flat plane at the home altitude everywhere (a NAV_LAND item's
        altitude is ignored, as PX4 lands on its land detector)."""
        return self.home_local[2]

    def _begin_land(self, xy, mission: bool = False) -> None:
        self.ground_z = self.landing_ground(xy)
        self._takeoff = None
        self._land = {"xy": (float(xy[0]), float(xy[1])), "mission": mission, "vz": max(self.s.vel[2], 0.0)}
        self.landed_state = 4
        self.emit("landed_state")
        self._set_triplet(tuple(self.s.pos), (xy[0], xy[1], self.s.pos[2]), None, "land", self.p("NAV_ACC_RAD"))

    def _nav_update(self) -> None:
        """Check whether the current item (or takeoff / land stage) is done."""
        if not self.armed:
            return
        t = self.s.t
        if self._takeoff is not None:
            tk = self._takeoff
            alt_acc = self.p("NAV_MC_ALT_RAD")
            if 0 < tk["alt"] < alt_acc:
                alt_acc = tk["alt"] / 2.0
            if self.alt_rel > tk["alt"] - alt_acc and tk["lifted"]:
                self._takeoff = None
                if self.sub_mode == SUB_TAKEOFF:
                    self.main_mode, self.sub_mode = MODE_AUTO, SUB_LOITER
                    self.emit("mode")
                    tgt = tk["target"]
                    self._set_triplet(tgt, tgt, tgt, "loiter", self.p("NAV_ACC_RAD"))
                    return
                if tk["seq"] is not None:
                    # PX4: the takeoff item is then flown as a waypoint at the takeoff point
                    tgt = tk["target"]
                    it = self.items[tk["seq"]]
                    nxt_it = self._next_position_item(tk["seq"])
                    nxt = self.item_local(nxt_it) if nxt_it is not None else tgt
                    self._set_triplet(tuple(self.s.pos), tgt, nxt, "position", self.accept_radius(it))
                else:
                    self._set_mission_item()
                    return
            else:
                return
        if self._land is not None:
            if "pending" in self._land:
                dest = self.trip.cur
                if math.hypot(dest[0] - self.s.pos[0], dest[1] - self.s.pos[1]) <= self.p("NAV_ACC_RAD"):
                    self._begin_land(self._land["pending"], mission=True)
            return
        if self.sub_mode == SUB_RTL and self.main_mode == MODE_AUTO:
            dest = self.trip.cur
            if dest is not None and math.hypot(dest[0] - self.s.pos[0], dest[1] - self.s.pos[1]) <= self.p("NAV_ACC_RAD"):
                self.say("RTL: land at home")
                self._begin_land((self.home_local[0], self.home_local[1]))
            return
        if not (self.main_mode == MODE_AUTO and self.sub_mode == SUB_MISSION) or self.mission_finished:
            return
        # several items may be accepted in one cycle (a riser inside NAV_MC_ALT_RAD)
        for _ in range(len(self.items) + 1):
            if self.cur_seq >= len(self.items):
                return
            it = self.items[self.cur_seq]
            if it["command"] not in (NAV_WAYPOINT, NAV_TAKEOFF, NAV_LOITER_TIME):
                return
            tgt = self.trip.cur
            if self._pos_reached_t is None:
                dxy = math.hypot(tgt[0] - self.s.pos[0], tgt[1] - self.s.pos[1])
                dz = abs(tgt[2] - self.s.pos[2])
                if dxy <= self.trip.accept and dz <= self.p("NAV_MC_ALT_RAD"):
                    self._pos_reached_t = t
                else:
                    return
            hold = float(it["param1"]) if it["command"] in (NAV_WAYPOINT, NAV_LOITER_TIME) else 0.0
            if not math.isfinite(hold):
                hold = 0.0
            if t - self._pos_reached_t + 1e-9 < hold:
                return
            self._item_done()
            if not it.get("autocontinue", 1):
                self._hold_here()
                return
            self._set_mission_item()
            if self._takeoff is not None or self._land is not None or self.mission_finished:
                return

    # ---- flight task --------------------------------------------------------------------------
    def _flight_task_waypoints(self):
        """FlightTaskAuto's internal waypoints (prev, target, next) from the triplet."""
        tr = self.trip
        pos = self.s.pos
        prev, tgt, nxt = tr.prev, tr.cur, tr.next if tr.next is not None else tr.cur
        ux, uy = tgt[0] - prev[0], tgt[1] - prev[1]
        n = math.hypot(ux, uy)
        state = "none"
        closest = None
        if n > 1e-6:
            ux, uy = ux / n, uy / n
            ptx, pty = tgt[0] - pos[0], tgt[1] - pos[1]
            ppx, ppy = pos[0] - prev[0], pos[1] - prev[1]
            s = ppx * ux + ppy * uy
            closest = (prev[0] + ux * s, prev[1] + uy * s, tgt[2])
            if ux * ptx + uy * pty < 0.0:
                state = "target_behind"
            elif s < 0.0 and math.hypot(ppx, ppy) > tr.accept:
                state = "previous_infront"
            elif math.hypot(pos[0] - closest[0], pos[1] - closest[1], pos[2] - closest[2]) > tr.accept:
                # 3-D, against the point on the track at the *target altitude* (``_closest_pt`` has
                # z = target z). For a while PX4 main carried
                # ``(_position - _closest_pt).longerThan(_target_acceptance_radius)`` in
                # FlightTaskAuto::_getCurrentState() instead of the 2-D
                # ``Vector2f(_position - _closest_pt)`` (listed as a regression: 33be5d8356, fixed
                # in 2c62caeb7d; that PX4 revision itself was not read here). The recorded build
                # (5b6e441, 2025-02) behaves so: at every stairs_1p0 riser and after every takeoff
                # the setpoint climbs on the spot (0.02-0.08 m/s horizontally) until
                # hypot(cross-track, altitude error) drops below the acceptance radius, then flies
                # the leg (offtrack re-plans every cycle, target = that point on the track).
                state = "offtrack"
        if tr.version != self._ft_version or state != self._ft_state or state == "offtrack" or self._internal is None:
            here = (pos[0], pos[1], pos[2])
            if state == "target_behind":
                self._internal = (here, tgt, nxt)
            elif state == "previous_infront":
                self._internal = (here, prev, tgt)
            elif state == "offtrack":
                self._internal = (here, closest, tgt)
            else:
                self._internal = (prev, tgt, nxt)
            self._ft_state = state
            self._ft_version = tr.version
        return self._internal

    def _limits(self, up: bool) -> None:
        p = self.p
        cruise = self.cruise if self.cruise else p("MPC_XY_CRUISE")
        cruise = min(cruise, p("MPC_XY_VEL_MAX"))
        sm = self.smoother
        sm.cruise_speed = cruise
        sm.vertical_accept = p("NAV_MC_ALT_RAD")
        sm.traj_p = p("MPC_XY_TRAJ_P")
        sm.max_err = p("MPC_XY_ERR_MAX")
        sm.accept_radius = self.trip.accept
        if up:
            sm.set_limits(p("MPC_ACC_HOR"), p("MPC_XY_VEL_MAX"), p("MPC_JERK_AUTO"), p("MPC_ACC_UP_MAX"), p("MPC_Z_V_AUTO_UP"))
        else:
            sm.set_limits(p("MPC_ACC_HOR"), p("MPC_XY_VEL_MAX"), p("MPC_JERK_AUTO"), p("MPC_ACC_DOWN_MAX"), p("MPC_Z_V_AUTO_DN"))

    def _glue_smoother(self) -> None:
        self.smoother.reset(self.s.acc, self.s.vel, self.s.pos)

    def _setpoints(self) -> None:
        dt = self.dt
        kind = self.trip.kind
        s = self.s
        self._z_pos_ctrl = True
        if not self.armed or kind == "idle":
            self.sp_pos, self.sp_vel, self.sp_acc = list(s.pos), [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
            self._glue_smoother()
            return
        if self._takeoff is not None and self.trip.kind == "takeoff":
            self._takeoff_setpoints()
            return
        if kind == "land":
            self._land_setpoints()
            return
        wps = self._flight_task_waypoints()
        self._limits(up=self.smoother.velocity[2] < 0.0 or wps[1][2] < self.smoother.position[2])
        self.smoother.step(s.pos, wps, dt)
        self.sp_pos = list(self.smoother.position)
        self.sp_vel = list(self.smoother.velocity)
        self.sp_acc = list(self.smoother.acceleration)

    def _takeoff_setpoints(self) -> None:
        p, s, tk = self.p, self.s, self._takeoff
        tgt = tk["target"]
        since = s.t - tk["t0"]
        wait = p("MPC_SPOOLUP_TIME") + p("MPC_TKO_RAMP_T") if not tk["lifted"] else 0.0
        if self._arm_t is not None and not tk["lifted"]:
            wait -= min(s.t - self._arm_t - since, p("MPC_SPOOLUP_TIME"))
        ramp_t = max(p("MPC_TKO_RAMP_T"), 0.1)
        if since < wait:
            # spool-up and thrust ramp: the vehicle lifts only a little
            frac = max(0.0, (since - p("MPC_SPOOLUP_TIME") * 0.5) / max(wait, 1e-3))
            z = self.home_local[2] - TAKEOFF_LIFT_HEIGHT * min(frac, 1.0) ** 2
            self.sp_pos = [tgt[0], tgt[1], z]
            self.sp_vel, self.sp_acc = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
            self._glue_smoother()
            return
        if not tk["lifted"]:
            tk["lifted"] = True
            self.takeoff_detected = True
            self.landed = False
            self.landed_state = 3
            self.emit("landed_state")
            self.say("Takeoff detected")
        remaining = max(s.pos[2] - tgt[2], 0.0)
        brake = max_speed_from_distance(p("MPC_JERK_AUTO"), TAKEOFF_BRAKE_FACTOR * p("MPC_TKO_SPEED") / ramp_t, remaining, 0.0)
        vmax = min(TAKEOFF_CLIMB_FACTOR * p("MPC_TKO_SPEED"), brake)
        vz_up = min(tk["vz"] + TAKEOFF_ACCEL * self.dt, vmax)
        tk["vz"] = vz_up
        self.sp_vel = [0.0, 0.0, -vz_up]
        self.sp_acc = [0.0, 0.0, 0.0]
        self.sp_pos = [tgt[0], tgt[1], s.pos[2] - vz_up * self.dt]
        # the trajectory generator follows the vehicle during takeoff (PX4: forceSetPosition)
        self.smoother.reset([0.0, 0.0, 0.0], [0.0, 0.0, -vz_up], [tgt[0], tgt[1], s.pos[2]])
        self.smoother.ax[0].reset(0.0, 0.0, s.pos[0])
        self.smoother.ax[1].reset(0.0, 0.0, s.pos[1])
        self.sp_pos[0], self.sp_pos[1] = tgt[0], tgt[1]

    def _land_setpoints(self) -> None:
        p, s, ld = self.p, self.s, self._land
        h = self.ground_z - s.pos[2]
        if h > p("MPC_LAND_ALT1"):
            v = p("MPC_Z_VEL_MAX_DN")
        elif h > p("MPC_LAND_ALT2"):
            f = (h - p("MPC_LAND_ALT2")) / max(p("MPC_LAND_ALT1") - p("MPC_LAND_ALT2"), 1e-3)
            v = p("MPC_LAND_SPEED") + f * (p("MPC_Z_VEL_MAX_DN") - p("MPC_LAND_SPEED"))
        elif h > LAND_CRAWL_ALT:
            v = p("MPC_LAND_SPEED")
        else:
            v = min(LAND_CRAWL_SPEED, p("MPC_LAND_SPEED"))
        if self._touchdown_t is not None:
            v = 0.3
        dv = max(min(v - ld["vz"], p("MPC_ACC_DOWN_MAX") * self.dt * 0.5), -p("MPC_ACC_DOWN_MAX") * self.dt * 0.5)
        ld["vz"] += dv
        # horizontal: brake to the land position with the trajectory generator
        xy = ld["xy"]
        here = (xy[0], xy[1], s.pos[2])
        self._limits(up=False)
        self.smoother.accept_radius = p("NAV_ACC_RAD")
        self.smoother.ax[2].reset(0.0, ld["vz"], s.pos[2])
        self.smoother.step(s.pos, (here, here, here), self.dt, velocity_override=None)
        self.sp_pos = [self.smoother.position[0], self.smoother.position[1], s.pos[2]]
        self.sp_vel = [self.smoother.velocity[0], self.smoother.velocity[1], ld["vz"]]
        self.sp_acc = [self.smoother.acceleration[0], self.smoother.acceleration[1], 0.0]
        self._z_pos_ctrl = False

    # ---- control + physics --------------------------------------------------------------------
    def _physics(self) -> None:
        p, s, dt = self.p, self.s, self.dt
        if not self.armed or (self.landed and not (self._takeoff is not None and self._takeoff["lifted"])):
            if self.armed and self._takeoff is not None:
                # ramp: rise a little towards the setpoint, no horizontal motion
                s.pos[2] += (self.sp_pos[2] - s.pos[2]) * min(dt / 0.3, 1.0)
            for i in range(3):
                s.vel[i] = 0.0
                s.acc[i] = 0.0
            self._sp_hist.clear()
            return
        n_delay = int(round(TRACKING_DELAY_S / dt))
        self._sp_hist.append((list(self.sp_pos), list(self.sp_vel), list(self.sp_acc), self._z_pos_ctrl))
        if len(self._sp_hist) > n_delay + 1:
            del self._sp_hist[: len(self._sp_hist) - n_delay - 1]
        sp_pos, sp_vel, sp_acc, z_pos_ctrl = self._sp_hist[0]
        kp = (p("MPC_XY_P"), p("MPC_XY_P"), p("MPC_Z_P"))
        kv = (p("MPC_XY_VEL_P_ACC"), p("MPC_XY_VEL_P_ACC"), p("MPC_Z_VEL_P_ACC"))
        a_cmd = [0.0, 0.0, 0.0]
        for i in range(3):
            v_cmd = sp_vel[i]
            if i < 2 or z_pos_ctrl:
                v_cmd += kp[i] * (sp_pos[i] - s.pos[i])
            a_cmd[i] = sp_acc[i] + kv[i] * (v_cmd - s.vel[i])
        h = math.hypot(a_cmd[0], a_cmd[1])
        amax = G * math.tan(math.radians(45.0))
        if h > amax:
            a_cmd[0] *= amax / h
            a_cmd[1] *= amax / h
        lvl = self.noise.level
        if lvl > 0.0:
            nz = self.noise
            sig = (nz.sigma_xy * lvl, nz.sigma_xy * lvl, nz.sigma_z * lvl)
            taus = (nz.tau_s, nz.tau_s, nz.tau_z_s if nz.tau_z_s else nz.tau_s)
            for i in range(3):
                a = math.exp(-dt / taus[i])
                self._dist[i] = a * self._dist[i] + math.sqrt(1.0 - a * a) * sig[i] * self._rng.gauss(0.0, 1.0)
        k = min(dt / ACTUATOR_TAU, 1.0)  # first-order lag of the achieved acceleration
        wind = (self.noise.wind_ne[0], self.noise.wind_ne[1], 0.0)
        for i in range(3):
            s.acc[i] += (a_cmd[i] - s.acc[i]) * k
            acc = s.acc[i] + self._dist[i] + wind[i]
            s.vel[i] += acc * dt
            s.pos[i] += s.vel[i] * dt
        ground = self.ground_z
        if s.pos[2] > ground:    # the flat ground stops a descent below home altitude (SIH's ground)
            s.pos[2] = ground
            if s.vel[2] > 0:
                s.vel[2] = 0.0
            s.vel[0] *= 0.5
            s.vel[1] *= 0.5
        # heading (MPC_YAW_MODE 0: towards the target), rate-limited
        tgt = self.trip.cur
        if tgt is not None and self.trip.kind in ("position",) and int(self.p("MPC_YAW_MODE")) in (0, 4):
            dx, dy = tgt[0] - s.pos[0], tgt[1] - s.pos[1]
            if math.hypot(dx, dy) > self.trip.accept:
                want = math.atan2(dy, dx)
                err = (want - s.yaw + math.pi) % (2 * math.pi) - math.pi
                m = math.radians(self.p("MPC_YAWRAUTO_MAX")) * dt
                s.yaw = (s.yaw + max(-m, min(m, err)) + math.pi) % (2 * math.pi) - math.pi

    def _land_detector(self) -> None:
        if not self.armed:
            return
        s = self.s
        on_ground = s.pos[2] >= self.ground_z - 0.02
        if self._land is not None and "pending" not in self._land:
            if on_ground and self._touchdown_t is None:
                self._touchdown_t = s.t
            if self._touchdown_t is not None and self._landed_t is None and s.t - self._touchdown_t >= LAND_DETECT_S:
                self._landed_t = s.t
                self.landed = True
                self.landed_state = 1
                self.emit("landed_state")
                self.say("Landing detected")
                if self._land.get("mission"):
                    self._item_done_land()
            if self._landed_t is not None and s.t - self._landed_t >= self.p("COM_DISARM_LAND") > 0:
                self._touchdown_t = self._landed_t = None
                self._disarm("Disarmed by landing")
        elif self._takeoff is None and self.landed and self._arm_t is not None:
            if self.p("COM_DISARM_PRFLT") > 0 and s.t - self._arm_t > self.p("COM_DISARM_PRFLT"):
                self._disarm("Disarmed by auto preflight disarming")

    def _item_done_land(self) -> None:
        if self.cur_seq < len(self.items) and self.items[self.cur_seq]["command"] == NAV_LAND:
            self.seq_reached = self.cur_seq
            self.emit("reached", self.cur_seq)
            self.mission_finished = True

    def step(self) -> None:
        """Advance one ``dt``: navigator, setpoints, control and physics, land detector."""
        self._nav_update()
        self._setpoints()
        self._physics()
        self._land_detector()
        if self.armed and not self.landed and self.landed_state == 3 and self.alt_rel > 0.5 and self._takeoff is None:
            self.landed_state = 2
            self.emit("landed_state")
        self.s.t += self.dt
