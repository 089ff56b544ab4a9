"""The fitness on the device, as terms: eq. (11) propulsion (its window, plane and axis), eq. (12)
light, the arrival factor, the crowding cost, and the reduction over creatures and patterns
(eq. 13). The same readings as the C engine's (animata/evaluate/episode.py, animata/fitness.py),
each term once, as Warp kernels over the engine's own device arrays.

A term has reset (before the first control period), accumulate (after each period's physics;
on CUDA it is part of the captured graph, so it reads the period's index from the device clock,
never from the host) and finish (after the last period). Every thread writes only its own row
(world, creature) or individual, and every sum runs in a fixed order.

fitness_options() is the one place that reads the fitness keys of a config.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import warp as wp


@dataclass(frozen=True)
class FitnessOptions:
    """What the terms compute (the config's fitness keys, resolved for one world)."""
    window: int = 1  # control periods per eq. (11) window; 1 = the literal per-period sum
    horizontal: bool = False  # eq. (11) in the ground plane
    to_destination: bool = False  # eq. (11) projected on the horizontal line to the destination; V >= 0
    arrival_weight: float = 0.0  # each V L times 1 + w a; 0 = off
    arrival_mean: bool = False  # a averaged over the control periods, not read at the end
    crowding_weight: float = 0.0  # each V L costs w q |V L|, q = share of periods crowded; 0 = off
    crowding_distance: float = 0.2  # metres between two creatures' body centres of mass
    swarm: str = "sum"  # "sum" over the creatures, or "weakest": n_creatures times the weakest's
    cosine: bool = False  # eq. (12)'s L as the full-circle cosine to the static lights times Br (facing)


def fitness_options(cfg, world) -> FitnessOptions:
    """The fitness keys of cfg for this world (the only read of them in the Warp engine)."""
    e = cfg.fitness
    return FitnessOptions(
        window=max(1, int(round(e.propulsion_window / world.dt))),
        horizontal=e.propulsion_plane == "horizontal",
        to_destination=e.propulsion_axis == "destination",
        arrival_weight=float(e.arrival_weight),
        arrival_mean=e.arrival_measure == "mean",
        crowding_weight=float(e.crowding_weight) if world.n_creatures > 1 else 0.0,
        crowding_distance=float(e.crowding_distance) * world.creature.length_m,
        swarm=e.creatures, cosine=e.facing == "cosine")


@dataclass
class Frame:
    """The device arrays the terms read (the engine's own; their addresses never change)."""
    site_xpos: wp.array  # (nworld, nsite) vec3, after the period's physics
    xipos: wp.array  # (nworld, nbody) vec3, body centres of mass
    subtree_com: wp.array  # (nworld, nbody) vec3
    pos0: wp.array  # (rows, nsens) vec3, the sensors at the period's start
    axis0: wp.array  # (rows, nsens) vec3, their optical axes then
    reading: wp.array  # (rows, nsens, 4) float32: S_L, S_I, S_P, S_L-


@dataclass
class Tables:
    """The world's constant indices and the episode's sizes."""
    n_individuals: int
    n_patterns: int
    n_creatures: int
    dt: float
    sensor_sites: wp.array  # (ncre, nsens) int32
    root_body: wp.array  # (ncre,) int32
    creature_bodies: wp.array  # (ncre, nb) int32
    goal: wp.array  # (nworld,) vec3, each world's destination (animata.evaluate.episode.destinations)
    has_goal: wp.array  # (nworld,) int32, 0 where a world has no destination
    lights: wp.array | None = None  # (nworld, nl, 5) float32, the static lights (for the cosine facing)
    n_lights: int = 0

    @property
    def nworld(self) -> int:
        return self.n_individuals * self.n_patterns

    @property
    def rows(self) -> int:
        return self.nworld * self.n_creatures

    @property
    def n_sensors(self) -> int:
        return self.sensor_sites.shape[1]


# -- shared arithmetic --------------------------------------------------------------------------
@wp.func
def eq11_axis(p: wp.vec3, ax: wp.vec3, g: wp.vec3, has_goal: int, to_destination: int):
    """What eq. (11) projects on: the optical axis, or the unit horizontal line to the destination
    (zero at its own x, y; the optical axis where the world has none), as fitness.toward."""
    if to_destination == 0 or has_goal == 0:
        return ax
    d = wp.vec3(g[0] - p[0], g[1] - p[1], wp.float32(0.0))
    r = wp.sqrt(d[0] * d[0] + d[1] * d[1])
    if r > wp.float32(1.0e-9):
        return d / r
    return wp.vec3(0.0, 0.0, 0.0)


@wp.func
def projected(d: wp.vec3, ax: wp.vec3, dt: wp.float32, horizontal: int):
    """A sensor's eq. (11) term: its displacement over dt on the axis, x + y (+ z) in that order."""
    v = (d[0] / dt) * ax[0] + (d[1] / dt) * ax[1]
    if horizontal == 0:
        v = v + (d[2] / dt) * ax[2]
    return v


@wp.func
def arrival(d_start: wp.float64, d_now: wp.float64):
    """a = clip(1 - d_now / d_start, 0, 1); 0 where there is no start distance (fitness.arrival)."""
    if d_start <= wp.float64(0.0):
        return wp.float64(0.0)
    return wp.clamp(wp.float64(1.0) - d_now / d_start, wp.float64(0.0), wp.float64(1.0))


@wp.func
def goal_distance(subtree_com: wp.array2d(dtype=wp.vec3), root_body: wp.array(dtype=wp.int32),
                  goal: wp.array(dtype=wp.vec3), w: int, k: int):
    """Horizontal distance from creature k's centre of mass to world w's destination."""
    c = subtree_com[w, root_body[k]]
    g = goal[w]
    dx = wp.float64(c[0]) - wp.float64(g[0])
    dy = wp.float64(c[1]) - wp.float64(g[1])
    return wp.sqrt(dx * dx + dy * dy)


# -- kernels ------------------------------------------------------------------------------------
@wp.kernel
def tick(clock: wp.array(dtype=wp.int32)):
    clock[0] = clock[0] + 1


@wp.func
def window_v(site_xpos: wp.array2d(dtype=wp.vec3), sensor_sites: wp.array2d(dtype=wp.int32),
             win_pos: wp.array2d(dtype=wp.vec3), win_axis: wp.array2d(dtype=wp.vec3), row: int, w: int, k: int,
             n_sens: int, dt: wp.float32, horizontal: int):
    """Eq. (11) over the window that closes now: each sensor's displacement since it opened, projected."""
    v = wp.float32(0.0)
    for s in range(n_sens):
        v += projected(site_xpos[w, sensor_sites[k, s]] - win_pos[row, s], win_axis[row, s], dt, horizontal)
    return v


@wp.kernel
def propulsion_accumulate(site_xpos: wp.array2d(dtype=wp.vec3), sensor_sites: wp.array2d(dtype=wp.int32),
                          pos0: wp.array2d(dtype=wp.vec3), axis0: wp.array2d(dtype=wp.vec3),
                          goal: wp.array(dtype=wp.vec3), has_goal: wp.array(dtype=wp.int32),
                          clock: wp.array(dtype=wp.int32), window: int, horizontal: int, to_destination: int,
                          n_sens: int, n_cre: int, dt: wp.float32,
                          win_pos: wp.array2d(dtype=wp.vec3), win_axis: wp.array2d(dtype=wp.vec3),
                          V: wp.array(dtype=wp.float64)):
    """Eq. (11) of one row: a window opens at the period's start pose, and closes after its last period."""
    row = wp.tid()
    w = row // n_cre
    k = row - w * n_cre
    t = clock[0]
    if t % window == 0:
        for s in range(n_sens):
            win_pos[row, s] = pos0[row, s]
            win_axis[row, s] = eq11_axis(pos0[row, s], axis0[row, s], goal[w], has_goal[w], to_destination)
    if (t + 1) % window == 0:
        V[row] = V[row] + wp.float64(window_v(site_xpos, sensor_sites, win_pos, win_axis, row, w, k, n_sens, dt,
                                              horizontal))


@wp.kernel
def propulsion_finish(site_xpos: wp.array2d(dtype=wp.vec3), sensor_sites: wp.array2d(dtype=wp.int32),
                      clock: wp.array(dtype=wp.int32), window: int, horizontal: int, to_destination: int,
                      n_sens: int, n_cre: int, dt: wp.float32,
                      win_pos: wp.array2d(dtype=wp.vec3), win_axis: wp.array2d(dtype=wp.vec3),
                      V: wp.array(dtype=wp.float64)):
    """The last window closes where the episode ends (it may be short); V >= 0 toward the destination."""
    row = wp.tid()
    w = row // n_cre
    k = row - w * n_cre
    if clock[0] % window != 0:
        V[row] = V[row] + wp.float64(window_v(site_xpos, sensor_sites, win_pos, win_axis, row, w, k, n_sens, dt,
                                              horizontal))
    if to_destination != 0:  # net ground lost to the destination earns nothing, not a negative V
        V[row] = wp.max(V[row], wp.float64(0.0))


@wp.kernel
def light_accumulate(reading: wp.array3d(dtype=wp.float32), n_sens: int, L: wp.array(dtype=wp.float64)):
    """Eq. (12) of one row: S_L summed over its sensors."""
    row = wp.tid()
    lt = wp.float32(0.0)
    for s in range(n_sens):
        lt += reading[row, s, 0]
    L[row] = L[row] + wp.float64(lt)


@wp.kernel
def light_cosine_accumulate(pos0: wp.array2d(dtype=wp.vec3), axis0: wp.array2d(dtype=wp.vec3),
                            lights: wp.array3d(dtype=wp.float32), n_lights: int, n_cre: int, n_sens: int,
                            L: wp.array(dtype=wp.float64)):
    """Eq. (12) of one row with facing = "cosine" (sensors.light_cosine): per sensor the lights'
    Br cos(theta) (times the falloff) over the full circle, clipped to [-1, 1], summed over sensors."""
    row = wp.tid()
    w = row // n_cre
    lt = wp.float32(0.0)
    for s in range(n_sens):
        p = pos0[row, s]
        ax = axis0[row, s]
        acc = wp.float32(0.0)
        for j in range(n_lights):
            d = wp.vec3(lights[w, j, 0], lights[w, j, 1], lights[w, j, 2]) - p
            r = wp.max(wp.length(d), wp.float32(1e-9))
            c = wp.dot(d, ax) / r
            r0 = lights[w, j, 4]
            scale = wp.float32(1.0)
            if r0 > wp.float32(0.0):
                scale = wp.min(wp.float32(1.0), (r0 / r) * (r0 / r))
            acc += lights[w, j, 3] * scale * c
        lt += wp.clamp(acc, wp.float32(-1.0), wp.float32(1.0))
    L[row] = L[row] + wp.float64(lt)


@wp.kernel
def arrival_start(subtree_com: wp.array2d(dtype=wp.vec3), root_body: wp.array(dtype=wp.int32),
                  goal: wp.array(dtype=wp.vec3), has_goal: wp.array(dtype=wp.int32), n_cre: int,
                  d_start: wp.array(dtype=wp.float64), a_sum: wp.array(dtype=wp.float64)):
    row = wp.tid()
    w = row // n_cre
    k = row - w * n_cre
    d_start[row] = wp.float64(-1.0)  # no destination: a = 0
    if has_goal[w] != 0:
        d_start[row] = goal_distance(subtree_com, root_body, goal, w, k)
    a_sum[row] = wp.float64(0.0)


@wp.kernel
def arrival_accumulate(subtree_com: wp.array2d(dtype=wp.vec3), root_body: wp.array(dtype=wp.int32),
                       goal: wp.array(dtype=wp.vec3), n_cre: int, d_start: wp.array(dtype=wp.float64),
                       a_sum: wp.array(dtype=wp.float64)):
    """arrival_measure = "mean": a after each period's physics, summed."""
    row = wp.tid()
    w = row // n_cre
    k = row - w * n_cre
    a_sum[row] = a_sum[row] + arrival(d_start[row], goal_distance(subtree_com, root_body, goal, w, k))


@wp.kernel
def arrival_finish(subtree_com: wp.array2d(dtype=wp.vec3), root_body: wp.array(dtype=wp.int32),
                   goal: wp.array(dtype=wp.vec3), n_cre: int, d_start: wp.array(dtype=wp.float64),
                   a_sum: wp.array(dtype=wp.float64), clock: wp.array(dtype=wp.int32), mean: int,
                   weight: wp.float64, factor: wp.array(dtype=wp.float64)):
    """1 + w a, a read at the end or averaged over the periods."""
    row = wp.tid()
    w = row // n_cre
    k = row - w * n_cre
    a = wp.float64(0.0)
    if mean != 0:
        a = a_sum[row] / wp.float64(wp.max(clock[0], 1))
    else:
        a = arrival(d_start[row], goal_distance(subtree_com, root_body, goal, w, k))
    factor[row] = wp.float64(1.0) + weight * a


@wp.kernel
def crowding_accumulate(xipos: wp.array2d(dtype=wp.vec3), creature_bodies: wp.array2d(dtype=wp.int32),
                        n_cre: int, n_bodies: int, distance2: wp.float32, count: wp.array(dtype=wp.float64)):
    """One row is crowded in this period when a body centre of mass of another creature is closer
    than the distance to one of its own (fitness.crowded)."""
    row = wp.tid()
    w = row // n_cre
    k = row - w * n_cre
    near = int(0)
    for j in range(n_cre):
        if j != k:
            for a in range(n_bodies):
                pa = xipos[w, creature_bodies[k, a]]
                for b in range(n_bodies):
                    dd = pa - xipos[w, creature_bodies[j, b]]
                    if wp.dot(dd, dd) < distance2:
                        near = 1
    if near != 0:
        count[row] = count[row] + wp.float64(1.0)


@wp.kernel
def crowding_finish(count: wp.array(dtype=wp.float64), clock: wp.array(dtype=wp.int32), weight: wp.float64,
                    V: wp.array(dtype=wp.float64), L: wp.array(dtype=wp.float64),
                    factor: wp.array(dtype=wp.float64)):
    """1 - w q where V L >= 0, 1 + w q where it is negative: crowding always costs w q |V L|."""
    row = wp.tid()
    wq = weight * count[row] / wp.float64(wp.max(clock[0], 1))
    if V[row] * L[row] >= wp.float64(0.0):
        factor[row] = wp.float64(1.0) - wq
    else:
        factor[row] = wp.float64(1.0) + wq


@wp.kernel
def reduce_fitness(V: wp.array(dtype=wp.float64), L: wp.array(dtype=wp.float64), scale: wp.array(dtype=wp.float64),
           n_pat: int, n_cre: int, weakest: int, fitness: wp.array(dtype=wp.float64)):
    """Eq. (13) of one individual: each pattern's creatures' V L scale summed, or n_creatures times
    the weakest one's; then the patterns summed."""
    i = wp.tid()
    f = wp.float64(0.0)
    for p in range(n_pat):
        base = (i * n_pat + p) * n_cre
        acc = V[base] * L[base] * scale[base]
        for k in range(1, n_cre):
            prod = V[base + k] * L[base + k] * scale[base + k]
            if weakest != 0:
                acc = wp.min(acc, prod)
            else:
                acc = acc + prod
        if weakest != 0:
            acc = wp.float64(n_cre) * acc
        f = f + acc
    fitness[i] = f


@wp.kernel
def multiply(a: wp.array(dtype=wp.float64), b: wp.array(dtype=wp.float64)):
    i = wp.tid()
    a[i] = a[i] * b[i]


# -- terms --------------------------------------------------------------------------------------
class Propulsion:
    """Eq. (11): V per row, over windows, in 3-D or the ground plane, on the optical axis or the
    line to the destination (then floored at 0 per pattern)."""

    def __init__(self, opt: FitnessOptions, tab: Tables):
        self.opt, self.tab = opt, tab
        self.V = wp.zeros(tab.rows, dtype=wp.float64)
        self.win_pos = wp.zeros((tab.rows, tab.n_sensors), dtype=wp.vec3)
        self.win_axis = wp.zeros((tab.rows, tab.n_sensors), dtype=wp.vec3)

    def reset(self, f: Frame, clock) -> None:
        self.V.zero_()

    def accumulate(self, f: Frame, clock) -> None:
        o, t = self.opt, self.tab
        wp.launch(propulsion_accumulate, dim=t.rows,
                  inputs=[f.site_xpos, t.sensor_sites, f.pos0, f.axis0, t.goal, t.has_goal, clock, o.window,
                          int(o.horizontal), int(o.to_destination), t.n_sensors, t.n_creatures, t.dt],
                  outputs=[self.win_pos, self.win_axis, self.V])

    def finish(self, f: Frame, clock) -> None:
        o, t = self.opt, self.tab
        wp.launch(propulsion_finish, dim=t.rows,
                  inputs=[f.site_xpos, t.sensor_sites, clock, o.window, int(o.horizontal), int(o.to_destination),
                          t.n_sensors, t.n_creatures, t.dt],
                  outputs=[self.win_pos, self.win_axis, self.V])


class Light:
    """Eq. (12): L per row, S_L summed, or (facing = "cosine") the full-circle cosine to the lights."""

    def __init__(self, opt: FitnessOptions, tab: Tables):
        self.opt, self.tab = opt, tab
        self.L = wp.zeros(tab.rows, dtype=wp.float64)
        if opt.cosine and tab.lights is None:
            raise ValueError("the cosine facing needs the worlds' static lights (Tables.lights)")

    def reset(self, f: Frame, clock) -> None:
        self.L.zero_()

    def accumulate(self, f: Frame, clock) -> None:
        t = self.tab
        if self.opt.cosine:
            wp.launch(light_cosine_accumulate, dim=t.rows,
                      inputs=[f.pos0, f.axis0, t.lights, t.n_lights, t.n_creatures, t.n_sensors], outputs=[self.L])
            return
        wp.launch(light_accumulate, dim=t.rows, inputs=[f.reading, t.n_sensors], outputs=[self.L])

    def finish(self, f: Frame, clock) -> None:
        pass


class Arrival:
    """The arrival factor 1 + w a per row (arrival_weight, arrival_measure)."""

    def __init__(self, opt: FitnessOptions, tab: Tables):
        self.opt, self.tab = opt, tab
        self.d_start = wp.zeros(tab.rows, dtype=wp.float64)
        self.a_sum = wp.zeros(tab.rows, dtype=wp.float64)
        self.factor = wp.ones(tab.rows, dtype=wp.float64)

    def _where(self, f: Frame) -> list:
        return [f.subtree_com, self.tab.root_body, self.tab.goal]

    def reset(self, f: Frame, clock) -> None:
        t = self.tab
        wp.launch(arrival_start, dim=t.rows, inputs=[*self._where(f), t.has_goal, t.n_creatures],
                  outputs=[self.d_start, self.a_sum])

    def accumulate(self, f: Frame, clock) -> None:
        if self.opt.arrival_mean:
            wp.launch(arrival_accumulate, dim=self.tab.rows,
                      inputs=[*self._where(f), self.tab.n_creatures, self.d_start], outputs=[self.a_sum])

    def finish(self, f: Frame, clock) -> None:
        o, t = self.opt, self.tab
        wp.launch(arrival_finish, dim=t.rows,
                  inputs=[*self._where(f), t.n_creatures, self.d_start, self.a_sum, clock, int(o.arrival_mean),
                          o.arrival_weight], outputs=[self.factor])


class Crowding:
    """The crowding factor per row (crowding_weight, crowding_distance); reads the finished V and L."""

    def __init__(self, opt: FitnessOptions, tab: Tables, V: wp.array, L: wp.array):
        self.opt, self.tab, self.V, self.L = opt, tab, V, L
        self.count = wp.zeros(tab.rows, dtype=wp.float64)
        self.factor = wp.ones(tab.rows, dtype=wp.float64)

    def reset(self, f: Frame, clock) -> None:
        self.count.zero_()

    def accumulate(self, f: Frame, clock) -> None:
        t = self.tab
        d = self.opt.crowding_distance
        wp.launch(crowding_accumulate, dim=t.rows,
                  inputs=[f.xipos, t.creature_bodies, t.n_creatures, t.creature_bodies.shape[1], d * d],
                  outputs=[self.count])

    def finish(self, f: Frame, clock) -> None:
        wp.launch(crowding_finish, dim=self.tab.rows,
                  inputs=[self.count, clock, self.opt.crowding_weight, self.V, self.L], outputs=[self.factor])


class Reduction:
    """Eq. (13) per individual: the factors multiplied into each V L, reduced over creatures
    (sum or weakest) and summed over patterns."""

    def __init__(self, opt: FitnessOptions, tab: Tables, V, L, factors: list):
        self.opt, self.tab, self.V, self.L, self.factors = opt, tab, V, L, factors
        self.scale = wp.ones(tab.rows, dtype=wp.float64)
        self.fitness = wp.zeros(tab.n_individuals, dtype=wp.float64)

    def reset(self, f: Frame, clock) -> None:
        pass

    def accumulate(self, f: Frame, clock) -> None:
        pass

    def finish(self, f: Frame, clock) -> None:
        t = self.tab
        self.scale.fill_(1.0)
        for factor in self.factors:  # arrival, then crowding: the C engine's order
            wp.launch(multiply, dim=t.rows, inputs=[self.scale, factor])
        wp.launch(reduce_fitness, dim=t.n_individuals,
                  inputs=[self.V, self.L, self.scale, t.n_patterns, t.n_creatures, int(self.opt.swarm == "weakest")],
                  outputs=[self.fitness])


class DeviceFitness:
    """The terms a config asks for, in the order they must finish (propulsion before crowding, which
    reads the sign of V L; the reduction last), and one clock of control periods for all of them."""

    def __init__(self, opt: FitnessOptions, tab: Tables, frame: Frame):
        self.opt, self.tab, self.frame = opt, tab, frame
        self.clock = wp.zeros(1, dtype=wp.int32)
        self.propulsion, self.light = Propulsion(opt, tab), Light(opt, tab)
        self.terms: list = [self.propulsion, self.light]
        factors = []
        if opt.arrival_weight > 0:
            self.arrival = Arrival(opt, tab)
            self.terms.append(self.arrival)
            factors.append(self.arrival.factor)
        if opt.crowding_weight > 0 and tab.n_creatures > 1:
            self.crowding = Crowding(opt, tab, self.propulsion.V, self.light.L)
            self.terms.append(self.crowding)
            factors.append(self.crowding.factor)
        self.scaled = bool(factors)
        self.reduction = Reduction(opt, tab, self.propulsion.V, self.light.L, factors)
        self.terms.append(self.reduction)

    def reset(self) -> None:
        """After the start pose's forward pass, before the first period."""
        self.clock.zero_()
        for term in self.terms:
            term.reset(self.frame, self.clock)

    def accumulate(self) -> None:
        """After each control period's physics; advances the clock."""
        for term in self.terms:
            term.accumulate(self.frame, self.clock)
        wp.launch(tick, dim=1, inputs=[self.clock])

    def finish(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
        """(fitness (n_individuals,), V, L (rows,), scale (rows,) or None where no factor is on)."""
        for term in self.terms:
            term.finish(self.frame, self.clock)
        # copies: on the CPU device .numpy() is a view, which the next episode would overwrite
        scale = self.reduction.scale.numpy().copy() if self.scaled else None
        return (self.reduction.fitness.numpy().copy(), self.propulsion.V.numpy().copy(),
                self.light.L.numpy().copy(), scale)


def destination_table(lights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(goal (nworld, 3) float32, has_goal (nworld,) int32) from the worlds' lights (nworld, nl, 5)."""
    from animata.fitness import destinations
    goal = destinations(lights)
    has = np.isfinite(goal).all(axis=1)
    return np.where(has[:, None], goal, 0.0).astype(np.float32), has.astype(np.int32)
