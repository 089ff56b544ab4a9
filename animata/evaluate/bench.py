"""How fast the evaluator runs next to the physical limit and next to the naive way, in one run.

All figures are measured side by side on the same compiled model, substeps, population and threads.
A step is one control period (1/60 s) of one creature simulation (one individual in one pattern).

- raw: physics alone. The closed loop's own controls and fluid forces are recorded first, then
  replayed open-loop through `mujoco.batch.Batch.rollout` (control_spec CTRL | XFRC_APPLIED) on
  the same threads: exactly the same physics work, with no Python in the loop (the limit). The
  replay reproduces the closed loop's final state bit for bit (`raw_replays_closed_loop`).
- closed loop: animata's evaluator (sensors, ANN, CPG, fluid forces, fitness in the loop).
- naive: the way most users would write it: one individual and pattern at a time, a Python loop
  calling `mujoco.mj_step` and the controller (animata.control.policy, one row) every step, one
  process per physics thread (multiprocessing). Run on a subset of the simulations (a rate does not need all of them).

Repetitions are interleaved (raw, closed, ... raw, closed, ...) and the best of each is kept: on a
shared machine the best is the figure least disturbed by other jobs. Next to each wall-clock rate
the bench gives the CPU time per step (all threads of the process, or of the naive workers): a
machine busy with other jobs slows the wall clock but hardly the CPU time, so the cpu_* ratios
say how much work the loop adds even where the wall-clock figures are disturbed (the load average
is in "setup"). Figures, never pass/fail.
"""
from __future__ import annotations

import multiprocessing as mp
import os
import platform
import time

import mujoco
import numpy as np
from mujoco import batch as mjbatch

from animata import config as config_mod
from animata.config import Config
from animata.creature.physics import warning_count
from animata.control.controller import layout_for
from animata.control.policy import Policy, body_medium, readings
from animata.world.fluids import apply_forces, fluids
from animata.world.load import load_world

PAPER_STEPS_PER_GENERATION = 200 * 4 * 3000  # Tables 4-5: population x patterns x steps

_ORDER = ["raw_steps_per_s", "closed_loop_steps_per_s", "ratio_closed_to_raw", "naive_steps_per_s",
          "speedup_vs_naive", "thread_scaling", "paper_generation_s"]


def bench_config(scenario: str = "ground", population: int = 50, steps: int = 200, seed: int = 0,
                 overrides: dict | None = None) -> Config:
    """The paper preset at the bench's size; `overrides` ({section: {key: value}}) change any other key."""
    ov = {sec: dict(v) for sec, v in (overrides or {}).items()}
    for sec, v in {"run": {"scenario": scenario, "seed": seed},
                   "ga": {"population": population,  # no GA runs here
                          "elite": min(config_mod.GASection.elite, population - 1)},
                   "episode": {"steps": steps}}.items():
        ov.setdefault(sec, {}).update(v)
    return config_mod.build("paper", overrides=ov)


def bench_setup(scenario: str, population: int, steps: int, seed: int, overrides: dict | None):
    """(config, world, patterns, first-generation genomes, simulations) of a bench run; both
    engines' benches measure the same population."""
    cfg = bench_config(scenario, population, steps, seed, overrides)
    w = load_world(cfg)
    patterns = list(range(len(w.scenario.patterns)))
    return cfg, w, patterns, genomes_for(cfg, w, seed), population * len(patterns)


def genomes_for(cfg: Config, world, seed: int) -> np.ndarray:
    """A first generation: genes ~ U[-init_range, init_range], as the GA starts."""
    n = layout_for(world, cfg).n_genes
    r = cfg.ga.init_range
    return np.random.default_rng(seed).uniform(-r, r, (cfg.ga.population, n))


class _ControlRecorder:
    """Copies the inputs the closed loop gives MuJoCo (ctrl, xfrc_applied) at every control period."""

    def __init__(self, nsim: int, steps: int, nu: int, nbody: int, fluid: bool):
        self.ctrl = np.empty((nsim, steps, nu))
        self.xfrc = np.zeros((nsim, steps, nbody * 6)) if fluid else None

    def record(self, sim, t, reading, angle) -> None:
        self.ctrl[:, t] = sim.ctrl
        if self.xfrc is not None:
            self.xfrc[:, t] = sim.xfrc.reshape(sim.nsim, -1)

    def finish(self, sim, steps) -> None:
        self.final_qpos = sim.qpos.copy()
        self.clean = ~(sim.batch.warning[:, :, 0] > 0).any(axis=1)


class _Raw:
    """The recorded controls replayed open-loop with Batch.rollout, physics only."""

    def __init__(self, sim, rec: _ControlRecorder, patterns: list[int], n_ind: int, nthread: int,
                 chunk_bytes: int = 32 << 20):
        w = sim.world
        self.world, self.rec, self.patterns, self.n_ind = w, rec, patterns, n_ind
        self.batch = mjbatch.Batch(w.model, sim.nsim, nthread)
        self.spec = int(mujoco.mjtState.mjSTATE_CTRL)
        if rec.xfrc is not None:
            self.spec |= int(mujoco.mjtState.mjSTATE_XFRC_APPLIED)
        ncontrol = mujoco.mj_stateSize(w.model, self.spec)
        nsim, steps = rec.ctrl.shape[:2]
        per_step = nsim * w.substeps * ncontrol * 8
        self.chunk = max(1, min(steps, chunk_bytes // per_step))
        # the open-loop inputs, one row per substep, built before any timing
        self.controls = []
        for t0 in range(0, steps, self.chunk):
            c = rec.ctrl[:, t0:t0 + self.chunk]
            if rec.xfrc is not None:
                c = np.concatenate([c, rec.xfrc[:, t0:t0 + self.chunk]], axis=2)
            self.controls.append(np.ascontiguousarray(np.repeat(c, w.substeps, axis=1)))

    def run(self) -> None:
        w, b = self.world, self.batch
        b.reset(stage=mujoco.mjtStage.mjSTAGE_NONE)
        init = np.stack([w.initial_qpos(p) for p in self.patterns])
        b.bind("qpos")[:] = np.tile(init, (self.n_ind, 1))
        b.bind("qvel")[:] = 0.0
        for c in self.controls:
            try:
                b.rollout(c.shape[1], control=c, control_spec=self.spec, record=())
            except mjbatch.SimulationError:
                pass  # unstable simulations stop, as in the closed loop's accounting

    def replays(self) -> bool:
        """True when the open-loop replay ends in the closed loop's final state (clean simulations)."""
        q = self.batch.bind("qpos")
        ok = self.rec.clean
        return bool(ok.any() and np.array_equal(q[ok], self.rec.final_qpos[ok]))


# -- where a physics step goes: MuJoCo's own timers -------------------------------------------
_STAGES = [("position", "mjTIMER_POSITION"), ("kinematics", "mjTIMER_POS_KINEMATICS"),
           ("inertia", "mjTIMER_POS_INERTIA"), ("collision", "mjTIMER_POS_COLLISION"),
           ("make_constraints", "mjTIMER_POS_MAKE"), ("project_constraints", "mjTIMER_POS_PROJECT"),
           ("velocity", "mjTIMER_VELOCITY"), ("actuation", "mjTIMER_ACTUATION"),
           ("constraint_solver", "mjTIMER_CONSTRAINT"), ("advance", "mjTIMER_ADVANCE")]
_TIMED = _STAGES + [("step", "mjTIMER_STEP")]  # the stages and the whole mj_step
_TOP = ("position", "velocity", "actuation", "constraint_solver", "advance")  # the parts of mj_step


def stage_profile(world, rec: _ControlRecorder, patterns: list[int], sims: int = 8) -> dict:
    """Microseconds per physics step (one mj_step, one core) by stage, from MuJoCo's timers.

    The closed loop's recorded inputs of the first `sims` simulations are replayed through mj_step on
    one MjData; "other" is what mj_step spends outside the named stages (acceleration, sensors).
    Also the mean number of constraint rows (nefc), contacts and solver iterations per step.
    """
    m = world.model
    total = {k: 0.0 for k, _ in _STAGES} | {"step": 0.0}
    n_step, nefc, ncon, niter = 0, 0.0, 0.0, 0.0
    steps = rec.ctrl.shape[1]
    for i in range(min(sims, rec.ctrl.shape[0])):
        d = mujoco.MjData(m)
        d.qpos[:] = world.initial_qpos(patterns[i % len(patterns)])
        mujoco.mj_forward(m, d)
        # mj_forward runs (and times) the position, velocity and actuation stages outside any
        # mj_step: leave its time out, or those stages can add up to more than the steps.
        before = {key: d.timer[getattr(mujoco.mjtTimer, name)].duration for key, name in _TIMED}
        for t in range(steps):
            d.ctrl[:] = rec.ctrl[i, t]
            if rec.xfrc is not None:
                d.xfrc_applied[:] = rec.xfrc[i, t].reshape(m.nbody, 6)
            for _ in range(world.substeps):
                mujoco.mj_step(m, d)
                nefc += d.nefc
                ncon += d.ncon
                niter += int(d.solver_niter[0])
        for key, name in _TIMED:
            total[key] += d.timer[getattr(mujoco.mjtTimer, name)].duration - before[key]
        n_step += steps * world.substeps
        if warning_count(d):
            break
    us = {k: 1e6 * v / max(n_step, 1) for k, v in total.items()}
    us["other"] = max(0.0, us["step"] - sum(us[k] for k in _TOP))
    return {"us_per_physics_step": us, "physics_steps_per_control_period": world.substeps,
            "us_per_control_period": us["step"] * world.substeps,
            "nefc_mean": nefc / max(n_step, 1), "contacts_mean": ncon / max(n_step, 1),
            "solver_iterations_mean": niter / max(n_step, 1), "simulations": min(sims, rec.ctrl.shape[0])}


# -- the naive reference: one process per core, one simulation at a time, mj_step in Python ----
_NAIVE: dict = {}


def _naive_init(cfg_dict: dict) -> None:
    cfg = config_mod.from_dict(cfg_dict, "bench")
    w = load_world(cfg)
    water, air = fluids(w)
    _NAIVE.update(cfg=cfg, world=w, data=mujoco.MjData(w.model), water=water, air=air,
                  policy=Policy(w, cfg, 1))  # one creature, one simulation: one controller row


def _naive_episode(task) -> tuple[float, float]:
    """One individual in one pattern, written the plain way: (its fitness term V * L, CPU seconds)."""
    genome, pattern, steps = task
    cpu0 = time.process_time()
    cfg, w, d, policy = _NAIVE["cfg"], _NAIVE["world"], _NAIVE["data"], _NAIVE["policy"]
    water, air = _NAIVE["water"], _NAIVE["air"]
    m = w.model
    mujoco.mj_resetData(m, d)
    d.qpos[:] = w.initial_qpos(pattern)
    mujoco.mj_forward(m, d)
    weights, motor = policy.controllers(genome[None], np.zeros(1, dtype=np.int64))
    policy.reset()
    lights = w.lights(pattern)[None]  # (1, n_lights, 5): one row of lights for all sensors
    sites, act = w.sensor_sites[0], w.actuators[0]
    V = L = 0.0
    xfrc = np.zeros((1, m.nbody, 6))
    if water is not None:
        water.reset()
    for _ in range(steps):
        pos = d.site_xpos[sites]
        reading, axis = readings(pos, d.site_xmat[sites], lights, water, cfg.sensors.pressure_threshold,
                                 cfg.ann.negative_light_input)
        angle, omega = d.qpos[w.dof_qpos[0]], d.qvel[w.dof_qvel[0]]
        medium = None
        if policy.reads_body:
            medium = body_medium(d.xpos[w.creature_bodies[0]], water, cfg.sensors.pressure_threshold)[None]
        d.ctrl[act] = policy.act(weights, motor, reading[None], angle[None], omega[None], medium=medium)[0]
        if water is not None or air is not None:
            apply_forces(water, air, xfrc, d.geom_xpos[None], d.geom_xmat[None], d.xpos[None], d.cvel[None],
                         d.subtree_com[None], d.xipos[None])
            d.xfrc_applied[:] = xfrc[0]
        for _ in range(w.substeps):
            mujoco.mj_step(m, d)
        V += float(np.einsum("kd,kd->", (d.site_xpos[sites] - pos) / w.dt, axis))
        L += float(reading[..., 0].sum())
    return V * L, time.process_time() - cpu0


def _naive_ready(_) -> int:
    return os.getpid()


def naive_steps_per_s(cfg: Config, genomes: np.ndarray, patterns: list[int], steps: int, processes: int,
                      n_sims: int) -> tuple[float, float]:
    """(steps/s wall clock, CPU seconds per step) of the naive loop on `processes` processes."""
    tasks = [(genomes[i // len(patterns)], patterns[i % len(patterns)], steps) for i in range(n_sims)]
    ctx = mp.get_context("spawn")  # a clean interpreter per worker: no inherited threads
    with ctx.Pool(processes, initializer=_naive_init, initargs=(cfg.to_dict(),)) as pool:
        pool.map(_naive_ready, range(4 * processes), chunksize=1)  # workers up, worlds built
        t0 = time.perf_counter()
        out = pool.map(_naive_episode, tasks, chunksize=1)
        secs = time.perf_counter() - t0
    return n_sims * steps / secs, sum(c for _, c in out) / (n_sims * steps)


# -- the whole bench ----------------------------------------------------------------------------
def run_estimate(steps_per_s: float, population: int, patterns: int, episode_steps: int,
                 generations: int | None) -> dict | None:
    """What a run of this size costs at a measured closed-loop rate: every individual plays every
    pattern for episode_steps control periods, each generation (the GA's own time is negligible).
    None where no run is to be priced (generations None)."""
    if not generations:
        return None
    generation_s = population * patterns * episode_steps / steps_per_s
    return {"population": population, "patterns": patterns, "episode_steps": episode_steps,
            "generations": generations, "generation_s": generation_s, "run_s": generation_s * generations}


def run_bench(scenario: str = "ground", population: int = 50, steps: int = 200,
              threads: list[int] | None = None, repeat: int = 2, naive_sims: int | None = None,
              seed: int = 0, log=None, overrides: dict | None = None,
              generations: int | None = None, episode_steps: int | None = None) -> dict:
    """generations: also estimate a run of that many generations of this population, with
    episodes of episode_steps control periods (default: steps)."""
    from animata.evaluate.episode import Simulator
    say = log or (lambda s: None)
    threads = sorted(set(threads or [1, os.cpu_count() or 1]))
    main = max(threads)
    cfg, w, patterns, genomes, nsim = bench_setup(scenario, population, steps, seed, overrides)
    fluid = w.scenario.has_water or w.scenario.air_density > 0

    sims = {t: Simulator(w, cfg, nsim, t) for t in threads}
    sequential = Simulator(w, cfg, nsim, main, overlap=False)

    say(f"recording the closed loop's controls ({nsim} simulations x {steps} steps)")
    rec = _ControlRecorder(nsim, steps, w.model.nu, w.model.nbody, fluid)
    reference = Simulator(w, cfg, nsim, main).run(genomes, patterns, steps, recorder=rec)
    raw = _Raw(sims[main], rec, patterns, population, main)

    best: dict[str, float] = {}
    cpu: dict[str, float] = {}  # CPU seconds per step, the least of the repetitions

    def keep(key: str, fn) -> None:
        c0, t0 = time.process_time(), time.perf_counter()
        fn()
        rate = nsim * steps / (time.perf_counter() - t0)
        c = (time.process_time() - c0) / (nsim * steps)
        best[key] = max(best.get(key, 0.0), rate)
        cpu[key] = min(cpu.get(key, np.inf), c)
        done[0] += 1
        say(f"  [{done[0]}/{n_measures}] {key}: {rate:,.0f} steps/s")

    done, n_measures = [0], repeat * (len(threads) + 2)

    load0 = os.getloadavg()[0] if hasattr(os, "getloadavg") else None

    identical = True
    for r in range(repeat):
        say(f"repetition {r + 1}/{repeat}")
        keep("raw", raw.run)
        for t in sorted(threads, reverse=True):
            out: dict = {}
            keep(f"closed/{t}", lambda: out.setdefault("r", sims[t].run(genomes, patterns, steps)))
            identical &= bool(np.array_equal(out["r"].fitness, reference.fitness))
        out = {}
        keep("sequential", lambda: out.setdefault("r", sequential.run(genomes, patterns, steps)))
        identical &= bool(np.array_equal(out["r"].fitness, reference.fitness))

    say("per-stage profile (MuJoCo timers, one core)")
    stages = stage_profile(w, rec, patterns)

    n_naive = min(nsim, naive_sims or max(2 * main, nsim // 16))
    say(f"naive reference: {n_naive} simulations, one at a time, on {main} processes")
    naive, naive_cpu = naive_steps_per_s(cfg, genomes, patterns, steps, main, n_naive)
    load1 = os.getloadavg()[0] if hasattr(os, "getloadavg") else None

    closed = best[f"closed/{main}"]
    scaling = {str(t): best[f"closed/{t}"] for t in threads}
    res = {
        "raw_steps_per_s": best["raw"],
        "closed_loop_steps_per_s": closed,
        "ratio_closed_to_raw": closed / best["raw"],
        "naive_steps_per_s": naive,
        "speedup_vs_naive": closed / naive,
        "thread_scaling": scaling,
        "thread_speedup": scaling[str(main)] / scaling[str(min(threads))],
        "paper_generation_s": PAPER_STEPS_PER_GENERATION / closed,
        "run_estimate": run_estimate(closed, population, len(patterns), episode_steps or steps, generations),
        "closed_loop_no_overlap_steps_per_s": best["sequential"],
        "overlap_speedup": closed / best["sequential"],
        "cpu_us_per_step": {"raw": 1e6 * cpu["raw"], "closed_loop": 1e6 * cpu[f"closed/{main}"],
                            "closed_loop_no_overlap": 1e6 * cpu["sequential"], "naive": 1e6 * naive_cpu,
                            **{f"closed_loop_{t}_threads": 1e6 * cpu[f"closed/{t}"] for t in threads}},
        "cpu_ratio_closed_to_raw": cpu["raw"] / cpu[f"closed/{main}"],
        "cpu_speedup_vs_naive": naive_cpu / cpu[f"closed/{main}"],
        "stages": stages,
        # CPU per control period outside MuJoCo (sensors, ANN, CPG, fluid forces, fitness, Python)
        "controller_cpu_us_per_step": 1e6 * (cpu[f"closed/{main}"] - cpu["raw"]),
        "raw_replays_closed_loop": raw.replays(),
        "results_identical_across_threads_and_overlap": identical,
        "setup": {"scenario": w.scenario.name, "population": population, "patterns": len(patterns),
                  "simulations": nsim, "steps": steps, "substeps": w.substeps, "timestep": w.model.opt.timestep,
                  "physics": cfg.episode.physics, "integrator": cfg.episode.integrator or "setting's",
                  "threads": main, "threads_measured": threads, "repeat": repeat, "naive_simulations": n_naive,
                  "cpu_count": os.cpu_count(), "mujoco": mujoco.__version__, "numpy": np.__version__,
                  "python": platform.python_version(), "step": "one control period (1/60 s) of one simulation",
                  "load_average_start_end": [load0, load1]},
    }
    return res


def _hours(seconds: float) -> str:
    """3725 -> '1 h 02 min'"""
    m = int(round(seconds / 60))
    return f"{m // 60} h {m % 60:02d} min"


def estimate_line(est: dict) -> str:
    """The text line of a run_estimate, for both engines' benches."""
    return (f"  this run ({est['population']} x {est['patterns']} patterns x {est['episode_steps']} steps"
            f" per generation) ~ {est['generation_s']:.0f} s a generation, {est['generations']}"
            f" generations ~ {_hours(est['run_s'])}")


def format_text(res: dict) -> str:
    s = res["setup"]
    lines = [f"animata bench: scenario {s['scenario']}, physics {s.get('physics', 'standard')}, "
             f"{s['simulations']} simulations "
             f"({s['population']} x {s['patterns']} patterns) x {s['steps']} steps, {s['substeps']} substeps, "
             f"{s['threads']} threads, best of {s['repeat']}, load average {s['load_average_start_end']}"]
    lines.append(f"  raw physics (open-loop rollout)   {res['raw_steps_per_s']:12.0f} steps/s")
    lines.append(f"  closed loop (animata evaluator)   {res['closed_loop_steps_per_s']:12.0f} steps/s"
                 f"   ratio to raw {res['ratio_closed_to_raw']:.3f}")
    lines.append(f"  closed loop without overlap       {res['closed_loop_no_overlap_steps_per_s']:12.0f} steps/s"
                 f"   overlap gain {res['overlap_speedup']:.2f}x")
    lines.append(f"  naive (mj_step loop per process)  {res['naive_steps_per_s']:12.0f} steps/s"
                 f"   speedup {res['speedup_vs_naive']:.2f}x")
    sc = "  ".join(f"{t} thr {v:.0f}" for t, v in res["thread_scaling"].items())
    lines.append(f"  thread scaling                    {sc}   ({res['thread_speedup']:.2f}x)")
    cu = res["cpu_us_per_step"]
    lines.append(f"  CPU per step: raw {cu['raw']:.0f} us, closed loop {cu['closed_loop']:.0f} us "
                 f"(ratio {res['cpu_ratio_closed_to_raw']:.3f}), naive {cu['naive']:.0f} us "
                 f"(speedup {res['cpu_speedup_vs_naive']:.2f}x)")
    st = res["stages"]
    us = st["us_per_physics_step"]
    lines.append(f"  one physics step (mj_step, 1 core) {us['step']:.1f} us x {st['physics_steps_per_control_period']}"
                 f" per control period; controller (outside MuJoCo) {res['controller_cpu_us_per_step']:.1f} us CPU"
                 f" per control period")
    lines.append("    " + ", ".join(f"{k} {us[k]:.1f}" for k in _TOP + ("other",)) + " us")
    lines.append("    position = " + ", ".join(f"{k} {us[k]:.1f}" for k in ("kinematics", "inertia", "collision",
                                                                        "make_constraints", "project_constraints"))
                 + f" us; nefc {st['nefc_mean']:.1f}, contacts {st['contacts_mean']:.1f}, "
                 f"solver iterations {st['solver_iterations_mean']:.1f}")
    lines.append(f"  one paper generation (200 x 4 x 3000 steps) ~ {res['paper_generation_s']:.0f} s")
    if res.get("run_estimate"):
        lines.append(estimate_line(res["run_estimate"]))
    lines.append(f"  raw replay reproduces the closed loop: {res['raw_replays_closed_loop']}; "
                 f"results identical across threads/overlap: {res['results_identical_across_threads_and_overlap']}")
    return "\n".join(lines)
