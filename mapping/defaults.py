"""The clearance defaults every layer shares, kept in one place (mapping is the lowest layer, so
the planner, the flight code, the service and the CLI can all import them).

A scene file, a plan request or a CLI flag may set its own; these apply when none does.
"""
#: the paper's safety distance l: closer than this to an obstacle costs (F2), metres
DEFAULT_SAFETY_DISTANCE_M = 0.5
#: the vehicle's radius r: a path sample closer than this to an obstacle is infeasible, metres
DEFAULT_UAV_RADIUS_M = 0.25
