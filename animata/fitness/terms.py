"""The fitness as a list of terms (the NumPy implementation): each term is a small object that the
episode loop calls three times over, and that holds no physics of its own.

    reset(ep)            once, after the start pose is set (ep: the Episode below)
    accumulate(ep, st)   once per control period and part of the batch (st: the Step below)
    finish(ep, tally)    once, when time is up: writes its share into the Tally

The terms run in their list's order, and each finish may read what an earlier one wrote: the
propulsion V (eq. 11) and the facing L (eq. 12) come first, then the factors that scale each V L
(arrival, crowding), then the reduction over creatures and patterns (eq. 13). `build` makes the
list from the config's [fitness] section (docs/config.md); with its defaults it is eq. (11)-(13)
exactly. Each term's arithmetic is the one the loop did inline before, operation for operation,
so that results are the same bit for bit.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, NamedTuple

import numpy as np

from animata.fitness import equations as eq
from animata.sensors import light_cosine


@dataclass
class Episode:
    """What the terms may read about the episode; the simulator fills it in."""
    n_ind: int  # individuals
    n_pat: int  # start patterns
    n_cre: int  # creatures per simulation
    n_sensors: int  # optical sensors per creature
    steps: int  # control periods
    dt: float  # seconds per control period
    lights: np.ndarray  # (nsim, n_lights, 5) each simulation's static lights (x, y, z, Br, falloff)
    # callable(goal, sims) -> (n, ncre): horizontal distance of each creature's centre of mass to
    # its simulation's destination goal (n, 3), for simulations `sims` (goal holds their rows only)
    distance: Callable
    # callable(sims) -> (n, ncre, n_bodies, 3): the centres of mass of every creature's bodies
    bodies: Callable
    body_length: float  # metres per body length

    @property
    def nsim(self) -> int:
        return self.n_ind * self.n_pat

    @property
    def shape(self) -> tuple[int, int, int]:
        return self.n_ind, self.n_pat, self.n_cre


class Step(NamedTuple):
    """One control period of one part of the batch, as the fitness sees it."""
    t: int  # the period, from 0
    sims: slice  # the part's simulations
    pos0: np.ndarray  # (n, ncre, nsens, 3) sensor positions at the period's start
    axis0: np.ndarray  # (n, ncre, nsens, 3) their optical axes at the start
    pos1: np.ndarray  # (n, ncre, nsens, 3) sensor positions at its end
    reading: np.ndarray  # (n, ncre, nsens, 3 or 4) the sensor readings at its start (S_L first)


@dataclass
class Tally:
    """What the terms' finish steps make: (n_individuals, n_patterns, n_creatures) arrays, and the
    fitness (n_individuals,)."""
    V: np.ndarray | None = None  # eq. (11)
    L: np.ndarray | None = None  # eq. (12)
    scale: np.ndarray | None = None  # what each V L is multiplied by; None = eq. (13) exactly
    fitness: np.ndarray | None = None  # eq. (13)


class Propulsion:
    """Eq. (11): V = the sensors' velocity projected on an axis, summed over periods and sensors.

    window: control periods per sum (1 = per period, the literal reading; more = each window adds
    the net displacement over it, divided by dt). horizontal: both vectors projected on the ground
    plane first. destination: the axis is the horizontal line from the sensor to the destination
    (taken at the window's start; the optical axis where a simulation has none), and each pattern's
    V is floored at 0."""

    def __init__(self, window: int = 1, horizontal: bool = False, destination: bool = False):
        self.window, self.horizontal, self.destination = max(1, int(window)), horizontal, destination

    def reset(self, ep: Episode) -> None:
        self.V = np.zeros((ep.nsim, ep.n_cre))
        self.goal = eq.destinations(ep.lights) if self.destination else None
        if self.window > 1:  # where the sensors were and faced when their window opened
            self.win_pos = np.zeros((ep.nsim, ep.n_cre, ep.n_sensors, 3))
            self.win_axis = np.zeros_like(self.win_pos)

    def _axis(self, st: Step) -> np.ndarray:
        return eq.toward(st.pos0, self.goal[st.sims], st.axis0) if self.destination else st.axis0

    def accumulate(self, ep: Episode, st: Step) -> None:
        s = st.sims
        if self.window <= 1:
            self.V[s] += eq.propulsive_velocity(st.pos0, st.pos1, self._axis(st), ep.dt, self.horizontal)
            return
        if st.t % self.window == 0:  # a window opens: where the sensors are and face
            self.win_pos[s], self.win_axis[s] = st.pos0, self._axis(st)
        if (st.t + 1) % self.window == 0 or st.t + 1 == ep.steps:  # it closes (the last may be short)
            self.V[s] += eq.propulsive_velocity(self.win_pos[s], st.pos1, self.win_axis[s], ep.dt, self.horizontal)

    def finish(self, ep: Episode, tally: Tally) -> None:
        V = self.V.reshape(ep.shape)
        # toward the destination, net ground lost earns nothing rather than a negative V
        tally.V = np.maximum(V, 0.0) if self.destination else V


class Facing:
    """Eq. (12): L = S_L summed over periods and sensors (the light term). cosine (fitness.facing =
    "cosine"): the cosine of each sensor's angle to the static lights over the full circle, times Br,
    instead of S_L, which is 0 for a light behind: so that turning away from a negative light earns
    as much as turning toward a positive one (docs/paper.md, "Flight earns nothing")."""

    def __init__(self, cosine: bool = False):
        self.cosine = cosine

    def reset(self, ep: Episode) -> None:
        self.L = np.zeros((ep.nsim, ep.n_cre))

    def accumulate(self, ep: Episode, st: Step) -> None:
        if self.cosine:
            lights = ep.lights[st.sims][:, None, None]  # (n, 1, 1, n_lights, 5) against (n, ncre, nsens)
            self.L[st.sims] += eq.light_term(light_cosine(st.pos0, st.axis0, lights))
            return
        self.L[st.sims] += eq.light_term(st.reading[..., 0])

    def finish(self, ep: Episode, tally: Tally) -> None:
        tally.L = self.L.reshape(ep.shape)


class Arrival:
    """Not in the paper: each V L times 1 + weight a, a the share of its start distance to the
    destination that the creature's centre of mass has closed (eq.arrival): when time is up
    (mean = False), or averaged over every control period (mean = True)."""

    def __init__(self, weight: float, mean: bool = False):
        self.weight, self.mean = weight, mean

    def reset(self, ep: Episode) -> None:
        self.goal = eq.destinations(ep.lights)
        self.d_start = ep.distance(self.goal, slice(None))
        if self.mean:  # the sum over periods of a, read after each period's physics
            self.a_sum = np.zeros((ep.nsim, ep.n_cre))

    def accumulate(self, ep: Episode, st: Step) -> None:
        if self.mean:
            s = st.sims
            self.a_sum[s] += eq.arrival(self.d_start[s], ep.distance(self.goal[s], s))

    def finish(self, ep: Episode, tally: Tally) -> None:
        if self.mean:
            a = self.a_sum / max(ep.steps, 1)
        else:
            a = eq.arrival(self.d_start, ep.distance(self.goal, slice(None)))
        f = (1.0 + self.weight * a).reshape(ep.shape)
        tally.scale = f if tally.scale is None else tally.scale * f


class Crowding:
    """Not in the paper: each creature's V L loses weight x q of its magnitude, q the share of
    control periods in which one of its bodies' centres of mass lies within `distance` body lengths
    of one of another creature's (eq.crowded, eq.crowding_factor). Reads V and L: after them."""

    def __init__(self, weight: float, distance: float):
        self.weight, self.distance = weight, distance

    def reset(self, ep: Episode) -> None:
        self.count = np.zeros((ep.nsim, ep.n_cre))
        self.metres = self.distance * ep.body_length

    def accumulate(self, ep: Episode, st: Step) -> None:
        self.count[st.sims] += eq.crowded(ep.bodies(st.sims), self.metres)

    def finish(self, ep: Episode, tally: Tally) -> None:
        share = (self.count / max(ep.steps, 1)).reshape(ep.shape)
        keep = eq.crowding_factor(share, self.weight, tally.V * tally.L)
        tally.scale = keep if tally.scale is None else tally.scale * keep


class Reduction:
    """Eq. (13): the creatures' products V L (times the scale) reduced over the creatures of each
    pattern ("sum"; "weakest" = n_creatures times the smallest), then summed over the patterns."""

    def __init__(self, creatures: str = "sum"):
        self.creatures = creatures

    def reset(self, ep: Episode) -> None:
        pass

    def accumulate(self, ep: Episode, st: Step) -> None:
        pass

    def finish(self, ep: Episode, tally: Tally) -> None:
        tally.fitness = eq.fitness(tally.V, tally.L, tally.scale, self.creatures)


def window_steps(seconds: float, dt: float) -> int:
    """Control periods per eq. (11) window of `seconds`; 1 = the literal per-period sum."""
    return max(1, int(round(seconds / dt)))


def build(fit, n_creatures: int, dt: float) -> list:
    """The terms of the config's [fitness] section `fit` (a FitnessSection), in the order their
    finish steps must run. A term that would change nothing (arrival at weight 0, crowding at
    weight 0 or for one creature) is left out, so the defaults compute eq. (11)-(13) only."""
    terms: list = [Propulsion(window_steps(fit.propulsion_window, dt), fit.propulsion_plane == "horizontal",
                              fit.propulsion_axis == "destination"), Facing(fit.facing == "cosine")]
    if fit.arrival_weight > 0:
        terms.append(Arrival(fit.arrival_weight, fit.arrival_measure == "mean"))
    if fit.crowding_weight > 0 and n_creatures > 1:
        terms.append(Crowding(fit.crowding_weight, fit.crowding_distance))
    terms.append(Reduction(fit.creatures))
    return terms


def reset(terms: list, ep: Episode) -> None:
    for term in terms:
        term.reset(ep)


def accumulate(terms: list, ep: Episode, st: Step) -> None:
    for term in terms:
        term.accumulate(ep, st)


def finish(terms: list, ep: Episode) -> Tally:
    tally = Tally()
    for term in terms:
        term.finish(ep, tally)
    return tally
