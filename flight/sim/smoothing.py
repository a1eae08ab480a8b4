"""Jerk-limited setpoint generation in the manner of PX4's ``VelocitySmoothing`` and
``PositionSmoothing`` (src/lib/motion_planning), written from the algorithm's description:

* per axis, a velocity target is reached with at most ``max_jerk`` and ``max_accel`` in three
  phases (jerk +j for T1, 0 for T2, -j for T3); x and y are time-synchronised so that the
  horizontal path between two updates is straight;
* every control step, a velocity target is computed from the waypoint triplet (previous,
  target, next): towards an L1 point 5 m ahead on the track while not turning, straight to the
  target while turning; its horizontal size is the speed from which the vehicle can still
  brake to the speed allowed at the target (that speed comes from the turn angle, the
  acceptance radius and ``MPC_XY_TRAJ_P``, so corners are slowed down), the vertical one the
  speed from which it can stop at the target altitude;
* integration time is stretched when the vehicle lags behind its setpoint (``MPC_XY_ERR_MAX``).

Everything is plain Python floats: three axes, 50 Hz, called a few thousand times per flight.
"""
from __future__ import annotations

import math
from collections.abc import Sequence

EPS = 1e-6
#: a point or vector in local NED (a tuple, or a state's list)
Vec3 = Sequence[float]
#: FlightTaskAuto's waypoints (previous, target, next)
Waypoints = tuple[Vec3, Vec3, Vec3]


def max_speed_from_distance(jerk: float, accel: float, distance: float, final_speed: float) -> float:
    """Largest speed from which a jerk/accel-limited brake over ``distance`` ends at ``final_speed``
    (conservative: the acceleration ramp time is counted twice, as PX4's TrajMath does)."""
    b = 4.0 * accel * accel / jerk
    c = -2.0 * accel * max(distance, 0.0) - final_speed * final_speed
    v = 0.5 * (-b + math.sqrt(b * b - 4.0 * c))
    return max(v, final_speed)


def max_speed_in_turn(alpha: float, accel: float, radius: float) -> float:
    """Speed at a corner of (interior) angle ``alpha`` with lateral accel ``accel`` inside ``radius``."""
    return math.sqrt(max(accel * radius * math.tan(alpha / 2.0), 0.0))


class Axis:
    """One axis of a jerk-limited velocity trajectory (state j, a, v, x)."""

    __slots__ = ("j", "a", "v", "x", "max_jerk", "max_accel", "max_vel", "T1", "T2", "T3", "dir", "vel_sp",
                 "t_local", "a0", "v0", "x0")

    def __init__(self, max_jerk: float = 4.0, max_accel: float = 3.0, max_vel: float = 5.0):
        self.j = self.a = self.v = self.x = 0.0
        self.max_jerk, self.max_accel, self.max_vel = max_jerk, max_accel, max_vel
        self.T1 = self.T2 = self.T3 = 0.0
        self.dir = 0.0
        self.vel_sp = 0.0
        self.t_local = 0.0
        self.a0 = self.v0 = self.x0 = 0.0

    def reset(self, a: float, v: float, x: float) -> None:
        self.j, self.a, self.v, self.x = 0.0, a, v, x
        self.T1 = self.T2 = self.T3 = 0.0
        self.t_local = 0.0
        self.a0, self.v0, self.x0 = a, v, x
        self.vel_sp = v

    @property
    def total_time(self) -> float:
        return self.T1 + self.T2 + self.T3

    # -- durations ------------------------------------------------------------------------------
    def _vel_at_zero_accel(self) -> float:
        if abs(self.a) < EPS:
            return self.v
        jz = -math.copysign(self.max_jerk, self.a)
        tz = -self.a / jz
        return self.v + self.a * tz + 0.5 * jz * tz * tz

    def update_durations(self, vel_setpoint: float) -> None:
        """Plan the shortest three-phase profile from the current state to ``vel_setpoint``."""
        self.vel_sp = max(-self.max_vel, min(self.max_vel, vel_setpoint))
        self.t_local = 0.0
        self.a0, self.v0, self.x0 = self.a, self.v, self.x
        dv_zero = self.vel_sp - self._vel_at_zero_accel()
        d = 1.0 if dv_zero > EPS else (-1.0 if dv_zero < -EPS else (math.copysign(1.0, self.a) if abs(self.a) > EPS else 0.0))
        self.dir = d
        if d == 0.0:
            self.T1 = self.T2 = self.T3 = 0.0
            return
        jm = d * self.max_jerk
        dv = self.vel_sp - self.v
        self.T1 = self._t1_free(self.a, dv, jm)
        self.T3 = max(self.a / jm + self.T1, 0.0)
        self.T2 = self._t2(self.T1, self.T3, self.a, dv, jm)

    def _saturate_t1(self, a0: float, jm: float, t1: float) -> float:
        a1 = a0 + jm * t1
        if a1 > self.max_accel:
            t1 = (self.max_accel - a0) / jm
        elif a1 < -self.max_accel:
            t1 = (-self.max_accel - a0) / jm
        return max(t1, 0.0)

    def _t1_free(self, a0: float, dv: float, jm: float) -> float:
        delta = 2.0 * a0 * a0 + 4.0 * jm * dv
        if delta < 0.0:
            return 0.0
        s = math.sqrt(delta)
        t1 = 0.0
        for cand in ((-a0 + 0.5 * s) / jm, (-a0 - 0.5 * s) / jm):
            if cand >= 0.0 and a0 / jm + cand >= 0.0:
                t1 = cand
                break
        return self._saturate_t1(a0, jm, t1)

    @staticmethod
    def _t2(t1: float, t3: float, a0: float, dv: float, jm: float) -> float:
        a1 = a0 + jm * t1
        if abs(a1) < EPS:
            return 0.0
        dv13 = a0 * t1 + 0.5 * jm * t1 * t1 + a1 * t3 - 0.5 * jm * t3 * t3
        return max((dv - dv13) / a1, 0.0)

    def update_durations_given_time(self, total: float) -> None:
        """Re-plan the same velocity change so that it lasts ``total`` seconds (time sync)."""
        if self.dir == 0.0 or total <= self.total_time + EPS:
            return
        jm = self.dir * self.max_jerk
        a0, dv = self.a0, self.vel_sp - self.v0
        # T3 = a0/jm + T1, T2 = total - T1 - T3; velocity change = dv: quadratic in T1
        # dv = a0*T1 + jm*T1^2/2 + a1*T2 + a1^2/(2 jm), a1 = a0 + jm*T1
        qa = -jm
        qb = jm * total - a0
        qc = a0 * total - a0 * a0 / (2.0 * jm) - dv
        # -jm T1^2 + (jm total - a0) T1 + (a0 total - a0^2/(2jm) - dv) = 0 (derived above)
        disc = qb * qb - 4.0 * qa * qc
        if disc < 0.0:
            return
        s = math.sqrt(disc)
        best = None
        for t1 in ((-qb + s) / (2.0 * qa), (-qb - s) / (2.0 * qa)):
            t3 = a0 / jm + t1
            t2 = total - t1 - t3
            if t1 >= -EPS and t3 >= -EPS and t2 >= -EPS:
                if best is None or t1 < best[0]:
                    best = (max(t1, 0.0), max(t2, 0.0), max(t3, 0.0))
        if best is None:
            return
        t1, t2, t3 = best
        if abs(a0 + jm * t1) > self.max_accel + 1e-3:
            return
        self.T1, self.T2, self.T3 = t1, t2, t3

    # -- integration ----------------------------------------------------------------------------
    def update_traj(self, dt: float, time_stretch: float = 1.0) -> None:
        self.t_local += dt * time_stretch
        t = self.t_local
        jm = self.dir * self.max_jerk
        a, v, x = self.a0, self.v0, self.x0
        j = 0.0
        for dur, jerk in ((self.T1, jm), (self.T2, 0.0), (self.T3, -jm)):
            if t <= 0.0:
                break
            h = min(t, dur)
            x += v * h + 0.5 * a * h * h + jerk * h * h * h / 6.0
            v += a * h + 0.5 * jerk * h * h
            a += jerk * h
            j = jerk if h < dur else 0.0
            t -= h
        if t > 0.0:  # constant velocity after the profile
            if self.total_time > 0.0:
                a = 0.0
            x += v * t + 0.5 * a * t * t
            v += a * t
            j = 0.0
        self.j, self.a, self.v, self.x = j, a, v, x


def time_synchronize(axes: list[Axis]) -> None:
    """Stretch the shorter axes' profiles to the longest one's duration."""
    longest = max(ax.total_time for ax in axes)
    if longest <= EPS:
        return
    for ax in axes:
        if ax.total_time < longest - EPS:
            ax.update_durations_given_time(longest)


def _norm2(x: float, y: float) -> float:
    return math.hypot(x, y)


class PositionSmoother:
    """Setpoints along a waypoint triplet, after PX4's ``PositionSmoothing``."""

    L1_MIN = 5.0

    def __init__(self) -> None:
        self.ax = [Axis(), Axis(), Axis()]
        self.cruise_speed = 5.0
        self.accept_radius = 2.0
        self.vertical_accept = 0.8
        self.traj_p = 0.5
        self.max_err = 2.0
        self._max_speed_prev = 0.0

    def reset(self, acc: Vec3, vel: Vec3, pos: Vec3) -> None:
        for i in range(3):
            self.ax[i].reset(acc[i], vel[i], pos[i])

    def set_limits(self, acc_xy: float, vel_xy: float, jerk: float, acc_z: float, vel_z: float) -> None:
        for i in (0, 1):
            self.ax[i].max_accel, self.ax[i].max_vel, self.ax[i].max_jerk = acc_xy, vel_xy, jerk
        self.ax[2].max_accel, self.ax[2].max_vel, self.ax[2].max_jerk = acc_z, vel_z, jerk

    @property
    def position(self) -> tuple[float, float, float]:
        return (self.ax[0].x, self.ax[1].x, self.ax[2].x)

    @property
    def velocity(self) -> tuple[float, float, float]:
        return (self.ax[0].v, self.ax[1].v, self.ax[2].v)

    @property
    def acceleration(self) -> tuple[float, float, float]:
        return (self.ax[0].a, self.ax[1].a, self.ax[2].a)

    def force_position_z(self, z: float) -> None:
        """Glue the vertical setpoint to the vehicle (PX4 does this during the takeoff ramp)."""
        self.ax[2].x = z
        self.ax[2].update_durations(self.ax[2].vel_sp)

    # -- velocity target ------------------------------------------------------------------------
    def _is_turning(self, target: Vec3) -> bool:
        vx, vy = self.ax[0].v, self.ax[1].v
        px, py = self.ax[0].x, self.ax[1].x
        dx, dy = target[0] - px, target[1] - py
        vn, dn = _norm2(vx, vy), _norm2(dx, dy)
        if vn < 0.2 or dn <= self.accept_radius:
            return False
        cos_align = (vx * dx + vy * dy) / (vn * dn)
        return cos_align < 0.98

    def _l1_point(self, prev: Vec3, target: Vec3) -> tuple[float, float]:
        px, py = self.ax[0].x, self.ax[1].x
        ux, uy = target[0] - prev[0], target[1] - prev[1]
        n = _norm2(ux, uy)
        if n < EPS:
            return (target[0], target[1])
        ux, uy = ux / n, uy / n
        s = (px - prev[0]) * ux + (py - prev[1]) * uy
        cx, cy = prev[0] + ux * s, prev[1] + uy * s
        cte = _norm2(cx - px, cy - py)
        l1 = max(self.accept_radius, self.L1_MIN)
        along = math.sqrt(l1 * l1 - cte * cte) if l1 > cte else 0.0
        return (cx + along * ux, cy + along * uy)

    def _start_speed(self, start: Vec3, target: Vec3, nxt: Vec3, exit_speed: float) -> float:
        d_tn = _norm2(target[0] - nxt[0], target[1] - nxt[1])
        speed_at_target = 0.0
        if (d_tn > 0.001 and d_tn >= self.accept_radius and abs(target[2] - start[2]) < self.vertical_accept
                and abs(nxt[2] - target[2]) < self.vertical_accept):
            ax, ay = target[0] - start[0], target[1] - start[1]
            bx, by = target[0] - nxt[0], target[1] - nxt[1]
            na, nb = _norm2(ax, ay), _norm2(bx, by)
            if na > EPS and nb > EPS:
                c = max(-1.0, min(1.0, (ax * bx + ay * by) / (na * nb)))
                alpha = min(max(math.acos(c), 0.0), math.pi - 1e-6)
            else:
                alpha = 0.0
            turn = max_speed_in_turn(alpha, self.traj_p * self.ax[0].max_accel, self.accept_radius)
            speed_at_target = min(turn, exit_speed, self.cruise_speed)
        dist = _norm2(start[0] - target[0], start[1] - target[1])
        v = max_speed_from_distance(self.ax[0].max_jerk, self.ax[0].max_accel, dist, speed_at_target)
        return min(self.cruise_speed, v)

    def max_xy_speed(self, waypoints: Waypoints) -> float:
        pts = [self.position, waypoints[1], waypoints[2]]
        speed = 0.0
        for i in (2, 1):
            speed = self._start_speed(pts[i - 1], pts[i], pts[min(i + 1, 2)], speed)
        return speed

    def max_z_speed(self, waypoints: Waypoints) -> float:
        """Vertical speed limit: brake to the speed allowed at the target; that speed is not zero
        when the next waypoint has another altitude (a 'vertical corner' inside the vertical
        acceptance radius), which is what lets PX4 overshoot a climb."""
        _, target, nxt = waypoints
        p = self.position
        arrival = 0.0
        if abs(target[2] - nxt[2]) > 0.001:
            s0 = (_norm2(p[0], p[1]), p[2])
            s1 = (_norm2(target[0], target[1]), target[2])
            s2 = (_norm2(nxt[0], nxt[1]), nxt[2])
            ax, ay = s1[0] - s0[0], s1[1] - s0[1]
            bx, by = s1[0] - s2[0], s1[1] - s2[1]
            na, nb = _norm2(ax, ay), _norm2(bx, by)
            c = (ax * bx + ay * by) / (na * nb) if na > EPS and nb > EPS else 1.0
            alpha = min(max(math.acos(max(-1.0, min(1.0, c))), 0.0), math.pi - 1e-6)
            arrival = min(max_speed_in_turn(alpha, self.ax[2].max_accel, self.vertical_accept), self.ax[2].max_vel)
        dist = abs(target[2] - p[2])
        v = max_speed_from_distance(self.ax[2].max_jerk, self.ax[2].max_accel, dist, arrival)
        return max(min(self.ax[2].max_vel, v), 0.0)

    def velocity_target(self, waypoints: Waypoints) -> tuple[float, float, float]:
        prev, target, _ = waypoints
        turning = self._is_turning(target)
        if turning:
            lx, ly = self._l1_point(prev, target)
            cross: Vec3 = (lx, ly, target[2])
        else:
            cross = target
        p = self.position
        u = [cross[i] - p[i] for i in range(3)]
        n = math.sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2])
        u = [c / n for c in u] if n > EPS else [0.0, 0.0, 0.0]
        xy = self.max_xy_speed(waypoints)
        if turning:
            xy = min(self._max_speed_prev, xy)
        else:
            self._max_speed_prev = xy
        z = self.max_z_speed(waypoints)
        k = math.sqrt(xy * xy + z * z)
        v = [c * k for c in u]
        # clamp the horizontal norm, then the vertical one, scaling the whole vector (PX4 TrajMath
        # clampToXYNorm / clampToZNorm): the setpoint moves along the straight 3-D line
        for max_norm, idx in ((xy, (0, 1)), (z, (2,))):
            nn = math.sqrt(sum(v[i] * v[i] for i in idx))
            if nn > EPS and max_norm < nn:
                s = max_norm / nn
                if max_norm < 0.5 and nn < 0.5:
                    for i in idx:
                        v[i] *= s
                else:
                    v = [c * s for c in v]
        return (v[0], v[1], v[2])

    # -- one step -------------------------------------------------------------------------------
    def step(self, vehicle_pos: Vec3, waypoints: Waypoints, dt: float, zero_velocity: bool = False,
             velocity_override: tuple[float, float, float] | None = None) -> tuple[float, float, float]:
        """Advance one control step; returns the (unsmoothed) velocity target used."""
        if velocity_override is not None:
            vt = velocity_override
        elif zero_velocity:
            vt = (0.0, 0.0, 0.0)
        else:
            vt = self.velocity_target(waypoints)
        px, py = self.ax[0].x, self.ax[1].x
        ex, ey = px - vehicle_pos[0], py - vehicle_pos[1]
        err = _norm2(ex, ey)
        stretch = 1.0 - min(max(err / self.max_err, 0.0), 1.0)
        if ex * self.ax[0].v + ey * self.ax[1].v < 0.0:
            stretch = 1.0
        for a in self.ax:
            a.update_traj(dt, stretch)
        time_sync_pair = [self.ax[0], self.ax[1]]
        for i in range(3):
            self.ax[i].update_durations(vt[i])
        time_synchronize(time_sync_pair)
        return vt
