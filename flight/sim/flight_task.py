"""The built-in vehicle's flight task (PX4's ``FlightTaskAuto`` and its takeoff / land
behaviour): turns the navigator's triplet into position / velocity / acceleration setpoints.

* waypoints: PX4's internal waypoints (target behind / previous in front / off track, relative
  to the acceptance radius; the off-track test is 3-D against the track point at the target
  altitude, as in the recorded PX4 build, so a riser or the climb after takeoff is flown
  vertically first; on the slope of a climbing / descending leg) fed to the jerk-limited
  ``PositionSmoother``;
* takeoff as PX4's: spool-up, takeoff ramp, then a climb at ``MPC_TKO_SPEED`` reached and
  braked with the ramp's acceleration (see the constants below);
* landing at ``MPC_LAND_SPEED`` (``MPC_LAND_ALT1/2`` slow-down), crawl near the ground.

``update(nav, state, status, touchdown) -> Setpoint`` each cycle: the navigator's output and the
vehicle's state in, the setpoint out. The takeoff's lift-off (PX4's takeoff state machine, part
of the flight task) is marked on the navigator's takeoff work item and in the vehicle status.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

from flight.sim.smoothing import PositionSmoother, max_speed_from_distance
from flight.sim.topics import EventQueue, Setpoint, VehicleState, VehicleStatus
from flight.sim.vocabulary import TAKING_OFF

if TYPE_CHECKING:
    from flight.sim.navigator import LandState, NavigatorOutput, Point, TakeoffState, Triplet
    from flight.sim.params import ParamStore

# Takeoff as PX4's trajectory setpoint shows it (the ULog of a corridor flight, scene1 with the
# tight profile: MPC_TKO_SPEED 1.0, 4.4 m): after spool-up + ramp the climb speed rises at
# MPC_TKO_SPEED / MPC_TKO_RAMP_T (0.33 m/s^2) to MPC_TKO_SPEED and brakes towards the takeoff
# altitude with that same acceleration (setpoint 0.77 / 0.66 / 0.50 m/s at 1.0 / 0.7 / 0.4 m
# left; the model: 0.76 / 0.60 / 0.47). Arming -> takeoff reached: PX4 11.4 s, model 11.5 s;
# on the four stock-parameter recordings (1.5 m/s, 2.5 m) PX4 7.3-7.5 s, model 7.3 s (the
# earlier fit, a climb capped at 0.4 * MPC_TKO_SPEED, gave 8.1 s there and 17.6 s on scene1).
TAKEOFF_LIFT_HEIGHT = 0.2      # metres gained during the ramp (ground effect, thrust ramp)
LAND_CRAWL_ALT = 1.0
LAND_CRAWL_SPEED = 0.35
TOUCHDOWN_SPEED = 0.3          # descent setpoint once on the ground (until the land detector fires)


class FlightTask:
    """Setpoint generation of one vehicle from the navigator's triplet and work items."""

    def __init__(self, params: ParamStore, events: EventQueue, dt: float):
        self.params = params
        self.events = events
        self.dt = dt
        self.smoother = PositionSmoother()
        self.sp_pos = [0.0, 0.0, 0.0]
        self.sp_vel = [0.0, 0.0, 0.0]
        self.sp_acc = [0.0, 0.0, 0.0]
        self.z_pos_ctrl = True          # False: vertical velocity control (landing)
        self._internal: tuple[Point, Point, Point] | None = None   # (prev, target, next) of the flight task
        self._state: str | None = None
        self._version = -1

    # ---- FlightTaskAuto ---------------------------------------------------------------------------
    def waypoints(self, tr: Triplet, pos: list[float]) -> tuple[Point, Point, Point]:
        """FlightTaskAuto's internal waypoints (prev, target, next) from the triplet."""
        prev, tgt = tr.prev, tr.cur
        assert prev is not None and tgt is not None, "a position triplet has a previous and a current point"
        nxt = tr.next if tr.next is not None else tgt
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
            if abs(tgt[2] - prev[2]) > tr.accept:
                # a sloped leg: PX4 projects on the 3-D line prev -> target (see below)
                f = min(max(s / n, 0.0), 1.0)
                closest = (closest[0], closest[1], prev[2] + f * (tgt[2] - prev[2]))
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
                # On a leg that climbs or descends by more than the acceptance radius the point is
                # taken on the slope instead: PX4 flew scene1's 1.8 m descent over 12 m (corridor
                # flight, tight profile) along the slope (2.36 m at 58 % of the leg, slope 2.16 m),
                # where the target-altitude point would have made it descend on the spot first
                # (p95 distance to PX4's track 1.26 m that way, 0.34 m on the slope). Level legs
                # keep the target altitude (equal within millimetres; the test is sensitive to them
                # near the takeoff overshoot of dense_curve_2p0).
                state = "offtrack"
        if tr.version != self._version or state != self._state or state == "offtrack" or self._internal is None:
            here = (pos[0], pos[1], pos[2])
            if state == "target_behind":
                self._internal = (here, tgt, nxt)
            elif state == "previous_infront":
                self._internal = (here, prev, tgt)
            elif state == "offtrack":
                assert closest is not None       # off track is only found on a leg of some length
                self._internal = (here, closest, tgt)
            else:
                self._internal = (prev, tgt, nxt)
            self._state = state
            self._version = tr.version
        assert self._internal is not None
        return self._internal

    def _limits(self, up: bool, cruise_speed: float | None, accept: float) -> None:
        p = self.params
        cruise = cruise_speed if cruise_speed else p["MPC_XY_CRUISE"]
        cruise = min(cruise, p["MPC_XY_VEL_MAX"])
        sm = self.smoother
        sm.cruise_speed = cruise
        sm.vertical_accept = p["NAV_MC_ALT_RAD"]
        sm.traj_p = p["MPC_XY_TRAJ_P"]
        sm.max_err = p["MPC_XY_ERR_MAX"]
        sm.accept_radius = accept
        if up:
            sm.set_limits(p["MPC_ACC_HOR"], p["MPC_XY_VEL_MAX"], p["MPC_JERK_AUTO"], p["MPC_ACC_UP_MAX"], p["MPC_Z_V_AUTO_UP"])
        else:
            sm.set_limits(p["MPC_ACC_HOR"], p["MPC_XY_VEL_MAX"], p["MPC_JERK_AUTO"], p["MPC_ACC_DOWN_MAX"], p["MPC_Z_V_AUTO_DN"])

    def _glue_smoother(self, s: VehicleState) -> None:
        self.smoother.reset(s.acc, s.vel, s.pos)

    def update(self, nav: NavigatorOutput, s: VehicleState, status: VehicleStatus, touchdown: bool) -> Setpoint:
        """This cycle's setpoints (``touchdown``: the land detector felt the ground)."""
        self._update(nav, s, status, touchdown)
        return Setpoint(self.sp_pos, self.sp_vel, self.sp_acc, self.z_pos_ctrl)

    def _update(self, nav: NavigatorOutput, s: VehicleState, status: VehicleStatus, touchdown: bool) -> None:
        trip = nav.triplet
        kind = trip.kind
        self.z_pos_ctrl = True
        if not status.armed or kind == "idle":
            self.sp_pos, self.sp_vel, self.sp_acc = list(s.pos), [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
            self._glue_smoother(s)
            return
        if nav.takeoff is not None and kind == "takeoff":
            self._takeoff_setpoints(nav.takeoff, s, status)
            return
        if kind == "land" and nav.landing is not None:
            self._land_setpoints(nav.landing, nav.cruise, trip.accept, s, status, touchdown)
            return
        wps = self.waypoints(trip, s.pos)
        self._limits(self.smoother.velocity[2] < 0.0 or wps[1][2] < self.smoother.position[2], nav.cruise, trip.accept)
        self.smoother.step(s.pos, wps, self.dt)
        self.sp_pos = list(self.smoother.position)
        self.sp_vel = list(self.smoother.velocity)
        self.sp_acc = list(self.smoother.acceleration)

    # ---- takeoff ------------------------------------------------------------------------------
    def _takeoff_setpoints(self, tk: TakeoffState, s: VehicleState, status: VehicleStatus) -> None:
        p, dt = self.params, self.dt
        tgt = tk.target
        since = s.t - tk.t0
        wait = p["MPC_SPOOLUP_TIME"] + p["MPC_TKO_RAMP_T"] if not tk.lifted else 0.0
        if status.arm_t is not None and not tk.lifted:
            wait -= min(s.t - status.arm_t - since, p["MPC_SPOOLUP_TIME"])
        ramp_t = max(p["MPC_TKO_RAMP_T"], 0.1)
        if since < wait:
            # spool-up and thrust ramp: the vehicle lifts only a little
            frac = max(0.0, (since - p["MPC_SPOOLUP_TIME"] * 0.5) / max(wait, 1e-3))
            z = status.home_local[2] - TAKEOFF_LIFT_HEIGHT * min(frac, 1.0) ** 2
            self.sp_pos = [tgt[0], tgt[1], z]
            self.sp_vel, self.sp_acc = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
            self._glue_smoother(s)
            return
        if not tk.lifted:
            tk.lifted = True
            status.landed = False
            status.landed_state = TAKING_OFF
            self.events.emit("landed_state")
            self.events.say("Takeoff detected")
        remaining = max(s.pos[2] - tgt[2], 0.0)
        acc = p["MPC_TKO_SPEED"] / ramp_t      # PX4's takeoff ramp: MPC_TKO_SPEED over MPC_TKO_RAMP_T
        brake = max_speed_from_distance(p["MPC_JERK_AUTO"], acc, remaining, 0.0)
        vz_up = min(tk.vz + acc * dt, p["MPC_TKO_SPEED"], brake)
        tk.vz = vz_up
        self.sp_vel = [0.0, 0.0, -vz_up]
        self.sp_acc = [0.0, 0.0, 0.0]
        self.sp_pos = [tgt[0], tgt[1], s.pos[2] - vz_up * dt]
        # the trajectory generator follows the vehicle during takeoff (PX4: forceSetPosition)
        self.smoother.reset([0.0, 0.0, 0.0], [0.0, 0.0, -vz_up], [tgt[0], tgt[1], s.pos[2]])
        self.smoother.ax[0].reset(0.0, 0.0, s.pos[0])
        self.smoother.ax[1].reset(0.0, 0.0, s.pos[1])
        self.sp_pos[0], self.sp_pos[1] = tgt[0], tgt[1]

    # ---- landing ------------------------------------------------------------------------------
    def _descent_speed(self, h: float) -> float:
        """PX4's landing speed profile by height above the ground."""
        p = self.params
        if h > p["MPC_LAND_ALT1"]:
            return p["MPC_Z_VEL_MAX_DN"]
        if h > p["MPC_LAND_ALT2"]:
            f = (h - p["MPC_LAND_ALT2"]) / max(p["MPC_LAND_ALT1"] - p["MPC_LAND_ALT2"], 1e-3)
            return p["MPC_LAND_SPEED"] + f * (p["MPC_Z_VEL_MAX_DN"] - p["MPC_LAND_SPEED"])
        if h > LAND_CRAWL_ALT:
            return p["MPC_LAND_SPEED"]
        return min(LAND_CRAWL_SPEED, p["MPC_LAND_SPEED"])

    def _land_setpoints(self, ld: LandState, cruise: float | None, accept: float, s: VehicleState,
                        status: VehicleStatus, touchdown: bool) -> None:
        p, dt = self.params, self.dt
        vz = self._descent_speed(status.ground_z - s.pos[2])
        if touchdown:
            vz = TOUCHDOWN_SPEED
        dv = max(min(vz - ld.vz, p["MPC_ACC_DOWN_MAX"] * dt * 0.5), -p["MPC_ACC_DOWN_MAX"] * dt * 0.5)
        ld.vz += dv
        # horizontal: brake to the land position with the trajectory generator
        xy = ld.xy
        here = (xy[0], xy[1], s.pos[2])
        self._limits(False, cruise, accept)
        self.smoother.accept_radius = p["NAV_ACC_RAD"]
        self.smoother.ax[2].reset(0.0, ld.vz, s.pos[2])
        self.smoother.step(s.pos, (here, here, here), dt, velocity_override=None)
        self.sp_pos = [self.smoother.position[0], self.smoother.position[1], s.pos[2]]
        self.sp_vel = [self.smoother.velocity[0], self.smoother.velocity[1], ld.vz]
        self.sp_acc = [self.smoother.acceleration[0], self.smoother.acceleration[1], 0.0]
        self.z_pos_ctrl = False
