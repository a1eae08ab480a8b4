"""Polyline and segment geometry (path geometry, beside ``flight.geo``'s geodesy and frames) shared
by mission building, path simplification, the flight report and the service's drawn series: pure
numpy on (N, 3) arrays of local map coordinates (metres).

It lives apart so that ``flight.mission`` (acceptance radii, segment speeds) and ``flight.report``
(tracking errors) both use it without importing each other: the report reads missions, the mission
never reads reports.
"""
from __future__ import annotations

import numpy as np

#: spacing of the points a polyline is sampled at for clearance checks (a voxel is 0.1 m or more)
SAMPLE_STEP_M = 0.05


def polyline_samples(pts: np.ndarray, step: float = SAMPLE_STEP_M) -> np.ndarray:
    """Points along the polyline ``pts`` (N, 3) at most ``step`` apart, its vertices included, so a
    clearance check between waypoints cannot step over a thin wall."""
    out = [pts[:1]]
    for a, b in zip(pts[:-1], pts[1:], strict=False):
        m = max(int(np.ceil(np.linalg.norm(b - a) / step)), 1)
        out.append(a + (b - a) * (np.arange(1, m + 1) / m)[:, None])
    return np.concatenate(out)


def point_at(w: np.ndarray, s_w: np.ndarray, s: float) -> np.ndarray:
    """The point at arc length ``s`` along the polyline ``w`` whose cumulative vertex arc lengths
    are ``s_w`` (clamped to the polyline's ends)."""
    j = int(np.clip(np.searchsorted(s_w, s, "right") - 1, 0, len(w) - 2))
    L = s_w[j + 1] - s_w[j]
    t = 0.0 if L <= 0 else (s - s_w[j]) / L
    point: np.ndarray = w[j] + (w[j + 1] - w[j]) * float(np.clip(t, 0.0, 1.0))
    return point


def segment_distances(p: np.ndarray, a: np.ndarray, b: np.ndarray, horizontal: bool = False,
                      chunk: int = 4096) -> np.ndarray:
    """(T, S) distance of each point of ``p`` (T, 3) to each segment ``a[s]``-``b[s]``; with
    ``horizontal`` only x/y count (a vertical segment becomes a point). Works in chunks of
    ``chunk`` points so a long track against a dense path stays within memory."""
    if horizontal:
        p, a, b = p[:, :2], a[:, :2], b[:, :2]
    ab = b - a
    L2 = np.einsum("ij,ij->i", ab, ab)
    out = np.empty((len(p), len(a)))
    for s in range(0, len(p), chunk):
        q = p[s:s + chunk, None, :] - a[None]
        with np.errstate(invalid="ignore", divide="ignore"):
            u = np.where(L2 > 1e-12, np.einsum("tsk,sk->ts", q, ab) / np.where(L2 > 1e-12, L2, 1.0), 0.0)
        u = np.clip(u, 0.0, 1.0)
        out[s:s + chunk] = np.linalg.norm(q - u[..., None] * ab[None], axis=2)
    return out


def point_line_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance of points to the infinite lines through a-b (to a when a == b), row-wise."""
    ab = b - a
    n = np.linalg.norm(ab, axis=1)
    q = p - a
    cr = np.linalg.norm(np.cross(q, ab), axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        d: np.ndarray = np.where(n > 1e-9, cr / np.where(n > 1e-9, n, 1.0), np.linalg.norm(q, axis=1))
    return d


def polyline_distance(points: np.ndarray, line: np.ndarray) -> np.ndarray:
    """Distance of each point to the polyline ``line`` ((N, 3)), metres."""
    best = np.full(len(points), np.inf)
    for a, b in zip(line[:-1], line[1:], strict=False):
        ab = b - a
        u = np.clip(((points - a) @ ab) / max(float(ab @ ab), 1e-12), 0.0, 1.0)
        best = np.minimum(best, np.linalg.norm(points - (a + u[:, None] * ab), axis=1))
    return best if len(line) > 1 else np.linalg.norm(points - line[0], axis=1)
