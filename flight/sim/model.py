"""The built-in vehicle's multicopter: PX4-like navigator (mission mode), flight task and
position control, stepped at a fixed ``dt`` of simulated time. No I/O here: the MAVLink
server (``flight.sim.server``) feeds it commands and reads its state, and the calibration
benchmark can run it directly.

``Multicopter`` is the vehicle (commander: arming, modes, commands) and runs one cycle in PX4's
order, each part in its own module (every point was checked against the PX4 SITL recordings).
It owns the data the parts exchange (``flight.sim.topics``: ``state``, ``status``, ``setpoint``,
``events``) and passes each part what it needs every cycle: navigator state -> triplet, flight
task triplet + state -> setpoint, control setpoint -> new state, land detector state -> landed:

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
from dataclasses import dataclass
from typing import Any

from flight.geo import GeoPoint, MapProjection
from flight.sim.control import PositionControl
from flight.sim.flight_task import FlightTask
from flight.sim.land_detector import LandDetector
from flight.sim.navigator import Navigator, Triplet
from flight.sim.params import ParamStore
from flight.sim.topics import Event, EventQueue, Setpoint, VehicleState, VehicleStatus
from flight.sim.vocabulary import (
    MODE_ALTCTL,
    MODE_AUTO,
    MODE_POSCTL,
    SUB_LAND,
    SUB_LOITER,
    SUB_MISSION,
    SUB_RTL,
    SUB_TAKEOFF,
)

__all__ = ["Event", "Multicopter", "Noise", "Triplet", "VehicleState", "VehicleStatus"]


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


class Multicopter:
    """One vehicle: call ``step()`` every ``dt`` simulated seconds.

    It holds the parameters, home, the vehicle ``state`` and ``status`` (armed / landed, PX4's
    mode), the last ``setpoint``, the event queue, and the commands a ground station sends; the
    parts are ``nav`` (navigator), ``task`` (flight task), ``control`` (position control +
    physics) and ``land_detector``."""

    def __init__(self, home: GeoPoint, params: ParamStore | None = None, dt: float = 0.02, noise: Noise | None = None):
        self.params = params or ParamStore()
        self.home = home
        self.origin = home
        self.proj = MapProjection(home.lat, home.lon)
        self.dt = float(dt)
        self.noise = noise or Noise()
        self.state = VehicleState()
        self.status = VehicleStatus()
        self.setpoint = Setpoint()
        self.events = EventQueue()
        self.nav = Navigator(self.params, self.events, self.proj, self.origin)
        self.task = FlightTask(self.params, self.events, self.dt)
        self.control = PositionControl(self.params, self.noise, self.dt)
        self.land_detector = LandDetector(self.params, self.events)

    # ---- what the server reads ----------------------------------------------------------------
    @property
    def items(self) -> list[dict[str, Any]]:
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

    def global_position(self) -> tuple[float, float, float]:
        pos = self.state.pos
        lat, lon = self.proj.reproject(pos[0], pos[1])
        return float(lat), float(lon), self.origin.alt - pos[2]

    def _set_mode(self, main: int, sub: int) -> None:
        self.status.main_mode, self.status.sub_mode = main, sub
        self.events.emit("mode")

    # ---- mission management ----------------------------------------------------------------
    def set_mission(self, items: list[dict[str, Any]]) -> None:
        self.nav.set_mission(items)
        if self.status.in_mission_mode and not self.status.landed:
            self.nav.set_mission_item(self.state, self.status)

    def set_current(self, seq: int) -> bool:
        if not self.nav.set_current(seq):
            return False
        if self.status.in_mission_mode and self.status.armed:
            self.nav.set_mission_item(self.state, self.status)
        return True

    # ---- commands -----------------------------------------------------------------------------
    def arm(self) -> tuple[bool, str]:
        st, s = self.status, self.state
        if st.armed:
            return True, ""
        if not st.landed:
            return False, "Arming denied: vehicle is in the air"
        st.armed = True
        st.arm_t = s.t
        # PX4 sets home again at arming
        st.home_local = (s.pos[0], s.pos[1], s.pos[2])
        st.ground_z = s.pos[2]
        lat, lon, alt = self.global_position()
        self.home = GeoPoint(lat, lon, alt)
        self.events.emit("home")
        self.events.emit("armed", True)
        self.events.say("Armed by external command")
        if st.in_mission_mode:
            self.nav.start_mission(s, st)
        return True, ""

    def disarm(self, force: bool = False) -> tuple[bool, str]:
        if not self.status.armed:
            return True, ""
        if not self.status.landed and not force:
            return False, "Disarming denied: not landed"
        self.disarm_now("Disarmed by external command")
        return True, ""

    def disarm_now(self, text: str) -> None:
        self.status.armed = False
        self.nav.clear()
        self.events.emit("armed", False)
        self.events.say(text)
        self._set_mode(MODE_AUTO, SUB_LOITER)
        s = self.state
        for i in range(3):
            s.vel[i] = s.acc[i] = 0.0

    def set_mode(self, main: int, sub: int) -> bool:
        st = self.status
        if main == MODE_AUTO and sub == SUB_MISSION:
            if st.in_mission_mode:
                return True          # already flying it (a retransmitted command must not restart the item)
            if not self.nav.items:
                self.events.say("Mission rejected: no mission", 4)
                return False
            self._set_mode(main, sub)
            if st.armed:
                self.nav.start_mission(self.state, st)
            return True
        if main == MODE_AUTO and sub == SUB_LOITER:
            self._set_mode(main, sub)
            if not st.landed:
                self.nav.hold_here(self.setpoint.pos)
            return True
        if main == MODE_AUTO and sub == SUB_LAND:
            return self.land()
        if main == MODE_AUTO and sub == SUB_RTL:
            return self.rtl()
        if main == MODE_AUTO and sub == SUB_TAKEOFF:
            return self.takeoff(None)
        if main in (MODE_POSCTL, MODE_ALTCTL):  # position / altitude: hold where we are
            self._set_mode(main, 0)
            if not st.landed:
                self.nav.hold_here(self.setpoint.pos)
            return True
        return False

    def start_mission(self, first: int | None = None) -> bool:
        if first is not None and 0 <= first < len(self.nav.items):
            self.nav.cur_seq = first
        return self.set_mode(MODE_AUTO, SUB_MISSION)

    def takeoff(self, alt_rel: float | None) -> bool:
        if not self.status.armed:
            return False
        a = float(alt_rel) if alt_rel is not None and math.isfinite(alt_rel) else self.params["MIS_TAKEOFF_ALT"]
        self._set_mode(MODE_AUTO, SUB_TAKEOFF)
        s = self.state
        self.nav.begin_takeoff(a, (s.pos[0], s.pos[1]), None, s, self.status)
        return True

    def land(self) -> bool:
        if not self.status.armed:
            return False
        self._set_mode(MODE_AUTO, SUB_LAND)
        self.events.say("Landing at current position")
        s = self.state
        self.nav.begin_land((s.pos[0], s.pos[1]), s, self.status)
        return True

    def rtl(self) -> bool:
        return self.nav.start_rtl(self.state, self.status)

    # ---- one cycle ----------------------------------------------------------------------------
    def step(self) -> None:
        """Advance one ``dt``: navigator, setpoints, control and physics, land detector."""
        s, st = self.state, self.status
        nav = self.nav.update(s, st, self.setpoint.pos)
        touchdown = self.land_detector.touchdown_t is not None
        self.setpoint = self.task.update(nav, s, st, touchdown)
        self.control.update(self.setpoint, nav, s, st)
        found = self.land_detector.update(s, st, self.nav.descending, self.nav.takeoff is not None)
        if found.landed:
            self.nav.on_landed()
        if found.disarm is not None:
            self.disarm_now(found.disarm)
        self.land_detector.update_in_air(s, st, self.nav.takeoff is not None)
        s.t += self.dt
