"""The built-in vehicle's multicopter: PX4-like navigator (mission mode), flight task and
position control, stepped at a fixed ``dt`` of simulated time. No I/O here: the MAVLink
server (``flight.sim.server``) feeds it commands and reads its state, and the calibration
benchmark can run it directly.

``Multicopter`` is the vehicle (commander: arming, modes, commands; shared state) and runs one
cycle in PX4's order, each part in its own module (every point was checked against the PX4
SITL recordings):

* ``flight.sim.navigator``: mission items, acceptance (horizontal circle of param2, else
  ``NAV_ACC_RAD``, altitude within ``NAV_MC_ALT_RAD``, several items in one cycle), holds
  (param1; the reached message comes at the end of the hold), ``DO_CHANGE_SPEED``, the takeoff
  item (accepted at takeoff altitude - ``NAV_MC_ALT_RAD``, then flown as a waypoint at the
  takeoff point, as PX4 does), ``NAV_LAND``, ``NAV_LOITER_UNLIM``, "mission finished,
  loitering", land and RTL;
* ``flight.sim.flight_task``: FlightTaskAuto's internal waypoints and the jerk-limited
  ``PositionSmoother``, PX4's takeoff (spool-up, ramp, distance-limited climb) and landing
  (``MPC_LAND_SPEED``, crawl near the ground);
* ``flight.sim.control``: position control with the profile's gains, the tracking delay and
  actuator lag, wind gusts and estimator-like noise (``Noise``), SIH's flat ground;
* ``flight.sim.land_detector``: land detection and auto-disarm (``COM_DISARM_LAND``),
  preflight auto-disarm.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from flight.geo import GeoPoint, MapProjection
from flight.sim.control import PositionControl
from flight.sim.flight_task import FlightTask
from flight.sim.land_detector import LandDetector
from flight.sim.navigator import Navigator, Triplet
from flight.sim.params import ParamStore
from flight.sim.vocabulary import (
    MODE_ALTCTL,
    MODE_AUTO,
    MODE_POSCTL,
    ON_GROUND,
    SUB_LAND,
    SUB_LOITER,
    SUB_MISSION,
    SUB_RTL,
    SUB_TAKEOFF,
)

__all__ = ["Event", "Multicopter", "Noise", "Triplet", "VehicleState"]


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
    """One vehicle: call ``step()`` every ``dt`` simulated seconds.

    It holds what every part reads (parameters, home, the vehicle state ``s``, armed / landed,
    PX4's mode, the event queue) and the commands a ground station sends; the parts are
    ``nav`` (navigator), ``task`` (flight task), ``control`` (position control + physics) and
    ``land_detector``."""

    def __init__(self, home: GeoPoint, params: ParamStore | None = None, dt: float = 0.02, noise: Noise | None = None):
        self.params = params or ParamStore()
        self.home = home
        self.origin = home
        self.proj = MapProjection(home.lat, home.lon)
        self.dt = float(dt)
        self.noise = noise or Noise()
        self.s = VehicleState()
        self.home_local = (0.0, 0.0, 0.0)
        self.armed = False
        self.landed = True
        self.landed_state = ON_GROUND
        self.main_mode, self.sub_mode = MODE_AUTO, SUB_LOITER
        self.events: list[Event] = []
        self.arm_t: float | None = None
        self.ground_z = 0.0           # local NED down of the ground under the vehicle while landing / landed
        self.nav = Navigator(self)
        self.task = FlightTask(self)
        self.control = PositionControl(self)
        self.land_detector = LandDetector(self)

    # ---- what the server reads ----------------------------------------------------------------
    @property
    def items(self) -> list[dict]:
        return self.nav.items

    @property
    def cur_seq(self) -> int:
        return self.nav.cur_seq

    @property
    def mission_finished(self) -> bool:
        return self.nav.mission_finished

    @property
    def cruise(self) -> float | None:
        return self.nav.cruise

    @cruise.setter
    def cruise(self, speed: float | None) -> None:
        self.nav.cruise = speed

    @property
    def sp_pos(self) -> list[float]:
        return self.task.sp_pos

    @property
    def sp_vel(self) -> list[float]:
        return self.task.sp_vel

    @property
    def sp_acc(self) -> list[float]:
        return self.task.sp_acc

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

    def global_position(self) -> tuple[float, float, float]:
        lat, lon = self.proj.reproject(self.s.pos[0], self.s.pos[1])
        return float(lat), float(lon), self.origin.alt - self.s.pos[2]

    def landing_ground(self, xy) -> float:  # noqa: ARG002 (SIH's ground is flat: xy kept for a terrain)
        """Local NED down of the ground where the vehicle lands: like PX4 SIH, the vehicle has no
        terrain, its ground is a flat plane at the home altitude everywhere (a NAV_LAND item's
        altitude is ignored, as PX4 lands on its land detector)."""
        return self.home_local[2]

    @property
    def _in_mission_mode(self) -> bool:
        return self.main_mode == MODE_AUTO and self.sub_mode == SUB_MISSION

    def _set_mode(self, main: int, sub: int) -> None:
        self.main_mode, self.sub_mode = main, sub
        self.emit("mode")

    # ---- mission management ----------------------------------------------------------------
    def set_mission(self, items: list[dict]) -> None:
        self.nav.set_mission(items)
        if self._in_mission_mode and not self.landed:
            self.nav.set_mission_item()

    def set_current(self, seq: int) -> bool:
        nav = self.nav
        if not 0 <= seq < len(nav.items):
            return False
        nav.cur_seq = seq
        nav.mission_finished = False
        self.emit("current", seq)
        if self._in_mission_mode and self.armed:
            nav.set_mission_item()
        return True

    # ---- commands -----------------------------------------------------------------------------
    def arm(self) -> tuple[bool, str]:
        if self.armed:
            return True, ""
        if not self.landed:
            return False, "Arming denied: vehicle is in the air"
        self.armed = True
        self.arm_t = self.s.t
        # PX4 sets home again at arming
        self.home_local = (self.s.pos[0], self.s.pos[1], self.s.pos[2])
        self.ground_z = self.s.pos[2]
        lat, lon, alt = self.global_position()
        self.home = GeoPoint(lat, lon, alt)
        self.emit("home")
        self.emit("armed", True)
        self.say("Armed by external command")
        if self._in_mission_mode:
            self.nav.start_mission()
        return True, ""

    def disarm(self, force: bool = False) -> tuple[bool, str]:
        if not self.armed:
            return True, ""
        if not self.landed and not force:
            return False, "Disarming denied: not landed"
        self.disarm_now("Disarmed by external command")
        return True, ""

    def disarm_now(self, text: str) -> None:
        self.armed = False
        self.nav.takeoff = None
        self.nav.landing = None
        self.nav.trip = Triplet(kind="idle")
        self.emit("armed", False)
        self.say(text)
        self._set_mode(MODE_AUTO, SUB_LOITER)
        for i in range(3):
            self.s.vel[i] = self.s.acc[i] = 0.0

    def set_mode(self, main: int, sub: int) -> bool:
        if main == MODE_AUTO and sub == SUB_MISSION:
            if self._in_mission_mode:
                return True          # already flying it (a retransmitted command must not restart the item)
            if not self.nav.items:
                self.say("Mission rejected: no mission", 4)
                return False
            self._set_mode(main, sub)
            if self.armed:
                self.nav.start_mission()
            return True
        if main == MODE_AUTO and sub == SUB_LOITER:
            self._set_mode(main, sub)
            if not self.landed:
                self.nav.hold_here()
            return True
        if main == MODE_AUTO and sub == SUB_LAND:
            return self.land()
        if main == MODE_AUTO and sub == SUB_RTL:
            return self.rtl()
        if main == MODE_AUTO and sub == SUB_TAKEOFF:
            return self.takeoff(None)
        if main in (MODE_POSCTL, MODE_ALTCTL):  # position / altitude: hold where we are
            self._set_mode(main, 0)
            if not self.landed:
                self.nav.hold_here()
            return True
        return False

    def start_mission(self, first: int | None = None) -> bool:
        if first is not None and 0 <= first < len(self.nav.items):
            self.nav.cur_seq = first
        return self.set_mode(MODE_AUTO, SUB_MISSION)

    def takeoff(self, alt_rel: float | None) -> bool:
        if not self.armed:
            return False
        a = float(alt_rel) if alt_rel is not None and math.isfinite(alt_rel) else self.p("MIS_TAKEOFF_ALT")
        self._set_mode(MODE_AUTO, SUB_TAKEOFF)
        self.nav.begin_takeoff(a, (self.s.pos[0], self.s.pos[1]), seq=None)
        return True

    def land(self) -> bool:
        if not self.armed:
            return False
        self._set_mode(MODE_AUTO, SUB_LAND)
        self.say("Landing at current position")
        self.nav.begin_land((self.s.pos[0], self.s.pos[1]))
        return True

    def rtl(self) -> bool:
        if not self.armed or self.landed:
            return False
        self._set_mode(MODE_AUTO, SUB_RTL)
        self.say(f"RTL: start return at {round(max(self.alt_rel, 0.0)):d} m above home")
        self.nav.return_home()
        return True

    # ---- one cycle ----------------------------------------------------------------------------
    def step(self) -> None:
        """Advance one ``dt``: navigator, setpoints, control and physics, land detector."""
        self.nav.update()
        self.task.update()
        self.control.update()
        self.land_detector.update()
        self.land_detector.update_in_air()
        self.s.t += self.dt
