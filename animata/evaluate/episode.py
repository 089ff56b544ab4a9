"""The closed loop, vectorised over a whole batch of simulations: sensors -> ANN -> CPG -> torques
-> physics, with the fitness terms of eq. (11)-(13) (animata/fitness/terms.py, built from the
config's [fitness] section) fed every control period on the way.

One simulation = one (individual, start pattern) pair; it may hold several creatures (swarm), which
share the individual's controller. Rows of the controller arrays are (simulation, creature) pairs.
Physics runs in MuJoCo's C threads (mujoco.batch); everything here is numpy over all rows at once.
Every row is computed independently, so a simulation's result is the same whatever the batch
size, the thread count or the engine: the replay of one individual reproduces its fitness exactly.
"""
from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import NamedTuple

import mujoco
import numpy as np
from mujoco import batch as mjbatch

from animata import fitness as fitness_mod
from animata.config import Config
from animata.control.policy import Policy, body_medium, readings
from animata.world.builder import World
from animata.world.fluids import apply_forces, fluids

# Any MuJoCo warning in a simulation (bad qpos/qvel/qacc with its automatic reset, bad ctrl,
# contact or constraint buffers full) makes it unstable. Batch.warning is (nsim, mjNWARNING, 2)
# of mjWarningStat (lastinfo, number): the count is column 1 (column 0 is the index of the
# offending DOF, 0 for the first one, which hid a reset at DOF 0).
_WARNING_COUNT = 1


class Part(NamedTuple):
    """A contiguous range of simulations (and their controller rows) stepped as one unit."""
    sims: slice
    rows: slice
    ids: np.ndarray | None  # int32 simulation ids for Batch.step, None = all
    n: int  # simulations in the part


def split(nsim: int, ncre: int, parts: int) -> list[Part]:
    """nsim simulations cut into `parts` contiguous, nearly equal parts."""
    if parts <= 1 or nsim < 2:
        return [Part(slice(0, nsim), slice(0, nsim * ncre), None, nsim)]
    edges = np.linspace(0, nsim, min(parts, nsim) + 1).round().astype(int)
    return [Part(slice(a, b), slice(a * ncre, b * ncre), np.arange(a, b, dtype=np.int32), b - a)
            for a, b in zip(edges[:-1], edges[1:])]


def limit_blas_threads(n: int = 1) -> bool:
    """Cap the threads of numpy's OpenBLAS (already loaded) at n; True if it could be done.

    The small matrix products of the loop (ANN layers, per-body force sums) are far too small to
    gain from BLAS threads, and those threads spin against MuJoCo's: measured on 2 cores, the water
    forces of 200 simulations took 9.9 ms per call with OpenBLAS's default threads and 2.6 ms with
    one (docs/scaling.md). Matrix products do not split their sums across threads, so results
    are the same either way.
    """
    import ctypes
    try:
        with open("/proc/self/maps") as fh:
            libs = {f[-1] for f in (line.split() for line in fh)
                    if len(f) >= 6 and "openblas" in f[-1].lower() and ".so" in f[-1]}
    except OSError:
        return False
    names = ("scipy_openblas_set_num_threads64_", "scipy_openblas_set_num_threads_64_", "openblas_set_num_threads64_",
             "openblas_set_num_threads", "scipy_openblas_set_num_threads")
    done = False
    for path in sorted(libs):
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for name in names:
            fn = getattr(lib, name, None)
            if fn is not None:
                fn(ctypes.c_int(n))
                done = True
                break
    return done


# Kept here for callers that found them in this module.
destinations = fitness_mod.destinations


def propulsion_window_steps(cfg: Config, dt: float) -> int:
    """Control periods per eq. (11) window (fitness.propulsion_window); 1 = the literal sum."""
    return fitness_mod.window_steps(cfg.fitness.propulsion_window, dt)


@dataclass
class EpisodeResult:
    fitness: np.ndarray  # (n_individuals,) eq. (13)
    V: np.ndarray  # (n_individuals, n_patterns, n_creatures) eq. (11)
    L: np.ndarray  # (n_individuals, n_patterns, n_creatures) eq. (12)
    unstable: np.ndarray  # (n_individuals,) bool: diverged in any pattern
    # (n_individuals, n_patterns, n_creatures) what each V L is multiplied by: 1 + w a of
    # fitness.arrival_weight, times the crowding factor of fitness.crowding_weight; None = eq. (13) exactly
    scale: np.ndarray | None = None
    # With run.extra_scenarios: every world's own result, run.scenario's first; then fitness is the
    # sum of the worlds' fitness and unstable is any world's, while V, L and scale stay run.scenario's.
    worlds: tuple = ()

    @property
    def products(self) -> np.ndarray:
        """Each pattern's (and creature's) V L, times the arrival and crowding factors."""
        return fitness_mod.products(self.V, self.L, self.scale)

    def pattern_fitness(self, swarm: str) -> np.ndarray:
        """(n_individuals, n_patterns): each pattern's share of the fitness under the reading
        fitness.creatures = swarm (the config the fitness was computed with)."""
        return fitness_mod.pattern_fitness(self.V, self.L, self.scale, swarm)


class Simulator:
    """A live batch of nsim simulations of one world, reused across generations."""

    def __init__(self, world: World, cfg: Config, nsim: int, nthread: int = 0, persistent: bool = False,
                 overlap: bool | None = None):
        self.world, self.cfg, self.nsim = world, cfg, nsim
        limit_blas_threads(1)
        # persistent=True keeps a whole MjData per simulation (contacts readable): replay only.
        self.batch = mjbatch.Batch(world.model, nsim, nthread, persistent=persistent)
        b = self.batch
        # Overlap (docs/scaling.md): the simulations are cut in two halves; while MuJoCo steps one
        # half in a background thread (the GIL is released in C), Python runs the controller of the
        # other. Every row's arithmetic is the same as without it, so results are bit-identical.
        # With one physics thread there is nothing to overlap with: the run stays on one core.
        self.overlap = (b.nthread > 1 and nsim >= 2) if overlap is None else (overlap and nsim >= 2)
        self.qpos, self.qvel, self.ctrl = b.bind("qpos"), b.bind("qvel"), b.bind("ctrl")
        self.site_xpos, self.site_xmat = b.bind("site_xpos"), b.bind("site_xmat")
        self.xpos = b.bind("xpos")
        self.xipos = b.bind("xipos")  # body centres of mass: fluids, crowding
        # a creature's centre of mass is its root body's subtree centre of mass
        self.subtree_com = b.bind("subtree_com")
        # Fluids: our own water (with a surface) or our own air drag, both through xfrc_applied.
        self.water, self.air = fluids(world)
        if self.water is not None or self.air is not None:
            self.xfrc = b.bind("xfrc_applied")
            self.geom_xpos, self.geom_xmat = b.bind("geom_xpos"), b.bind("geom_xmat")
            self.cvel = b.bind("cvel")
        self.rows = nsim * world.n_creatures
        n = world.n_creatures
        self._other_roots = np.array([[world.root_body[j] for j in range(n) if j != k] for k in range(n)],
                                     dtype=np.int64).reshape(n, max(n - 1, 0))
        self.policy = Policy(world, cfg, self.rows)
        self.layout, self.cpg = self.policy.layout, self.policy.cpg

    @property
    def last_outputs(self) -> np.ndarray | None:
        """The ANN outputs of the last act() (its part's rows)."""
        return self.policy.last_outputs

    # -- pieces of one control period, each over the rows of a part (default: all) -------------
    def _part(self, part: Part | None) -> Part:
        return part if part is not None else split(self.nsim, self.world.n_creatures, 1)[0]

    def _lights(self, static: np.ndarray, part: Part | None = None) -> np.ndarray:
        """(n, ncre, n_lights, 5): static lights plus the other creatures as negative lights.

        static: (n, n_lights, 5), the part's own rows."""
        w, p = self.world, self._part(part)
        n = w.n_creatures
        lights = np.broadcast_to(static[:, None], (p.n, n) + static.shape[1:])
        if n == 1:
            return lights
        # others[k] = the creatures other than k, as a fixed (ncre, ncre - 1) table of root bodies
        others = np.empty((p.n, n, n - 1, 5))
        others[..., :3] = self.xpos[p.sims][:, self._other_roots]
        others[..., 3] = w.scenario.perceive_brightness
        others[..., 4] = w.scenario.perceive_radius * w.creature.length_m
        return np.concatenate([lights, others], axis=2)

    def sense(self, static_lights: np.ndarray, part: Part | None = None):
        """Sensor readings (n, ncre, nsens, 3 or 4) and the sensor poses used by the fitness.

        static_lights: (n, n_lights, 5) for the part's simulations."""
        w, p = self.world, self._part(part)
        pos = self.site_xpos[p.sims][:, w.sensor_sites]  # (n, ncre, nsens, 3)
        mat = self.site_xmat[p.sims][:, w.sensor_sites]  # (n, ncre, nsens, 9), row-major
        lights = self._lights(static_lights, p)[:, :, None]  # (n, ncre, 1, nl, 5)
        reading, axis = readings(pos, mat, lights, self.water, self.cfg.sensors.pressure_threshold,
                                 self.cfg.ann.negative_light_input)
        return reading, pos, axis  # reading (n, ncre, nsens, 3), or 4 with S_L- (ann.negative_light_input)

    def act(self, weights: list[np.ndarray], reading: np.ndarray, part: Part | None = None,
            motor: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """ANN (eq. 4-5) -> CPG parameters -> CPG (eq. 6-8) -> normalised torques (rows, ndof).

        weights, reading (and motor) hold the part's rows only."""
        w, p = self.world, self._part(part)
        rows = p.n * w.n_creatures
        angle = self.qpos[p.sims][:, w.dof_qpos].reshape(rows, -1)
        omega = self.qvel[p.sims][:, w.dof_qvel].reshape(rows, -1)
        motor = self.motor[p.rows] if motor is None else motor
        return self.policy.act(weights, motor, reading, angle, omega, p.rows, self.medium(p)), angle

    def medium(self, part: Part | None = None) -> np.ndarray | None:
        """(rows,) the share of each creature's bodies in water, where the phase synapses' mix reads
        the medium along the body (sensors.medium_sensing = body); None where it reads the sensors."""
        if not self.policy.reads_body:
            return None
        p = self._part(part)
        pos = self.xpos[p.sims][:, self.world.creature_bodies]  # (n, ncre, nb, 3)
        return body_medium(pos, self.water, self.cfg.sensors.pressure_threshold).reshape(-1)

    # -- an episode ---------------------------------------------------------------------------
    def run(self, genomes: np.ndarray, patterns: list[int], steps: int, recorder=None,
            progress=None) -> EpisodeResult:
        """progress: optional callable(control steps done), called after each control period; it
        only observes (the result is the same with or without it)."""
        w = self.world
        n_ind, n_pat, n_cre = len(genomes), len(patterns), w.n_creatures
        assert n_ind * n_pat == self.nsim, "simulator size must equal individuals x patterns"
        b = self.batch
        b.reset(stage=mujoco.mjtStage.mjSTAGE_NONE)
        init = np.stack([w.initial_qpos(p) for p in patterns])  # (n_pat, nq)
        self.qpos[:] = np.tile(init, (n_ind, 1))
        self.qvel[:] = 0.0
        self.ctrl[:] = 0.0
        if self.water is not None or self.air is not None:
            self.xfrc[:] = 0.0
        if self.water is not None:
            self.water.reset()  # the reactive forces' history starts over
        b.forward(stage=mujoco.mjtStage.mjSTAGE_VEL)
        static = np.stack([w.lights(p) for p in patterns])  # (n_pat, nl, 5); same count per pattern
        static = np.tile(static, (n_ind, 1, 1))
        # Weights per row: row r = (sim s = i * n_pat + p, creature k) uses individual i.
        row_ind = np.repeat(np.arange(n_ind), n_pat * n_cre)
        weights, self.motor = self.policy.controllers(genomes, row_ind)
        self.policy.reset()
        # the fitness terms of the config's [fitness] section (animata/fitness/terms.py)
        terms = fitness_mod.build(self.cfg.fitness, n_cre, w.dt)
        ep = fitness_mod.Episode(n_ind, n_pat, n_cre, w.n_sensors, steps, w.dt, static, self.destination_distance,
                                 lambda sims: self.xipos[sims][:, w.creature_bodies], w.creature.length_m)
        fitness_mod.reset(terms, ep)
        unstable = np.zeros(self.nsim, dtype=bool)
        act_idx = w.actuators
        dt = w.dt
        speed_limit2 = (self.cfg.episode.max_speed * w.creature.length_m * dt) ** 2
        parts = split(self.nsim, n_cre, 2 if self.overlap and recorder is None else 1)
        # Each part's own rows, as views: the part's arithmetic is the whole batch's, row by row.
        own = [(static[p.sims], [lw[p.rows] for lw in weights], self.motor[p.rows]) for p in parts]

        def control(i: int, t: int):
            """Python half of a control period for part i: sensors, ANN, CPG, torques, fluid forces."""
            p, (st, wts, mot) = parts[i], own[i]
            reading, pos0, axis0 = self.sense(st, p)
            torque, angle = self.act(wts, reading, p, mot)
            sl = p.sims
            self.ctrl[sl][:, act_idx] = torque.reshape(p.n, n_cre, -1)
            if self.water is not None or self.air is not None:
                apply_forces(self.water, self.air, self.xfrc[sl], self.geom_xpos[sl], self.geom_xmat[sl],
                             self.xpos[sl], self.cvel[sl], self.subtree_com[sl], self.xipos[sl], rows=sl)
            if recorder is not None:
                recorder.record(self, t, reading, angle)
            return reading, pos0, axis0

        def physics(i: int):
            """C half: MuJoCo steps part i (releases the GIL); returns the ids that raised."""
            try:
                b.step(ids=parts[i].ids, nstep=w.substeps, stage=mujoco.mjtStage.mjSTAGE_VEL)
            except mjbatch.SimulationError as e:
                return e.ids
            return None

        def account(i: int, t: int, pending, failed) -> None:
            """The instability checks and the fitness terms of control period t that part i has just stepped."""
            p = parts[i]
            reading, pos0, axis0 = pending
            if failed is not None:
                unstable[failed] = True
            pos1 = self.site_xpos[p.sims][:, w.sensor_sites]
            # A sensor faster than max_speed body lengths/s has been thrown by a blow-up that
            # MuJoCo did not flag: such an individual must not win on a huge finite V.
            jump = ((pos1 - pos0) ** 2).sum(axis=-1).max(axis=(1, 2))
            unstable[p.sims] |= jump > speed_limit2
            fitness_mod.accumulate(terms, ep, fitness_mod.Step(t, p.sims, pos0, axis0, pos1, reading))

        if len(parts) == 1:
            for t in range(steps):
                pending = control(0, t)
                account(0, t, pending, physics(0))
                if progress is not None:
                    progress(t + 1)
        else:
            # Pipeline: part 0 steps in the background while part 1's controller runs, and so on.
            # One MuJoCo call at a time (a Batch's calls must not overlap), on all its threads.
            with ThreadPoolExecutor(1, thread_name_prefix="animata-physics") as pool:
                pend0 = control(0, 0) if steps else None
                fut = pool.submit(physics, 0) if steps else None
                for t in range(steps):
                    pend1 = control(1, t)
                    failed0 = fut.result()
                    fut = pool.submit(physics, 1)
                    account(0, t, pend0, failed0)
                    if t + 1 < steps:
                        pend0 = control(0, t + 1)
                    failed1 = fut.result()
                    if t + 1 < steps:
                        fut = pool.submit(physics, 0)
                    account(1, t, pend1, failed1)
                    if progress is not None:
                        progress(t + 1)
        unstable |= (b.warning[:, :, _WARNING_COUNT] > 0).any(axis=1)
        unstable |= ~np.isfinite(self.qpos).all(axis=1)
        if recorder is not None:
            recorder.finish(self, steps)
        tally = fitness_mod.finish(terms, ep)  # eq. (13)
        bad = unstable.reshape(n_ind, n_pat).any(axis=1)
        fitness = np.where(bad | ~np.isfinite(tally.fitness), -np.inf, tally.fitness)
        return EpisodeResult(fitness=fitness, V=tally.V, L=tally.L, unstable=bad, scale=tally.scale)

    def destination_distance(self, goal: np.ndarray, sims: slice = slice(None)) -> np.ndarray:
        """(nsim, ncre) horizontal distance from each creature's centre of mass to its simulation's
        destination goal (nsim, 3); NaN where a simulation has none. sims: only these simulations
        (goal holds their rows only)."""
        com = self.subtree_com[sims][:, self.world.root_body, :2]  # (n, ncre, 2)
        return np.linalg.norm(com - goal[:, None, :2], axis=-1)
