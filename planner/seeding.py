"""Seed paths for a leg: the grid reference path and the straight chord as N waypoints.

The product's plan does not start from random paths only: the deterministic grid reference
(``planner.reference``, computed for every plan anyway) is already a good answer, and on
straight stretches the chord is the best one. ``leg_seeds`` turns both into the optimiser's
decision vector (N free waypoints), the algorithms put them into their initial populations
(``planner.algorithms.base.seed_population``) and the ``Tracker`` scores them first, so a
seeded run can only improve on them (elitism: the result never costs more than its best seed).

Resampling keeps every corner of the reference polyline as a waypoint and spreads the
remaining waypoints over its segments in proportion to their lengths (largest remainder), so
the resampled path is the reference path itself, not an approximation that could cut a corner
into an obstacle. A reference with more corners than N is resampled at equal arc length.
"""
from __future__ import annotations

import numpy as np

from planner.problem import LegProblem


def resample_polyline(poly: np.ndarray, n: int) -> np.ndarray:
    """(M, 3) polyline from a to b -> (n, 3) interior waypoints on it (see the module docstring)."""
    poly = np.asarray(poly, dtype=np.float64)
    seg = np.linalg.norm(np.diff(poly, axis=0), axis=1)
    keep = np.concatenate([[True], seg > 1e-9])
    poly, seg = poly[keep], seg[seg > 1e-9]
    corners = len(poly) - 2
    total = float(seg.sum())
    if total <= 0:
        return np.repeat(poly[:1], n, axis=0)
    if corners > n:
        t = np.arange(1, n + 1) / (n + 1) * total
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        return np.stack([np.interp(t, cum, poly[:, k]) for k in range(3)], axis=1)
    extra = n - corners  # points to place inside the segments
    share = seg / total * extra
    count = np.floor(share).astype(int)
    for i in np.argsort(-(share - count), kind="stable")[:extra - count.sum()]:
        count[i] += 1
    out = []
    for i, c in enumerate(count):
        t = np.arange(1, c + 1)[:, None] / (c + 1)
        out.append(poly[i] + t * (poly[i + 1] - poly[i]))
        if i < len(count) - 1:
            out.append(poly[i + 1][None])
    return np.vstack(out)


def leg_seeds(leg: LegProblem, reference: np.ndarray | None = None, chord_clearance: float | None = None) -> np.ndarray:
    """(K, N, 3) Cartesian seed paths of ``leg`` (a ``LegProblem``): the reference polyline
    resampled (when there is one), then the straight chord when it keeps the UAV radius
    (``chord_clearance`` >= ``leg.uav_radius``, or measured on the leg's field when None) and
    is not the reference already."""
    seeds = []
    if reference is not None and len(reference) >= 2:
        seeds.append(resample_polyline(reference, leg.n_waypoints))
    chord = leg.straight_line()
    if chord_clearance is None:
        t = np.linspace(0.0, 1.0, max(2, int(np.ceil(leg.chord / leg.sample_spacing)) + 1))[:, None]
        chord_clearance = float(leg.clearance(leg.a + t * (leg.b - leg.a)).min())
    if chord_clearance >= leg.uav_radius and not (seeds and np.allclose(seeds[0], chord, atol=1e-9)):
        seeds.append(chord)
    return np.stack(seeds) if seeds else np.empty((0, leg.n_waypoints, 3))
