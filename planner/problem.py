"""The planning problem and the paper's cost function (Eqs. 1-7), vectorised over a population.

A route visits fixed points p_0 (start), p_1..p_K (inspection points, in order), p_K+1 (end).
Each leg p_i -> p_i+1 is an independent optimisation problem (``LegProblem``) over N free
intermediate waypoints (the paper's N = 25), so legs can run in parallel.

Cost of a leg path a, w_1..w_N, b (N + 1 segments), F = b1 F1 + b2 F2 + b3 F3:

- F1 (Eq. 1): length, metres.
- F2 (Eq. 2): every segment is sampled at spacing h <= ``sample_spacing`` (default half the
  map resolution), the first sample at the segment start (so every waypoint is checked). A
  sample with clearance c < l (safety distance) costs k (l - c) per metre of path it stands
  for: F2 = k * sum (l - c_s) h_s. Integrating per metre (not per sample) makes the cost
  independent of the sample spacing. Clearance is the map's distance field at the nearest voxel
  (``mapping.DistanceField.clearance(method="nearest")``); outside the map it is 0.
- Feasibility: a sample with c < uav_radius, or outside the map, makes the path infeasible.
  An infeasible path costs F + ``infeasible_base`` + ``infeasible_scale`` * V, where
  V = sum (r - c_s) h_s (metres x metres of violation; outside the map the depth is r plus the
  distance to the map box), so infeasible paths are ranked by how infeasible they are and every
  infeasible path costs more than any feasible one of sane length. Costs are always finite
  (non-finite waypoints get ``NONFINITE_COST``).
- F3 (Eqs. 3-6): a1 * sum of turning angles between consecutive segments projected on the
  horizontal plane (Eq. 4, computed with atan2(|cross|, dot), so in [0, pi]) + a2 * sum of
  |psi_j - psi_j-1| with the climb angle psi = atan2(dz, horizontal length) (Eq. 5).
  The joined route must be smooth at the fixed points too, while legs stay independent: a leg
  includes as an extra segment 0 the direction of the previous leg's straight chord
  (p_i-1 -> p_i) and as an extra last segment the next leg's chord (p_i+1 -> p_i+2). So the turn
  at a fixed point is charged on both sides against the neighbour's chord, which both legs
  know in advance. ``RouteProblem.breakdown`` scores the joined path with its true turns.

The safety sampling runs in a numba kernel that skips ahead where the distance field proves
no cost is possible: from a sample with clearance c >= l + m (m = sqrt(3) * resolution bounds
the nearest-voxel lookup's error, and the step never crosses the map border) the next
c - l - m metres cannot hold a sample closer than l, so only samples that could cost are
taken at the full spacing. ``skip=False`` samples uniformly and matches the pure-numpy
reference (``leg_terms_numpy``) to rounding; tests compare both.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from planner.errors import PlanError

try:  # numba is a dependency; the numpy reference still works without it
    import numba
except ImportError:  # pragma: no cover
    numba = None

#: Cost given to a path with a non-finite coordinate (NaN/inf from a broken update).
NONFINITE_COST = 1e15

# columns of the per-path terms array
T_F1, T_F2, T_TURN, T_CLIMB, T_VIOL, T_MINC, T_NBAD = range(7)
N_TERMS = 7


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

    def __post_init__(self) -> None:
        for name, val in asdict(self).items():
            if not (isinstance(val, (int, float)) and math.isfinite(val) and val >= 0):
                raise PlanError(f"CostWeights.{name} must be a finite number >= 0, got {val!r}")

    def as_dict(self) -> dict:
        return asdict(self)


# ---------------------------------------------------------------------------------------------
# The kernel


def _leg_terms_py(W, a, b, pd, has_pd, nd, has_nd, field, shape, strides, origin, inv_res, res,
                  lo, hi, l, r, spacing, skip, out):
    """Per path of W (P, N, 3): F1, F2 (unweighted by b2, with k), turn sum, climb sum,
    violation V, min clearance, number of infeasible samples. Written for numba."""
    P = W.shape[0]
    N = W.shape[1]
    half = 0.5 * res
    margin = math.sqrt(3.0) * res
    for p in range(P):
        f1 = 0.0
        f2 = 0.0
        turn = 0.0
        climb = 0.0
        viol = 0.0
        minc = 1e300
        nbad = 0
        bad = False
        px = a[0]
        py = a[1]
        pz = a[2]
        have_prev = has_pd
        hxp = pd[0]
        hyp = pd[1]
        psip = math.atan2(pd[2], math.sqrt(pd[0] * pd[0] + pd[1] * pd[1]))
        for s in range(N + 2):
            if s < N:
                qx = W[p, s, 0]
                qy = W[p, s, 1]
                qz = W[p, s, 2]
            elif s == N:
                qx = b[0]
                qy = b[1]
                qz = b[2]
            else:
                if not has_nd:
                    break
                qx = px + nd[0]
                qy = py + nd[1]
                qz = pz + nd[2]
            dx = qx - px
            dy = qy - py
            dz = qz - pz
            hl = math.sqrt(dx * dx + dy * dy)
            L = math.sqrt(hl * hl + dz * dz)
            if not math.isfinite(L):
                bad = True
                break
            psi = math.atan2(dz, hl)
            if have_prev:
                cr = hxp * dy - hyp * dx
                dt = hxp * dx + hyp * dy
                turn += abs(math.atan2(abs(cr), dt))
                climb += abs(psi - psip)
            have_prev = True
            hxp = dx
            hyp = dy
            psip = psi
            if s == N + 1:
                break
            f1 += L
            # safety samples along p -> q
            n = int(math.ceil(L / spacing))
            if n < 1:
                n = 1
            h0 = L / n
            t = 0.0
            i = 0
            while True:
                if skip:
                    if t >= L - 1e-9 * (L + 1.0) and i > 0:
                        break
                else:
                    if i >= n:
                        break
                    t = i * h0
                frac = t / L if L > 0.0 else 0.0
                x = px + frac * dx
                y = py + frac * dy
                z = pz + frac * dz
                fx = math.floor((x - origin[0]) * inv_res)
                fy = math.floor((y - origin[1]) * inv_res)
                fz = math.floor((z - origin[2]) * inv_res)
                inside = (fx >= 0 and fx < shape[0] and fy >= 0 and fy < shape[1]
                          and fz >= 0 and fz < shape[2])
                if inside:
                    c = field[int(fx) * strides[0] + int(fy) * strides[1] + int(fz)] - half
                    if c < 0.0:
                        c = 0.0
                    depth = r - c
                else:
                    c = 0.0
                    ox = max(lo[0] - x, 0.0, x - hi[0])
                    oy = max(lo[1] - y, 0.0, y - hi[1])
                    oz = max(lo[2] - z, 0.0, z - hi[2])
                    depth = r + math.sqrt(ox * ox + oy * oy + oz * oz)
                step = h0
                if skip and inside and c > l + margin:
                    jump = c - l - margin
                    db = min(x - lo[0], hi[0] - x, y - lo[1], hi[1] - y, z - lo[2], hi[2] - z)
                    if db < jump:
                        jump = db
                    if jump > step:
                        step = jump
                w = h0
                if skip and t + w > L:
                    w = L - t
                if c < minc:
                    minc = c
                if c < l:
                    f2 += (l - c) * w
                if not inside or c < r:
                    nbad += 1
                    if depth > 0.0:
                        viol += depth * w
                t += step
                i += 1
            px = qx
            py = qy
            pz = qz
        if bad:
            out[p, 0] = NONFINITE_COST
            out[p, 1] = 0.0
            out[p, 2] = 0.0
            out[p, 3] = 0.0
            out[p, 4] = NONFINITE_COST
            out[p, 5] = 0.0
            out[p, 6] = 1.0
        else:
            out[p, 0] = f1
            out[p, 1] = f2
            out[p, 2] = turn
            out[p, 3] = climb
            out[p, 4] = viol
            out[p, 5] = minc
            out[p, 6] = nbad


if numba is not None:
    _leg_terms_nb = numba.njit(cache=True, nogil=True)(_leg_terms_py)
else:  # pragma: no cover
    _leg_terms_nb = _leg_terms_py


# ---------------------------------------------------------------------------------------------
# Problems


class LegProblem:
    """One leg a -> b with ``n_waypoints`` free waypoints; the unit the algorithms optimise.

    Decision vector: Cartesian waypoints, ``(P, N, 3)`` or flat ``(P, D)`` with D = 3N in
    x1, y1, z1, x2, ... order, bounded by ``xl``/``xu`` (the leg's search box: the box around a
    and b grown by ``search_margin``, clipped to the map). SPSO/GSPSODE/DE use the spherical
    encoding of ``planner.encoding`` with bounds ``sph_xl``/``sph_xu`` centred on the leg's
    direction. Picklable (the service runs legs in worker processes).
    """

    def __init__(self, a, b, n_waypoints: int, *, field: np.ndarray, grid_shape, origin,
                 resolution: float, map_bounds: np.ndarray, weights: CostWeights,
                 safety_distance: float, uav_radius: float, prev_dir=None, next_dir=None,
                 sample_spacing: float | None = None, search_margin: float | None = None,
                 index: int = 0, skip: bool = True) -> None:
        self.index = int(index)
        self.a = np.asarray(a, dtype=np.float64).reshape(3)
        self.b = np.asarray(b, dtype=np.float64).reshape(3)
        self.n_waypoints = int(n_waypoints)
        self.dim = 3 * self.n_waypoints
        self.weights = weights
        self.safety_distance = float(safety_distance)
        self.uav_radius = float(uav_radius)
        self.prev_dir = None if prev_dir is None else _unit(prev_dir)
        self.next_dir = None if next_dir is None else _unit(next_dir)
        self._field = np.ascontiguousarray(field, dtype=np.float32).ravel()
        self._shape = np.asarray(grid_shape, dtype=np.int64)
        self._strides = np.array([self._shape[1] * self._shape[2], self._shape[2], 1], dtype=np.int64)
        self._origin = np.asarray(origin, dtype=np.float64)
        self.resolution = float(resolution)
        self.map_bounds = np.asarray(map_bounds, dtype=np.float64)
        self.sample_spacing = float(sample_spacing) if sample_spacing else 0.5 * self.resolution
        self.skip = bool(skip)
        self.n_evaluated = 0  # paths scored so far (all entry points)
        self.chord = float(np.linalg.norm(self.b - self.a))
        lo = np.minimum(self.a, self.b)
        hi = np.maximum(self.a, self.b)
        if search_margin is not None:
            m = float(search_margin)
            lo, hi = lo - m, hi + m
        else:
            lo, hi = self.map_bounds[0].copy(), self.map_bounds[1].copy()
        self.box = np.stack([np.maximum(lo, self.map_bounds[0]), np.minimum(hi, self.map_bounds[1])])
        self.xl = np.tile(self.box[0], self.n_waypoints)
        self.xu = np.tile(self.box[1], self.n_waypoints)
        # pymoo-style attributes
        self.n_var = self.dim
        self.n_obj = 1
        from planner.encoding import spherical_bounds

        self.sph_lo, self.sph_hi = spherical_bounds(self.a, self.b, self.n_waypoints)
        self.sph_xl = self.sph_lo.ravel()
        self.sph_xu = self.sph_hi.ravel()

    # -- scoring ------------------------------------------------------------------------
    def terms(self, W: np.ndarray, backend: str = "numba") -> np.ndarray:
        """(P, N, 3) -> (P, 7) raw terms (see T_* columns); ``backend`` numba or numpy."""
        W = np.ascontiguousarray(W, dtype=np.float64)
        if W.ndim != 3 or W.shape[1:] != (self.n_waypoints, 3):
            raise PlanError(f"leg {self.index}: waypoints must have shape (P, {self.n_waypoints}, 3), got {W.shape}")
        self.n_evaluated += W.shape[0]
        if backend == "numpy":
            return leg_terms_numpy(self, W)
        out = np.empty((W.shape[0], N_TERMS), dtype=np.float64)
        pd = self.prev_dir if self.prev_dir is not None else np.zeros(3)
        nd = self.next_dir if self.next_dir is not None else np.zeros(3)
        _leg_terms_nb(W, self.a, self.b, pd, self.prev_dir is not None, nd, self.next_dir is not None,
                      self._field, self._shape, self._strides, self._origin, 1.0 / self.resolution,
                      self.resolution, self.map_bounds[0], self.map_bounds[1], self.safety_distance,
                      self.uav_radius, self.sample_spacing, self.skip, out)
        return out

    def cost_from_terms(self, T: np.ndarray) -> np.ndarray:
        w = self.weights
        f3 = w.a1 * T[:, T_TURN] + w.a2 * T[:, T_CLIMB]
        cost = w.b1 * T[:, T_F1] + w.b2 * w.k * T[:, T_F2] + w.b3 * f3
        infeasible = T[:, T_NBAD] > 0
        cost = np.where(infeasible, cost + w.infeasible_base + w.infeasible_scale * T[:, T_VIOL], cost)
        return np.minimum(np.nan_to_num(cost, nan=NONFINITE_COST, posinf=NONFINITE_COST), NONFINITE_COST)

    def evaluate(self, W: np.ndarray, backend: str = "numba") -> np.ndarray:
        """Costs of Cartesian waypoint sets ``(..., N, 3) -> (...)``; always finite."""
        W = np.asarray(W, dtype=np.float64)
        lead = W.shape[:-2]
        flat = W.reshape((-1, self.n_waypoints, 3)) if W.ndim >= 2 else W
        return self.cost_from_terms(self.terms(flat, backend)).reshape(lead)

    def evaluate_flat(self, X: np.ndarray) -> np.ndarray | float:
        """(P, D) -> (P,) costs; (D,) -> float."""
        X = np.asarray(X, dtype=np.float64)
        if X.shape[-1] != self.dim or X.ndim > 2:
            raise PlanError(f"leg {self.index}: decision vectors must have shape (P, {self.dim}) or ({self.dim},), got {X.shape}")
        c = self.evaluate(X.reshape(X.shape[:-1] + (self.n_waypoints, 3)))
        return float(c) if X.ndim == 1 else c

    def scipy_objective(self, x: np.ndarray):
        """For ``scipy.optimize`` (``differential_evolution(vectorized=True)`` passes (D, S))."""
        x = np.asarray(x, dtype=np.float64)
        return self.evaluate_flat(x) if x.ndim == 1 else self.evaluate_flat(x.T)

    @property
    def scipy_bounds(self) -> list[tuple[float, float]]:
        return list(zip(self.xl.tolist(), self.xu.tolist()))

    def _evaluate(self, x, out, *args, **kwargs) -> None:
        """pymoo ``Problem._evaluate`` signature: x (P, D) -> out["F"] (P, 1)."""
        out["F"] = np.asarray(self.evaluate_flat(np.atleast_2d(x))).reshape(-1, 1)

    # spherical encoding
    def to_cartesian(self, S: np.ndarray) -> np.ndarray:
        from planner.encoding import spherical_to_cartesian

        return spherical_to_cartesian(S, self.a)

    def to_spherical(self, W: np.ndarray) -> np.ndarray:
        from planner.encoding import cartesian_to_spherical

        return cartesian_to_spherical(W, self.a)

    def evaluate_spherical(self, S: np.ndarray) -> np.ndarray:
        """(P, N, 3) spherical (rho, psi, phi) -> (P,) costs."""
        return self.evaluate(self.to_cartesian(S))

    def straight_line(self) -> np.ndarray:
        """(N, 3) waypoints evenly spaced on the chord a -> b."""
        t = np.arange(1, self.n_waypoints + 1)[:, None] / (self.n_waypoints + 1)
        return self.a + t * (self.b - self.a)

    def random_cartesian(self, population: int, rng: np.random.Generator) -> np.ndarray:
        """(P, N, 3) uniform in the leg's search box (the common initialisation of Cartesian
        encodings), sorted along the chord so a random path still runs a -> b."""
        W = rng.uniform(self.box[0], self.box[1], size=(population, self.n_waypoints, 3))
        u = (self.b - self.a) / max(self.chord, 1e-12)
        order = np.argsort((W - self.a) @ u, axis=1, kind="stable")
        return np.take_along_axis(W, order[..., None], axis=1)

    def random_spherical(self, population: int, rng: np.random.Generator) -> np.ndarray:
        """(P, N, 3) spherical vectors uniform in ``sph_lo``/``sph_hi``."""
        return rng.uniform(self.sph_lo, self.sph_hi, size=(population, self.n_waypoints, 3))

    def breakdown(self, w: np.ndarray) -> dict:
        """Cost breakdown of one path (N, 3), from the dense numpy reference (no skipping)."""
        T = self.terms(np.asarray(w, dtype=np.float64)[None], backend="numpy")
        return _breakdown(T[0], self.cost_from_terms(T)[0], self.weights)

    def __repr__(self) -> str:
        return (f"LegProblem(index={self.index}, a={self.a.tolist()}, b={self.b.tolist()}, "
                f"N={self.n_waypoints}, chord={self.chord:.2f} m)")


def _breakdown(t: np.ndarray, cost: float, w: CostWeights) -> dict:
    return {"cost": float(cost), "F1": float(t[T_F1]), "F2": float(w.k * t[T_F2]),
            "F3": float(w.a1 * t[T_TURN] + w.a2 * t[T_CLIMB]),
            "turn_rad": float(t[T_TURN]), "climb_change_rad": float(t[T_CLIMB]),
            "min_clearance": float(t[T_MINC]), "feasible": bool(t[T_NBAD] == 0),
            "violation": float(t[T_VIOL]), "length": float(t[T_F1])}


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64).reshape(3)
    n = np.linalg.norm(v)
    return v / n if n > 0 else v


def leg_terms_numpy(leg: LegProblem, W: np.ndarray) -> np.ndarray:
    """Pure-numpy reference of the kernel (uniform sampling, no skipping): (P, N, 3) -> (P, 7)."""
    P, N = W.shape[0], W.shape[1]
    pts = np.concatenate([np.broadcast_to(leg.a, (P, 1, 3)), W, np.broadcast_to(leg.b, (P, 1, 3))], axis=1)
    seg = np.diff(pts, axis=1)  # (P, N+1, 3)
    out = np.zeros((P, N_TERMS))
    finite = np.isfinite(seg).all(axis=(1, 2))
    seg = np.where(finite[:, None, None], seg, 0.0)
    pts = np.where(finite[:, None, None], pts, 0.0)
    L = np.sqrt((seg[..., :2] ** 2).sum(-1) + seg[..., 2] ** 2)
    out[:, T_F1] = L.sum(1)
    dirs = seg
    if leg.prev_dir is not None:
        dirs = np.concatenate([np.broadcast_to(leg.prev_dir, (P, 1, 3)), dirs], axis=1)
    if leg.next_dir is not None:
        dirs = np.concatenate([dirs, np.broadcast_to(leg.next_dir, (P, 1, 3))], axis=1)
    h = dirs[..., :2]
    cr = h[:, :-1, 0] * h[:, 1:, 1] - h[:, :-1, 1] * h[:, 1:, 0]
    dt = (h[:, :-1] * h[:, 1:]).sum(-1)
    out[:, T_TURN] = np.abs(np.arctan2(np.abs(cr), dt)).sum(1)
    psi = np.arctan2(dirs[..., 2], np.sqrt((h ** 2).sum(-1)))
    out[:, T_CLIMB] = np.abs(np.diff(psi, axis=1)).sum(1)
    # samples: i * h0 along each segment, i = 0..n-1
    n = np.maximum(np.ceil(L / leg.sample_spacing).astype(np.int64), 1)
    h0 = L / n
    flat_n = n.ravel()
    rep = np.repeat(np.arange(flat_n.size), flat_n)
    i = np.arange(rep.size) - np.repeat(np.cumsum(flat_n) - flat_n, flat_n)
    Lr = L.ravel()[rep]
    t = i * h0.ravel()[rep]
    frac = np.divide(t, Lr, out=np.zeros_like(t), where=Lr > 0)
    p0 = pts[:, :-1].reshape(-1, 3)[rep]
    x = p0 + frac[:, None] * seg.reshape(-1, 3)[rep]
    fidx = np.floor((x - leg._origin) * (1.0 / leg.resolution))
    inside = np.all((fidx >= 0) & (fidx < leg._shape), axis=1)
    lin = np.where(inside, fidx.astype(np.int64) @ leg._strides, 0)
    c = np.where(inside, np.maximum(leg._field[lin].astype(np.float64) - 0.5 * leg.resolution, 0.0), 0.0)
    over = np.maximum(np.maximum(leg.map_bounds[0] - x, x - leg.map_bounds[1]), 0.0)
    depth = np.where(inside, leg.uav_radius - c, leg.uav_radius + np.sqrt((over ** 2).sum(1)))
    w = h0.ravel()[rep]
    owner = rep // (N + 1)
    l = leg.safety_distance
    out[:, T_F2] = np.bincount(owner, np.where(c < l, (l - c) * w, 0.0), minlength=P)
    badm = ~inside | (c < leg.uav_radius)
    out[:, T_VIOL] = np.bincount(owner, np.where(badm & (depth > 0), depth * w, 0.0), minlength=P)
    out[:, T_NBAD] = np.bincount(owner, badm.astype(np.float64), minlength=P)
    minc = np.full(P, np.inf)
    np.minimum.at(minc, owner, c)
    out[:, T_MINC] = minc
    out[~finite] = [NONFINITE_COST, 0, 0, 0, NONFINITE_COST, 0, 1]
    return out


class RouteProblem:
    """Start -> inspection points (in order) -> end on a map: one ``LegProblem`` per leg."""

    def __init__(self, map, fixed_points, n_waypoints: int = 25, weights: CostWeights | None = None,
                 safety_distance: float = 0.5, uav_radius: float = 0.25, *, name: str | None = None,
                 scene: str | None = None, sample_spacing: float | None = None,
                 search_margin: float | None = "auto", skip: bool = True) -> None:
        self.map = map
        self.name = name or getattr(map, "name", "map")
        self.scene = scene
        self.weights = weights if weights is not None else CostWeights()
        if not isinstance(self.weights, CostWeights):
            raise PlanError(f"weights must be a CostWeights, got {type(weights).__name__}")
        try:
            fp = np.asarray(fixed_points, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise PlanError(f"fixed points must be a list of [x, y, z] in metres ({exc})") from exc
        if fp.ndim != 2 or fp.shape[1] != 3 or len(fp) < 2:
            raise PlanError(f"fixed points must be at least two [x, y, z] (start and end), got shape {fp.shape}")
        if not np.isfinite(fp).all():
            raise PlanError("fixed points must be finite numbers")
        if not isinstance(n_waypoints, (int, np.integer)) or n_waypoints < 1:
            raise PlanError(f"n_waypoints must be an integer >= 1, got {n_waypoints!r}")
        r, l = float(uav_radius), float(safety_distance)
        if not (math.isfinite(r) and r >= 0):
            raise PlanError(f"uav_radius must be >= 0 metres, got {uav_radius}")
        if not (math.isfinite(l) and l >= r):
            raise PlanError(f"safety_distance must be >= uav_radius ({r} m), got {safety_distance}")
        if sample_spacing is not None and not (math.isfinite(sample_spacing) and sample_spacing > 0):
            raise PlanError(f"sample_spacing must be a positive number of metres, got {sample_spacing}")
        self.fixed_points = fp
        self.n_waypoints = int(n_waypoints)
        self.safety_distance, self.uav_radius = l, r
        self.sample_spacing = sample_spacing
        names = _point_names(len(fp))
        inside = map.contains(fp)
        for i in np.flatnonzero(~inside):
            raise PlanError(f"{names[i]} {fp[i].round(3).tolist()} is outside the map "
                            f"(bounds {np.round(map.bounds, 3).tolist()})")
        clear = map.clearance(fp)
        for i in np.flatnonzero(clear < r):
            raise PlanError(f"{names[i]} {fp[i].round(3).tolist()} is {clear[i]:.2f} m from an obstacle, "
                            f"closer than the UAV radius {r} m (inside or touching an obstacle)")
        for i in range(len(fp) - 1):
            if np.linalg.norm(fp[i + 1] - fp[i]) < 1e-6:
                raise PlanError(f"{names[i]} and {names[i + 1]} are the same point: a leg needs two distinct ends")
        self.legs: list[LegProblem] = []
        dfield = map.distance
        for i in range(len(fp) - 1):
            a, b = fp[i], fp[i + 1]
            chord = float(np.linalg.norm(b - a))
            margin = max(3.0, 0.5 * chord) if search_margin == "auto" else search_margin
            self.legs.append(LegProblem(
                a, b, self.n_waypoints, field=dfield.centre_distance, grid_shape=map.grid.shape,
                origin=map.grid.origin, resolution=map.resolution, map_bounds=map.bounds,
                weights=self.weights, safety_distance=l, uav_radius=r,
                prev_dir=(fp[i] - fp[i - 1]) if i > 0 else None,
                next_dir=(fp[i + 2] - fp[i + 1]) if i + 2 < len(fp) else None,
                sample_spacing=sample_spacing, search_margin=margin, index=i, skip=skip))

    @property
    def n_legs(self) -> int:
        return len(self.legs)

    def join(self, leg_waypoints: list[np.ndarray]) -> tuple[np.ndarray, list[int]]:
        """Leg waypoint sets -> full path (M, 3) with fixed points, and their indices in it."""
        parts, idx = [self.fixed_points[:1]], [0]
        for i, w in enumerate(leg_waypoints):
            parts += [np.asarray(w, dtype=np.float64).reshape(-1, 3), self.fixed_points[i + 1:i + 2]]
            idx.append(idx[-1] + len(parts[-2]) + 1)
        return np.vstack(parts), idx

    def breakdown(self, path: np.ndarray) -> dict:
        """Cost breakdown of a whole joined path (M, 3) including its fixed points: the true
        turns at the fixed points, dense sampling. ``cost`` is F of the joined path."""
        path = np.asarray(path, dtype=np.float64)
        if path.ndim != 2 or path.shape[1] != 3 or len(path) < 2:
            raise PlanError(f"path must have shape (M, 3) with M >= 2, got {path.shape}")
        whole = LegProblem(path[0], path[-1], len(path) - 2, field=self.map.distance.centre_distance,
                           grid_shape=self.map.grid.shape, origin=self.map.grid.origin,
                           resolution=self.map.resolution, map_bounds=self.map.bounds,
                           weights=self.weights, safety_distance=self.safety_distance,
                           uav_radius=self.uav_radius, sample_spacing=self.sample_spacing)
        return whole.breakdown(path[1:-1]) if len(path) > 2 else whole.breakdown(np.zeros((0, 3)))

    def describe(self) -> dict:
        return {"name": self.name, "scene": self.scene, "fixed_points": self.fixed_points.tolist(),
                "n_waypoints": self.n_waypoints, "safety_distance": self.safety_distance,
                "uav_radius": self.uav_radius, "weights": self.weights.as_dict(), "legs": self.n_legs}

    @classmethod
    def from_scene(cls, scene, **kw) -> "RouteProblem":
        kw.setdefault("safety_distance", scene.safety_distance)
        kw.setdefault("uav_radius", scene.uav_radius)
        return cls(scene.map, scene.fixed_points, name=scene.name, scene=scene.name, **kw)


def _point_names(n: int) -> list[str]:
    return ["start"] + [f"inspection point {i}" for i in range(1, n - 1)] + ["end"]
