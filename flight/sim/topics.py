"""The data the built-in vehicle's parts exchange, as PX4's modules exchange uORB topics: the
vehicle's kinematic state (``vehicle_local_position``), the commander's status (armed, landed,
mode, home: ``vehicle_status`` / ``vehicle_land_detected`` / ``home_position``), the flight task's
setpoint (``trajectory_setpoint``) and the event queue the MAVLink server turns into messages.

``Multicopter`` owns one of each and passes them to its parts every cycle (navigator: state ->
triplet; flight task: triplet + state -> setpoint; control: setpoint -> new state), so no part
holds the vehicle or reaches into a sibling.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from flight.sim.vocabulary import MODE_AUTO, ON_GROUND, SUB_LOITER, SUB_MISSION


@dataclass
class Event:
    kind: str                    # statustext | reached | current | landed_state | armed | mode | home
    value: Any = None            # statustext: the text; reached / current: the item; armed: bool
    severity: int = 6


class EventQueue(list[Event]):
    """What happened this cycle, for the server to report (STATUSTEXT, MISSION_ITEM_REACHED, ...)."""

    def emit(self, kind: str, value: Any = None, severity: int = 6) -> None:
        self.append(Event(kind, value, severity))

    def say(self, text: str, severity: int = 6) -> None:
        self.emit("statustext", text, severity)


def _zeros() -> list[float]:
    return [0.0, 0.0, 0.0]


@dataclass
class VehicleState:
    """Kinematics in local NED (m, m/s, m/s^2), heading (rad) and vehicle time (s)."""

    t: float = 0.0
    pos: list[float] = field(default_factory=_zeros)
    vel: list[float] = field(default_factory=_zeros)
    acc: list[float] = field(default_factory=_zeros)
    yaw: float = 0.0


@dataclass
class VehicleStatus:
    """The commander's view: armed, landed, PX4's mode, home and the ground under the vehicle."""

    armed: bool = False
    landed: bool = True
    landed_state: int = ON_GROUND
    main_mode: int = MODE_AUTO
    sub_mode: int = SUB_LOITER
    arm_t: float | None = None
    home_local: tuple[float, float, float] = (0.0, 0.0, 0.0)
    ground_z: float = 0.0        # local NED down of the ground under the vehicle while landing / landed

    @property
    def in_mission_mode(self) -> bool:
        return self.main_mode == MODE_AUTO and self.sub_mode == SUB_MISSION

    def alt_rel(self, state: VehicleState) -> float:
        """Height above home (m, up)."""
        return -(state.pos[2] - self.home_local[2])


@dataclass
class Setpoint:
    """The flight task's output: position / velocity / acceleration setpoints (local NED);
    ``z_pos_ctrl`` False while the vertical is velocity-controlled (landing)."""

    pos: list[float] = field(default_factory=_zeros)
    vel: list[float] = field(default_factory=_zeros)
    acc: list[float] = field(default_factory=_zeros)
    z_pos_ctrl: bool = True
