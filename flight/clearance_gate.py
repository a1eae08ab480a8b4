"""Refuse to fly a plan that keeps less clearance than the vehicle needs, unless the operator
accepts each such place (issue #15 item 0, the flight side).

The vehicle needs the UAV radius plus its tracking margin (``Profile.tracking_margin_m``: how
far PX4 strays from the planned line, measured on PX4 SIH) between the planned path and every
obstacle. The planner keeps that wherever the corridor has room and lists the places where it
did not (``planner.safety.low_clearance_places``, the one clearance definition of the
product, so the figures here are the plan's own). Before a flight those places are checked
again on the map the plan was made on; a place the operator has not accepted, by its segment
index, stops the flight before a vehicle is opened. Accepting is per place: there is no
profile field or flag that turns the check off, and the margin can be raised but not lowered
below the measured one.

A GPS-denied flight on drifting odometry (``OdometryErrorModel.drift_pct`` > 0) needs more: its
position error grows with the distance flown and nothing bounds it, so the vehicle can be where
its estimate is not by more than any tracking margin (a 1 %-per-100 m flight of scene 1 met every
target on its estimate and touched a wall in truth). The requirement then adds the drift's
95 % horizontal radius at the end of the path (``localisation_margin_m``). Map-based
localisation has no drift: its bounded error is inside the tracking margin, which GPS-denied
flights on PX4 SIH meet on their true track (README, "GPS-denied flights").
"""
from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from flight.errors import FlightError
from flight.odometry_model import OdometryErrorModel
from flight.profile import Profile
from mapping.interface import CorridorMap
from planner.safety import Place, low_clearance_places, min_clearance

#: ``accept`` values: segment indices, or every place of this plan ("all", the CLI's spelling)
Accept = Iterable[int] | Literal["all"]

#: a 2-D normal error stays within this many per-axis sigmas 95 % of the time (sqrt(chi2_2(0.95)))
HORIZONTAL_95_SIGMAS = 2.4477


@dataclass(frozen=True)
class ClearanceCheck:
    """The plan's low-clearance places against what the operator accepted."""

    required_m: float
    min_clearance_m: float
    places: tuple[Place, ...]
    accepted_segments: tuple[int, ...]
    localisation_margin_m: float = 0.0   # the drift allowance inside required_m (0: none)

    @property
    def refused(self) -> list[Place]:
        """The places no one accepted: the flight must not start while there are any."""
        return [p for p in self.places if p.segment not in self.accepted_segments]

    @property
    def accepted(self) -> list[Place]:
        return [p for p in self.places if p.segment in self.accepted_segments]

    def as_dict(self) -> dict[str, Any]:
        """What the flight report records: the requirement, every place, which were accepted."""
        return {"required_m": self.required_m, "min_clearance_m": self.min_clearance_m,
                "localisation_margin_m": self.localisation_margin_m,
                "places": [p.as_dict() for p in self.places],
                "accepted_places": [p.as_dict() for p in self.accepted],
                "refused_places": [p.as_dict() for p in self.refused]}

    def what_is_required(self) -> str:
        """What ``required_m`` is made of, for the refusal's text."""
        if self.localisation_margin_m > 0:
            return (f"UAV radius + tracking margin + {self.localisation_margin_m:.2f} m for the odometry's drift "
                    f"over the path")
        return "UAV radius + tracking margin"

    def describe(self, places: list[Place] | None = None) -> list[str]:
        """One line per place: segment, where, clearance, required."""
        return [f"segment {p.segment}: {np.round(p.start, 2).tolist()} -> {np.round(p.end, 2).tolist()}, "
                f"clearance {p.clearance_m:.2f} m, required {p.required_m:.2f} m"
                f"{' (the corridor is narrower than that here)' if p.narrow else ''}"
                for p in (self.places if places is None else places)]


class LowClearanceRefused(FlightError):
    """The plan comes closer to obstacles than UAV radius + tracking margin at places the
    operator did not accept; nothing was flown."""

    def __init__(self, check: ClearanceCheck) -> None:
        self.check = check
        segs = ",".join(str(p.segment) for p in check.refused)
        super().__init__(
            f"refused to fly: the plan keeps less than the required {check.required_m:.2f} m ({check.what_is_required()}) "
            f"from obstacles at {len(check.refused)} place(s) not accepted (segments {segs}; "
            f"lowest clearance {min(p.clearance_m for p in check.refused):.2f} m). Re-plan with more room, or "
            f"accept those places explicitly (accept_places: [{segs}], corridor fly --accept-places {segs})")


def required_clearance(uav_radius: float, profile: Profile) -> float:
    """What the vehicle needs between the planned path and an obstacle."""
    return float(uav_radius) + float(profile.tracking_margin_m)


def localisation_margin(odometry: OdometryErrorModel | None, waypoints: np.ndarray) -> float:
    """The extra clearance a drifting position source needs: the drift's 95 % horizontal radius
    after the whole path (its worst, at the end). 0 with GPS (None) or map localisation."""
    if odometry is None or odometry.drift_pct <= 0:
        return 0.0
    w = np.asarray(waypoints, dtype=float)
    length = float(np.linalg.norm(np.diff(w, axis=0), axis=1).sum()) if len(w) > 1 else 0.0
    return round(HORIZONTAL_95_SIGMAS * odometry.drift_axis_std(length), 3)


def check_clearance(corridor_map: CorridorMap, waypoints: np.ndarray, fixed_points: np.ndarray, uav_radius: float,
                    profile: Profile, accept: Accept = (), odometry: OdometryErrorModel | None = None) -> ClearanceCheck:
    """The plan's places below the requirement on ``corridor_map`` restricted as the planner restricts
    it (the free space of the mission points), and which of them ``accept`` covers. ``odometry``:
    the error model of a GPS-denied flight (its drift raises the requirement)."""
    m = corridor_map if corridor_map.restricted else corridor_map.for_mission(fixed_points)
    extra = localisation_margin(odometry, waypoints)
    req = required_clearance(uav_radius, profile) + extra
    places = tuple(low_clearance_places(m, waypoints, req, fixed_points=fixed_points))
    segs = tuple(p.segment for p in places) if accept == "all" else tuple(sorted({int(s) for s in accept}))
    return ClearanceCheck(required_m=req, min_clearance_m=min_clearance(m, waypoints), places=places,
                          accepted_segments=segs, localisation_margin_m=extra)


def require_accepted(check: ClearanceCheck) -> None:
    """Raise ``LowClearanceRefused`` if any place is not accepted."""
    if check.refused:
        raise LowClearanceRefused(check)


def parse_accept(text: str | None) -> Accept:
    """``--accept-places``: ``3,7`` (segment indices) or ``all``; empty/None: none."""
    if not text:
        return ()
    if text.strip().lower() == "all":
        return "all"
    try:
        segs = [int(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise FlightError(f"--accept-places takes segment indices '3,7' or 'all', got {text!r}") from None
    if any(s < 0 for s in segs):
        raise FlightError(f"--accept-places: segment indices are >= 0, got {text!r}")
    return segs
