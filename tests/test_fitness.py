"""Eq. (11)-(13) on hand-built trajectories with known answers."""
import math

import numpy as np
import pytest

from animata import fitness, sensors


def straight_walk(speed, heading_deg, steps=300, dt=1 / 60, eye_deg=30.0):
    """Two eyes at +-eye_deg about a heading, moving at `speed` along the heading."""
    h = math.radians(heading_deg)
    d = np.array([math.cos(h), math.sin(h), 0.0])
    t = np.arange(steps + 1)[:, None] * dt
    centre = t * speed * d
    pos = np.stack([centre + [0, 0.05, 0], centre - [0, 0.05, 0]], axis=1)  # (T+1, 2, 3)
    axes = np.array([[math.cos(h + s * math.radians(eye_deg)), math.sin(h + s * math.radians(eye_deg)), 0]
                     for s in (1, -1)])
    return pos, np.broadcast_to(axes, (steps + 1, 2, 3))


def accumulate(pos, axes, light, dt=1 / 60):
    V = L = 0.0
    for t in range(len(pos) - 1):
        V += fitness.propulsive_velocity(pos[t], pos[t + 1], axes[t], dt)
        L += fitness.light_term(sensors.light_strength(pos[t], axes[t], light[None]))
    return V, L


def test_walking_straight_at_the_light():
    pos, axes = straight_walk(0.5, 0.0)
    V, L = accumulate(pos, axes, np.array([1e6, 0, 0, 1.0, 0.0]))
    c = math.cos(math.radians(30))
    assert V == pytest.approx(300 * 2 * 0.5 * c, rel=1e-9)
    assert L == pytest.approx(300 * 2 * c, rel=1e-6)


def test_walking_away_from_the_light_scores_no_light():
    pos, axes = straight_walk(0.5, 180.0)
    V, L = accumulate(pos, axes, np.array([1e6, 0, 0, 1.0, 0.0]))
    assert V > 0 and L == 0.0


def test_pattern_sum_of_products():
    V = np.array([[[2.0], [3.0], [1.0], [-1.0]]])
    L = np.array([[[10.0], [-1.0], [0.0], [-4.0]]])
    assert fitness.fitness(V, L)[0] == 2 * 10 - 3 + 0 + 4
