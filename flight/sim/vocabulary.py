"""The built-in vehicle's MAVLink vocabulary: pymavlink's enums for the commands, frames and
landed states the navigator understands, and PX4's custom flight modes (PX4's
``px4_custom_mode.h``, which pymavlink's common dialect does not carry)."""
from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink

NAV_WAYPOINT = mavlink.MAV_CMD_NAV_WAYPOINT
NAV_LOITER_UNLIM = mavlink.MAV_CMD_NAV_LOITER_UNLIM
NAV_LOITER_TIME = mavlink.MAV_CMD_NAV_LOITER_TIME
NAV_RTL = mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH
NAV_LAND = mavlink.MAV_CMD_NAV_LAND
NAV_TAKEOFF = mavlink.MAV_CMD_NAV_TAKEOFF
DO_CHANGE_SPEED = mavlink.MAV_CMD_DO_CHANGE_SPEED
DO_SET_HOME = mavlink.MAV_CMD_DO_SET_HOME

#: items that have a position (the navigator flies to them)
POSITION_CMDS = frozenset({NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TIME, NAV_LAND, NAV_TAKEOFF})
#: items an upload may contain (anything else is refused with MAV_MISSION_UNSUPPORTED)
SUPPORTED_CMDS = POSITION_CMDS | {NAV_RTL, DO_CHANGE_SPEED, DO_SET_HOME}
#: items whose param1 is a hold time at the position
HOLD_CMDS = frozenset({NAV_WAYPOINT, NAV_LOITER_TIME})

GLOBAL_FRAMES = frozenset({mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                           mavlink.MAV_FRAME_GLOBAL_INT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT})
#: frames whose x/y are degrees * 1e7
INT_FRAMES = frozenset({mavlink.MAV_FRAME_GLOBAL_INT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT})
#: frames whose altitude is relative to home
RELATIVE_FRAMES = frozenset({mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT})

ON_GROUND = mavlink.MAV_LANDED_STATE_ON_GROUND
IN_AIR = mavlink.MAV_LANDED_STATE_IN_AIR
TAKING_OFF = mavlink.MAV_LANDED_STATE_TAKEOFF
LANDING = mavlink.MAV_LANDED_STATE_LANDING

#: MAV_CMD_COMPONENT_ARM_DISARM param2 that forces a disarm in the air (PX4, ArduPilot)
FORCE_DISARM_MAGIC = 21196

# PX4 custom modes (main mode, auto sub mode)
MODE_MANUAL, MODE_ALTCTL, MODE_POSCTL, MODE_AUTO = 1, 2, 3, 4
SUB_READY, SUB_TAKEOFF, SUB_LOITER, SUB_MISSION, SUB_RTL, SUB_LAND = 1, 2, 3, 4, 5, 6
