"""Test corridors that look like LiDAR scans of real tunnels, not axis-aligned boxes.

The benchmark scenes (``mapping.scenes``) are unions of boxes; a real scan is a cloud of wall
points with range noise, with the tunnel bending and climbing, round or horseshoe sections,
pipes along the walls, a duct hanging from the roof, holes where something shadowed the
scanner, dust in the air, and ends left open where the survey stopped. This module makes such
clouds, as plain (N, 3) numpy arrays, deterministically from a seed, so that map building,
planning and flight can be tested on inputs nobody tuned the code around.

Mission points lie at least a section's radius inside an open end: nearer, more than 30% of
the directions leave the scan through the end, and ``mapping.enclosure`` counts that space as
outside the scan.

Every corridor is a sweep of a section (circle, horseshoe, rectangle) along a centreline made
of arcs that turn and climb (``Piece``), plus fittings sampled on their own surfaces. The
returned ``ScanCorridor`` keeps the centreline and the dust points so tests can check that a
path stays inside the tunnel and that a filter removed the dust and kept the walls.

Catalogue (``CORRIDORS``): ``bent-round`` (the issue #15 case: a curved round tunnel with a
hanging duct on the inside of the bend), ``sloped-horseshoe``, ``zigzag-duct`` (offsets of a
rectangular duct), ``pillar-hall`` and ``wall-gap-u`` (a U-bend whose legs have facing wall
gaps wider than the UAV: the unscanned space between the legs must never be planned through).
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from mapping.errors import MapError
from mapping.loaders import save_points

#: LiDAR-like point spacing on the walls (metres); below the default 0.1 m voxel so that a
#: wall voxelises closed except where a hole was cut
WALL_STEP = 0.04
NOISE_SIGMA = 0.015  # metres, range noise (1-2 cm)
UAV_RADIUS = 0.25


@dataclass(frozen=True)
class Piece:
    """One stretch of centreline: ``length`` metres along which the heading turns by
    ``turn_deg`` (positive = left) at a constant rate, climbing at ``climb_deg``."""

    length: float
    turn_deg: float = 0.0
    climb_deg: float = 0.0


@dataclass
class ScanCorridor:
    """A synthetic scan and the mission flown through it (ENU metres)."""

    name: str
    description: str
    points: np.ndarray  # (N, 3): walls, fittings, noise and dust
    dust: np.ndarray  # (D, 3): the dust points (also in ``points``)
    start: np.ndarray
    inspection_points: np.ndarray  # (K, 3)
    end: np.ndarray
    axis: np.ndarray  # (M, 3): the centreline, sampled every few centimetres
    inner_half_width: float  # the smallest distance from the axis to a wall (metres)
    uav_radius: float = UAV_RADIUS
    features: dict[str, Any] = field(default_factory=dict)

    @property
    def fixed_points(self) -> np.ndarray:
        return np.vstack([self.start, self.inspection_points, self.end])

    def distance_to_axis(self, pts: np.ndarray) -> np.ndarray:
        """Metres from each point to the nearest centreline sample (tests: inside the tunnel?)."""

        result: np.ndarray = cKDTree(self.axis).query(np.asarray(pts, dtype=np.float64).reshape(-1, 3))[0]
        return result

    def save_ply(self, path: str | Path) -> Path:

        return save_points(path, self.points)


# -- centrelines ------------------------------------------------------------------------
@dataclass
class _Axis:
    """A centreline sampled by arc length, with a frame per sample: tangent ``t``, a
    horizontal left normal ``n`` and ``b`` = t x n (up for a level tunnel)."""

    s: np.ndarray
    p: np.ndarray
    t: np.ndarray
    n: np.ndarray
    b: np.ndarray

    def at(self, s: float | np.ndarray) -> tuple[np.ndarray, ...]:
        i = np.clip(np.searchsorted(self.s, s), 0, len(self.s) - 1)
        return self.p[i], self.t[i], self.n[i], self.b[i]

    def point(self, s: float, u: float = 0.0, v: float = 0.0) -> np.ndarray:
        """The point at arc length ``s``, ``u`` metres left and ``v`` metres up of the axis."""
        p, _, n, b = self.at(s)
        result: np.ndarray = p + u * n + v * b
        return result

    @property
    def length(self) -> float:
        return float(self.s[-1])


def _axis(pieces: list[Piece], origin: tuple[float, float, float] = (0.0, 0.0, 0.0), heading_deg: float = 0.0, step: float = 0.01) -> _Axis:
    heading, climb, lengths = [], [], []
    h = np.radians(heading_deg)
    for pc in pieces:
        count = max(1, int(round(pc.length / step)))
        dh = np.radians(pc.turn_deg) / count
        heading.append(h + dh * (np.arange(count) + 0.5))
        climb.append(np.full(count, np.radians(pc.climb_deg)))
        lengths.append(np.full(count, pc.length / count))
        h += np.radians(pc.turn_deg)
    psi, th, ds = np.concatenate(heading), np.concatenate(climb), np.concatenate(lengths)
    t = np.stack([np.cos(psi) * np.cos(th), np.sin(psi) * np.cos(th), np.sin(th)], axis=1)
    p = np.asarray(origin, float) + np.vstack([np.zeros(3), np.cumsum(t * ds[:, None], axis=0)[:-1]])
    s = np.concatenate([[0.0], np.cumsum(ds)[:-1]])
    n = np.stack([-np.sin(psi), np.cos(psi), np.zeros_like(psi)], axis=1)
    b = np.cross(t, n)
    return _Axis(s, p, t, n, b)


# -- sections: closed curves in the (u, v) plane, sampled by perimeter length --------------
def _resample(poly: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    """Points every ``step`` metres along a closed polyline, and their perimeter coordinate."""
    closed = np.vstack([poly, poly[:1]])
    seg = np.linalg.norm(np.diff(closed, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    q = np.arange(0.0, cum[-1], step)
    uv = np.stack([np.interp(q, cum, closed[:, 0]), np.interp(q, cum, closed[:, 1])], axis=1)
    return uv, q


def round_section(radius: float) -> np.ndarray:
    a = np.linspace(0, 2 * np.pi, 720, endpoint=False)
    return np.stack([radius * np.cos(a), radius * np.sin(a)], axis=1)


def horseshoe_section(width: float, wall_height: float, floor_v: float) -> np.ndarray:
    """Flat floor at ``floor_v``, vertical walls ``wall_height`` high, a half-round roof."""
    r = width / 2
    top = floor_v + wall_height
    a = np.linspace(0, np.pi, 360)
    roof = np.stack([r * np.cos(a), top + r * np.sin(a)], axis=1)
    return np.vstack([[[r, floor_v]], roof, [[-r, floor_v]]])


def rect_section(width: float, height: float) -> np.ndarray:
    w, h = width / 2, height / 2
    return np.array([[w, -h], [w, h], [-w, h], [-w, -h]], float)


def _sweep(ax: _Axis, section: np.ndarray, rng: np.random.Generator, step: float = WALL_STEP,
           s_range: tuple[float, float] | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Wall points of ``section`` swept along ``ax``; also each point's (s, q) surface coordinate
    (arc length, perimeter position) for cutting holes, and its (u, v)."""
    uv, q = _resample(section, step)
    s0, s1 = s_range or (0.0, ax.length)
    stations = np.arange(s0, s1, step)
    p, _, n, b = ax.at(stations)
    jit = rng.uniform(-0.4, 0.4, (len(stations), len(uv), 2)) * step  # a scan is not a lattice
    u = uv[None, :, 0] + jit[..., 0]
    v = uv[None, :, 1] + jit[..., 1]
    pts = p[:, None, :] + u[..., None] * n[:, None, :] + v[..., None] * b[:, None, :]
    sq = np.stack(np.broadcast_arrays(stations[:, None], q[None, :]), axis=-1)
    uvs = np.stack([u, v], axis=-1)
    return pts.reshape(-1, 3), sq.reshape(-1, 2), uvs.reshape(-1, 2)


def _tube_along(ax: _Axis, rng: np.random.Generator, centre_uv: tuple[float, float], section: np.ndarray,
                s_range: tuple[float, float], step: float = WALL_STEP) -> np.ndarray:
    """A fitting running along the tunnel (a wall pipe, a duct): ``section`` offset to
    ``centre_uv``, with end caps so it reads as a solid."""
    shifted = section + np.asarray(centre_uv)
    pts, _, _ = _sweep(ax, shifted, rng, step, s_range)
    caps = []
    lo, hi = section.min(axis=0), section.max(axis=0)
    gu, gv = np.meshgrid(np.arange(lo[0], hi[0], step), np.arange(lo[1], hi[1], step))
    inside = _inside_polygon(np.stack([gu.ravel(), gv.ravel()], axis=1), section)
    cap_uv = np.stack([gu.ravel(), gv.ravel()], axis=1)[inside] + np.asarray(centre_uv)
    for s in s_range:
        p, _, n, b = ax.at(s)
        caps.append(p + cap_uv[:, :1] * n + cap_uv[:, 1:] * b)
    return np.vstack([pts, *caps])


def _rod(ax: _Axis, s: float, u: float, v0: float, v1: float, radius: float = 0.02) -> np.ndarray:
    """A thin rod across the section at arc length ``s`` (a duct's hanger), ``v0`` to ``v1``."""
    p, t, n, b = ax.at(s)
    a = np.linspace(0, 2 * np.pi, 8, endpoint=False)
    v = np.arange(v0, v1, WALL_STEP / 2)
    ring = radius * (np.cos(a)[:, None] * t + np.sin(a)[:, None] * n)
    result: np.ndarray = (p + u * n + v[:, None, None] * b + ring[None]).reshape(-1, 3)
    return result


def _inside_polygon(xy: np.ndarray, poly: np.ndarray) -> np.ndarray:
    from matplotlib.path import Path as MplPath  # lazy: matplotlib (~0.5 s) only for a scan's polygons

    return MplPath(poly).contains_points(xy)


def _cut_holes(pts: np.ndarray, sq: np.ndarray, rng: np.random.Generator, count: int,
               radius: tuple[float, float], s_span: tuple[float, float], perimeter: float,
               keep_clear: list[tuple[float, float, float]] | None = None) -> tuple[np.ndarray, list[dict[str, Any]]]:
    """Remove discs of wall points (occlusion shadows): returns the kept mask and the holes."""
    keep = np.ones(len(pts), bool)
    holes = []
    for _ in range(count):
        s = rng.uniform(*s_span)
        q = rng.uniform(0, perimeter)
        r = rng.uniform(*radius)
        dq = np.abs(sq[:, 1] - q)
        dq = np.minimum(dq, perimeter - dq)
        keep &= np.hypot(sq[:, 0] - s, dq) > r
        holes.append({"s": round(float(s), 3), "q": round(float(q), 3), "radius_m": round(float(r), 3)})
    for s, q, r in keep_clear or []:
        dq = np.abs(sq[:, 1] - q)
        dq = np.minimum(dq, perimeter - dq)
        keep &= np.hypot(sq[:, 0] - s, dq) > r
        holes.append({"s": s, "q": q, "radius_m": r, "gap": True})
    return keep, holes


def _dust(ax: _Axis, rng: np.random.Generator, count: int, max_offset: float, s_span: tuple[float, float]) -> np.ndarray:
    """Isolated points floating in the tunnel's air (dust, spray, a passing insect)."""
    s = rng.uniform(*s_span, count)
    r = max_offset * np.sqrt(rng.uniform(0, 1, count))
    a = rng.uniform(0, 2 * np.pi, count)
    p, _, n, b = ax.at(s)
    result: np.ndarray = p + (r * np.cos(a))[:, None] * n + (r * np.sin(a))[:, None] * b
    return result


def _noisy(pts: np.ndarray, rng: np.random.Generator, sigma: float = NOISE_SIGMA) -> np.ndarray:
    result: np.ndarray = pts + rng.normal(0.0, sigma, pts.shape)
    return result


def _perimeter(section: np.ndarray) -> float:
    closed = np.vstack([section, section[:1]])
    return float(np.linalg.norm(np.diff(closed, axis=0), axis=1).sum())


def _finish(name: str, description: str, rng: np.random.Generator, walls: list[np.ndarray], dust: np.ndarray, ax: _Axis,
            fixed_uv: list[tuple[float, float, float]], half_width: float, features: dict[str, Any]) -> ScanCorridor:
    solid = _noisy(np.vstack(walls), rng)
    pts = np.vstack([solid, dust])
    fixed = np.array([ax.point(*f) for f in fixed_uv])
    features = {**features, "wall_points": len(solid), "dust_points": len(dust)}
    return ScanCorridor(name, description, pts, dust, fixed[0], fixed[1:-1], fixed[-1],
                        ax.p[::5].copy(), half_width, UAV_RADIUS, features)


# -- the corridors ------------------------------------------------------------------------
def bent_round(seed: int = 0) -> ScanCorridor:
    """A round tunnel (3 m across) that runs straight, bends 70 degrees left and climbs 4
    degrees; two pipes along the right wall, a duct hanging from the roof on the inside of
    the bend (the shortest path between the points around the bend runs just under it),
    occlusion holes 0.16-0.36 m across, dust, both ends open."""
    rng = np.random.default_rng(seed)
    R = 1.5
    ax = _axis([Piece(5.0), Piece(8.0, turn_deg=70.0), Piece(6.0, climb_deg=4.0)], origin=(0, 0, 2.0))
    sec = round_section(R)
    wall, sq, _ = _sweep(ax, sec, rng)
    keep, holes = _cut_holes(wall, sq, rng, 14, (0.08, 0.18), (1.0, ax.length - 1.0), _perimeter(sec))
    pipe = round_section(0.08)
    pipes = [_tube_along(ax, rng, (-1.22, -0.55), pipe, (0.3, ax.length - 0.3)),
             _tube_along(ax, rng, (-1.05, -0.95), round_section(0.06), (0.3, ax.length - 0.3))]
    duct_uv, duct_sec, duct_s = (0.55, 0.35), rect_section(0.5, 0.36), (5.5, 12.0)
    duct = _tube_along(ax, rng, duct_uv, duct_sec, duct_s)
    hangers = [_rod(ax, s, duct_uv[0], 0.53, 1.42) for s in (6.0, 8.5, 11.0)]
    dust = _dust(ax, rng, 400, 1.2, (0.5, ax.length - 0.5))
    fixed = [(2.2, 0.0, 0.0), (4.5, -0.3, -0.2), (9.0, -0.4, -0.3), (14.0, 0.2, -0.2), (ax.length - 2.2, 0.0, 0.0)]
    return _finish("bent-round", bent_round.__doc__ or "", rng, [wall[keep], *pipes, duct, *hangers], dust, ax,
                   fixed, R - 0.3, {"holes": holes, "duct": {"uv_centre": duct_uv, "size_uv": [0.5, 0.36], "s": duct_s},
                                    "length_m": ax.length})


def sloped_horseshoe(seed: int = 0) -> ScanCorridor:
    """A horseshoe tunnel (3.2 m wide, flat floor, 1.4 m walls, half-round roof) that climbs
    6 degrees, levels and bends right; a cable tray on the left wall, a pipe on the floor
    edge, occlusion holes, dust, open ends."""
    rng = np.random.default_rng(seed)
    W = 3.2
    ax = _axis([Piece(6.0, climb_deg=6.0), Piece(3.0), Piece(7.0, turn_deg=-50.0), Piece(4.0, climb_deg=-3.0)],
               origin=(0, 0, 1.5))
    sec = horseshoe_section(W, 1.4, -1.2)
    wall, sq, _ = _sweep(ax, sec, rng)
    keep, holes = _cut_holes(wall, sq, rng, 12, (0.08, 0.18), (1.0, ax.length - 1.0), _perimeter(sec))
    tray = _tube_along(ax, rng, (1.35, 0.1), rect_section(0.3, 0.08), (0.4, ax.length - 0.4))
    pipe = _tube_along(ax, rng, (-1.3, -0.95), round_section(0.12), (0.4, ax.length - 0.4))
    dust = _dust(ax, rng, 300, 1.1, (0.5, ax.length - 0.5))
    fixed = [(2.3, 0.0, 0.0), (5.0, 0.5, 0.2), (11.0, -0.4, 0.0), (16.0, 0.3, 0.3), (ax.length - 2.3, 0.0, 0.0)]
    return _finish("sloped-horseshoe", sloped_horseshoe.__doc__ or "", rng, [wall[keep], tray, pipe], dust, ax,
                   fixed, 1.2 - 0.15, {"holes": holes, "length_m": ax.length})


def zigzag_duct(seed: int = 0) -> ScanCorridor:
    """A rectangular service duct (1.8 x 1.6 m) that jogs sideways: +45, -90, +90, -45
    degree bends with short straights between (an offset, zig and zag), a pipe along
    the roof, holes, dust, open ends."""
    rng = np.random.default_rng(seed)
    ax = _axis([Piece(3.0), Piece(2.5, 45.0), Piece(2.0), Piece(3.0, -90.0), Piece(2.0),
                Piece(3.0, 90.0), Piece(2.0), Piece(2.5, -45.0), Piece(3.0)], origin=(0, 0, 1.5))
    sec = rect_section(1.8, 1.6)
    wall, sq, _ = _sweep(ax, sec, rng)
    keep, holes = _cut_holes(wall, sq, rng, 10, (0.08, 0.15), (1.0, ax.length - 1.0), _perimeter(sec))
    pipe = _tube_along(ax, rng, (0.5, 0.65), round_section(0.07), (0.3, ax.length - 0.3))
    dust = _dust(ax, rng, 250, 0.6, (0.5, ax.length - 0.5))
    L = ax.length
    fixed = [(1.6, 0.0, 0.0), (L * 0.3, -0.2, -0.2), (L * 0.55, 0.2, 0.0), (L * 0.8, 0.0, -0.2), (L - 1.6, 0.0, 0.0)]
    return _finish("zigzag-duct", zigzag_duct.__doc__ or "", rng, [wall[keep], pipe], dust, ax,
                   fixed, 0.8 - 0.1, {"holes": holes, "length_m": L})


def wall_gap_u(seed: int = 0) -> ScanCorridor:
    """A round tunnel (2.4 m across) in a U: 8 m out, a 180 degree bend, 8 m back, the legs'
    axes 5 m apart. Each leg has a gap 1.4 m across (wider than the UAV and its safety distance) in its inner wall,
    facing the other's: the unscanned space between the legs is a 5 m short cut a planner
    must never take (it would leave the scan), as it must never fly out of an open end."""
    rng = np.random.default_rng(seed)
    R = 1.2
    bend = np.pi * 2.5
    ax = _axis([Piece(8.0), Piece(bend, 180.0), Piece(8.0)], origin=(0, 0, 1.5))
    sec = round_section(R)
    per = _perimeter(sec)
    wall, sq, _ = _sweep(ax, sec, rng)
    inner_q = 0.0  # perimeter position 0 is u = R: the left wall, the inside of a left bend
    gap_s = (4.0, ax.length - 4.0)
    keep, holes = _cut_holes(wall, sq, rng, 8, (0.08, 0.16), (1.0, ax.length - 1.0), per,
                             keep_clear=[(gap_s[0], inner_q, 0.7), (gap_s[1], inner_q, 0.7)])
    dust = _dust(ax, rng, 200, 0.9, (0.5, ax.length - 0.5))
    L = ax.length
    fixed = [(2.0, 0.0, 0.0), (gap_s[0], 0.3, 0.0), (gap_s[1], 0.3, 0.0), (L - 2.0, 0.0, 0.0)]
    return _finish("wall-gap-u", wall_gap_u.__doc__ or "", rng, [wall[keep]], dust, ax, fixed, R - 0.05,
                   {"holes": holes, "gaps": [{"s": s, "diameter_m": 1.4, "centre": ax.point(s, R, 0.0).round(3).tolist()}
                                             for s in gap_s],
                    "between_legs": ax.point(gap_s[0], 2.5, 0.0).round(3).tolist(), "length_m": L})


def pillar_hall(seed: int = 0) -> ScanCorridor:
    """A hall 14 x 8 x 3.5 m with six round pillars (0.35 m radius) in two rows, doorways
    open at both ends (the scan stops there), a beam under the roof, holes, dust."""
    rng = np.random.default_rng(seed)
    Lx, Ly, H = 14.0, 8.0, 3.5
    step = WALL_STEP
    g = np.arange
    parts = []
    xs, ys, zs = g(0, Lx, step), g(0, Ly, step), g(0, H, step)
    X, Y = np.meshgrid(xs, ys)
    parts += [np.stack([X.ravel(), Y.ravel(), np.full(X.size, z)], 1) for z in (0.0, H)]
    X, Z = np.meshgrid(xs, zs)
    parts += [np.stack([X.ravel(), np.full(X.size, y), Z.ravel()], 1) for y in (0.0, Ly)]
    Y, Z = np.meshgrid(ys, zs)
    door = (np.abs(Y - Ly / 2) < 1.0) & (Z < 2.4)
    parts += [np.stack([np.full(int((~door).sum()), x), Y[~door], Z[~door]], 1) for x in (0.0, Lx)]
    a = np.arange(0, 2 * np.pi, step / 0.35)
    A, Z = np.meshgrid(a, zs)
    pillars = [(x, y) for x in (3.5, 7.0, 10.5) for y in (2.6, 5.4)]
    parts += [np.stack([px + 0.35 * np.cos(A.ravel()), py + 0.35 * np.sin(A.ravel()), Z.ravel()], 1)
              for px, py in pillars]
    bx, bz = np.meshgrid(xs, g(H - 0.4, H, step))
    parts += [np.stack([bx.ravel(), np.full(bx.size, y), bz.ravel()], 1) for y in (3.85, 4.15)]
    wall = np.vstack(parts) + rng.uniform(-0.4, 0.4, (sum(len(p) for p in parts), 3)) * step
    keep = np.ones(len(wall), bool)
    holes = []
    for _ in range(12):  # occlusion shadows, 0.16-0.3 m across
        c, r = wall[rng.integers(len(wall))], rng.uniform(0.08, 0.15)
        keep &= np.linalg.norm(wall - c, axis=1) > r
        holes.append({"centre": c.round(3).tolist(), "radius_m": round(float(r), 3)})
    dust_pts = np.column_stack([rng.uniform(0.5, Lx - 0.5, 300), rng.uniform(0.5, Ly - 0.5, 300), rng.uniform(0.4, H - 0.6, 300)])
    fixed = np.array([[2.0, Ly / 2, 1.2], [5.25, 2.0, 1.5], [8.75, 6.0, 1.5], [12.0, 4.0, 2.0], [Lx - 2.0, Ly / 2, 1.2]])
    solid = _noisy(wall[keep], rng)
    axis = np.column_stack([np.linspace(0, Lx, 300)[:, None].repeat(9, 1).ravel(),
                            np.tile(np.linspace(0.5, Ly - 0.5, 9), 300), np.full(2700, 1.5)])
    return ScanCorridor("pillar-hall", pillar_hall.__doc__ or "", np.vstack([solid, dust_pts]), dust_pts,
                        fixed[0], fixed[1:-1], fixed[-1], axis, 0.4, UAV_RADIUS,
                        {"holes": holes, "pillars": pillars, "pillar_radius_m": 0.35, "wall_points": len(solid),
                         "dust_points": len(dust_pts), "length_m": Lx})


CORRIDORS: dict[str, Callable[[int], ScanCorridor]] = {
    "bent-round": bent_round, "sloped-horseshoe": sloped_horseshoe, "zigzag-duct": zigzag_duct,
    "pillar-hall": pillar_hall, "wall-gap-u": wall_gap_u,
}


def make_scan_corridor(name: str, seed: int = 0) -> ScanCorridor:
    """The corridor ``name`` of ``CORRIDORS`` with noise, holes and dust drawn from ``seed``."""

    if name not in CORRIDORS:
        raise MapError(f"unknown scan corridor {name!r}; one of {', '.join(CORRIDORS)}")
    return CORRIDORS[name](int(seed))
