"""The weights of the paper's cost (Eqs. 2, 6, 7), ``CostWeights``: checked and normalised by
``POST /plans`` in the API process, which must not load the cost kernels (numba) to do it; the
cost itself is ``planner.problem``."""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from planner.errors import PlanError


@dataclass(frozen=True)
class CostWeights:
    """Weights of the paper's cost (Eqs. 2, 6, 7). The paper gives no values; these defaults
    make one metre of length, one radian of turn and 0.1 m x 1 m of safety intrusion cost
    about the same."""

    b1: float = 1.0  #: Eq. 7 weight of F1 (length, per metre)
    b2: float = 1.0  #: Eq. 7 weight of F2 (safety)
    b3: float = 1.0  #: Eq. 7 weight of F3 (smoothness)
    k: float = 10.0  #: Eq. 2 penalty per metre of path per metre inside the safety distance
    a1: float = 1.0  #: Eq. 6 weight per radian of horizontal turning angle
    a2: float = 1.0  #: Eq. 6 weight per radian of climb-angle change
    infeasible_base: float = 1e4  #: added once to any infeasible path
    infeasible_scale: float = 1e3  #: per metre of path per metre closer than the UAV radius
    #: per metre of path per metre closer than the required clearance (a plan for flight: UAV
    #: radius + the vehicle's tracking margin), see ``LegProblem``'s ``required_clearance``
    clearance_scale: float = 1e3

    def __post_init__(self) -> None:
        for name, val in asdict(self).items():
            if not (isinstance(val, (int, float)) and math.isfinite(val) and val >= 0):
                raise PlanError(f"CostWeights.{name} must be a finite number >= 0, got {val!r}")

    def as_dict(self) -> dict[str, float]:
        return asdict(self)
