"""Any-angle shortcutting of a grid path: string pulling, then an elastic band.

A 26-connected grid path overestimates the Euclidean length by up to ~8 %. ``any_angle``
string-pulls it (greedy farthest line of sight from each anchor), then in rounds subdivides it
and moves each corner towards its neighbours' midpoint or along its segments while both
segments stay clear, and finally drops corners the line of sight no longer needs. Every line of
sight is an exact segment check (``segment_min_clearance``) on the search's ``ClearanceSource``.
"""
from __future__ import annotations

import numpy as np

from planner.reference.clearance import ClearanceSource, segment_min_clearance


def any_angle(m: ClearanceSource, poly: np.ndarray, thr: float, rounds: int = 4, sweeps: int = 60) -> np.ndarray:
    """Any-angle path from a grid polyline: string pulling, then rounds of subdivision + elastic
    band so the corners slide to where the taut string wraps the eroded obstacles."""
    p = string_pull(m, poly, thr)
    for _ in range(rounds):
        mid = 0.5 * (p[:-1] + p[1:])
        sub = np.empty((len(p) + len(mid), 3))
        sub[0::2], sub[1::2] = p, mid
        p = relax_corners(m, sub, thr, sweeps)
    return drop_redundant(m, p, thr)


def string_pull(m: ClearanceSource, poly: np.ndarray, thr: float, window: int = 600) -> np.ndarray:
    """Greedy farthest-line-of-sight shortcutting of a polyline (keeps the first and last point)."""
    out = [poly[0]]
    i, n = 0, len(poly)
    while i < n - 1:
        js = np.arange(i + 1, min(n, i + 1 + window))
        ok = segment_min_clearance(m, np.repeat(poly[i][None], len(js), 0), poly[js]) >= thr
        # an adjacent grid edge is clear up to samples on a shared block corner; keep it if
        # nothing is visible (the final min_clearance reports any such dip)
        j = int(js[np.flatnonzero(ok)[-1]]) if ok.any() else i + 1
        out.append(poly[j])
        i = j
    return np.asarray(out)


def relax_corners(m: ClearanceSource, path: np.ndarray, thr: float, sweeps: int = 60) -> np.ndarray:
    """Elastic band: move every corner to the candidate that shortens the path most while both
    adjacent segments stay clear; candidates are steps towards the neighbours' midpoint and
    slides along either adjacent segment (so a corner blocked towards the midpoint can still
    slide to where the taut string leaves the obstacle). Odd and even corners alternate so each
    half-sweep is one vectorised clearance query."""
    p = path.copy()
    mid_a = np.array([1.0, 0.5, 0.25, 0.125, 0.0625])
    slide_a = np.array([0.5, 0.25, 0.1, 0.04])
    for _ in range(sweeps):
        moved = 0.0
        for parity in (1, 2):
            ks = np.arange(parity, len(p) - 1, 2)
            if not len(ks):
                continue
            prev, cur, nxt = p[ks - 1], p[ks], p[ks + 1]
            cand = np.concatenate([
                cur[None] + mid_a[:, None, None] * (0.5 * (prev + nxt) - cur)[None],
                cur[None] + slide_a[:, None, None] * (prev - cur)[None],
                cur[None] + slide_a[:, None, None] * (nxt - cur)[None]])  # (A, K, 3)
            old = np.linalg.norm(cur - prev, axis=1) + np.linalg.norm(nxt - cur, axis=1)
            new = np.linalg.norm(cand - prev, axis=2) + np.linalg.norm(nxt - cand, axis=2)
            A, K = new.shape
            flat = cand.reshape(-1, 3)
            # both adjacent segments of every candidate in one query (one clearance read)
            mc = segment_min_clearance(m, np.concatenate([np.tile(prev, (A, 1)), flat]),
                                       np.concatenate([flat, np.tile(nxt, (A, 1))]))
            mc1, mc2 = mc[:A * K].reshape(A, K), mc[A * K:].reshape(A, K)
            ok = (mc1 >= thr) & (mc2 >= thr) & (new < old - 1e-9)
            has = ok.any(axis=0)
            if has.any():
                best = np.argmin(np.where(ok, new, np.inf), axis=0)
                upd = cand[best[has], np.flatnonzero(has)]
                moved = max(moved, float(np.linalg.norm(upd - p[ks[has]], axis=1).max()))
                p[ks[has]] = upd
        if moved < 0.01 * m.resolution:
            break
    return p


def drop_redundant(m: ClearanceSource, p: np.ndarray, thr: float) -> np.ndarray:
    """``p`` without the corners whose neighbours see each other at ``thr``."""
    keep = [0]
    for k in range(1, len(p) - 1):
        if segment_min_clearance(m, p[keep[-1]], p[k + 1])[0] < thr:
            keep.append(k)
    keep.append(len(p) - 1)
    return p[keep]
