"""The generations loop: ask -> evaluate -> tell -> log -> checkpoint, in a run directory.

The world is built once per run and handed to the optimizer factory, the memory estimate and the
evaluator. What the directory holds is animata.run.rundir's; what a resume checks is
animata.run.resume's. All writes are atomic.
"""
from __future__ import annotations

import json
import math
import signal
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from animata.config import Config
from animata.control.controller import layout_for
from animata.errors import UserError
from animata.evaluate.base import engine_factory, make_evaluator
from animata.evaluate.worlds import WorldsEvaluator
from animata.evolve import registry, seeding
from animata.progress import GenerationProgress
from animata.run import lock as rundir_lock
from animata.run import resume as resume_mod
from animata.run.memory import estimate_memory
from animata.run.rundir import RunDir
from animata.storage import load_checkpoint, remove_stale_temps, save_checkpoint
from animata.world.builder import World
from animata.world.load import load_extra_worlds, load_world
from animata.world.smoke import check_world


def _stats(f: np.ndarray) -> tuple[float, float, float]:
    ok = f[np.isfinite(f)]
    if not len(ok):
        return -math.inf, math.nan, math.nan
    return float(ok.max()), float(ok.mean()), float(ok.std())


class _Stop(BaseException):
    """Raised by the first SIGINT/SIGTERM while a generation is being evaluated: the generation is
    abandoned at once (within a control period); nothing of it has been written."""


class _Interrupt:
    """SIGINT/SIGTERM during the evaluation of a generation stop it at once (`_Stop`, raised in
    the main thread when the current control period's physics returns); during the writes that
    follow a generation they set a flag checked once the writes are done (writes are never cut)."""

    def __init__(self):
        self.hit = None
        self.stoppable = False
        self.cut = False  # True when a generation was abandoned

    def __enter__(self):
        self.old = {s: signal.signal(s, self._handle) for s in (signal.SIGINT, signal.SIGTERM)}
        return self

    def _handle(self, signum, frame):
        if self.hit is not None:  # second Ctrl-C: stop now (the last checkpoint stays valid)
            raise KeyboardInterrupt
        self.hit = signal.Signals(signum).name
        if self.stoppable:
            self.stoppable = False
            self.cut = True
            raise _Stop

    def __exit__(self, *exc):
        for s, h in self.old.items():
            signal.signal(s, h)
        return False



def _interrupted_message(sig: str, generations: int, cut: bool, resume_cmd: str) -> str:
    """What an interrupted run has on disk, truthfully: the completed generations, or nothing."""
    lost = f"generation {generations} was cut short and is lost; " if cut else ""
    if generations == 0:
        return (f"interrupted by {sig} before the first generation completed; {lost}nothing was saved "
                "(no checkpoint): start again with --force")
    saved = "generation 0 is" if generations == 1 else f"generations 0-{generations - 1} are"
    return (f"interrupted by {sig} after generation {generations}: {saved} "
            f"saved and the checkpoint is valid; {lost}Resume with: {resume_cmd}")


@dataclass
class RunResult:
    out: Path
    generations: int
    best_fitness: float
    interrupted: str | None
    lock: object = None  # with evolve(keep_lock=True): the run directory's lock, still held


def _fmt(x: float) -> str:
    return f"{x:.6g}" if math.isfinite(x) else str(x)


def evolve(cfg: Config, out: Path, resume: bool = False, force: bool = False, progress: bool = True,
           log=print, explicit: dict | None = None, keep_lock: bool = False,
           ray_address: str | None = None) -> RunResult:
    """Run (or, with resume, continue) the generations loop in `out`.

    The directory's lock (animata.run.lock) is held from the first write to the return; with
    `keep_lock` a successful call returns still holding it (RunResult.lock: release it with
    animata.run.lock.release), so that what follows (the final render) runs under the same lock.

    Everything that can be refused is checked before the first write: the directory, the
    checkpoint (format, checksums, configuration, optimizer state), the creature and scenario,
    the memory estimate. `explicit` holds the options the user gave (section -> key -> value);
    on resume any that contradicts the stored config is refused. `ray_address`: the Ray cluster
    of run.engine = "ray" (None: a Ray of its own on this machine).
    """
    run = RunDir(out)
    run.check(resume, force)
    if resume:
        state, meta = load_checkpoint(run.path)
        cfg = resume_mod.resume_config(cfg, run, meta, explicit)
    registry.optimizer_class(cfg.run.optimizer)  # each registry refuses a name it does not hold
    engine_factory(cfg.run.engine)
    # the one world of this run: a resumed run's from its own copies of creature and scenario files
    world = run.world(cfg) if resume else load_world(cfg)
    extra_worlds = run.extra_worlds(cfg) if resume else load_extra_worlds(cfg)
    check_extra_worlds(cfg, world, extra_worlds)
    for w in (world, *extra_worlds):
        estimate_memory(cfg, w)
        check_world(w)  # a world nobody can live in: refused now, not after a generation of -inf
    seed = None  # the genome a new run starts from (run.init_from); a resumed one has its population
    if resume:
        resume_mod.restore_checked(cfg, state, meta, world, run)
    elif cfg.run.init_from:
        seed = seeding.read_seed(cfg.run.init_from, layout_for(world, cfg))
    # Everything checked: take the directory's lock (held for the run's life), then check again
    # under it, since another process may have changed the directory in between.
    run.create()
    lock = rundir_lock.acquire(run.path)
    res = None
    try:
        remove_stale_temps(run.path, owned=True)  # a killed writer's temporary files (we hold the lock)
        res = _evolve_locked(cfg, run, resume, force, progress, log, explicit, world, ray_address, seed,
                             extra_worlds)
        if keep_lock:
            res.lock = lock
        return res
    finally:
        if res is None or not keep_lock:
            rundir_lock.release(lock)


def extra_weights(cfg: Config) -> list[float]:
    """Each extra scenario's fitness factor (run.extra_weights; 1 each when none are given)."""
    return [float(x) for x in cfg.run.extra_weights] or [1.0] * len(cfg.run.extra_scenarios)


def evaluator_for(cfg: Config, world: World, extra_worlds, n_individuals: int, ray_address: str | None = None):
    """The run's evaluator of n_individuals genomes a generation: run.engine's in the run's world, and
    with run.extra_scenarios one per world, their fitness summed (animata.evaluate.worlds)."""
    if not extra_worlds:
        return make_evaluator(world, cfg, n_individuals, ray_address)
    worlds = (world, *extra_worlds)
    sizes = [n_individuals * len(w.scenario.patterns) * cfg.episode.steps for w in worlds]
    return WorldsEvaluator([make_evaluator(w, cfg, n_individuals, ray_address) for w in worlds], sizes,
                           [1.0, *extra_weights(cfg)])


def check_extra_worlds(cfg: Config, world: World, extra_worlds: list[World]) -> None:
    """Refuse (one line) extra scenarios one genome cannot drive as it drives run.scenario's. The
    engine is checked here too: a resume may change it after the config was validated."""
    if extra_worlds and cfg.run.engine not in ("local", "warp"):
        raise UserError(f"run.extra_scenarios is supported by --engine local and warp only, not {cfg.run.engine!r}")
    n_genes = layout_for(world, cfg).n_genes
    for name, w in zip(cfg.run.extra_scenarios, extra_worlds):
        if layout_for(w, cfg).n_genes != n_genes:
            raise UserError(f"run.extra_scenarios: {name} gives the controller {layout_for(w, cfg).n_genes} genes, "
                            f"{cfg.run.scenario} {n_genes}: one genome cannot drive both")


def _best_record(cfg: Config, res, genomes: np.ndarray, g: int) -> dict:
    """best.json's record of the generation's best individual. With run.extra_scenarios, fitness is
    the (weighted) sum over all the worlds; pattern_fitness, V and L are run.scenario's (what its replay
    reproduces), and extra_scenarios holds each extra world's own fitness and pattern_fitness."""
    i = int(np.argmax(res.fitness))
    rec = {"fitness": float(res.fitness[i]), "generation": g,
           "pattern_fitness": res.pattern_fitness(cfg.fitness.creatures)[i].tolist(),
           "V": res.V[i].tolist(), "L": res.L[i].tolist(),
           "genome": genomes[i].tolist(), "n_genes": genomes.shape[1],
           "scenario": cfg.run.scenario, "optimizer": cfg.run.optimizer}
    if res.worlds:
        own, *extra = res.worlds
        rec["scenario_fitness"] = float(own.fitness[i])
        rec["extra_scenarios"] = [{"scenario": name, "fitness": float(r.fitness[i]), "weight": weight,
                                   "pattern_fitness": r.pattern_fitness(cfg.fitness.creatures)[i].tolist()}
                                  for name, r, weight in zip(cfg.run.extra_scenarios, extra, extra_weights(cfg))]
    return rec


CALIBRATION_STEPS = 20  # control periods of the whole population timed before the first generation


def _estimate(evaluator, opt, cfg: Config, sim_steps: int) -> str | None:
    """The run's wall time, priced before its first generation: the evaluator's own batch (the whole
    population, every pattern) timed over a few control periods. Only the local C engine's batch can
    be timed apart; a replay resets every simulation, so the run is unchanged by it."""
    left = cfg.run.generations - opt.generation
    sim = getattr(evaluator, "sim", None)
    if sim is None or left <= 0 or not hasattr(evaluator, "patterns"):
        return None
    k = min(CALIBRATION_STEPS, cfg.episode.steps)
    t0 = time.perf_counter()
    sim.run(opt.ask().copy(), evaluator.patterns, k)
    gen_s = (time.perf_counter() - t0) / k * cfg.episode.steps
    total = gen_s * left
    h, m = divmod(int(round(total / 60)), 60)
    return (f"estimate: ~{gen_s:.0f} s a generation on this machine now, {left} generation"
            f"{'s' if left != 1 else ''} ~ {f'{h} h {m} min' if h else f'{m} min' if m else f'{total:.0f} s'}"
            f" ({sim_steps / cfg.episode.steps:.0f} simulations timed over {k} control periods)")


def _evolve_locked(cfg: Config, run: RunDir, resume: bool, force: bool, progress: bool, log,
                   explicit: dict | None, world: World, ray_address: str | None,
                   seed: dict | None = None, extra_worlds: list[World] = ()) -> RunResult:
    out = run.path
    run.check(resume, force)
    stored_generations = None
    if resume:
        state, meta = load_checkpoint(out)
        cfg = resume_mod.resume_config(cfg, run, meta, explicit)
        stored_generations = run.stored_config().run.generations
        opt = resume_mod.restore_checked(cfg, state, meta, world, run)
        history, best = resume_mod.resume_records(meta, run, opt.generation)
    else:
        opt = registry.make(cfg, layout_for(world, cfg), seeding.genome_of(seed))
        history, best = [], None
        run.start(cfg, world, force, seed)
        if seed is not None:
            log(f"starting from the genome in {seeding.source_file(seed['from'])}"
                + (f" (generation {seed['generation']}, fitness {seed['fitness']:.6g})"
                   if isinstance(seed.get("fitness"), (int, float)) and "generation" in seed else "")
                + ("; its S_L- synapses start at 0" if "widened" in seed else ""))
    copies = run.copies_sha()  # the world's copies as this run evaluates them (a resume checked them)
    n_ind = len(opt.ask())
    evaluator = evaluator_for(cfg, world, extra_worlds, n_ind, ray_address)
    sizes = [n_ind * len(w.scenario.patterns) * cfg.episode.steps for w in (world, *extra_worlds)]
    estimate = _estimate(evaluator, opt, cfg, sum(sizes)) if progress else None  # --no-progress: quiet
    if estimate:
        log(estimate)
    bar = GenerationProgress(cfg.run.generations, opt.generation, cfg.episode.steps / cfg.episode.control_hz,
                             enabled=progress)
    sim_steps = sum(sizes)
    interrupted = None
    intr = None
    try:
        with _Interrupt() as intr:
            while opt.generation < cfg.run.generations:
                t0 = time.perf_counter()
                bar.begin(opt.generation)
                genomes = opt.ask().copy()
                intr.stoppable = True
                try:
                    res = evaluator.evaluate(genomes, progress=bar.update) if bar.live else evaluator.evaluate(genomes)
                finally:
                    intr.stoppable = False
                opt.tell(res.fitness)
                secs = time.perf_counter() - t0
                g = opt.generation - 1
                bmax, mean, std = _stats(res.fitness)
                history.append({"generation": g, "best": _fmt(bmax), "mean": _fmt(mean), "std": _fmt(std),
                                "best_so_far": _fmt(opt.best_fitness), "unstable": int(res.unstable.sum()),
                                "evaluations": len(genomes), "seconds": f"{secs:.3f}",
                                "evals_per_s": f"{len(genomes) / secs:.2f}"})
                if best is None or res.fitness[int(np.argmax(res.fitness))] > best["fitness"]:
                    best = _best_record(cfg, res, genomes, g)
                best_text = json.dumps(best)
                try:
                    run.write_generation(history, best_text, g)
                    # the checkpoint carries history and best too: a resume needs nothing else
                    save_checkpoint(out, opt.state(), resume_mod.checkpoint_meta(cfg, opt.generation, history,
                                                                                  best_text, copies))
                except OSError as e:
                    raise UserError(f"cannot write to {out} ({e.strerror}) after generation {g}; the last checkpoint "
                                    f"is intact: resume with {resume_mod.resume_command(cfg, out, stored_generations)}"
                                    ) from None
                bar.end(g, bmax, mean, opt.best_fitness, secs, sim_steps)
                if intr.hit:
                    interrupted = intr.hit
                    break
    except (KeyboardInterrupt, _Stop):
        interrupted = (intr.hit if intr is not None else None) or "SIGINT"
    finally:
        bar.close()
        evaluator.close()
    done = opt.generation
    if interrupted:  # what is on disk, read back: the truth even after a second Ctrl-C mid-write
        done = resume_mod.saved_generations(run)
        log(_interrupted_message(interrupted, done, bool(intr is not None and intr.cut),
                                 resume_mod.resume_command(cfg, out, stored_generations)))
    return RunResult(out, done, opt.best_fitness, interrupted)
