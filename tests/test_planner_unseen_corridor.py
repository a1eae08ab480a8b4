"""The default plan on a corridor the planner was never tuned on (issue 19): an S-bend that
climbs, built here (not in ``mapping.scan_corridors``' catalogue, whose five corridors the
refinement's settings were measured on) from the same scan ingredients: a round section
swept along arcs, range noise, occlusion holes, a wall pipe, dust, open ends, its own seed.

The plan (``corridor plan``'s default: seeded GSPSODE, stall 20, the smooth-cost refinement,
required clearance = UAV radius + 0.25 m) must cost at most ``RATIO`` x the best path a strong
peer finds on the same legs and the same joined-path cost: CMA-ES started from the plan itself
with several seconds of CPU per leg (the local optimiser the issue names), which never returns
worse than the plan (it keeps its start), so the ratio measures what the plan leaves."""
from __future__ import annotations

import numpy as np
import pytest

from mapping import Map
from mapping.loaders import remove_dust
from mapping.scan_corridors import (
    Piece,
    ScanCorridor,
    _axis,
    _cut_holes,
    _dust,
    _finish,
    _perimeter,
    _sweep,
    _tube_along,
    round_section,
)
from planner import RouteProblem, plan_route

pytest.importorskip("cma")

#: plan / best peer the default plan must stay within here (issue 19's target on the benchmark
#: corridors is 1.01; this corridor is held to 1.02 because nobody tuned for it)
RATIO = 1.02
PEER_CPU_PER_LEG = 4.0


def s_bend_climb(seed: int = 11) -> ScanCorridor:
    """A round tunnel 2.6 m across: straight, 55 degrees right while climbing 7 degrees, a short
    straight, 75 degrees left level, straight again; a pipe low on the left wall, holes, dust."""
    rng = np.random.default_rng(seed)
    R = 1.3
    ax = _axis([Piece(4.0), Piece(6.0, turn_deg=-55.0, climb_deg=7.0), Piece(2.5),
                Piece(6.5, turn_deg=75.0), Piece(3.5)], origin=(0, 0, 1.8), heading_deg=20.0)
    sec = round_section(R)
    wall, sq, _ = _sweep(ax, sec, rng)
    keep, holes = _cut_holes(wall, sq, rng, 12, (0.08, 0.16), (1.0, ax.length - 1.0), _perimeter(sec))
    pipe = _tube_along(ax, rng, (0.95, -0.75), round_section(0.1), (0.3, ax.length - 0.3))
    dust = _dust(ax, rng, 300, 1.0, (0.5, ax.length - 0.5))
    L = ax.length
    fixed = [(1.8, 0.0, 0.0), (L * 0.3, 0.35, 0.25), (L * 0.55, -0.3, -0.2), (L * 0.78, 0.3, 0.1), (L - 1.8, 0.0, 0.0)]
    return _finish("s-bend-climb", s_bend_climb.__doc__ or "", rng, [wall[keep], pipe], dust, ax, fixed, R - 0.35,
                   {"holes": holes, "length_m": L})


@pytest.mark.slow
def test_default_plan_is_within_ratio_of_cma_from_the_plan_on_an_unseen_corridor():
    from planner.peers import _cma_leg
    from planner.thirdparty import TubeEncoding

    sc = s_bend_climb()
    m = Map.from_points(remove_dust(sc.points)[0], 0.1, name=sc.name)
    problem = RouteProblem(m, sc.fixed_points, safety_distance=0.5, uav_radius=sc.uav_radius, name=sc.name,
                           required_clearance=sc.uav_radius + 0.25)
    plan = plan_route(problem, "gspsode", 100, 100, seed=0, lower_bound=False, stall="auto")
    assert plan.breakdown["feasible"], plan.breakdown
    fi = plan.fixed_index
    legs = [_cma_leg(TubeEncoding(leg, plan.path[fi[k] + 1:fi[k + 1]]), PEER_CPU_PER_LEG, 0, sigma=0.1)
            for k, leg in enumerate(problem.legs)]
    peer = float(problem.breakdown(problem.join(legs)[0])["cost"])
    print(f"{sc.name}: plan {plan.cost:.3f}, CMA-ES from the plan ({PEER_CPU_PER_LEG:g} s CPU/leg) {peer:.3f}, "
          f"ratio {plan.cost / peer:.4f}")
    assert plan.cost <= RATIO * peer, (plan.cost, peer)
    # the plan stays inside the tunnel: every waypoint within the section of the centreline
    assert float(sc.distance_to_axis(plan.path).max()) < 1.3
