"""What the ``px4`` test files share: their marks (the group, and the skip without a PX4 build)
and scene 2 planned as ``corridor fly`` plans a scene. The group runs in a process of its own
(scripts/test.sh, ``-n 0``); a file that flies two PX4s at once does it in two threads, one PX4
per core (the product picks a free instance for each)."""
from __future__ import annotations

import argparse

import pytest

from flight.px4_sitl import PX4_SITL_ENV, px4_sitl_dir

PX4_MARKS = [
    pytest.mark.px4,
    pytest.mark.skipif(px4_sitl_dir() is None,
                       reason=f"needs a PX4 SITL build: set {PX4_SITL_ENV} to a folder with bin/px4 and etc/"),
]


def plan_scene2() -> dict:
    """scene 2, planned as `corridor fly` plans a scene (seeded: the same plan in every file);
    the CLI is imported here, when a px4 test runs, not when the files are collected."""
    from cli.fly_cmd import _plan_scene

    return _plan_scene("scene2", argparse.Namespace(population=60, iterations=60, waypoints=8, seed=0))
