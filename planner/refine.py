"""Local refinement of a leg's path on a smooth version of the cost (what the product adds to GSPSODE).

Why: the seeded GSPSODE starts from the grid reference path and, at the product's budget, mostly
confirms it (issue 19: 4.5-5.6 % above the best path found on corridors the tests did not tune
for). The grid path is in the right corridor but is made of voxel-grid moves; the best path
nearby is found by following the cost's gradient, as CHOMP and EGO-Planner do with a distance
field: the clearance field has a gradient, and so do length and the turn and climb angles.

How: ``SmoothLeg`` is the leg's cost F (``planner.problem``: b1 F1 + b2 F2 + b3 F3, the
required-clearance penalty and the infeasibility's per-metre part) with two changes that make it
differentiable, nothing else:

- clearance is the *trilinear* interpolation of the leg's own field (the cost reads the nearest
  voxel of the same field, a step function whose gradient is zero), with its analytic gradient;
- |x| in the turn and climb sums is sqrt(x^2 + eps^2) (eps = 1e-4: 0.0004 rad per straight joint).

Samples sit at the midpoints of M equal pieces of every segment (M from the starting path,
pieces of at most half a voxel), weighted by their length, as the cost integrates per metre.
``refine_leg`` minimises it with scipy's L-BFGS-B (``lbfgs``) over the waypoint coordinates (bounded by
the leg's region box) from a start path, and returns the result only if the *true* cost
(``LegProblem.evaluate``) is lower than the start's: the cost the product reports and compares
stays the paper's.
"""
from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize
from threadpoolctl import ThreadpoolController

from planner.encoding import _jit
from planner.problem import LegProblem, jit_brick_cell, jit_brick_slot

_EPS = 1e-4


@_jit
def _voxel(field: np.ndarray, shape: np.ndarray, strides: np.ndarray, bricked: bool, btab: np.ndarray,
           bstr: np.ndarray, ix: int, iy: int, iz: int) -> float:
    """Centre distance of voxel (ix, iy, iz) of a leg's field (dense or bricked), 0 outside."""
    if ix < 0 or iy < 0 or iz < 0 or ix >= shape[0] or iy >= shape[1] or iz >= shape[2]:
        return 0.0
    if bricked:
        slot = btab[jit_brick_slot(ix, iy, iz, bstr)]
        if slot < 0:
            return 0.0
        brick_value: float = field[jit_brick_cell(slot, ix, iy, iz)]
        return brick_value
    dense_value: float = field[ix * strides[0] + iy * strides[1] + iz]
    return dense_value


@_jit
def _trilinear(field: np.ndarray, shape: np.ndarray, strides: np.ndarray, bricked: bool, btab: np.ndarray,
               bstr: np.ndarray, origin: np.ndarray, res: float, X: np.ndarray, val: np.ndarray,
               grad: np.ndarray) -> None:
    """Trilinear centre distance at points X (S, 3) and its gradient (metres per metre)."""
    for s in range(X.shape[0]):
        gx = (X[s, 0] - origin[0]) / res - 0.5
        gy = (X[s, 1] - origin[1]) / res - 0.5
        gz = (X[s, 2] - origin[2]) / res - 0.5
        ix = int(np.floor(gx))
        iy = int(np.floor(gy))
        iz = int(np.floor(gz))
        fx = gx - ix
        fy = gy - iy
        fz = gz - iz
        v = 0.0
        dx = 0.0
        dy = 0.0
        dz = 0.0
        for a in range(2):
            wx = fx if a else 1.0 - fx
            sx = 1.0 if a else -1.0
            for b in range(2):
                wy = fy if b else 1.0 - fy
                sy = 1.0 if b else -1.0
                for c in range(2):
                    wz = fz if c else 1.0 - fz
                    sz = 1.0 if c else -1.0
                    f = _voxel(field, shape, strides, bricked, btab, bstr, ix + a, iy + b, iz + c)
                    v += wx * wy * wz * f
                    dx += sx * wy * wz * f
                    dy += wx * sy * wz * f
                    dz += wx * wy * sz * f
        val[s] = v
        grad[s, 0] = dx / res
        grad[s, 1] = dy / res
        grad[s, 2] = dz / res


@_jit
def _clearance_terms(P: np.ndarray, S: np.ndarray, L: np.ndarray, Ls: np.ndarray, t: np.ndarray, field: np.ndarray,
                     shape: np.ndarray, strides: np.ndarray, bricked: bool, btab: np.ndarray, bstr: np.ndarray,
                     origin: np.ndarray, res: float, l: float, r: float, q: float, k2: float, kr: float,
                     kq: float, gP: np.ndarray, gS: np.ndarray) -> float:
    """F2 + the required-clearance and violation penalties, integrated over the samples at
    fractions ``t`` of every segment S_j = P_j+1 - P_j (weight L_j / M each), on the trilinear
    clearance; adds d/dP (through the sample positions) to ``gP`` and d/dS (positions and
    weights) to ``gS``. One pass per sample, the trilinear interpolation (``_trilinear``'s
    arithmetic) and the voxel reads (``_voxel``'s) written out in the loop: as calls they cost
    ten times the arithmetic (numba passes and reference-counts every array argument of every
    call, 8 voxel reads a sample), most of a plan's refinement CPU."""
    M = t.shape[0]
    half = 0.5 * res
    F = 0.0
    for j in range(S.shape[0]):
        h = L[j] / M
        phis = 0.0
        for i in range(M):
            gx = (P[j, 0] + t[i] * S[j, 0] - origin[0]) / res - 0.5
            gy = (P[j, 1] + t[i] * S[j, 1] - origin[1]) / res - 0.5
            gz = (P[j, 2] + t[i] * S[j, 2] - origin[2]) / res - 0.5
            ix = int(np.floor(gx))
            iy = int(np.floor(gy))
            iz = int(np.floor(gz))
            fx = gx - ix
            fy = gy - iy
            fz = gz - iz
            v = 0.0
            dx = 0.0
            dy = 0.0
            dz = 0.0
            for a in range(2):
                wx = fx if a else 1.0 - fx
                sx = 1.0 if a else -1.0
                for b in range(2):
                    wy = fy if b else 1.0 - fy
                    sy = 1.0 if b else -1.0
                    for e in range(2):
                        wz = fz if e else 1.0 - fz
                        sz = 1.0 if e else -1.0
                        vx, vy, vz = ix + a, iy + b, iz + e
                        f = 0.0
                        if vx >= 0 and vy >= 0 and vz >= 0 and vx < shape[0] and vy < shape[1] and vz < shape[2]:
                            if bricked:
                                slot = btab[jit_brick_slot(vx, vy, vz, bstr)]
                                if slot >= 0:
                                    f = field[jit_brick_cell(slot, vx, vy, vz)]
                            else:
                                f = field[vx * strides[0] + vy * strides[1] + vz]
                        v += wx * wy * wz * f
                        dx += sx * wy * wz * f
                        dy += wx * sy * wz * f
                        dz += wx * wy * sz * f
            c = v - half
            phi = 0.0
            dphi = 0.0
            if c < l:
                phi += k2 * (l - c)
                dphi -= k2
            if c < r:
                phi += kr * (r - c)
                dphi -= kr
            if q >= 0.0 and c < q:
                phi += kq * (q - c)
                dphi -= kq
            phis += phi
            if dphi != 0.0:
                gr0 = dx / res
                gr1 = dy / res
                gr2 = dz / res
                g0 = dphi * h * gr0
                gP[j, 0] += g0
                gS[j, 0] += g0 * t[i]
                g1 = dphi * h * gr1
                gP[j, 1] += g1
                gS[j, 1] += g1 * t[i]
                g2 = dphi * h * gr2
                gP[j, 2] += g2
                gS[j, 2] += g2 * t[i]
        F += phis * h
        for d in range(3):
            gS[j, d] += phis / M * S[j, d] / Ls[j]
    return F


@dataclass
class Refined:
    w: np.ndarray  # (N, 3) waypoints: the refined path, or the start if refining did not lower the cost
    cost: float  # its true cost (LegProblem.evaluate)
    start_cost: float
    evaluations: int  # smooth-cost evaluations (each about one path's worth of samples)
    improved: bool


class SmoothLeg:
    """The leg's cost, differentiable (module docstring): ``value_grad(x)`` for x = waypoints flat (3N,)."""

    def __init__(self, leg: LegProblem, start: np.ndarray, margin: float = 0.0) -> None:
        self.leg = leg
        self.N = leg.n_waypoints
        w = leg.weights
        self.res = leg.resolution
        self.l = leg.safety_distance + margin
        self.r = leg.uav_radius
        self.q = None if leg.required_clearance is None else leg.required_clearance + margin
        self.k2 = w.b2 * w.k
        self.kq = 0.0 if self.q is None else w.clearance_scale
        self.kr = w.infeasible_scale
        self.b1, self.ta, self.ca = w.b1, w.b3 * w.a1, w.b3 * w.a2
        pts = np.vstack([leg.a, np.asarray(start, dtype=np.float64).reshape(-1, 3), leg.b])
        longest = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).max())
        self.M = max(2, int(math.ceil(1.5 * longest / (0.5 * self.res))))  # room for segments to grow
        self.t = (np.arange(self.M) + 0.5) / self.M
        # the neighbouring legs' directions as (0 or 1, 3) rows (the compiled cost's arguments)
        self._prev = np.zeros((0, 3)) if leg.prev_dir is None else np.asarray(leg.prev_dir, dtype=np.float64).reshape(1, 3)
        self._next = np.zeros((0, 3)) if leg.next_dir is None else np.asarray(leg.next_dir, dtype=np.float64).reshape(1, 3)
        self.evaluations = 0

    # -- clearance -----------------------------------------------------------------------
    def clearance_grad(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Trilinear clearance (S,) of points X (S, 3) on the leg's field, and its gradient (S, 3)."""
        leg = self.leg
        X = np.ascontiguousarray(X, dtype=np.float64)
        val = np.empty(len(X))
        grad = np.empty((len(X), 3))
        _trilinear(*leg.field_arrays, self.res, X, val, grad)
        return val - 0.5 * self.res, grad

    # -- the cost --------------------------------------------------------------------------
    def value_grad(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        """The smooth cost of waypoints ``x`` (3N,) and its gradient, in one compiled call
        (``_value_grad``): L-BFGS-B calls this a few hundred times per leg and margin, and the
        numpy glue around the compiled terms was half of the refinement's CPU."""
        self.evaluations += 1
        leg = self.leg
        g = np.empty(3 * self.N)
        F = _value_grad(np.ascontiguousarray(x, dtype=np.float64), leg.a, leg.b, self._prev, self._next,
                        self.b1, self.ta, self.ca, self.t, *leg.field_arrays, self.res, self.l, self.r,
                        -1.0 if self.q is None else self.q, self.k2, self.kr, self.kq, g)
        return F, g


@_jit
def _value_grad(x: np.ndarray, a: np.ndarray, b: np.ndarray, prev_dir: np.ndarray, next_dir: np.ndarray, b1: float,
                ta: float, ca: float, t: np.ndarray, field: np.ndarray, shape: np.ndarray, strides: np.ndarray,
                bricked: bool, btab: np.ndarray, bstr: np.ndarray, origin: np.ndarray, res: float, l: float,
                r: float, q: float, k2: float, kr: float, kq: float, g: np.ndarray) -> float:
    """``SmoothLeg.value_grad``: b1 F1 + the clearance terms (``_clearance_terms``) + the angle
    terms (``_angle_terms``, with the neighbouring legs' directions ``prev_dir`` / ``next_dir``
    when they have rows) of the path a -> x -> b; writes the gradient to ``g`` (3N,)."""
    # Element by element, in the order the array expressions this replaced computed (numba's
    # ``(S * S).sum(axis=1)``: ((0 + x0) + x1) + x2; ``L.sum()``: sequential from 0; ``gP[1:] +=
    # gS`` before ``gP[:-1] -= gS``), so the cost and the gradient are the same to the bit: the
    # array expressions' axis sums, broadcasting checks and their error messages were ~15 s of
    # numba compilation in the first plan of a fresh install (a cold cache), for no speed.
    N = x.shape[0] // 3
    K = N + 1  # segments
    P = np.empty((N + 2, 3))
    for d in range(3):
        P[0, d] = a[d]
        P[N + 1, d] = b[d]
    for i in range(N):
        for d in range(3):
            P[i + 1, d] = x[3 * i + d]
    S = np.empty((K, 3))  # segments P_j+1 - P_j
    L = np.empty(K)
    Ls = np.empty(K)
    length = 0.0
    for j in range(K):
        for d in range(3):
            S[j, d] = P[j + 1, d] - P[j, d]
        ss = 0.0
        for d in range(3):
            ss += S[j, d] * S[j, d]
        L[j] = math.sqrt(ss)
        Ls[j] = L[j] if (L[j] >= 1e-12 or L[j] != L[j]) else 1e-12  # np.maximum(L, 1e-12), NaN kept
        length += L[j]
    gS = np.zeros((K, 3))  # dF/dsegment
    gP = np.zeros((N + 2, 3))  # dF/dpoint (direct terms)
    F: float = b1 * length
    for j in range(K):
        for d in range(3):
            gS[j, d] += b1 * S[j, d] / Ls[j]
    F += _clearance_terms(P, S, L, Ls, t, field, shape, strides, bricked, btab, bstr, origin, res,
                          l, r, q, k2, kr, kq, gP, gS)
    off = prev_dir.shape[0]
    D = np.empty((off + K + next_dir.shape[0], 3))
    for j in range(off):
        for d in range(3):
            D[j, d] = prev_dir[j, d]
    for j in range(K):
        for d in range(3):
            D[off + j, d] = S[j, d]
    for j in range(next_dir.shape[0]):
        for d in range(3):
            D[off + K + j, d] = next_dir[j, d]
    gD = np.zeros((D.shape[0], 3))
    F += _angle_terms(D, ta, ca, gD)
    for j in range(K):
        for d in range(3):
            gS[j, d] += gD[off + j, d]
    for j in range(K):
        for d in range(3):
            gP[j + 1, d] += gS[j, d]
    for j in range(K):
        for d in range(3):
            gP[j, d] -= gS[j, d]
    for i in range(N):
        for d in range(3):
            g[3 * i + d] = gP[i + 1, d]
    return F


@_jit
def _angle_terms(D: np.ndarray, ta: float, ca: float, g: np.ndarray) -> float:
    """b3 (a1 sum of horizontal turns + a2 sum of climb-angle changes) of direction vectors D
    (K, 3), smoothed, in one compiled pass over the joints (adds the gradient (K, 3) to ``g``)."""
    K = D.shape[0]
    total = 0.0
    for j in range(K - 1):  # horizontal turns between D[j] and D[j+1]
        ux, uy, vx, vy = D[j, 0], D[j, 1], D[j + 1, 0], D[j + 1, 1]
        cr = ux * vy - uy * vx
        dt = ux * vx + uy * vy
        s = math.sqrt(cr * cr + _EPS * _EPS)
        den = s * s + dt * dt
        total += ta * math.atan2(s, dt)
        dth_ds = dt / den
        dth_ddt = -s / den
        a = dth_ds * cr / s
        g[j, 0] += ta * (a * vy + dth_ddt * vx)
        g[j, 1] += ta * (-a * vx + dth_ddt * vy)
        g[j + 1, 0] += ta * (-a * uy + dth_ddt * ux)
        g[j + 1, 1] += ta * (a * ux + dth_ddt * uy)
    psi = np.empty(K)
    dpsi = np.empty((K, 3))
    for j in range(K):  # climb angles and their gradients
        hl = math.sqrt(D[j, 0] ** 2 + D[j, 1] ** 2 + 1e-18)
        dz = D[j, 2]
        psi[j] = math.atan2(dz, hl)
        Dd = hl * hl + dz * dz + 1e-18
        dpsi[j, 0] = -dz / Dd * D[j, 0] / hl
        dpsi[j, 1] = -dz / Dd * D[j, 1] / hl
        dpsi[j, 2] = hl / Dd
    for j in range(K - 1):
        dlt = psi[j + 1] - psi[j]
        sm = math.sqrt(dlt * dlt + _EPS * _EPS)
        total += ca * sm
        dsm = dlt / sm
        for d in range(3):
            g[j + 1, d] += ca * dsm * dpsi[j + 1, d]
            g[j, d] -= ca * dsm * dpsi[j, d]
    return total


def lbfgs(fun: Callable[[np.ndarray], tuple[float, np.ndarray]], x0: np.ndarray, lo: np.ndarray, hi: np.ndarray, max_iterations: int = 150,
          tol: float = 1e-7) -> tuple[np.ndarray, float]:
    """Minimise ``fun`` (x -> (value, gradient)) from ``x0`` within the box [lo, hi] with
    ``scipy.optimize.minimize(method="L-BFGS-B")``.

    BLAS is limited to one thread around the call (``threadpoolctl``): on this 75-variable
    problem OpenBLAS's thread pool spent 12 times the CPU of one thread (4.5 s against 0.36 s
    for 20 runs, measured before the limit), and a plan must fit in one core's second."""

    x0 = np.clip(np.asarray(x0, dtype=np.float64), lo, hi)
    with _blas_controller().limit(limits=1, user_api="blas"):
        res = minimize(fun, x0, jac=True, method="L-BFGS-B", bounds=list(zip(lo, hi, strict=True)),
                       options={"maxiter": int(max_iterations), "ftol": tol, "gtol": 1e-9, "maxcor": 8})
    return np.asarray(res.x, dtype=np.float64), float(res.fun)


@functools.cache
def _blas_controller() -> ThreadpoolController:
    """One ``threadpoolctl.ThreadpoolController`` per process (it scans the loaded libraries once)."""

    return ThreadpoolController()


#: clearance margins (in voxels) the smooth cost is minimised with, the best true cost kept: the
#: trilinear optimum sits exactly on l or the required clearance, where the cost's nearest-voxel
#: clearance may read up to half a voxel diagonal less; a margin of 0.4 voxel moves it off that
#: edge (measured on the pillar hall: 8.48 without, 8.01 with; on the zig-zag duct the reverse)
MARGINS_VOXELS = (0.0, 0.4)


def refine_leg(leg: LegProblem, start: np.ndarray, max_iterations: int = 300,
               margins: tuple[float, ...] | None = None) -> Refined:
    """L-BFGS-B (``lbfgs``) on ``SmoothLeg`` from ``start`` (N, 3), once per margin of ``margins``
    (metres; default ``MARGINS_VOXELS`` of the leg's voxel); the lowest true cost, if it is lower
    than the start's. ``max_iterations`` 300: at 120 the legs of the zig-zag duct still hit the
    limit unconverged (plan 26.89 against 24.96 at 300, ``benchmarks/bench_planner_quality.py``);
    the other catalogue corridors converge before 120 (same cost at both)."""
    w0 = np.asarray(start, dtype=np.float64).reshape(leg.n_waypoints, 3)
    c0 = float(leg.evaluate(w0[None])[0])
    best_w, best_c, evals = w0, c0, 0
    for margin in (tuple(m * leg.resolution for m in MARGINS_VOXELS) if margins is None else margins):
        sm = SmoothLeg(leg, w0, margin)
        x, _ = lbfgs(sm.value_grad, w0.ravel(), leg.xl, leg.xu, max_iterations)
        evals += sm.evaluations
        w = x.reshape(leg.n_waypoints, 3)
        c = float(leg.evaluate(w[None])[0])
        if c < best_c:
            best_w, best_c = w, c
    return Refined(w=best_w, cost=best_c, start_cost=c0, evaluations=evals, improved=best_c < c0)
