"""The closed loop on MuJoCo Warp: n_individuals x n_patterns worlds live on one device, and every
control period (sensors, ANN, CPG, torques, fluid forces, the physics substeps, the fitness sums)
runs there as Warp kernels, the fitness as the terms of animata/evaluate/warp/terms.py. Genomes go
in once per generation; fitness, V, L (and the arrival and crowding scale) and the unstable flags
come out once. On a CUDA device the control period is captured once as a CUDA graph and
replayed every step.

Reproducibility (docs/scaling.md, "The Warp engine"): the same genomes on the same device give
the same numbers on every run (fixed-order sums, one writer per value); against the C engine
and across devices results agree within float32 tolerances, not bit for bit.
"""
from __future__ import annotations

import os
from pathlib import Path

import mujoco
import numpy as np

from animata.config import Config
from animata.control.ann import TEMPERATURE
from animata.control.controller import layout_for
from animata.control.cpg import QUADRATURE_GAIN, inhibitor_table, start_state
from animata.errors import UserError
from animata.evaluate.episode import EpisodeResult
from animata.world.builder import World
from animata.world.fluids import fluids

# MuJoCo Warp's per-world overflow bits that mean the physics dropped something (contacts,
# constraint rows): such a world's result is not the model's, so it is flagged unstable.
_DROPPED = ("NEFC", "NJMAX_NNZ", "BROADPHASE", "NARROWPHASE", "CCD", "NVMAX", "EPA_HORIZON")


def kernel_cache_dir() -> Path:
    """Where compiled kernels are kept between runs: $ANIMATA_WARP_CACHE, else the user's cache."""
    env = os.environ.get("ANIMATA_WARP_CACHE")
    if env:
        return Path(env)
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "animata" / "warp"


def init_warp():
    """Import and initialise Warp once, with animata's kernel cache and without its banner."""
    import warp as wp
    if not getattr(init_warp, "done", False):
        wp.config.kernel_cache_dir = str(kernel_cache_dir())  # read by the first wp.init() only
        wp.config.log_level = wp.LOG_ERROR  # no banner, no line per loaded module
        init_warp.done = True
    wp.init()
    return wp


def resolve_device(name: str) -> str:
    """"" = the first CUDA device if there is one, else the CPU; otherwise Warp's device name."""
    wp = init_warp()
    if not name:
        return "cuda:0" if wp.is_cuda_available() else "cpu"
    return str(wp.get_device(name))


class WarpSimulator:
    """A live set of nworld = n_individuals x n_patterns worlds of one world model on one device."""

    def __init__(self, world: World, cfg: Config, n_individuals: int, device: str = "",
                 nconmax: int | None = None, njmax: int | None = None):
        wp = init_warp()
        import mujoco_warp as mjw
        from animata.evaluate.warp import kernels as K
        from animata.evaluate.warp import terms
        from animata.evaluate.warp.fluids import DeviceFluid
        self.wp, self.mjw, self.K = wp, mjw, K
        self.world, self.cfg = world, cfg
        self.device = resolve_device(device)
        self.patterns = list(range(len(world.scenario.patterns)))
        n_pat, n_cre = len(self.patterns), world.n_creatures
        self.n_individuals, self.nworld, self.rows = n_individuals, n_individuals * n_pat, n_individuals * n_pat * n_cre
        self.layout = layout_for(world, cfg)
        m = world.model
        self.nq = m.nq
        with wp.ScopedDevice(self.device):
            try:
                self.m = mjw.put_model(m)
            except (NotImplementedError, ValueError) as e:  # a feature MuJoCo Warp does not have
                raise UserError(f"MuJoCo Warp cannot run this world ({type(e).__name__}: {e}); "
                                "use --engine local") from None
            self.m.opt.warn_overflow = 0  # overflows are read per world from d.overflow instead
            d0 = mujoco.MjData(m)
            d0.qpos[:] = world.initial_qpos(0)  # qpos0 may stack a swarm's creatures in one place
            mujoco.mj_forward(m, d0)
            # contacts per world: each creature body on the floor, twice, and room for the obstacles
            nconmax = nconmax or max(32, 4 * m.nbody)
            njmax = njmax or max(128, 4 * nconmax + 2 * m.njnt)
            self.d = mjw.put_data(m, d0, nworld=self.nworld, nconmax=nconmax, njmax=njmax)
            water, air = fluids(world)
            self._tables(world, cfg, water)
            self.fluid = DeviceFluid(water, air, m)
            self.fitness = self._fitness(terms, terms.fitness_options(cfg, world))
        self.graph = None

    # -- constant tables -------------------------------------------------------------------------
    def _tables(self, world: World, cfg: Config, water) -> None:
        wp, lay = self.wp, self.layout
        n_pat, n_cre = len(self.patterns), world.n_creatures
        i32 = lambda a: wp.array(np.ascontiguousarray(a, dtype=np.int32))  # noqa: E731
        self.sensor_sites = i32(world.sensor_sites)
        self.dof_qpos, self.dof_qvel = i32(world.dof_qpos), i32(world.dof_qvel)
        self.actuators = i32(world.actuators)
        others = np.array([[world.root_body[j] for j in range(n_cre) if j != k] for k in range(n_cre)],
                          dtype=np.int32).reshape(n_cre, max(n_cre - 1, 0))
        self.n_others = others.shape[1]
        self.other_roots = i32(others if others.size else np.zeros((n_cre, 1)))
        static = np.stack([world.lights(p) for p in self.patterns])  # (n_pat, nl, 5)
        self.n_lights = static.shape[1]
        lights = np.tile(static, (self.n_individuals, 1, 1))
        if lights.shape[1] == 0:
            lights = np.zeros((self.nworld, 1, 5))
        self.lights = wp.array(lights.astype(np.float32))
        self.init_qpos = wp.array(np.stack([world.initial_qpos(p) for p in self.patterns]).astype(np.float32))
        self.table = i32(inhibitor_table(world.n_dof, cfg.cpg.inhibitors).reshape(world.n_dof, -1)
                         if cfg.cpg.inhibitors else np.zeros((world.n_dof, 1)))
        self.n_inh = cfg.cpg.inhibitors if world.n_dof >= 2 else 0
        self.x0 = wp.array(start_state(world.n_dof).astype(np.float32))
        rows, ndof, nsens = self.rows, world.n_dof, world.n_sensors
        f32 = wp.float32
        self.reading = wp.zeros((rows, nsens, 4), dtype=f32)  # S_L, S_I, S_P, S_L-
        self.pos0 = wp.zeros((rows, nsens), dtype=wp.vec3)
        self.axis0 = wp.zeros((rows, nsens), dtype=wp.vec3)
        self.inputs = wp.zeros((rows, lay.n_inputs), dtype=f32)
        self.acts = []  # one output buffer per layer
        for r, c in lay.shapes:
            self.acts.append(wp.zeros((rows, r), dtype=f32))
        self.cx = wp.zeros((rows, ndof), dtype=f32)
        self.cz = wp.zeros((rows, ndof), dtype=f32)
        self.cy = wp.zeros((rows, ndof), dtype=f32)
        self.unstable = wp.zeros(self.nworld, dtype=wp.int32)
        self.genomes = wp.zeros((self.n_individuals, lay.n_genes), dtype=f32)
        sc = world.scenario
        self.has_water = int(water is not None and water.surface_z is not None)
        self.surface_z = float(water.surface_z) if self.has_water else 0.0
        self.rho_g = float(water.density * water.gravity) if self.has_water else 0.0
        self.perceive = (float(sc.perceive_brightness), float(sc.perceive_radius * world.creature.length_m))
        centred = cfg.ann.inputs == "centred"
        self.gain = wp.vec3(cfg.ann.light_gain if cfg.ann.light_input else 0.0, 1.0, 1.0)  # ann.light_input
        self.rest = wp.vec3(0.0, 1.0, 0.0) if centred else wp.vec3(0.0, 0.0, 0.0)
        self.cos_rest = 1.0 if centred else 0.0
        self.synapse_kind = (3 if lay.medium else 2) if lay.phase else (1 if lay.motor else 0)
        # sensors.medium_sensing = body: the mix reads the bodies' share in water (0 out of water)
        self.reads_body = int(lay.medium and cfg.sensors.medium_sensing == "body")
        self.creature_bodies = i32(world.creature_bodies)
        self.medium = wp.zeros(rows, dtype=f32)
        # cpg.steering: the steering synapses' first gene (-1: none) and each sensor's side
        self.steer0 = lay.n_genes - lay.n_dof if lay.steering else -1
        self.side = wp.array(np.asarray(world.creature.sensor_side, dtype=np.float32))
        tau = cfg.cpg.steering_memory  # cpg.steering_memory: each row's last D and its fade per period
        self.fade = float(np.exp(-world.dt / tau)) if tau > 0 else 0.0
        self.last_d = wp.zeros(rows, dtype=f32)
        self.dt = world.dt
        self.speed_limit2 = (cfg.episode.max_speed * world.creature.length_m * world.dt) ** 2

    def _fitness(self, terms, opt):
        """The fitness terms of opt on this engine's arrays."""
        w, d = self.world, self.d
        goal, has = terms.destination_table(self.lights.numpy()[:, :self.n_lights])
        tab = terms.Tables(self.n_individuals, len(self.patterns), w.n_creatures, self.dt, self.sensor_sites,
                           self.wp.array(np.asarray(w.root_body, dtype=np.int32)), self.creature_bodies,
                           self.wp.array(goal, dtype=self.wp.vec3), self.wp.array(has),
                           lights=self.lights, n_lights=self.n_lights)
        frame = terms.Frame(d.site_xpos, d.xipos, d.subtree_com, self.pos0, self.axis0, self.reading)
        return terms.DeviceFitness(opt, tab, frame)

    # -- one control period ----------------------------------------------------------------------
    def _period(self) -> None:
        wp, K, w, cfg, lay, d = self.wp, self.K, self.world, self.cfg, self.layout, self.d
        nw, rows, n_cre = self.nworld, self.rows, w.n_creatures
        rpi = len(self.patterns) * n_cre  # rows per individual
        wp.launch(K.sense, dim=(nw, n_cre, w.n_sensors),
                  inputs=[d.site_xpos, d.site_xmat, d.xpos, self.sensor_sites, self.lights, self.n_lights,
                          self.other_roots, self.n_others, self.perceive[0], self.perceive[1], self.has_water,
                          self.surface_z, self.rho_g, cfg.sensors.pressure_threshold, n_cre],
                  outputs=[self.reading, self.pos0, self.axis0])
        wp.launch(K.ann_inputs, dim=(rows, lay.n_inputs),
                  inputs=[self.reading, d.qpos, d.qvel, self.dof_qpos, self.dof_qvel, self.gain, self.rest,
                          self.cos_rest, cfg.sensors.omega_max, w.n_sensors, w.n_dof, n_cre],
                  outputs=[self.inputs])
        x, offset = self.inputs, 0
        for i, (r, c) in enumerate(lay.shapes):
            wp.launch(K.dense, dim=(rows, r), inputs=[self.genomes, rpi, offset, c - 1, TEMPERATURE, x],
                      outputs=[self.acts[i]])
            x, offset = self.acts[i], offset + r * c
        if self.reads_body and self.has_water:
            wp.launch(K.body_medium, dim=rows,
                      inputs=[d.xpos, self.creature_bodies, self.creature_bodies.shape[1], n_cre, self.surface_z,
                              self.rho_g, cfg.sensors.pressure_threshold], outputs=[self.medium])
        cp = cfg.cpg
        wp.launch(K.cpg_torques, dim=rows,
                  inputs=[x, self.genomes, rpi, lay.n_ann_genes, self.synapse_kind, self.table, self.n_inh,
                          cp.a, cp.tr, cp.ta, w.dt / cp.dt_substeps, cp.dt_substeps, cp.g_max, cp.b_min, cp.b_max,
                          cp.posture, int(lay.posture), cp.output_scale, QUADRATURE_GAIN, w.n_dof, n_cre,
                          self.reading, w.n_sensors, self.reads_body, self.medium, self.steer0, cp.steering,
                          self.side, self.fade, self.last_d, self.actuators, self.cx, self.cz,
                          self.cy],
                  outputs=[d.ctrl])
        if self.fluid.active:
            self.fluid.apply(d, nw)
        for _ in range(w.substeps):
            self.mjw.step(self.m, d)
        # as the C engine's Batch.step(stage=mjSTAGE_VEL): the poses and velocities of the state
        # after the step (mj_step leaves them one substep behind), read by the fitness and sensors
        self.mjw.kinematics(self.m, d)
        self.mjw.com_pos(self.m, d)
        self.mjw.com_vel(self.m, d)
        wp.launch(K.watch, dim=nw,
                  inputs=[d.site_xpos, d.qpos, self.sensor_sites, w.n_sensors, n_cre, self.nq, self.pos0,
                          self.speed_limit2], outputs=[self.unstable])
        self.fitness.accumulate()

    def _reset(self, genomes: np.ndarray) -> None:
        wp, mjw, w = self.wp, self.mjw, self.world
        self.genomes.assign(np.ascontiguousarray(genomes, dtype=np.float32))
        mjw.reset_data(self.m, self.d)
        self.fluid.reset()
        wp.launch(self.K.start, dim=self.nworld,
                  inputs=[self.init_qpos, len(self.patterns), self.x0, w.n_creatures, w.n_dof, self.nq],
                  outputs=[self.d.qpos, self.cx, self.cz, self.unstable])
        mjw.forward(self.m, self.d)
        self.last_d.zero_()
        self.fitness.reset()

    def _capture(self) -> None:
        """On CUDA: one control period as a graph (kernels are compiled by a first, uncaptured run)."""
        wp = self.wp
        if self.graph is not None or not wp.get_device(self.device).is_cuda:
            return
        self._period()
        with wp.ScopedCapture(device=self.device) as cap:
            self._period()
        self.graph = cap.graph

    # -- an episode ------------------------------------------------------------------------------
    def run(self, genomes: np.ndarray, steps: int, progress=None, observe=None) -> EpisodeResult:
        """Every individual in every pattern for `steps` control periods.

        progress: optional callable(control steps done) after each period; observe: optional
        callable(t, data) after each period's physics (for tests and comparisons: it syncs)."""
        wp = self.wp
        genomes = np.asarray(genomes, dtype=np.float64)
        assert genomes.shape == (self.n_individuals, self.layout.n_genes), genomes.shape
        n_pat, n_cre = len(self.patterns), self.world.n_creatures
        with wp.ScopedDevice(self.device):
            if steps:
                self._capture()
            self._reset(genomes)
            for t in range(steps):
                if self.graph is not None:
                    wp.capture_launch(self.graph)
                else:
                    self._period()
                if observe is not None:
                    observe(t, self.d)
                if progress is not None:
                    progress(t + 1)
            fitness, V, L, scale = self.fitness.finish()
            wp.synchronize_device(self.device)
            shape = (self.n_individuals, n_pat, n_cre)
            V, L = V.reshape(shape), L.reshape(shape)
            scale = None if scale is None else scale.reshape(shape)
            unstable = self.unstable.numpy().astype(bool)
            unstable |= self._dropped()
            unstable |= ~np.isfinite(genomes).all(axis=1).repeat(n_pat)
        bad = unstable.reshape(self.n_individuals, n_pat).any(axis=1)
        fitness = np.where(bad | ~np.isfinite(fitness), -np.inf, fitness)
        return EpisodeResult(fitness=fitness, V=V, L=L, unstable=bad, scale=scale)

    def _dropped(self) -> np.ndarray:
        """(nworld,) True where MuJoCo Warp dropped contacts or constraint rows (see _DROPPED)."""
        from mujoco_warp._src.types import OverflowType
        mask = 0
        for name in _DROPPED:
            mask |= int(getattr(OverflowType, name, 0))
        return (self.d.overflow.numpy().astype(np.int64) & mask) != 0


class WarpEvaluator:
    """The Evaluator protocol (animata.evaluate.base) on MuJoCo Warp (cfg.run.device)."""

    def __init__(self, world: World, cfg: Config, n_individuals: int):
        self.world, self.cfg = world, cfg
        self.sim = WarpSimulator(world, cfg, n_individuals, cfg.run.device)

    def evaluate(self, genomes: np.ndarray, progress=None) -> EpisodeResult:
        steps, nsim = self.cfg.episode.steps, self.sim.nworld
        tick = None if progress is None else (lambda t: progress(t * nsim, steps * nsim))
        return self.sim.run(genomes, steps, progress=tick)

    def close(self) -> None:
        self.sim = None
