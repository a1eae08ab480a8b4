"""Flight profile: how a planned path is flown (speed, radii, holds, takeoff, final action) and
the PX4 parameters set before the flight so that a PX4 vehicle (and the built-in one, which
honours the same parameters) flies it that way.

Defaults are for a narrow pipe corridor (slow and tight) and answer the quirks seen in the real
PX4 SITL recordings in ``missions/flights/px4-sih/``:

* Takeoff accepted 0.8 m early (at takeoff alt - ``NAV_MC_ALT_RAD``) while still climbing, then
  an overshoot of up to 1.5 m (``dense_curve_2p0``: high vertical speed allowed at WP 1).
  -> ``NAV_MC_ALT_RAD`` 0.35 m, slower climb (``MPC_TKO_SPEED``, ``MPC_Z_V_AUTO_UP`` 1 m/s) and a
  hold waypoint at the start point right after takeoff (``takeoff_hold_s``) so the vehicle
  settles above home before it enters the corridor.
* Vertical risers skipped: a waypoint directly above the previous one within ``NAV_MC_ALT_RAD``
  counts as reached at once (``stairs_1p0``). -> ``NAV_MC_ALT_RAD`` 0.35 m, so altitude changes
  of a planned path are flown, not skipped; not smaller, because PX4's vertical tracking noise
  (0.15 m RMS, peaks 0.3-0.4 m) then makes waypoints accepted late or passed outside their
  cylinder, and a passed waypoint sends the setpoint back (built-in vehicle, noise level 1,
  seeds 0-2: scene 1 flights 124-133 s with 0.35 m against 127-152 s with 0.2 m, scene 3
  131-153 s against 147-182 s, cross-track maxima alike).
* A multi-metre excursion after just missing a 0.3 m acceptance circle (``zigzag_1p5_repeat``:
  passed at 0.32 m, 5 m excursion). PX4 tracks its setpoint with 0.3-0.4 m RMS noise, so a 0.3 m
  circle can be missed. -> acceptance radius 0.5 m (the recorded passes came within 0.07-0.33 m
  of the waypoints, so 0.5 m leaves margin), and a slow cruise (1 m/s) so a corner is entered
  at low speed; ``MPC_XY_ERR_MAX`` 1 m keeps the setpoint close to the vehicle.
* Corner cutting grows with speed and radius (``corner_5p0_stock``: 1.7 m at 5 m/s, 2 m radius).
  -> 1 m/s cruise, ``MPC_ACC_HOR`` 2 m/s^2, and, where the map says a waypoint is tight
  (clearance < UAV radius + acceptance radius), a smaller radius there (clearance - UAV radius,
  at least ``min_acceptance_radius_m`` 0.3 m), so that cutting that corner by up to the radius
  keeps the UAV off the wall.
"""
from __future__ import annotations

import math
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from flight.errors import ProfileError

#: The only PX4 parameters ``extra_params`` may set, each within (min, max) of PX4's documented
#: range: how the vehicle flies the path (acceptance, speeds, accelerations, position-control
#: gains). Anything else (failsafes such as ``NAV_DLL_ACT`` / ``COM_*_ACT``, ``SYS_AUTOSTART``,
#: geofence, estimator, arming checks) is refused: no flight profile may switch off a safety.
PX4_PARAM_RANGES: dict[str, tuple[float, float]] = {
    "NAV_MC_ALT_RAD": (0.05, 200.0),
    "NAV_ACC_RAD": (0.05, 200.0),
    "MPC_XY_CRUISE": (0.0, 20.0),
    "MPC_XY_VEL_MAX": (0.0, 20.0),
    "MPC_ACC_HOR": (2.0, 15.0),
    "MPC_JERK_AUTO": (1.0, 80.0),
    "MPC_XY_ERR_MAX": (0.1, 10.0),
    "MPC_XY_TRAJ_P": (0.1, 1.0),
    "MPC_TKO_SPEED": (1.0, 5.0),
    "MPC_Z_V_AUTO_UP": (0.5, 8.0),
    "MPC_Z_V_AUTO_DN": (0.5, 4.0),
    "MPC_LAND_SPEED": (0.6, 4.0),
    "MPC_YAW_MODE": (0, 4),
    "MIS_TAKEOFF_ALT": (0.0, 200.0),
    "MPC_XY_P": (0.0, 2.0),
    "MPC_XY_VEL_P_ACC": (1.2, 5.0),
    "MPC_XY_VEL_I_ACC": (0.0, 60.0),
    "MPC_XY_VEL_D_ACC": (0.1, 2.0),
    "MPC_Z_P": (0.0, 1.5),
    "MPC_Z_VEL_P_ACC": (2.0, 15.0),
    "MPC_Z_VEL_I_ACC": (0.2, 3.0),
    "MPC_TKO_RAMP_T": (0.0, 5.0),
    "MPC_LAND_ALT1": (0.0, 122.0),
    "MPC_LAND_ALT2": (0.0, 122.0),
}


#: PX4 position-control gains for ``tracking="tight"``. With PX4's stock gains (MPC_XY_P 0.95,
#: MPC_XY_VEL_P_ACC 1.8) the SIH vehicle's reported position wanders 0.23 m (std) across the
#: corridor around its own trajectory setpoint, which is the whole error budget of a 1.2 m gap;
#: scene 2 on PX4 SIH, same plan, one flight each: stock 0.71 m max / 0.29 m RMS cross-track,
#: MPC_XY_P 1.8 + VEL_P 3.0 0.52 / 0.20, these 0.42 / 0.15 (ULog: estimate-minus-setpoint std
#: 0.23 -> 0.18 -> lower). They stay inside PX4's documented ranges.
TIGHT_TRACKING_GAINS: dict[str, float] = {
    "MPC_XY_P": 2.0, "MPC_XY_VEL_P_ACC": 4.0, "MPC_XY_VEL_I_ACC": 1.0, "MPC_XY_VEL_D_ACC": 0.3,
    "MPC_Z_P": 1.5, "MPC_Z_VEL_P_ACC": 8.0,
}


#: Estimator settings for corridor flights. A downward range finder sees pipes, stairs and
#: cable trays under the vehicle, not the floor its altitude is planned from, and PX4's
#: conditional range aiding (EKF2_RNG_CTRL 1) switches the height source on and off as the
#: vehicle slows and climbs. On PX4 SIH (scene 2, 2026-12-16, ULog estimator_status_flags):
#: cs_rng_hgt toggled 10 times in one flight, the height estimate sat 0.3-0.7 m under the
#: simulated truth while it was on, and the trajectory setpoint dipped 0.9 m there (cross-track
#: max 0.83 m, a target miss); the same plan with EKF2_RNG_CTRL 0: 0.43 m max, 0.17 m RMS.
#: Height comes from the baro/GPS (or vision) fusion instead. Set by the product, not by a
#: client: EKF2_* stays out of PX4_PARAM_RANGES.
CORRIDOR_ESTIMATOR_PARAMS: dict[str, int] = {"EKF2_RNG_CTRL": 0}


#: PX4 SIH's cross-track error with TIGHT_TRACKING_GAINS: 0.15-0.2 m RMS, 0.3-0.46 m max on the
#: scenes (benchmarks/fly_px4_scenes.py). A plan that keeps less than UAV radius + this margin from
#: obstacles will be flown closer than the UAV radius somewhere. Measured on the nine recorded
#: PX4 SIH flights (missions/flights/px4-sih/corridor/*/report.json, path.json): the flown
#: track's lowest clearance fell short of the plan's by 0.00-0.10 m on scenes 1-2 and by 0.19 /
#: 0.26 m on scene 3 (its 1.1 m gap, planned 0.45 m), 0.45 m in the one flight with an estimator
#: excursion (scene3-seed2); the per-flight 95th percentile of cross-track was 0.26-0.37 m.
PX4_TRACKING_MARGIN_M = 0.25


def flight_safety_distance(safety_distance: float, uav_radius: float,
                           margin: float = PX4_TRACKING_MARGIN_M) -> float:
    """The safety distance to plan a path that will be flown with: at least the UAV radius plus
    PX4's tracking margin. Scene 3's own l = 0.4 m gave paths 0.41 m from the T junction's corner
    and PX4 flew them 0.21 m from it (UAV radius 0.25 m); planned with 0.5 m the path keeps
    0.43 m in the 1.2 m gaps and more elsewhere."""
    return max(float(safety_distance), float(uav_radius) + margin)


class Profile(BaseModel):
    """How to fly a planned path. Field names are the service's query parameters."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    cruise_speed_m_s: float = Field(1.0, gt=0.0, le=15.0, description="horizontal cruise speed (DO_CHANGE_SPEED, MPC_XY_CRUISE)")
    acceptance_radius_m: float = Field(0.5, ge=0.1, le=10.0, description="horizontal acceptance radius of every waypoint (param2)")
    min_acceptance_radius_m: float | None = Field(
        0.3, ge=0.1, le=10.0,
        description="with a map: a waypoint closer to obstacles than UAV radius + acceptance radius gets a smaller "
                    "radius (clearance - UAV radius), down to this; None: the same radius everywhere")
    pass_radius_m: float | None = Field(
        1.0, ge=0.1, le=10.0,
        description="with a map: the largest acceptance radius of the planner's intermediate waypoints (gentle "
                    "turns, no hold), so that tracking noise does not make the vehicle miss a circle and turn back; "
                    "limited so that the chord through the circle keeps the UAV radius off obstacles and stays "
                    "within max_corner_cut_m of the path. None: acceptance_radius_m")
    max_corner_cut_m: float = Field(
        0.2, ge=0.0, le=5.0,
        description="with a map: how far the chord PX4 flies through an intermediate waypoint's circle may stray "
                    "from the planned path (bounds pass_radius_m on curves)")
    clearance_margin_m: float = Field(
        PX4_TRACKING_MARGIN_M, ge=0.0, le=2.0,
        description="with a map: the chord PX4 flies through an intermediate waypoint's circle keeps the UAV radius "
                    "plus this margin off obstacles (or the plan's own clearance there, if smaller); PX4 SIH's "
                    "tracking error (0.15-0.2 m RMS with tight gains) comes on top of the chord")
    tracking_margin_m: float = Field(
        PX4_TRACKING_MARGIN_M, ge=PX4_TRACKING_MARGIN_M, le=2.0,
        description="how far the vehicle strays from the planned line (PX4 SIH, measured: see "
                    "flight.profile.PX4_TRACKING_MARGIN_M): a flight whose plan keeps less than UAV radius + this "
                    "from obstacles is refused unless the operator accepts each such place; may be raised, never "
                    "lowered below the measured value")
    tight_speed_m_s: float | None = Field(
        0.5, gt=0.0, le=15.0,
        description="with a map: cruise speed on segments closer to obstacles than the UAV radius + tight_clearance_m "
                    "(DO_CHANGE_SPEED items); None: cruise speed everywhere")
    tight_clearance_m: float = Field(0.45, ge=0.0, le=5.0, description="see tight_speed_m_s")
    altitude_acceptance_m: float = Field(0.35, ge=0.05, le=5.0, description="vertical acceptance (NAV_MC_ALT_RAD)")
    hold_s: float = Field(2.0, ge=0.0, le=600.0, description="hold time at inspection points (param1)")
    takeoff_hold_s: float = Field(2.0, ge=0.0, le=600.0, description="hold at the start point right after takeoff")
    takeoff_alt_m: float | None = Field(None, gt=0.3, le=100.0,
                                        description="takeoff altitude above home; default: the start point's height above the floor")
    takeoff_speed_m_s: float = Field(1.0, ge=1.0, le=5.0, description="climb speed in takeoff (MPC_TKO_SPEED)")
    climb_speed_m_s: float = Field(1.0, ge=0.5, le=8.0, description="max climb speed in missions (MPC_Z_V_AUTO_UP)")
    descent_speed_m_s: float = Field(1.0, ge=0.5, le=4.0, description="max descent speed in missions (MPC_Z_V_AUTO_DN)")
    horizontal_accel_m_s2: float = Field(2.0, ge=2.0, le=15.0, description="MPC_ACC_HOR")
    jerk_m_s3: float = Field(4.0, ge=1.0, le=80.0, description="MPC_JERK_AUTO")
    max_position_error_m: float = Field(1.0, ge=0.1, le=10.0, description="MPC_XY_ERR_MAX")
    final_action: Literal["land", "loiter"] = Field("land", description="after the last waypoint: land there or loiter")
    tracking: Literal["tight", "stock"] = Field(
        "tight", description="PX4 position-control gains: 'tight' (TIGHT_TRACKING_GAINS, for narrow corridors) or "
                             "PX4's stock gains")
    simplify_tolerance_m: float | None = Field(
        0.1, ge=0.0, le=1.0,
        description="drop waypoints where the planned path is straight, keeping the flown polyline within this "
                    "distance of the plan and its clearance (flight.simplify); None keeps every waypoint")
    stall_s: float = Field(30.0, ge=5.0, le=600.0,
                           description="end the flight (land) when it makes no progress towards the active mission "
                                       "item for this long (plus the item's hold)")
    extra_params: dict[str, float] = Field(default_factory=dict, description="further PX4 parameters to set before flight")

    @model_validator(mode="after")
    def _check(self) -> Profile:
        for name, value in self.extra_params.items():
            lo_hi = PX4_PARAM_RANGES.get(name)
            if lo_hi is None:
                raise ValueError(f"extra_params: {name!r} is not a parameter a flight profile may set; allowed: "
                                 + ", ".join(sorted(PX4_PARAM_RANGES)))
            if not math.isfinite(float(value)) or not lo_hi[0] <= float(value) <= lo_hi[1]:
                raise ValueError(f"extra_params: {name}={value} is outside PX4's range [{lo_hi[0]}, {lo_hi[1]}]")
        if self.min_acceptance_radius_m is not None and self.min_acceptance_radius_m > self.acceptance_radius_m:
            raise ValueError(f"min_acceptance_radius_m {self.min_acceptance_radius_m} exceeds acceptance_radius_m "
                             f"{self.acceptance_radius_m}")
        if self.cruise_speed_m_s > self.px4_params().get("MPC_XY_VEL_MAX", 12.0):
            raise ValueError(f"cruise_speed_m_s {self.cruise_speed_m_s} exceeds MPC_XY_VEL_MAX")
        return self

    @classmethod
    def create(cls, **fields: Any) -> Profile:
        """Build a profile, turning pydantic's validation error into one ``ProfileError`` line."""
        try:
            return cls(**{k: v for k, v in fields.items() if v is not None or k == "takeoff_alt_m"})
        except ValidationError as exc:
            raise ProfileError("invalid flight profile: " + "; ".join(
                f"{'.'.join(str(p) for p in e['loc']) or 'profile'}: {e['msg']}" for e in exc.errors())) from None

    @classmethod
    def from_json(cls, d: dict[str, Any] | None) -> Profile:
        if d is None:
            return cls()
        if not isinstance(d, dict):
            raise ProfileError(f"flight profile must be a JSON object, got {type(d).__name__}")
        return cls.create(**d)

    def to_json(self) -> dict[str, Any]:
        return self.model_dump()

    def with_changes(self, **changes: Any) -> Profile:
        return Profile.create(**{**self.model_dump(), **{k: v for k, v in changes.items() if v is not None}})

    def px4_params(self) -> dict[str, float]:
        """PX4 parameters to set before the flight (name -> value); ints for integer params."""
        p: dict[str, float] = {
            "MPC_XY_CRUISE": self.cruise_speed_m_s,
            "NAV_ACC_RAD": self.acceptance_radius_m,
            "NAV_MC_ALT_RAD": self.altitude_acceptance_m,
            "MPC_ACC_HOR": self.horizontal_accel_m_s2,
            "MPC_JERK_AUTO": self.jerk_m_s3,
            "MPC_XY_ERR_MAX": self.max_position_error_m,
            "MPC_TKO_SPEED": self.takeoff_speed_m_s,
            "MPC_Z_V_AUTO_UP": self.climb_speed_m_s,
            "MPC_Z_V_AUTO_DN": self.descent_speed_m_s,
            "MPC_YAW_MODE": 0,
        }
        if self.tracking == "tight":
            p.update(TIGHT_TRACKING_GAINS)
        p.update(CORRIDOR_ESTIMATOR_PARAMS)
        p.update({k: float(v) for k, v in self.extra_params.items()})
        if "MPC_YAW_MODE" in self.extra_params:
            p["MPC_YAW_MODE"] = int(self.extra_params["MPC_YAW_MODE"])
        return p
