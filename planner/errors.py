"""The planner layer's one exception type."""
from __future__ import annotations


class PlanError(ValueError):
    """Bad planning input (unknown algorithm, fixed point in an obstacle, bad budget, ...).

    The message says what is wrong and where, so the CLI can print it as one line and the
    service can return it as a 4xx body."""
