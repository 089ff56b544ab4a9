"""The fitness of eq. (11)-(13), vectorised over a batch: the arithmetic the terms
(animata/fitness/terms.py) are made of.

V = sum over steps and sensors of the propulsive velocity component: the velocity of each sensor
projected on its own optical axis (the direction the creature "looks" and pushes toward; Fig. 3 is
lost, docs/paper.md). L = sum over steps and sensors of S_L. f = sum over start patterns of V_p L_p.

Beyond the paper (off by default; the [fitness] section, docs/config.md): fitness.arrival_weight w scales each V_p L_p by 1 + w a_p, where
a_p is the share of the start distance to the destination that the creature has closed by the end
(docs/paper.md, "Arriving counts"), or with fitness.arrival_measure = "mean" that share averaged
over every control period ("Staying counts"). fitness.propulsion_axis = "destination" projects
eq. (11) on the direction to the destination instead of the optical axis ("Propulsion toward the
destination").
"""
from __future__ import annotations

import numpy as np


def destinations(lights: np.ndarray) -> np.ndarray:
    """(nsim, 3) the destination of each simulation: its brightest positive light, as
    `animata analyze` picks it (the first of equals); NaN where it has none. lights: (nsim, nl, 5)."""
    br = lights[..., 3]
    goal = np.full((len(lights), 3), np.nan)
    has = (br > 0).any(axis=1)
    if has.any():
        pick = np.argmax(np.where(br > 0, br, -np.inf), axis=1)
        goal[has] = lights[np.arange(len(lights)), pick, :3][has]
    return goal


def propulsive_velocity(pos0: np.ndarray, pos1: np.ndarray, axis0: np.ndarray, dt: float,
                        horizontal: bool = False) -> np.ndarray:
    """Per-step term of eq. (11), summed over the sensor axis (-2): sensor velocity . sensor axis.

    pos0, pos1: (..., n_sensors, 3) sensor positions at the start and end of the control period;
    axis0: (..., n_sensors, 3) optical axes at the start. horizontal: both projected on the ground
    plane first (fitness.propulsion_plane = "horizontal"). Returns (...).
    """
    d = 2 if horizontal else 3  # x, y (, z): a slice of all three is the literal term exactly
    # The sums in one fixed order (x + y + z per sensor, then sensor by sensor), not einsum's: its
    # order follows the arrays' memory layout, which differs between a batch of one simulation (a
    # replay) and of several, and changed the last bit of V between them. This order is the one
    # einsum took for a batch of several, so those results are unchanged.
    prod = (pos1[..., :d] - pos0[..., :d]) / dt * axis0[..., :d]
    per_sensor = prod[..., 0]
    for j in range(1, d):
        per_sensor = per_sensor + prod[..., j]
    out = per_sensor[..., 0]
    for k in range(1, per_sensor.shape[-1]):
        out = out + per_sensor[..., k]
    return out


def toward(pos: np.ndarray, goal: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """Unit horizontal directions from sensors to their destination (fitness.propulsion_axis =
    "destination"). pos, axis: (n, ..., 3) sensor positions and optical axes; goal: (n, 3), NaN where
    a simulation has no destination: there the optical axis is kept. A sensor at the destination's
    own x, y gets a zero direction (it cannot approach further)."""
    g = goal.reshape(goal.shape[:1] + (1,) * (pos.ndim - 2) + (3,))
    d = np.zeros_like(pos)
    d[..., :2] = g[..., :2] - pos[..., :2]
    r = np.sqrt((d[..., :2] ** 2).sum(axis=-1, keepdims=True))
    d = np.where(r > 1e-9, d / np.maximum(r, 1e-9), 0.0)
    return np.where(np.isnan(g[..., :1]), axis, d)


def light_term(s_l: np.ndarray) -> np.ndarray:
    """Per-step term of eq. (12): S_L summed over the sensors (last axis)."""
    return s_l.sum(axis=-1)


def arrival(d_start: np.ndarray, d_end: np.ndarray) -> np.ndarray:
    """a = clip(1 - d_end / d_start, 0, 1): 1 at the destination, 0 at the start distance or
    further (and where there is no start distance, d_start <= 0)."""
    d_start, d_end = np.asarray(d_start, float), np.asarray(d_end, float)
    ok = d_start > 0
    return np.where(ok, np.clip(1.0 - d_end / np.where(ok, d_start, 1.0), 0.0, 1.0), 0.0)


def crowded(points: np.ndarray, distance: float) -> np.ndarray:
    """(n, ncre) bool: creature k has a body centre of mass within `distance` (metres) of one of
    another creature's (fitness.crowding_weight). points: (n, ncre, nb, 3) body centres of mass.

    All pairs at once as |a|^2 + |b|^2 - 2 a.b (one batched matrix product): for eight
    salamanders that is 136 x 136 distances a simulation."""
    n, c, b, _ = points.shape
    if c < 2:
        return np.zeros((n, c), dtype=bool)
    flat = points.reshape(n, c * b, 3)
    sq = np.einsum("nid,nid->ni", flat, flat)
    d2 = sq[:, :, None] + sq[:, None, :] - 2.0 * np.matmul(flat, flat.transpose(0, 2, 1))
    near = (d2 < distance * distance).reshape(n, c, b, c, b).any(axis=(2, 4))  # (n, c, c)
    near[:, np.arange(c), np.arange(c)] = False  # a creature's own bodies do not crowd it
    return near.any(axis=2)


def crowding_factor(share: np.ndarray, weight: float, product: np.ndarray) -> np.ndarray:
    """What a creature crowded a share q of the episode multiplies its V L by: 1 - weight q where
    V L >= 0 and 1 + weight q where it is negative, so that crowding always costs weight q |V L|
    (a plain 1 - weight q would make a negative V L less negative, paying for crowding)."""
    wq = weight * np.asarray(share, float)
    return np.where(np.asarray(product) >= 0, 1.0 - wq, 1.0 + wq)


def products(V: np.ndarray, L: np.ndarray, scale: np.ndarray | None = None) -> np.ndarray:
    """V_p L_p per (individual, pattern, creature), times the scale where given (the arrival
    factor 1 + w a, the crowding factor, or both multiplied)."""
    return V * L if scale is None else V * L * scale


def pattern_fitness(V: np.ndarray, L: np.ndarray, scale: np.ndarray | None = None,
                    swarm: str = "sum") -> np.ndarray:
    """Each pattern's share of the fitness, (n_individuals, n_patterns): its creatures' products
    summed (swarm = "sum"), or n_creatures times the weakest creature's (swarm = "weakest",
    fitness.creatures: a swarm scores as well as its worst member does, on the scale of the sum)."""
    p = products(V, L, scale)
    return p.sum(axis=2) if swarm == "sum" else p.shape[2] * p.min(axis=2)


def fitness(V: np.ndarray, L: np.ndarray, scale: np.ndarray | None = None, swarm: str = "sum") -> np.ndarray:
    """Eq. (13): f = sum_p V_p L_p. V, L: (n_individuals, n_patterns, n_creatures); creatures of a
    swarm each contribute their own product (they share the controller), or with swarm = "weakest"
    n_creatures times the weakest one's. scale: the same shape, what each V L is multiplied by
    (the arrival and crowding factors, see products; None: the paper's eq. (13) exactly)."""
    if swarm == "sum":  # one reduction over patterns and creatures, as always (bit for bit)
        return products(V, L, scale).sum(axis=(1, 2))
    return pattern_fitness(V, L, scale, swarm).sum(axis=1)
