"""The generations loop: ask -> evaluate -> tell -> log -> checkpoint, in a run directory.

Run directory: config.toml (fully resolved), history.csv (one row per generation), best.json
(best genome and what replays it), creature.xml (the creature the run used), checkpoint.json/.npz
(everything needed to resume bit for bit). All writes are atomic.
"""
from __future__ import annotations

import csv
import io
import json
import math
import os
import signal
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from animata import config as config_mod
from animata.config import Config
from animata.creature.loader import CreatureInfo, load_creature
from animata.errors import UserError
from animata.evaluate.episode import layout_for
from animata.storage import atomic_write_text, load_checkpoint, save_checkpoint
from animata.world import scenario as scenario_mod
from animata.world.builder import World, build_world

HISTORY_COLUMNS = ["generation", "best", "mean", "std", "best_so_far", "unstable", "evaluations",
                   "seconds", "evals_per_s"]
RUN_MARKERS = ("config.toml", "history.csv", "checkpoint.json", "best.json")


def creature_for(cfg: Config, run_dir: Path | None = None) -> CreatureInfo:
    """The run's creature: the copy saved in the run directory wins over the original path."""
    if run_dir is not None and (run_dir / "creature.xml").is_file() and cfg.run.creature:
        return load_creature(str(run_dir / "creature.xml"))
    return load_creature(cfg.run.creature or None)


def world_for(cfg: Config, run_dir: Path | None = None) -> World:
    sc = scenario_mod.load(cfg.run.scenario)
    return build_world(sc, creature_for(cfg, run_dir), cfg.episode.substeps, cfg.episode.integrator,
                       cfg.episode.control_hz)


def make_optimizer(cfg: Config, world: World):
    lay = layout_for(world, cfg)
    if cfg.run.optimizer == "cmaes":
        from animata.evolve.cmaes import CMAES
        diag = {"auto": None, "true": True, "false": False}[cfg.cmaes.diagonal]
        return CMAES(lay.n_genes, cfg.ga.population, cfg.run.seed, sigma0=cfg.cmaes.sigma0, diagonal=diag)
    from animata.evolve.ga import GA
    return GA(lay.n_genes, cfg.ga, lay.output_neuron_slices(), cfg.run.seed)


def restore_optimizer(cfg: Config, state: dict):
    if cfg.run.optimizer == "cmaes":
        from animata.evolve.cmaes import CMAES
        return CMAES.from_state(state, cfg)
    from animata.evolve.ga import GA
    return GA.from_state(state, cfg.ga)


def is_run_dir(d: Path) -> bool:
    return (d / "config.toml").is_file() and (d / "best.json").is_file()


def prepare_dir(out: Path, resume: bool, force: bool) -> None:
    if resume:
        if not (out / "checkpoint.json").is_file():
            raise UserError(f"{out}: nothing to resume (no checkpoint.json); run without --resume")
        return
    if out.exists() and not out.is_dir():
        raise UserError(f"output path {out} exists and is not a directory")
    if out.is_dir() and any((out / m).exists() for m in RUN_MARKERS) and not force:
        raise UserError(f"{out} already holds a run; use --resume to continue it or --force to overwrite it")
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / f".write-test-{os.getpid()}"
        probe.write_text("")
        probe.unlink()
    except OSError as e:
        raise UserError(f"output directory {out} is not writable ({e.strerror})") from None
    if force:
        for m in RUN_MARKERS + ("checkpoint.npz", "creature.xml"):
            (out / m).unlink(missing_ok=True)


def _stats(f: np.ndarray) -> tuple[float, float, float]:
    ok = f[np.isfinite(f)]
    if not len(ok):
        return -math.inf, math.nan, math.nan
    return float(ok.max()), float(ok.mean()), float(ok.std())


def _read_history(path: Path, upto: int) -> list[dict]:
    if not path.is_file():
        return []
    with path.open() as fh:
        rows = [r for r in csv.DictReader(fh)]
    return [r for r in rows if int(r["generation"]) < upto]


def _history_text(rows: list[dict]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=HISTORY_COLUMNS, lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    return buf.getvalue()


class _Interrupt:
    """Turn SIGINT/SIGTERM into a flag checked between generations (writes are never cut)."""

    def __init__(self):
        self.hit = None

    def __enter__(self):
        self.old = {s: signal.signal(s, self._handle) for s in (signal.SIGINT, signal.SIGTERM)}
        return self

    def _handle(self, signum, frame):
        if self.hit is not None:  # second Ctrl-C: stop now (the last checkpoint stays valid)
            raise KeyboardInterrupt
        self.hit = signal.Signals(signum).name

    def __exit__(self, *exc):
        for s, h in self.old.items():
            signal.signal(s, h)
        return False


@dataclass
class RunResult:
    out: Path
    generations: int
    best_fitness: float
    interrupted: str | None


def _fmt(x: float) -> str:
    return f"{x:.6g}" if math.isfinite(x) else str(x)


def evolve(cfg: Config, out: Path, resume: bool = False, force: bool = False, progress: bool = True,
           log=print) -> RunResult:
    out = Path(out)
    prepare_dir(out, resume, force)
    if resume:
        state, meta = load_checkpoint(out)
        stored = config_mod.from_dict(config_mod.read_toml(out / "config.toml"), str(out / "config.toml"))
        if cfg.run.generations > stored.run.generations:
            stored.run.generations = cfg.run.generations  # resuming may extend a run
        stored.run.workers, stored.run.engine = cfg.run.workers, cfg.run.engine
        cfg = stored
        if meta.get("config_sha") != _config_sha(cfg):
            raise UserError(f"{out}: checkpoint belongs to a different configuration; refusing to resume")
    world = world_for(cfg, out if resume else None)
    if not resume:
        if cfg.run.creature:
            atomic_write_text(out / "creature.xml", world.creature.xml)
        atomic_write_text(out / "config.toml", cfg.to_toml())
    estimate_memory(cfg, world)
    opt = restore_optimizer(cfg, state) if resume else make_optimizer(cfg, world)
    history = _read_history(out / "history.csv", opt.generation) if resume else []
    best = json.loads((out / "best.json").read_text()) if resume and (out / "best.json").exists() else None
    from animata.evaluate.base import make_evaluator
    n_ind = len(opt.ask())
    evaluator = make_evaluator(lambda: world_for(cfg, out), cfg, n_ind)
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=cfg.run.generations, initial=opt.generation, desc="evolve", unit="gen",
                   file=sys.stderr, dynamic_ncols=True)
    interrupted = None
    try:
        with _Interrupt() as intr:
            while opt.generation < cfg.run.generations:
                t0 = time.perf_counter()
                genomes = opt.ask().copy()
                res = evaluator.evaluate(genomes)
                opt.tell(res.fitness)
                secs = time.perf_counter() - t0
                g = opt.generation - 1
                bmax, mean, std = _stats(res.fitness)
                history.append({"generation": g, "best": _fmt(bmax), "mean": _fmt(mean), "std": _fmt(std),
                                "best_so_far": _fmt(opt.best_fitness), "unstable": int(res.unstable.sum()),
                                "evaluations": len(genomes), "seconds": f"{secs:.3f}",
                                "evals_per_s": f"{len(genomes) / secs:.2f}"})
                i = int(np.argmax(res.fitness))
                if best is None or res.fitness[i] > best["fitness"]:
                    best = {"fitness": float(res.fitness[i]), "generation": g,
                            "pattern_fitness": (res.V[i] * res.L[i]).sum(axis=1).tolist(),
                            "V": res.V[i].tolist(), "L": res.L[i].tolist(),
                            "genome": genomes[i].tolist(), "n_genes": genomes.shape[1],
                            "scenario": cfg.run.scenario, "optimizer": cfg.run.optimizer}
                atomic_write_text(out / "history.csv", _history_text(history))
                atomic_write_text(out / "best.json", json.dumps(best))
                save_checkpoint(out, opt.state(), {"config_sha": _config_sha(cfg), "generation": opt.generation})
                if bar is not None:
                    steps = len(genomes) * len(world.scenario.patterns) * cfg.episode.steps
                    bar.set_postfix_str(f"gen {g} best {bmax:.4g} mean {mean:.4g} "
                                        f"{len(genomes) / secs:.1f} eval/s {steps / secs:.0f} steps/s")
                    bar.update(1)
                if intr.hit:
                    interrupted = intr.hit
                    break
    except KeyboardInterrupt:
        interrupted = "SIGINT"
    finally:
        if bar is not None:
            bar.close()
        evaluator.close()
    if interrupted:
        log(f"interrupted by {interrupted} after generation {opt.generation}; checkpoint is valid. "
            f"Resume with: animata evolve {cfg.run.scenario} --out {out} --resume")
    return RunResult(out, opt.generation, opt.best_fitness, interrupted)


def _config_sha(cfg: Config) -> str:
    import hashlib
    d = cfg.to_dict()
    for k in ("generations", "workers", "engine"):  # may change on resume without changing results
        d["run"].pop(k)
    return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()


def estimate_memory(cfg: Config, world: World, limit_fraction: float = 0.8) -> int:
    """Refuse up front a run whose simulations would not fit in memory; return the estimate (bytes)."""
    import mujoco
    per_sim = mujoco.MjData(world.model).nbuffer if hasattr(mujoco.MjData(world.model), "nbuffer") else 0
    m = world.model
    per_sim = max(per_sim, 8 * (m.nq + m.nv * 4 + m.nbody * 40 + m.ngeom * 20 + m.nv * m.nv))
    n = cfg.ga.population * len(world.scenario.patterns)
    lay = layout_for(world, cfg)
    est = n * per_sim + n * world.n_creatures * lay.n_genes * 8 * 2
    try:
        avail = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_AVPHYS_PAGES")
    except (ValueError, OSError):
        return est
    if est > limit_fraction * avail:
        raise UserError(f"run would need about {est / 2**30:.1f} GiB for {n} simulations but only "
                        f"{avail / 2**30:.1f} GiB is available; reduce ga.population or the creature/scenario size")
    return est
