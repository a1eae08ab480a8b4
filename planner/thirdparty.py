"""A leg in the shapes third-party optimisers take: a bounded flat vector whose random samples
are sane paths, the vectorised objective, and a real ``pymoo.core.problem.Problem``.

The tube encoding (``TubeEncoding``). A leg's Cartesian box (``LegProblem.xl``/``xu``) spans
the whole region around the leg: a uniform sample of it is a zigzag of N waypoints through the
rock on both sides. The tube encoding instead measures every waypoint from a guide path
g_1..g_N (by default the grid reference path resampled to N waypoints, ``planner.seeding``; the
chord when there is none):

    x in [-1, 1]^(3N),   w_j = g_j + h_j * (x_3j, x_3j+1, x_3j+2)

with h_j the clearance of g_j, at most half the guide's waypoint spacing (and never below two
voxels): each waypoint of a random sample lies within one clearance of a collision-free path
and no segment can fold back, so a uniform sample of the bounds is a path wandering along the
corridor about 1.2 times the guide's length, and x = 0 is the guide itself. Every optimiser then scores the
same cost F (``LegProblem.evaluate``) of the decoded waypoints.

``pymoo_problem(leg)`` wraps it as ``pymoo.core.problem.Problem`` (pymoo is in the ``peers``
extra, imported only here), so ``pymoo.optimize.minimize(pymoo_problem(leg), GA(), ...)``
works; ``encoding="box"`` gives the plain Cartesian box instead.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from planner.errors import PlanError
from planner.problem import LegProblem
from planner.seeding import resample_polyline


class TubeEncoding:
    """Flat decision vectors in [-1, 1]^(3N) around a guide path of ``leg`` (module docstring)."""

    def __init__(self, leg: LegProblem, guide: np.ndarray | None = None, min_halfwidth: float | None = None) -> None:
        self.leg = leg
        g = leg.straight_line() if guide is None else np.asarray(guide, dtype=np.float64)
        if g.shape != (leg.n_waypoints, 3):
            raise PlanError(f"guide must have shape ({leg.n_waypoints}, 3), got {g.shape}")
        self.guide = g
        floor = 2 * leg.resolution if min_halfwidth is None else float(min_halfwidth)
        pts = np.vstack([leg.a, g, leg.b])
        spacing = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()) / (leg.n_waypoints + 1)
        h = np.minimum(leg.clearance(g), 0.5 * spacing)
        self.halfwidth = np.maximum(h, floor)[:, None] * np.ones((1, 3))
        self.dim = 3 * leg.n_waypoints
        self.xl = -np.ones(self.dim)
        self.xu = np.ones(self.dim)

    @classmethod
    def around_reference(cls, leg: LegProblem, reference_path: np.ndarray | None) -> TubeEncoding:
        """The tube around a reference polyline (``planner.reference``) resampled to N."""

        guide = None if reference_path is None or len(reference_path) < 2 else resample_polyline(reference_path, leg.n_waypoints)
        return cls(leg, guide)

    def decode(self, X: np.ndarray) -> np.ndarray:
        """(P, 3N) or (3N,) -> (P, N, 3) or (N, 3) waypoints."""
        X = np.asarray(X, dtype=np.float64)
        if X.shape[-1] != self.dim or X.ndim > 2:
            raise PlanError(f"decision vectors must have shape (P, {self.dim}) or ({self.dim},), got {X.shape}")
        W: np.ndarray = self.guide + X.reshape(X.shape[:-1] + (self.leg.n_waypoints, 3)) * self.halfwidth
        return W

    def objective(self, X: np.ndarray) -> np.ndarray | float:
        """(P, 3N) -> (P,) costs F; (3N,) -> float."""
        X = np.asarray(X, dtype=np.float64)
        c = self.leg.evaluate(self.decode(np.atleast_2d(X)))
        return float(c[0]) if X.ndim == 1 else c

    def scipy_objective(self, x: np.ndarray) -> np.ndarray | float:
        """For ``scipy.optimize.differential_evolution(..., vectorized=True)``: (D, S) -> (S,)."""
        x = np.asarray(x, dtype=np.float64)
        return self.objective(x) if x.ndim == 1 else self.objective(x.T)

    @property
    def scipy_bounds(self) -> list[tuple[float, float]]:
        return [(-1.0, 1.0)] * self.dim


def pymoo_problem(leg: LegProblem, encoding: str | TubeEncoding = "tube",
                  reference_path: np.ndarray | None = None) -> Any:  # a pymoo Problem (pymoo is untyped)
    """The leg as a ``pymoo.core.problem.Problem`` (one objective, box bounds, vectorised).

    ``encoding``: ``"tube"`` (default; around ``reference_path`` or the chord), ``"box"`` (the
    Cartesian waypoints in the leg's region box), or a ``TubeEncoding``. The returned problem's
    ``decode(x)`` gives the waypoints of a solution ``x``."""
    from pymoo.core.problem import Problem  # optional extra (pymoo peers)

    if isinstance(encoding, TubeEncoding):
        enc = encoding
    elif encoding == "tube":
        enc = TubeEncoding.around_reference(leg, reference_path)
    elif encoding == "box":
        enc = None
    else:
        raise PlanError(f"encoding must be 'tube', 'box' or a TubeEncoding, got {encoding!r}")

    class LegPymooProblem(Problem):  # type: ignore[misc]  # pymoo ships no type information: Problem is Any
        """One leg of a route: minimise F of N waypoints (``planner.problem``)."""

        def __init__(self) -> None:
            if enc is None:
                super().__init__(n_var=leg.dim, n_obj=1, xl=leg.xl, xu=leg.xu, vtype=float)
            else:
                super().__init__(n_var=enc.dim, n_obj=1, xl=enc.xl, xu=enc.xu, vtype=float)

        def decode(self, x: np.ndarray) -> np.ndarray:
            x = np.asarray(x, dtype=np.float64)
            return enc.decode(x) if enc is not None else x.reshape(x.shape[:-1] + (leg.n_waypoints, 3))

        def _evaluate(self, x: np.ndarray, out: dict[str, Any], *args: Any, **kwargs: Any) -> None:
            out["F"] = leg.evaluate(self.decode(np.atleast_2d(x))).reshape(-1, 1)

    return LegPymooProblem()
