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
  (``mapping.DistanceField.clearance(method="nearest")``), capped by the distance to the border
  of the leg's region (``region_field``: the box around the leg's two fixed points grown by
  ``search_margin``, default max(3 m, chord / 4), clipped to the map), so that border counts as
  an obstacle; outside the region it is 0. The region bounds every encoding alike (it is the
  Cartesian encodings' box, ``LegProblem.box``) and keeps a leg's data small (cache, pickling).
- Feasibility: a sample with c < uav_radius, or outside the region, makes the path infeasible.
  An infeasible path costs F + ``infeasible_base`` + ``infeasible_scale`` * V, where
  V = sum (r - c_s) h_s (metres x metres of violation; outside the region the depth is r plus
  the distance to the region), so infeasible paths are ranked by how infeasible they are and every
  infeasible path costs more than any feasible one of sane length. Costs are always finite
  (non-finite waypoints get ``NONFINITE_COST``).
- Required clearance (the product's, not the paper's; ``required_clearance``, None by default): a
  plan made for flight keeps UAV radius + the vehicle's tracking margin. Every metre of path
  closer than it costs ``clearance_scale`` per metre of shortfall, Q = sum (q - c_s)^+ h_s (column
  ``T_REQ``): an exact L1 penalty, steeper than any detour the corridor offers, so the optimum
  keeps q wherever the corridor has room, and passes a gap narrower than 2q through its middle
  (``planner.safety`` lists such places). The skip radius then counts from max(l, q).
- F3 (Eqs. 3-6): a1 * sum of turning angles between consecutive segments projected on the
  horizontal plane (Eq. 4, computed with atan2(|cross|, dot), so in [0, pi]) + a2 * sum of
  |psi_j - psi_j-1| with the climb angle psi = atan2(dz, horizontal length) (Eq. 5).
  The joined route must be smooth at the fixed points too, while legs stay independent: a leg
  includes as an extra segment 0 the direction of the previous leg's straight chord
  (p_i-1 -> p_i) and as an extra last segment the next leg's chord (p_i+1 -> p_i+2). So the turn
  at a fixed point is charged on both sides against the neighbour's chord, which both legs
  know in advance. ``RouteProblem.breakdown`` scores the joined path with its true turns.

On a sparse map (``mapping.SparseMap``, a corridor whose bounding box is too large for a dense
grid) the region's field is computed on demand and stored as 8^3 bricks (``sparse_region_field``;
values capped at the map's clearance cap, at least l + 1 m, which no cost term reads past); the
kernel looks voxels up through the brick table, a missing brick being obstacle. The margin is
max(3 m, min(chord / 4, 10 m)) there, and ``RouteProblem.breakdown`` scores a joined path leg by
leg on the legs' regions.

The safety sampling runs in a numba kernel that skips ahead where it is proven that no sample
could cost anything: ``safe_radius`` gives per voxel a radius (from the 1-Lipschitz clearance
field itself: c - l - sqrt(3) res) such that from a sample in voxel v every point within that
radius has clearance >= l and lies inside the region; the kernel jumps to where that ball ends (carrying the ball over
to the next segment) and samples at the full spacing only near obstacles, where the cost is. The
skipped samples would have added exactly 0 to F2 and nothing to the infeasibility, so F2 differs
from uniform sampling only by where the samples fall. ``skip=False`` samples uniformly and
matches the pure-numpy reference (``leg_terms_numpy``) to rounding; tests compare both.
Outside the region the samples are spaced by the distance to the region (they only rank an
infeasible path).

Why one module of ~900 lines: the cost is defined once here, three ways that must agree to
rounding: the numba kernel the optimisers call, its pure-numpy reference the tests compare it
with, and ``LegProblem``, which lays out the arrays both read (the leg region's clearance grid,
the brick table of sparse maps, the skip radii). A change to the cost or to that layout touches
all three, and the tests that pin them together read this one file.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
import numpy.typing as npt
from scipy import ndimage

from mapping.interface import CorridorMap, LegField
from mapping.sparse_map import BRICK, brick_cell_index, brick_slot_index
from planner.encoding import _jit, cartesian_to_spherical, sph_step, spherical_bounds, spherical_to_cartesian
from planner.errors import PlanError
from planner.route_checks import check_clearance, check_route, point_names
from planner.weights import CostWeights

if TYPE_CHECKING:  # a scene's file reading (yaml, the map loaders) is not the cost's to import
    from mapping.scenes import Scene

#: Cost given to a path with a non-finite coordinate (NaN/inf from a broken update).
NONFINITE_COST = 1e15

#: a bricked leg field's lookups, compiled for the kernels (``mapping.sparse_map``'s one brick size
#: and index arithmetic)
jit_brick_slot = _jit(brick_slot_index)
jit_brick_cell = _jit(brick_cell_index)
_EMPTY_TABLE = np.zeros(0, dtype=np.int32)
_EMPTY_STR = np.zeros(2, dtype=np.int64)


class FieldArrays(NamedTuple):
    """A leg's clearance field as the compiled kernels take it, in their argument order (here and
    in planner.refine): a dense grid or a sparse map's bricks, flat, with the strides to index it."""

    field: np.ndarray     # float32 centre distances, flat (the dense cells, or the bricks' cells)
    shape: np.ndarray     # (3,) int64 cells of the region
    strides: np.ndarray   # (3,) int64 of the dense cell index
    bricked: bool
    btab: np.ndarray      # int32 brick table, flat (empty when dense)
    bstr: np.ndarray      # (2,) int64 strides of the brick table
    origin: np.ndarray    # (3,) float64 corner of cell (0, 0, 0)

# columns of the per-path terms array
T_F1, T_F2, T_TURN, T_CLIMB, T_VIOL, T_MINC, T_NBAD, T_REQ = range(8)
N_TERMS = 8


# ---------------------------------------------------------------------------------------------
# The kernel

_TAN_PI_8 = math.tan(math.pi / 8)
_ATAN_C = (0.9999999999955764, -0.33333333191655223, 0.19999987527135768, -0.1428523066302667,
           0.11101213130472473, -0.08975313957295238, 0.06906879710395501, -0.03660492068181071)
_C0, _C1, _C2, _C3, _C4, _C5, _C6, _C7 = _ATAN_C


@_jit
def fast_atan2(y: float, x: float) -> float:
    """atan2 to ~2e-13 rad (least-squares odd polynomial on [0, tan(pi/8)] after the usual
    reductions); about 5x faster than the libm call in numba, and the angles dominate the
    kernel's time. The numpy reference uses ``numpy.arctan2``."""
    ax = abs(x)
    ay = abs(y)
    mx = max(ax, ay)
    a = min(ax, ay) / (mx if mx > 0.0 else 1.0)
    big = a > _TAN_PI_8
    t = (a - 1.0) / (a + 1.0) if big else a
    z = t * t
    r = (math.pi / 4 if big else 0.0) + t * (_C0 + z * (_C1 + z * (_C2 + z * (_C3 + z * (_C4 + z * (_C5 + z * (_C6 + z * _C7)))))))
    r = math.pi / 2 - r if ay > ax else r
    r = math.pi - r if x < 0.0 else r
    return -r if y < 0.0 else r


def _leg_terms_py(W: np.ndarray, sph: bool, a: np.ndarray, b: np.ndarray, pd: np.ndarray, has_pd: bool,
                  nd: np.ndarray, has_nd: bool, field: np.ndarray, shape: np.ndarray, strides: np.ndarray,
                  origin: np.ndarray, inv_res: float, res: float, lo: np.ndarray, hi: np.ndarray, l: float,
                  r: float, q: float, spacing: float, skip: bool, bricked: bool, btab: np.ndarray,
                  bstr: np.ndarray, out: np.ndarray) -> None:
    """Per path of W (P, N, 3): F1, F2 (unweighted by b2, with k), turn sum, climb sum,
    violation V, min clearance, number of infeasible samples, shortfall Q below the required
    clearance ``q``. Written for numba. With ``sph`` W holds spherical vectors (rho, psi, phi),
    chained from a like ``spherical_to_cartesian``."""
    P = W.shape[0]
    N = W.shape[1]
    half = 0.5 * res
    nx = float(shape[0])
    ny = float(shape[1])
    nz = float(shape[2])
    s0 = strides[0]
    s1 = strides[1]
    for p in range(P):
        f1 = 0.0
        f2 = 0.0
        turn = 0.0
        climb = 0.0
        viol = 0.0
        minc = 1e300
        nbad = 0
        short = 0.0
        bad = False
        px = a[0]
        py = a[1]
        pz = a[2]
        have_prev = has_pd
        hxp = pd[0]
        hyp = pd[1]
        R = 0.0  # radius of the current safe ball (skip mode)
        bx = 0.0
        by = 0.0
        bz = 0.0
        psip = fast_atan2(pd[2], math.sqrt(pd[0] * pd[0] + pd[1] * pd[1]))
        for s in range(N + 2):
            if s < N:
                if sph:
                    sx, sy, sz = sph_step(W[p, s, 0], W[p, s, 1], W[p, s, 2])
                    qx = px + sx
                    qy = py + sy
                    qz = pz + sz
                else:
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
            psi = fast_atan2(dz, hl)
            if have_prev:
                cr = hxp * dy - hyp * dx
                dt = hxp * dx + hyp * dy
                turn += fast_atan2(abs(cr), dt)
                climb += abs(psi - psip)
            have_prev = True
            hxp = dx
            hyp = dy
            psip = psi
            if s == N + 1:
                break
            f1 += L
            # safety samples along p -> q: uniform at i * h0, or (skip) only where the last
            # safe ball (centre bx.., radius R: no point in it can be closer than l) ends
            n = int(math.ceil(L / spacing))
            if n < 1:
                n = 1
            h0 = L / n
            t = 0.0
            iL = 1.0 / L if L > 0.0 else 0.0
            ux = dx * iL
            uy = dy * iL
            uz = dz * iL
            gx = (px - origin[0]) * inv_res
            gy = (py - origin[1]) * inv_res
            gz = (pz - origin[2]) * inv_res
            gux = ux * inv_res
            guy = uy * inv_res
            guz = uz * inv_res
            if skip and R > 0.0:
                vx = px - bx
                vy = py - by
                vz = pz - bz
                bb = ux * vx + uy * vy + uz * vz
                cc = vx * vx + vy * vy + vz * vz - R * R
                if cc < 0.0:
                    t = -bb + math.sqrt(bb * bb - cc)
            i = 0
            while True:
                if skip:
                    if t >= L:
                        break
                else:
                    if i >= n:
                        break
                    t = i * h0
                fx = gx + t * gux  # grid coordinates of the sample
                fy = gy + t * guy
                fz = gz + t * guz
                inside = (fx >= 0.0) & (fx < nx) & (fy >= 0.0) & (fy < ny) & (fz >= 0.0) & (fz < nz)
                if inside:
                    if bricked:  # brick table lookup (sparse maps): a missing brick is all obstacle
                        ix = int(fx)
                        iy = int(fy)
                        iz = int(fz)
                        slot = btab[jit_brick_slot(ix, iy, iz, bstr)]
                        if slot < 0:
                            c = 0.0
                            sr = 0.0
                        else:
                            lin = 2 * jit_brick_cell(slot, ix, iy, iz)
                            c = max(field[lin] - half, 0.0)
                            sr = field[lin + 1]
                    else:
                        lin = 2 * (int(fx) * s0 + int(fy) * s1 + int(fz))
                        c = max(field[lin] - half, 0.0)
                        sr = field[lin + 1]
                    dout = 0.0
                else:
                    x = px + t * ux
                    y = py + t * uy
                    z = pz + t * uz
                    c = 0.0
                    ox = max(lo[0] - x, 0.0, x - hi[0])
                    oy = max(lo[1] - y, 0.0, y - hi[1])
                    oz = max(lo[2] - z, 0.0, z - hi[2])
                    dout = math.sqrt(ox * ox + oy * oy + oz * oz)
                # branch-free accumulation (mispredicted branches cost more than the arithmetic)
                step = h0
                if skip:
                    R = 0.0
                    if inside:
                        if sr > 0.0:
                            R = sr
                            bx = px + t * ux
                            by = py + t * uy
                            bz = pz + t * uz
                            step = max(step, R)
                    else:
                        step = max(step, dout)  # outside: coarse steps, the violation only ranks the path
                w = min(step, L - t)
                minc = min(minc, c)
                f2 += max(l - c, 0.0) * w
                short += max(q - c, 0.0) * w
                bad = (c < r) | (not inside)
                nbad += bad
                viol += (r - c + dout) * w if bad else 0.0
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
            out[p, 7] = 0.0
        else:
            out[p, 0] = f1
            out[p, 1] = f2
            out[p, 2] = turn
            out[p, 3] = climb
            out[p, 4] = viol
            out[p, 5] = minc
            out[p, 6] = nbad
            out[p, 7] = short


@_jit
def _combine(T: np.ndarray, wv: np.ndarray, out: np.ndarray) -> None:
    """Cost per row of terms T with weight vector (b1, b2 k, b3 a1, b3 a2, base, scale,
    clearance scale or 0 without a required clearance)."""
    for p in range(T.shape[0]):
        c = wv[0] * T[p, 0] + wv[1] * T[p, 1] + wv[2] * T[p, 2] + wv[3] * T[p, 3] + wv[6] * T[p, 7]
        if T[p, 6] > 0:
            c = c + wv[4] + wv[5] * T[p, 4]
        if not (c < NONFINITE_COST):  # also catches NaN
            c = NONFINITE_COST
        out[p] = c


_leg_terms_nb = _jit(_leg_terms_py)


# ---------------------------------------------------------------------------------------------
# Problems


@_jit
def _nearest_clearance(X: np.ndarray, field: np.ndarray, shape: np.ndarray, strides: np.ndarray, bricked: bool,
                       btab: np.ndarray, bstr: np.ndarray, origin: np.ndarray, inv_res: float,
                       half: float) -> np.ndarray:
    """``LegProblem.clearance`` in one compiled pass: the nearest voxel's centre distance minus
    half a voxel (never below 0), 0 outside the region or in a brick with no free voxel (the
    reference search reads it thousands of times a plan, a few points each)."""
    out = np.zeros(X.shape[0])
    for s in range(X.shape[0]):
        g0 = np.floor((X[s, 0] - origin[0]) * inv_res)
        g1 = np.floor((X[s, 1] - origin[1]) * inv_res)
        g2 = np.floor((X[s, 2] - origin[2]) * inv_res)
        if not (g0 >= 0 and g1 >= 0 and g2 >= 0 and g0 < shape[0] and g1 < shape[1] and g2 < shape[2]):
            continue
        ix, iy, iz = int(g0), int(g1), int(g2)
        if bricked:
            slot = btab[jit_brick_slot(ix, iy, iz, bstr)]
            if slot < 0:
                continue
            v = float(field[jit_brick_cell(slot, ix, iy, iz)])
        else:
            v = float(field[ix * strides[0] + iy * strides[1] + iz])
        out[s] = max(v - half, 0.0)
    return out


@dataclass(frozen=True)
class Scoring:
    """How paths are scored, the same for every leg of a route and for its joined path: the
    cost weights, the safety distance l and UAV radius r (metres), the required clearance (see
    ``LegProblem``), the sampling step along the path (None: half a voxel) and whether the
    kernel skips through open space (``skip``, see the module docstring)."""

    weights: CostWeights
    safety_distance: float
    uav_radius: float
    required_clearance: float | None = None
    sample_spacing: float | None = None
    skip: bool = True


class LegProblem:
    """One leg a -> b with ``n_waypoints`` free waypoints; the unit the algorithms optimise.

    Decision vector: Cartesian waypoints, ``(P, N, 3)`` or flat ``(P, D)`` with D = 3N in
    x1, y1, z1, x2, ... order, bounded by ``xl``/``xu`` (the leg's search box: the box around a
    and b grown by ``search_margin``, clipped to the map). SPSO/GSPSODE/DE use the spherical
    encoding of ``planner.encoding`` with bounds ``sph_xl``/``sph_xu`` centred on the leg's
    direction. Picklable (the service runs legs in worker processes).
    """

    def __init__(self, a: npt.ArrayLike, b: npt.ArrayLike, n_waypoints: int, region: LegField, resolution: float,
                 scoring: Scoring, *, prev_dir: npt.ArrayLike | None = None, next_dir: npt.ArrayLike | None = None,
                 index: int = 0) -> None:
        """``region``: the leg region's clearance field (``CorridorMap.leg_field``) on the map's
        grid of ``resolution`` metres; ``scoring``: how paths are scored; ``prev_dir``,
        ``next_dir``: the neighbouring legs' directions (the smoothness at the fixed points);
        ``index``: the leg's place in the route (its messages name it).

        ``scoring.required_clearance``: None, or the clearance a plan for flight must keep (UAV radius +
        the vehicle's tracking margin, >= the UAV radius): every metre of path closer than it costs
        ``weights.clearance_scale`` per metre of shortfall, a penalty steeper than any detour the
        corridor offers, so the optimum keeps it wherever the corridor has room (an exact L1
        penalty) and passes a narrower gap as far from its walls as it can.
        ``region.dense``: the leg region's clearance grid (``region_field``), (nx, ny, nz) float32
        metres between voxel centres, with the region's border folded in; ``region.origin`` its
        minimum corner. Or ``region.bricks`` (a sparse map's region, ``sparse_region_field``):
        (brick table (bx, by, bz) int32 of slots, -1 = all obstacle; (K, 8, 8, 8) float32
        blocks; the region's shape in voxels): the same values, stored only where there is
        free space."""
        field, bricks, origin = region.dense, region.bricks, region.origin
        self.scoring = scoring
        self.index = int(index)
        self.a = np.asarray(a, dtype=np.float64).reshape(3)
        self.b = np.asarray(b, dtype=np.float64).reshape(3)
        self.n_waypoints = int(n_waypoints)
        self.dim = 3 * self.n_waypoints
        self.weights = scoring.weights
        self.safety_distance = float(scoring.safety_distance)
        self.uav_radius = float(scoring.uav_radius)
        self.required_clearance = check_required_clearance(scoring.required_clearance, self.uav_radius)
        self.prev_dir = None if prev_dir is None else _unit(prev_dir)
        self.next_dir = None if next_dir is None else _unit(next_dir)
        self._btab3: np.ndarray | None = None
        self._field3: np.ndarray | None = None
        if bricks is not None:
            table, blocks, shape = bricks
            self._btab3 = np.ascontiguousarray(table, dtype=np.int32)
            self._bdata = np.ascontiguousarray(blocks, dtype=np.float32).reshape(-1, BRICK, BRICK, BRICK)
            self._bstr = np.array([self._btab3.shape[1] * self._btab3.shape[2], self._btab3.shape[2]], dtype=np.int64)
            self._shape = np.asarray(shape, dtype=np.int64)
        else:
            field = np.asarray(field)
            if field.ndim != 3:
                raise PlanError(f"leg {index}: the clearance field must be a 3-D grid, got shape {field.shape}")
            self._shape = np.asarray(field.shape, dtype=np.int64)
            self._field3 = np.ascontiguousarray(field, dtype=np.float32)
        self._strides = np.array([self._shape[1] * self._shape[2], self._shape[2], 1], dtype=np.int64)
        self._origin = np.asarray(origin, dtype=np.float64).reshape(3)
        self.resolution = float(resolution)
        self.box = np.stack([self._origin, self._origin + self._shape * self.resolution])
        self.map_bounds = self.box  # the leg's world: outside it is "outside the map"
        self.sample_spacing = float(scoring.sample_spacing) if scoring.sample_spacing else 0.5 * self.resolution
        self.skip = bool(scoring.skip)
        self.n_evaluated = 0  # paths scored so far (all entry points)
        self.chord = float(np.linalg.norm(self.b - self.a))
        self._init_views()
        self.xl = np.tile(self.box[0], self.n_waypoints)
        self.xu = np.tile(self.box[1], self.n_waypoints)
        # pymoo-style attributes
        self.n_var = self.dim
        self.n_obj = 1

        self.sph_lo, self.sph_hi = spherical_bounds(self.a, self.b, self.n_waypoints)
        self.sph_xl = self.sph_lo.ravel()
        self.sph_xu = self.sph_hi.ravel()

    def dense_field(self) -> np.ndarray:
        """The (nx, ny, nz) float32 centre-distance grid of a dense leg's region (border folded in)."""
        if self._field3 is None:
            raise PlanError(f"leg {self.index}: a bricked (sparse map) leg, not a dense field")
        return self._field3

    def brick_field(self) -> tuple[np.ndarray, np.ndarray, tuple[int, int, int]]:
        """(table, blocks, shape) of a bricked leg (a sparse map's), to build another problem on it."""
        if self._btab3 is None:
            raise PlanError(f"leg {self.index}: not a bricked (sparse map) leg")
        nx, ny, nz = (int(v) for v in self._shape)
        return self._btab3, self._bdata, (nx, ny, nz)

    @property
    def region(self) -> LegField:
        """The leg's clearance field (dense or bricked), to score other paths on the same region."""
        if self._field3 is None:
            return LegField(self._origin, bricks=self.brick_field())
        return LegField(self._origin, dense=self._field3)

    @property
    def bricked(self) -> bool:
        return self._field3 is None

    @property
    def origin(self) -> np.ndarray:
        """Minimum corner (metres) of the leg's region: voxel (0, 0, 0) of its field."""
        return self._origin

    def _init_views(self) -> None:
        # centre distance per voxel, flat (a view); bricked: the blocks, flat
        self._field = self._bdata.ravel() if self._field3 is None else self._field3.ravel()
        bt = self._btab3
        self.field_arrays = FieldArrays(self._field, self._shape, self._strides, bt is not None,
                                        _EMPTY_TABLE if bt is None else bt.ravel(),
                                        _EMPTY_STR if bt is None else self._bstr, self._origin)
        self._kern_flat: np.ndarray | None = None  # (centre distance, safe radius) interleaved, built on first use
        self._kern_sr = False

    def _kernel_field(self) -> np.ndarray:
        """The kernel's grid: centre distance and safe radius side by side (one cache line per
        lookup). Built lazily, so constructing a problem (the service validates requests that
        way) stays cheap and a worker process builds its own leg's copy."""
        if self._kern_flat is None or (self.skip and not self._kern_sr):
            k = np.empty((self._field.size, 2), dtype=np.float32)
            k[:, 0] = self._field
            if not self.skip:
                k[:, 1] = 0.0
            elif self._btab3 is not None:
                k[:, 1] = safe_radius_bricks(self._btab3, self._bdata, self._shape, self.resolution, self.costly_below).ravel()
            elif self._field3 is not None:
                k[:, 1] = safe_radius(self._field3, self.resolution, self.costly_below).ravel()
            self._kern_flat, self._kern_sr = k.ravel(), self.skip
        return self._kern_flat

    @property
    def costly_below(self) -> float:
        """The clearance below which a sample costs something: l, or the required clearance if larger."""
        return max(self.safety_distance, self.required_clearance or 0.0)

    @property
    def _q(self) -> float:
        """The kernel's required clearance (the UAV radius when none is set: its term is then unweighted)."""
        return self.uav_radius if self.required_clearance is None else self.required_clearance

    def __getstate__(self) -> dict[str, Any]:
        d = self.__dict__.copy()
        for k in ("_field", "field_arrays", "_kern_flat", "_kern_sr"):  # views, made again on load
            d.pop(k, None)
        return d

    def __setstate__(self, d: dict[str, Any]) -> None:
        self.__dict__.update(d)
        self._init_views()

    # -- scoring ------------------------------------------------------------------------
    def terms(self, W: np.ndarray, backend: str = "numba", spherical: bool = False) -> np.ndarray:
        """(P, N, 3) -> (P, 7) raw terms (see T_* columns); ``backend`` numba or numpy;
        ``spherical``: W holds spherical vectors (numba backend only)."""
        W = np.ascontiguousarray(W, dtype=np.float64)
        if W.ndim != 3 or W.shape[1:] != (self.n_waypoints, 3):
            raise PlanError(f"leg {self.index}: waypoints must have shape (P, {self.n_waypoints}, 3), got {W.shape}")
        self.n_evaluated += W.shape[0]
        if backend == "numpy":
            return leg_terms_numpy(self, self.to_cartesian(W) if spherical else W)
        out = np.empty((W.shape[0], N_TERMS), dtype=np.float64)
        pd = self.prev_dir if self.prev_dir is not None else np.zeros(3)
        nd = self.next_dir if self.next_dir is not None else np.zeros(3)
        _leg_terms_nb(W, bool(spherical), self.a, self.b, pd, self.prev_dir is not None, nd, self.next_dir is not None,
                      self._kernel_field(), self._shape, self._strides, self._origin, 1.0 / self.resolution,
                      self.resolution, self.map_bounds[0], self.map_bounds[1], self.safety_distance,
                      self.uav_radius, self._q, self.sample_spacing, self.skip, self.bricked,
                      _EMPTY_TABLE if self._btab3 is None else self._btab3.ravel(),
                      _EMPTY_STR if self._btab3 is None else self._bstr, out)
        return out

    def _values(self, fidx: np.ndarray, inside: np.ndarray) -> np.ndarray:
        """Raw centre distance (float64) at integer-valued grid coordinates (M, 3) of the
        leg's region (0 where not ``inside``)."""
        if self._btab3 is None:
            lin = np.where(inside, fidx.astype(np.int64) @ self._strides, 0) if len(fidx) else np.zeros(0, np.int64)
            return np.where(inside, self._field[lin].astype(np.float64), 0.0)
        ix = fidx.astype(np.int64)
        ix[~inside] = 0
        x, y, z = ix[:, 0], ix[:, 1], ix[:, 2]
        slot = self._btab3.ravel()[brick_slot_index(x, y, z, self._bstr)]
        lin = brick_cell_index(slot.astype(np.int64), x, y, z)
        ok = inside & (slot >= 0)
        return np.where(ok, self._field[np.where(ok, lin, 0)], np.float32(0)).astype(np.float64)

    def _weight_vector(self) -> np.ndarray:
        w = self.weights
        return np.array([w.b1, w.b2 * w.k, w.b3 * w.a1, w.b3 * w.a2, w.infeasible_base, w.infeasible_scale,
                         0.0 if self.required_clearance is None else w.clearance_scale])

    def cost_from_terms(self, T: np.ndarray) -> np.ndarray:
        """(P, 7) terms -> (P,) costs: b1 F1 + b2 F2 + b3 F3 (+ the infeasibility penalty)."""
        T = np.asarray(T, dtype=np.float64)
        out = np.empty(T.shape[0])
        _combine(T, self._weight_vector(), out)
        return out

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

    def scipy_objective(self, x: np.ndarray) -> np.ndarray | float:
        """For ``scipy.optimize`` (``differential_evolution(vectorized=True)`` passes (D, S))."""
        x = np.asarray(x, dtype=np.float64)
        return self.evaluate_flat(x) if x.ndim == 1 else self.evaluate_flat(x.T)

    @property
    def scipy_bounds(self) -> list[tuple[float, float]]:
        return list(zip(self.xl.tolist(), self.xu.tolist(), strict=True))

    def _evaluate(self, x: np.ndarray, out: dict[str, Any], *args: Any, **kwargs: Any) -> None:
        """pymoo ``Problem._evaluate`` signature: x (P, D) -> out["F"] (P, 1)."""
        out["F"] = np.asarray(self.evaluate_flat(np.atleast_2d(x))).reshape(-1, 1)

    # spherical encoding
    def to_cartesian(self, S: np.ndarray) -> np.ndarray:

        return spherical_to_cartesian(S, self.a)

    def to_spherical(self, W: np.ndarray) -> np.ndarray:

        return cartesian_to_spherical(W, self.a)

    def to_spherical_near(self, W: np.ndarray) -> np.ndarray:
        """``to_spherical`` with every azimuth unwrapped to within pi of the centre of the leg's
        azimuth bounds (the same direction, the angle the bounds can hold)."""
        S = np.array(self.to_spherical(W), dtype=np.float64)
        c = 0.5 * (self.sph_lo[:, 2] + self.sph_hi[:, 2])
        S[..., 2] = c + np.mod(S[..., 2] - c + np.pi, 2 * np.pi) - np.pi
        return S

    def evaluate_spherical(self, S: np.ndarray) -> np.ndarray:
        """(P, N, 3) spherical (rho, psi, phi) -> (P,) costs (conversion inside the kernel;
        equal to ``evaluate(to_cartesian(S))``)."""
        S = np.asarray(S, dtype=np.float64)
        return self.cost_from_terms(self.terms(S.reshape((-1, self.n_waypoints, 3)), spherical=True)).reshape(S.shape[:-2])

    def clearance(self, points: np.ndarray) -> np.ndarray:
        """Clearance (..., 3) -> (...) metres as the cost sees it: nearest voxel of the leg's
        region field (border included), 0 outside the region."""
        pts = np.asarray(points, dtype=np.float64)
        flat = np.ascontiguousarray(pts.reshape(-1, 3))
        c = _nearest_clearance(flat, *self.field_arrays, 1.0 / self.resolution, 0.5 * self.resolution)
        return c.reshape(pts.shape[:-1])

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

    def breakdown(self, w: np.ndarray) -> dict[str, Any]:
        """Cost breakdown of one path (N, 3), from the dense numpy reference (no skipping)."""
        T = self.terms(np.asarray(w, dtype=np.float64)[None], backend="numpy")
        return _breakdown(T[0], self.cost_from_terms(T)[0], self.weights, self.required_clearance)

    def polyline_breakdown(self, poly: np.ndarray) -> dict[str, Any]:
        """Cost breakdown of a polyline a -> ... -> b with any number of corners (a reference
        path, say) as this leg's cost scores it: the leg's own field, neighbours' directions,
        weights and clearances, dense sampling; no resampling to N waypoints."""
        poly = np.asarray(poly, dtype=np.float64)
        if poly.ndim != 2 or poly.shape[1] != 3 or len(poly) < 2 or not (
                np.allclose(poly[0], self.a) and np.allclose(poly[-1], self.b)):
            raise PlanError(f"leg {self.index}: a polyline from the leg's start to its end is needed, got shape {poly.shape}")
        inner = poly[1:-1] if len(poly) > 2 else 0.5 * (self.a + self.b)[None]
        piece = LegProblem(self.a, self.b, len(inner), self.region, self.resolution,
                           replace(self.scoring, skip=False), prev_dir=self.prev_dir,
                           next_dir=self.next_dir, index=self.index)
        return piece.breakdown(inner)

    def __repr__(self) -> str:
        return (f"LegProblem(index={self.index}, a={self.a.tolist()}, b={self.b.tolist()}, "
                f"N={self.n_waypoints}, chord={self.chord:.2f} m)")


def safe_radius(field: np.ndarray, resolution: float, safety_distance: float) -> np.ndarray:
    """Per voxel v, metres: a radius R(v) such that every point within R(v) of any point of v's
    cube lies in a voxel whose clearance is >= the safety distance l (and inside the grid), so
    the kernel may skip that far, exactly.

    From the field alone, no distance transform: the centre distance d is 1-Lipschitz over
    voxel centres (an exact Euclidean distance, capped by the distance to the grid's border), a
    point q within R of a point p of v lies in a voxel w with |w - v| <= R + sqrt(3) res, so
    c(w) = d(w) - res/2 >= c(v) - R - sqrt(3) res, and R(v) = c(v) - l - sqrt(3) res keeps
    c(w) >= l. Building it costs one pass over the leg's grid (a plan builds one per leg; the
    distance transform this replaced took most of a default plan's time) and it is at most
    about two voxels smaller than the exact gap to the costly voxels."""
    res = float(resolution)
    sr = field.astype(np.float32) - np.float32(0.5 * res + float(safety_distance) + math.sqrt(3.0) * res)
    np.maximum(sr, 0.0, out=sr)
    for ax in range(3):  # and never past the grid's border
        n = field.shape[ax]
        k = np.arange(n)
        sh = [1, 1, 1]
        sh[ax] = n
        np.minimum(sr, (np.minimum(k, n - 1 - k) * res).reshape(sh).astype(np.float32), out=sr)
    return sr


def safe_radius_bricks(table: np.ndarray, blocks: np.ndarray, shape: np.ndarray | tuple[int, ...], resolution: float,
                       safety_distance: float) -> np.ndarray:
    """``safe_radius`` of a bricked field: (K, 8, 8, 8) float32, the same values per voxel."""
    res = float(resolution)
    sr = blocks.astype(np.float32) - np.float32(0.5 * res + float(safety_distance) + math.sqrt(3.0) * res)
    np.maximum(sr, 0.0, out=sr)
    coords = np.zeros((len(blocks), 3), dtype=np.int64)
    used = np.argwhere(table >= 0)
    coords[table[tuple(used.T)]] = used
    for ax in range(3):  # never past the region's border
        n = int(shape[ax])
        k = coords[:, ax, None] * BRICK + np.arange(BRICK)[None]
        sh = [len(blocks), 1, 1, 1]
        sh[1 + ax] = BRICK
        np.minimum(sr, (np.minimum(k, n - 1 - k) * res).reshape(sh).astype(np.float32), out=sr)
    np.maximum(sr, 0.0, out=sr)
    return sr


def sparse_region_field(m: CorridorMap, lo: npt.ArrayLike, hi: npt.ArrayLike, safety_distance: float,
                        ) -> tuple[tuple[np.ndarray, np.ndarray, tuple[int, int, int]], np.ndarray]:
    """A bricked map's leg field (``CorridorMap.leg_field``) as ((table, blocks, shape), origin)."""
    lf = m.leg_field(np.asarray(lo), np.asarray(hi), safety_distance)
    if lf.bricks is None:
        raise PlanError(f"map {m.name}: its leg fields are dense, not bricks")
    return lf.bricks, lf.origin


def region_field(m: CorridorMap, lo: npt.ArrayLike | None = None, hi: npt.ArrayLike | None = None,
                 ) -> tuple[np.ndarray, np.ndarray]:
    """A dense map's leg field (``CorridorMap.leg_field``) of [lo, hi] (default the whole map) as
    (field (nx, ny, nz) float32, origin (3,))."""
    lo = m.bounds[0] if lo is None else np.asarray(lo)
    hi = m.bounds[1] if hi is None else np.asarray(hi)
    lf = m.leg_field(lo, hi, 0.0)
    if lf.dense is None:
        raise PlanError(f"map {m.name}: its leg fields are bricks, not a dense grid")
    return lf.dense, lf.origin


def _breakdown(t: np.ndarray, cost: float, w: CostWeights, required: float | None = None) -> dict[str, Any]:
    """``cost`` = b1 F1 + b2 F2 + b3 F3 (+ ``clearance_penalty`` with a required clearance, + the
    infeasibility penalty); ``clearance_shortfall``: metres x metres of path below the required
    clearance (0 without one)."""
    return {"cost": float(cost), "F1": float(t[T_F1]), "F2": float(w.k * t[T_F2]),
            "F3": float(w.a1 * t[T_TURN] + w.a2 * t[T_CLIMB]),
            "turn_rad": float(t[T_TURN]), "climb_change_rad": float(t[T_CLIMB]),
            "min_clearance": float(t[T_MINC]), "feasible": bool(t[T_NBAD] == 0),
            "violation": float(t[T_VIOL]), "length": float(t[T_F1]),
            "required_clearance": required,
            "clearance_shortfall": float(t[T_REQ]) if required is not None else 0.0,
            "clearance_penalty": float(w.clearance_scale * t[T_REQ]) if required is not None else 0.0}


def check_required_clearance(required: float | None, uav_radius: float) -> float | None:
    """None, or the required clearance as a float; PlanError unless it is finite and >= the UAV radius."""
    if required is None:
        return None
    if isinstance(required, bool) or not isinstance(required, (int, float, np.floating, np.integer)):
        raise PlanError(f"required_clearance must be a number of metres, got {required!r}")
    q = float(required)
    if not (math.isfinite(q) and uav_radius <= q <= 50.0):
        raise PlanError(f"required_clearance must be between the UAV radius ({uav_radius} m) and 50 m, got {required}")
    return q


def _unit(v: npt.ArrayLike) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64).reshape(3)
    n = np.linalg.norm(v)
    return v / n if n > 0 else v


def leg_terms_numpy(leg: LegProblem, W: np.ndarray) -> np.ndarray:
    """Pure-numpy reference of the kernel (uniform sampling, no skipping): (P, N, 3) -> (P, 7)."""
    P, N = W.shape[0], W.shape[1]
    pts = np.concatenate([np.broadcast_to(leg.a, (P, 1, 3)), W, np.broadcast_to(leg.b, (P, 1, 3))], axis=1)
    seg = np.diff(pts, axis=1)  # (P, N+1, 3)
    out = np.zeros((P, N_TERMS))
    finite = np.asarray(np.isfinite(seg).all(axis=(1, 2)))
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
    t = i * h0.ravel()[rep]
    iL = np.divide(1.0, L, out=np.zeros_like(L), where=L > 0)
    u = (seg * iL[..., None]).reshape(-1, 3)
    p0 = pts[:, :-1].reshape(-1, 3)[rep]
    x = p0 + t[:, None] * u[rep]
    inv = 1.0 / leg.resolution
    fidx = np.floor((p0 - leg._origin) * inv + t[:, None] * (u[rep] * inv))  # the kernel's formula
    inside = np.all((fidx >= 0) & (fidx < leg._shape), axis=1)
    c = np.where(inside, np.maximum(leg._values(fidx, inside) - 0.5 * leg.resolution, 0.0), 0.0)
    over = np.maximum(np.maximum(leg.map_bounds[0] - x, x - leg.map_bounds[1]), 0.0)
    depth = leg.uav_radius - c + np.where(inside, 0.0, np.sqrt((over ** 2).sum(1)))
    w = h0.ravel()[rep]
    owner = rep // (N + 1)
    l = leg.safety_distance
    out[:, T_F2] = np.bincount(owner, np.where(c < l, (l - c) * w, 0.0), minlength=P)
    q = leg._q
    out[:, T_REQ] = np.bincount(owner, np.where(c < q, (q - c) * w, 0.0), minlength=P)
    badm = ~inside | (c < leg.uav_radius)
    out[:, T_VIOL] = np.bincount(owner, np.where(badm & (depth > 0), depth * w, 0.0), minlength=P)
    out[:, T_NBAD] = np.bincount(owner, badm.astype(np.float64), minlength=P)
    minc = np.full(P, np.inf)
    np.minimum.at(minc, owner, c)
    out[:, T_MINC] = minc
    out[~finite] = [NONFINITE_COST, 0, 0, 0, NONFINITE_COST, 0, 1, 0]
    return out


class RouteProblem:
    """Start -> inspection points (in order) -> end on a map: one ``LegProblem`` per leg."""

    def __init__(self, corridor_map: CorridorMap, fixed_points: npt.ArrayLike, n_waypoints: int = 25, weights: CostWeights | None = None,
                 safety_distance: float = 0.5, uav_radius: float = 0.25, *, name: str | None = None,
                 scene: str | None = None, sample_spacing: float | None = None,
                 search_margin: float | str | None = "auto", skip: bool = True,
                 required_clearance: float | None = None) -> None:
        """``required_clearance``: the clearance a plan for flight keeps wherever the corridor has
        room (``LegProblem``); None: none beyond the UAV radius (the paper's cost)."""
        self.map = corridor_map
        self.name = name or corridor_map.name
        self.scene = scene
        self.weights = weights if weights is not None else CostWeights()
        if not isinstance(self.weights, CostWeights):
            raise PlanError(f"weights must be a CostWeights, got {type(weights).__name__}")
        fp, corridor_map = check_route(corridor_map, fixed_points, n_waypoints, safety_distance, uav_radius, sample_spacing)
        r, l = float(uav_radius), float(safety_distance)
        self.map = corridor_map
        self.fixed_points = fp
        self.n_waypoints = int(n_waypoints)
        self.safety_distance, self.uav_radius = l, r
        self.required_clearance = check_required_clearance(required_clearance, r)
        self.sample_spacing = sample_spacing
        #: what the legs are scored with (the joined path too, without skipping)
        self.scoring = Scoring(self.weights, l, r, self.required_clearance, sample_spacing, skip)
        names = point_names(len(fp))
        self.search_margin = search_margin
        self.legs: list[LegProblem] = leg_problems(corridor_map, fp, self.n_waypoints, self.scoring, search_margin=search_margin)
        #: the legs' fields are bricks (a map without a whole-map field): score paths leg by leg
        self.sparse = self.legs[0].bricked
        self._whole: tuple[np.ndarray, np.ndarray] | None = None
        if self.sparse:  # the fixed points' clearance from the legs' own fields (no whole-map field)
            check_clearance(np.array([self.legs[0].clearance(fp[0])] + [lg.clearance(lg.b) for lg in self.legs]),
                                  fp, names, r)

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

    def breakdown(self, path: np.ndarray) -> dict[str, Any]:
        """Cost breakdown of a whole joined path (M, 3) including its fixed points: the true
        turns at the fixed points, dense sampling. ``cost`` is F of the joined path."""
        path = np.asarray(path, dtype=np.float64)
        if path.ndim != 2 or path.shape[1] != 3 or len(path) < 2:
            raise PlanError(f"path must have shape (M, 3) with M >= 2, got {path.shape}")
        if self.sparse:
            return self._breakdown_by_leg(path)
        if self._whole is None:
            self._whole = region_field(self.map)
        fld, org = self._whole
        whole = LegProblem(path[0], path[-1], len(path) - 2, LegField(org, dense=fld), self.map.resolution,
                           replace(self.scoring, skip=False))
        return whole.breakdown(path[1:-1]) if len(path) > 2 else whole.breakdown(np.zeros((0, 3)))

    def _breakdown_by_leg(self, path: np.ndarray) -> dict[str, Any]:
        """``breakdown`` on a sparse map (no whole-map field): the joined path is cut at its fixed
        points and each piece scored on its leg's region, with the previous piece's last segment
        as the incoming direction (so each turn at a fixed point is counted once, as on the
        whole path); the terms are summed (the minimum clearance is the minimum) and combined
        once. A piece that leaves its leg's region counts as infeasible there."""
        cuts = self._fixed_positions(path)
        T = np.zeros((1, N_TERMS))
        T[0, T_MINC] = np.inf
        for i, leg in enumerate(self.legs):
            j0, j1 = cuts[i], cuts[i + 1]
            piece = LegProblem(path[j0], path[j1], max(j1 - j0 - 1, 1), leg.region, leg.resolution,
                               replace(self.scoring, skip=False),
                               prev_dir=(path[j0] - path[j0 - 1]) if j0 > 0 else None)
            w = path[j0 + 1:j1] if j1 - j0 > 1 else 0.5 * (path[j0] + path[j1])[None]
            t = piece.terms(w[None], backend="numpy")[0]
            T[0, :] += np.where(np.arange(N_TERMS) == T_MINC, 0.0, t)
            T[0, T_MINC] = min(T[0, T_MINC], t[T_MINC])
        return _breakdown(T[0], self.legs[0].cost_from_terms(T)[0], self.weights, self.required_clearance)

    def _fixed_positions(self, path: np.ndarray) -> list[int]:
        """Index in ``path`` of each fixed point, in order (the path must be a joined route)."""
        out, j = [], 0
        for k, p in enumerate(self.fixed_points):
            while j < len(path) and not np.allclose(path[j], p, atol=1e-9):
                j += 1
            if j == len(path) or (k == 0 and j != 0) or (k == len(self.fixed_points) - 1 and j != len(path) - 1):
                raise PlanError("on a sparse map a path is scored leg by leg: it must run through the route's "
                                "fixed points in order, from the start to the end")
            out.append(j)
            j += 1
        return out

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "scene": self.scene, "fixed_points": self.fixed_points.tolist(),
                "n_waypoints": self.n_waypoints, "safety_distance": self.safety_distance,
                "uav_radius": self.uav_radius, "required_clearance": self.required_clearance, "weights": self.weights.as_dict(), "legs": self.n_legs}

    @classmethod
    def from_scene(cls, scene: Scene, **kw: Any) -> RouteProblem:
        kw.setdefault("safety_distance", scene.safety_distance)
        kw.setdefault("uav_radius", scene.uav_radius)
        return cls(scene.map, scene.fixed_points, name=scene.name, scene=scene.name, **kw)


def leg_problems(corridor_map: CorridorMap, fp: np.ndarray, n_waypoints: int, scoring: Scoring, *,
                 search_margin: float | str | None = "auto") -> list[LegProblem]:
    """One ``LegProblem`` per pair of consecutive fixed points ``fp`` (K, 3) on ``corridor_map``, without
    the route's checks (``RouteProblem`` runs them first): each leg's region is the box of its
    ends grown by ``search_margin`` (``"auto"``: max(3 m, min(chord / 4, the map's cap)), doubled
    while the region's free space does not join the two ends at the safety distance (or at the
    ends' own clearance where that is less: the reference search's near-end rule); None: the whole
    map), its field ``CorridorMap.leg_field`` of that box. The doubling keeps a leg's cost able to
    score the way between its ends at all: the scan corridor wall-gap-u's leg 1 joins its ends
    only around a U-bend 6 m beyond them, and every path its optimiser could try was infeasible
    (F 30 000) while the joined path, scored on the whole map, followed the bend."""
    l = float(scoring.safety_distance)
    legs = []
    for i in range(len(fp) - 1):
        a, b = fp[i], fp[i + 1]
        chord = float(np.linalg.norm(b - a))
        margin = (1e9 if search_margin is None else  # the whole map (clipped to it)
                  max(3.0, min(0.25 * chord, corridor_map.leg_margin_cap)) if search_margin == "auto" else float(search_margin))
        lf = corridor_map.leg_field(np.minimum(a, b) - margin, np.maximum(a, b) + margin, l)
        while search_margin == "auto" and not _ends_joined(lf, a, b, corridor_map.resolution, l):
            wider = corridor_map.leg_field(np.minimum(a, b) - 2 * margin, np.maximum(a, b) + 2 * margin, l)
            if wider.dense is None or wider.dense.shape == lf.dense.shape:  # type: ignore[union-attr]  # (the map's whole box)
                break
            lf, margin = wider, 2 * margin
        legs.append(LegProblem(
            a, b, n_waypoints, lf, corridor_map.resolution, scoring,
            prev_dir=(fp[i] - fp[i - 1]) if i > 0 else None,
            next_dir=(fp[i + 2] - fp[i + 1]) if i + 2 < len(fp) else None, index=i))
    return legs


def _ends_joined(lf: LegField, a: np.ndarray, b: np.ndarray, resolution: float, safety_distance: float) -> bool:
    """Whether a dense leg field's voxels of clearance >= the safety distance (or the lesser
    clearance of an end point) join ``a`` and ``b`` (face-connected, so a conservative answer);
    True for a bricked field (a sparse map's regions are checked by
    ``planner.route_checks.check_mission_points``)."""
    if lf.dense is None:
        return True
    shape = np.asarray(lf.dense.shape)
    ia, ib = (np.floor((np.asarray(p) - lf.origin) / resolution).astype(np.int64) for p in (a, b))
    if not (np.all((ia >= 0) & (ia < shape)) and np.all((ib >= 0) & (ib < shape))):
        return False
    clear = lf.dense - np.float32(0.5 * resolution)
    need = min(np.float32(safety_distance), clear[tuple(ia)], clear[tuple(ib)])
    t = np.linspace(0.0, 1.0, int(np.ceil(np.linalg.norm(np.asarray(b) - a) / (0.5 * resolution))) + 2)[:, None]
    on_chord = np.clip(np.floor((a + t * (np.asarray(b) - a) - lf.origin) / resolution).astype(np.int64), 0, shape - 1)
    if (clear[tuple(on_chord.T)] >= need).all():  # the chord is clear: joined, no labelling
        return True
    labels, _ = ndimage.label(clear >= need)
    return bool(labels[tuple(ia)] > 0 and labels[tuple(ia)] == labels[tuple(ib)])
