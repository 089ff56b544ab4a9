"""Creature start layouts: a row across the heading, or a ring facing its centre."""
import math

import numpy as np
import pytest

from animata.creature.loader import load_creature
from animata.world import scenario
from animata.world.builder import build_world


def heading(q):
    w, x, y, z = q
    return math.degrees(math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))


def test_ring_places_creatures_on_the_circle_facing_the_centre():
    sc = scenario.load("swarm")
    world = build_world(sc, load_creature(None))
    q = world.initial_qpos(0)
    R = sc.spacing * world.creature.length_m
    for k, adr in enumerate(world.root_qpos):
        p = q[adr:adr + 2]
        assert np.linalg.norm(p) == pytest.approx(R, rel=1e-9)
        to_centre = math.degrees(math.atan2(-p[1], -p[0]))
        assert (heading(q[adr + 3:adr + 7]) - to_centre + 180) % 360 - 180 == pytest.approx(0, abs=1e-6)


def test_row_is_across_the_heading():
    sc = scenario.load("swarm")
    sc.layout = "row"
    sc.patterns[0].yaw_deg = 30.0
    world = build_world(sc, load_creature(None))
    q = world.initial_qpos(0)
    ps = np.array([q[a:a + 2] for a in world.root_qpos])
    d = np.diff(ps, axis=0)
    along = np.array([math.cos(math.radians(30)), math.sin(math.radians(30))])
    assert np.allclose(d @ along, 0, atol=1e-12)  # neighbours side by side, not one behind the other
    assert np.allclose(np.linalg.norm(d, axis=1), sc.spacing * world.creature.length_m)
    for a in world.root_qpos:
        assert heading(q[a + 3:a + 7]) == pytest.approx(30.0, abs=1e-6)
