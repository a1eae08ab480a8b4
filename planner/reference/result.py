"""``LegReference``: one leg's reference path, as the search found it and the plan stores it."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass
class LegReference:
    """Reference path of one leg."""

    length: float | None  # metres; None when no path exists at either clearance
    path: np.ndarray  # (M, 3) metres ENU, from the leg's start to its end (empty if none)
    clearance_used: float | None  # the threshold the path respects (safety distance or UAV radius)
    grid_length: float | None = None  # length of the raw 26-connected grid path, before smoothing
    coarsen: int = 1  # coarsening factor of the map grid used for the search
    note: str = ""  # why the fallback was used / why there is no path
    min_clearance: float | None = None  # along the final path, every voxel it crosses, on the leg's own field

    def as_dict(self) -> dict[str, Any]:
        return {"length": self.length, "clearance_used": self.clearance_used, "grid_length": self.grid_length,
                "coarsen": self.coarsen, "note": self.note, "min_clearance": self.min_clearance,
                "path": np.asarray(self.path).tolist()}


def no_path(coarsen: int, note: str) -> LegReference:
    """The reference of a leg the search did not join (``note`` says why)."""
    return LegReference(None, np.empty((0, 3)), None, coarsen=coarsen, note=note)
