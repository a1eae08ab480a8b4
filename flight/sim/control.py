"""The built-in vehicle's position control and physics: PX4's cascaded P (position) / P
(velocity -> acceleration) controller with the profile's gains, fed the flight task's
setpoints ``TRACKING_DELAY_S`` late, a first-order actuator lag, the tilt limit, optional
wind and SIH-like noise (``Noise``), the flat ground at home altitude, and the heading.

``update(setpoint, nav, state, status)`` each cycle: the flight task's setpoint in, the vehicle's
state advanced by one ``dt``."""
from __future__ import annotations

import math
import random
from typing import TYPE_CHECKING

from flight.sim.topics import Setpoint, VehicleState, VehicleStatus

if TYPE_CHECKING:
    from flight.sim.model import Noise
    from flight.sim.navigator import NavigatorOutput, Triplet
    from flight.sim.params import ParamStore

ACTUATOR_TAU = 0.05
# The SIH vehicle follows PX4's setpoint about 0.2-0.25 s late (0.3 m behind at 1.3 m/s in
# zigzag_1p5); this lag is what makes PX4's trajectory generator stretch its time
# (MPC_XY_ERR_MAX) and cut corners more than its setpoint. Fitted on corner_5p0_stock and
# dense_curve_2p0 (the flights whose timing is not dominated by noise, see
# ``flight.sim.calibration``): 0.25 s.
TRACKING_DELAY_S = 0.25
G = 9.80665
MAX_TILT_DEG = 45.0


class PositionControl:
    """Controller, disturbances and rigid-body integration of one vehicle."""

    def __init__(self, params: ParamStore, noise: Noise, dt: float):
        self.params = params
        self.noise = noise
        self.dt = dt
        self._rng = random.Random(noise.seed)
        self._dist = [0.0, 0.0, 0.0]        # Ornstein-Uhlenbeck acceleration disturbance
        #: recent setpoints: the vehicle follows them TRACKING_DELAY_S late
        self._sp_hist: list[tuple[list[float], list[float], list[float], bool]] = []

    @staticmethod
    def _on_ground(nav: NavigatorOutput, status: VehicleStatus) -> bool:
        tk = nav.takeoff
        return not status.armed or (status.landed and not (tk is not None and tk.lifted))

    def _hold_on_ground(self, sp: Setpoint, nav: NavigatorOutput, s: VehicleState, status: VehicleStatus) -> None:
        dt = self.dt
        if status.armed and nav.takeoff is not None:
            # ramp: rise a little towards the setpoint, no horizontal motion
            s.pos[2] += (sp.pos[2] - s.pos[2]) * min(dt / 0.3, 1.0)
        elif status.armed:
            # a land (a Stop) during the ramp, before lift-off: settle back onto the ground, where
            # the land detector sees it (it stayed at the ramp's height and never "landed")
            s.pos[2] += (status.ground_z - s.pos[2]) * min(dt / 0.3, 1.0)
        for i in range(3):
            s.vel[i] = 0.0
            s.acc[i] = 0.0
        self._sp_hist.clear()

    def _delayed_setpoint(self, sp: Setpoint) -> tuple[list[float], list[float], list[float], bool]:
        n_delay = int(round(TRACKING_DELAY_S / self.dt))
        self._sp_hist.append((list(sp.pos), list(sp.vel), list(sp.acc), sp.z_pos_ctrl))
        if len(self._sp_hist) > n_delay + 1:
            del self._sp_hist[: len(self._sp_hist) - n_delay - 1]
        return self._sp_hist[0]

    def _acceleration_command(self, sp: Setpoint, s: VehicleState) -> list[float]:
        p = self.params
        sp_pos, sp_vel, sp_acc, z_pos_ctrl = self._delayed_setpoint(sp)
        kp = (p["MPC_XY_P"], p["MPC_XY_P"], p["MPC_Z_P"])
        kv = (p["MPC_XY_VEL_P_ACC"], p["MPC_XY_VEL_P_ACC"], p["MPC_Z_VEL_P_ACC"])
        a_cmd = [0.0, 0.0, 0.0]
        for i in range(3):
            v_cmd = sp_vel[i]
            if i < 2 or z_pos_ctrl:
                v_cmd += kp[i] * (sp_pos[i] - s.pos[i])
            a_cmd[i] = sp_acc[i] + kv[i] * (v_cmd - s.vel[i])
        h = math.hypot(a_cmd[0], a_cmd[1])
        amax = G * math.tan(math.radians(MAX_TILT_DEG))
        if h > amax:
            a_cmd[0] *= amax / h
            a_cmd[1] *= amax / h
        return a_cmd

    def _disturbance(self) -> None:
        nz, dt = self.noise, self.dt
        lvl = nz.level
        if lvl <= 0.0:
            return
        sig = (nz.sigma_xy * lvl, nz.sigma_xy * lvl, nz.sigma_z * lvl)
        taus = (nz.tau_s, nz.tau_s, nz.tau_z_s if nz.tau_z_s else nz.tau_s)
        for i in range(3):
            a = math.exp(-dt / taus[i])
            self._dist[i] = a * self._dist[i] + math.sqrt(1.0 - a * a) * sig[i] * self._rng.gauss(0.0, 1.0)

    def _integrate(self, a_cmd: list[float], s: VehicleState, ground_z: float) -> None:
        dt = self.dt
        k = min(dt / ACTUATOR_TAU, 1.0)  # first-order lag of the achieved acceleration
        wind = (self.noise.wind_ne[0], self.noise.wind_ne[1], 0.0)
        for i in range(3):
            s.acc[i] += (a_cmd[i] - s.acc[i]) * k
            acc = s.acc[i] + self._dist[i] + wind[i]
            s.vel[i] += acc * dt
            s.pos[i] += s.vel[i] * dt
        if s.pos[2] > ground_z:    # the flat ground stops a descent below home altitude (SIH's ground)
            s.pos[2] = ground_z
            if s.vel[2] > 0:
                s.vel[2] = 0.0
            s.vel[0] *= 0.5
            s.vel[1] *= 0.5

    def _heading(self, trip: Triplet, s: VehicleState) -> None:
        """MPC_YAW_MODE 0 (or 4): towards the target, rate-limited."""
        tgt = trip.cur
        if tgt is not None and trip.kind == "position" and int(self.params["MPC_YAW_MODE"]) in (0, 4):
            dx, dy = tgt[0] - s.pos[0], tgt[1] - s.pos[1]
            if math.hypot(dx, dy) > trip.accept:
                want = math.atan2(dy, dx)
                err = (want - s.yaw + math.pi) % (2 * math.pi) - math.pi
                m = math.radians(self.params["MPC_YAWRAUTO_MAX"]) * self.dt
                s.yaw = (s.yaw + max(-m, min(m, err)) + math.pi) % (2 * math.pi) - math.pi

    def update(self, sp: Setpoint, nav: NavigatorOutput, s: VehicleState, status: VehicleStatus) -> None:
        """Advance ``s`` by one ``dt`` following ``sp`` (held on the ground until lift-off)."""
        if self._on_ground(nav, status):
            self._hold_on_ground(sp, nav, s, status)
            return
        a_cmd = self._acceleration_command(sp, s)
        self._disturbance()
        self._integrate(a_cmd, s, status.ground_z)
        self._heading(nav.triplet, s)
