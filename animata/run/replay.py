"""Replay the best genome of a run: the same simulation the fitness saw, recorded frame by frame."""
from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from animata.errors import UserError
from animata.evaluate.episode import EpisodeResult, Simulator
from animata.run.memory import check_replay_memory
from animata.run.rundir import RunDir
from animata.trajectory import Trajectory
from animata.world.builder import World


class Recorder:
    """Collects one frame per control period of simulation 0 (before each physics step)."""

    def __init__(self, world: World):
        self.world = world
        self.frames: dict[str, list] = {k: [] for k in
                                        ("qpos", "xpos", "xquat", "ctrl", "cpg", "angle", "sensors",
                                         "contacts", "obstacle", "creature")}
        m = world.model
        self.data = mujoco.MjData(m)
        self.foot_of_geom = {int(g): (k, i) for k in range(world.n_creatures)
                             for i, g in enumerate(world.feet[k])}
        self.ground = set(int(g) for g in world.floor_geoms)
        self.obstacles = set(int(g) for g in world.obstacle_geoms)
        self.owner = np.full(m.ngeom, -1)
        for k, gs in enumerate(world.creature_geoms):
            self.owner[gs] = k

    def _sample(self, sim: Simulator, reading: np.ndarray | None, angle: np.ndarray | None) -> None:
        w, f = self.world, self.frames
        # The evaluated batch is not persistent (that changes the last bits of the result), so
        # derived quantities (contacts, body poses) come from mj_forward on a copy of the state.
        d = sim.batch.get_data(0, self.data)
        mujoco.mj_forward(w.model, d)
        f["qpos"].append(d.qpos.copy())
        f["xpos"].append(d.xpos.copy())
        f["xquat"].append(d.xquat.copy())
        f["ctrl"].append(d.ctrl.copy())
        f["cpg"].append(sim.cpg.y[: w.n_creatures].copy())
        f["angle"].append(d.qpos[w.dof_qpos].copy())
        # S_L, S_I, S_P: a trajectory keeps eq. (1)-(3)'s readings whatever inputs the controller has
        f["sensors"].append(reading[0, ..., :3].copy() if reading is not None else f["sensors"][-1])
        feet = np.zeros((w.n_creatures, w.feet.shape[1]))
        obst = np.zeros(w.n_creatures)
        crea = np.zeros(w.n_creatures)
        for c in d.contact[: d.ncon] if d.ncon else []:
            g1, g2 = int(c.geom1), int(c.geom2)
            for a, b in ((g1, g2), (g2, g1)):
                if a in self.foot_of_geom and b in self.ground:
                    k, i = self.foot_of_geom[a]
                    feet[k, i] = 1.0
            o1, o2 = self.owner[g1], self.owner[g2]
            if o1 >= 0 and (g2 in self.obstacles):
                obst[o1] += 1
            if o2 >= 0 and (g1 in self.obstacles):
                obst[o2] += 1
            if o1 >= 0 and o2 >= 0 and o1 != o2:
                crea[o1] += 1
                crea[o2] += 1
        f["contacts"].append(feet)
        f["obstacle"].append(obst)
        f["creature"].append(crea)

    def record(self, sim: Simulator, t: int, reading: np.ndarray, angle: np.ndarray) -> None:
        self._sample(sim, reading, angle)

    def finish(self, sim: Simulator, steps: int) -> None:
        self._sample(sim, None, None)  # the final state, so the animation ends where the fitness did

    def trajectory(self, lights: list, meta: dict) -> Trajectory:
        f = self.frames
        T = len(f["qpos"])
        return Trajectory(
            time=np.arange(T) * self.world.dt, qpos=np.array(f["qpos"]), xpos=np.array(f["xpos"]),
            xquat=np.array(f["xquat"]), ctrl=np.array(f["ctrl"]), cpg=np.array(f["cpg"]),
            joint_angle=np.array(f["angle"]), sensors=np.array(f["sensors"]), contacts=np.array(f["contacts"]),
            lights=lights, meta=meta, obstacle_contacts=np.array(f["obstacle"]),
            creature_contacts=np.array(f["creature"]))


def _creature_name(info) -> str:
    """What the products call the creature: its file name, or the built-in salamander's name."""
    import os

    from animata.creature.loader import BUILTIN_NAME
    return os.path.basename(info.path) if info.path else BUILTIN_NAME


def simulate_genome(world: World, cfg, genome: np.ndarray, pattern: int, steps: int | None = None,
                    meta: dict | None = None, simulator=Simulator) -> tuple[Trajectory, EpisodeResult]:
    """One genome in one pattern, recorded frame by frame; `simulator` may be a Simulator subclass
    (a controlled variant, see animata.analysis.variants)."""
    sim = simulator(world, cfg, 1, 1)
    if len(genome) != sim.layout.n_genes:
        raise UserError(f"the genome has {len(genome)} genes but this creature's controller in scenario "
                        f"{world.scenario.name} needs {sim.layout.n_genes} (a different creature or animata version?)")
    rec = Recorder(world)
    res = sim.run(np.asarray(genome, dtype=np.float64)[None], [pattern], steps or cfg.episode.steps, rec)
    m = world.model
    body_names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, i) or "world" for i in range(m.nbody)]
    lights = [{"pos": list(map(float, l[:3])), "brightness": float(l[3])} for l in world.lights(pattern)]
    info = dict(meta or {})
    info.setdefault("creature", _creature_name(world.creature))  # what the products call it
    info.update({"pattern": pattern, "pattern_name": world.scenario.patterns[pattern].name,
                 "scenario": world.scenario.name, "fps": 1.0 / world.dt, "body_names": body_names,
                 "n_creatures": world.n_creatures, "creature_length_m": world.creature.length_m,
                 "creature_mass_kg": world.creature.mass_kg, "dof_joints": world.creature.dof_joints,
                 "feet": world.creature.feet, "water_surface_z": world.scenario.water_surface,
                 "pattern_fitness": float(res.pattern_fitness(cfg.fitness.creatures).sum()),
                 "V": float(res.V.sum()),
                 "L": float(res.L.sum()),
                 # any MuJoCo warning, or a genome that is not finite (NaN weights): never a valid replay
                 "unstable": bool(res.unstable[0]) or not bool(np.isfinite(np.asarray(genome, float)).all())})
    if sim.policy.reads_body and sim.water is not None:
        # the depth below which a body reads "water" for the phase synapses' mix (eq. 3's threshold)
        info["medium_body_depth_m"] = cfg.sensors.pressure_threshold / (sim.water.density * sim.water.gravity)
    return rec.trajectory(lights, info), res


def replay_run(run_dir: Path, pattern: int = 0, steps: int | None = None) -> tuple[mujoco.MjModel, Trajectory]:
    """The run's best genome in ``pattern`` for ``steps`` control steps (default: the run's episode)."""
    run = RunDir(run_dir)
    cfg, best = run.load()
    world = run.world(cfg)
    n = len(world.scenario.patterns)
    if not 0 <= pattern < n:
        raise UserError(f"--pattern must be in [0, {n - 1}] for scenario {world.scenario.name}, got {pattern}")
    check_replay_memory(world, steps or cfg.episode.steps)
    meta = {"generation": best["generation"], "fitness": best["fitness"], "optimizer": best.get("optimizer", "ga"),
            "run_dir": str(run_dir)}
    if cfg.run.creature:  # the original file's name, not the run's copy creature.xml
        meta["creature"] = Path(cfg.run.creature).name
    traj, _ = simulate_genome(world, cfg, best["genome"], pattern, steps=steps, meta=meta)
    return world.model, traj
