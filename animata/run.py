"""The generations loop: ask -> evaluate -> tell -> log -> checkpoint, in a run directory.

Run directory: config.toml (fully resolved), history.csv (one row per generation), best.json
(best genome and what replays it), creature.xml (the creature the run used, if given as a file),
scenario.toml (the scenario file the run used, if given as a file), checkpoint.json/.npz
(everything needed to resume bit for bit). All writes are atomic.
"""
from __future__ import annotations

import csv
import io
import json
import math
import os
import signal
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from animata import config as config_mod
from animata import rundir_lock
from animata.config import Config
from animata.creature.loader import CreatureInfo, load_creature
from animata.errors import UserError
from animata.evaluate.episode import layout_for
from animata.storage import atomic_write, atomic_write_text, load_checkpoint, save_checkpoint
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


def _is_scenario_file(name: str) -> bool:
    return name.endswith(".toml") or "/" in name


def scenario_for(cfg: Config, run_dir: Path | None = None):
    """The run's scenario: for a scenario given as a file, the copy saved in the run directory wins
    (editing or deleting the original cannot change a resumed run or a replay)."""
    if run_dir is not None and _is_scenario_file(cfg.run.scenario) and (run_dir / "scenario.toml").is_file():
        return scenario_mod.parse(config_mod.read_toml(run_dir / "scenario.toml"), cfg.run.scenario)
    return scenario_mod.load(cfg.run.scenario)


def world_for(cfg: Config, run_dir: Path | None = None) -> World:
    sc = scenario_for(cfg, run_dir)
    return build_world(sc, creature_for(cfg, run_dir), cfg.episode.substeps, cfg.episode.integrator,
                       cfg.episode.control_hz, cfg.episode.physics)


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


def _nearest_existing(p: Path) -> Path:
    p = Path(os.path.abspath(p))
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def _probe_writable(d: Path) -> None:
    """Create and delete a temporary file in d (access() says yes to root even on read-only mounts)."""
    import tempfile
    try:
        with tempfile.TemporaryFile(dir=d):
            pass
    except OSError as e:
        raise OSError(e.errno, e.strerror) from None


def check_dir(out: Path, resume: bool, force: bool) -> None:
    """Refuse an unusable output directory before anything is written (UserError, one line)."""
    out = Path(out)
    if resume and force:
        raise UserError("--resume and --force contradict each other; choose one")
    if out.exists() and not out.is_dir():
        raise UserError(f"output path {out} exists and is not a directory")
    if resume:
        if not (out / "checkpoint.json").is_file():
            raise UserError(f"{out}: nothing to resume (no checkpoint.json); run without --resume")
        target = out
    elif out.is_dir():
        if any((out / m).exists() for m in RUN_MARKERS) and not force:
            if not (out / "checkpoint.json").exists():
                raise UserError(f"{out} already holds a run that never finished a generation (no checkpoint); "
                                "use --force to overwrite it")
            raise UserError(f"{out} already holds a run; use --resume to continue it or --force to overwrite it")
        target = out
    else:
        target = _nearest_existing(out)
        if not target.is_dir():
            raise UserError(f"output directory {out} cannot be created: {target} is not a directory")
    try:
        _probe_writable(target)
    except OSError as e:
        where = "" if target == out else f"cannot create files in {target}: "
        raise UserError(f"output directory {out} is not writable ({where}{e.strerror})") from None


def init_dir(out: Path, force: bool) -> None:
    """Create the run directory; with --force, remove the previous run's files (only those)."""
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise UserError(f"output directory {out} cannot be created ({e.strerror})") from None
    if force:
        from animata.storage import NEXT_NPZ
        for m in RUN_MARKERS + ("checkpoint.npz", NEXT_NPZ, "creature.xml", "scenario.toml", "generation0.json"):
            (out / m).unlink(missing_ok=True)


def prepare_dir(out: Path, resume: bool, force: bool) -> None:
    """check_dir, then (for a new run) init_dir."""
    check_dir(out, resume, force)
    if not resume:
        init_dir(Path(out), force)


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


def _saved_generations(out: Path) -> int:
    """Generations the checkpoint on disk holds (0 when there is none or it does not load)."""
    try:
        return int(load_checkpoint(out)[1]["generation"])
    except (UserError, KeyError, TypeError, ValueError, OSError):
        return 0


def _interrupted_message(sig: str, generations: int, cut: bool, resume_cmd: str) -> str:
    """What an interrupted run has on disk, truthfully: the completed generations, or nothing."""
    lost = f"generation {generations} was cut short and is lost; " if cut else ""
    if generations == 0:
        return (f"interrupted by {sig} before the first generation completed; {lost}nothing was saved "
                "(no checkpoint): start again with --force")
    return (f"interrupted by {sig} after generation {generations}: generations 0-{generations - 1} are "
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


# run-section keys a resume may change: they do not change the results
RESUMABLE_KEYS = ("generations", "workers", "engine")


def _same(key: str, given, stored) -> bool:
    if key in ("scenario", "creature") and isinstance(given, str) and isinstance(stored, str):
        if key == "scenario":
            return Path(given).stem == Path(stored).stem
        return (given and stored and Path(given).resolve() == Path(stored).resolve()) or given == stored
    return given == stored


def _resume_config(cfg: Config, out: Path, meta: dict, explicit: dict | None) -> Config:
    """The run's stored config (it wins), refusing explicit options that contradict it."""
    stored = config_mod.from_dict(config_mod.read_toml(out / "config.toml"), str(out / "config.toml"))
    for section, vals in (explicit or {}).items():
        for key, given in vals.items():
            if section == "run" and key in RESUMABLE_KEYS:
                continue
            have = getattr(getattr(stored, section), key)
            if isinstance(have, float) and isinstance(given, int):
                given = float(given)
            if not _same(key, given, have):
                raise UserError(f"--resume: {section}.{key} = {given!r} differs from the run's {have!r} "
                                f"(a resumed run keeps its config.toml; drop the option, or start anew with --force)")
    if explicit is None:  # a caller's own Config: its generations count, if larger, extends the run
        stored.run.generations = max(stored.run.generations, cfg.run.generations)
    elif "generations" in explicit.get("run", {}):  # the command line: only what was asked for
        stored.run.generations = cfg.run.generations
    stored.run.workers, stored.run.engine = cfg.run.workers, cfg.run.engine
    if meta.get("config_sha") != _config_sha(stored):
        raise UserError(f"{out}: checkpoint belongs to a different configuration than {out / 'config.toml'}; "
                        "refusing to resume")
    return stored


def _restore_checked(cfg: Config, state: dict, meta: dict, world: World, out: Path):
    """The optimizer from a checkpoint, or UserError: never a half-restored optimizer."""
    where = out / "checkpoint.json"
    kind = str(state.get("optimizer", state.get("name", "")))
    if kind != cfg.run.optimizer:
        raise UserError(f"{where}: checkpoint was written by optimizer {kind!r} but the run uses "
                        f"{cfg.run.optimizer!r}; refusing to resume")
    try:
        opt = restore_optimizer(cfg, state)
        n_genes = layout_for(world, cfg).n_genes
        pop = np.asarray(opt.ask())
    except UserError as e:
        raise UserError(f"{where}: {e}") from None
    except (KeyError, ValueError, TypeError, IndexError, AttributeError) as e:
        raise UserError(f"{where}: checkpoint state is incomplete or inconsistent "
                        f"({type(e).__name__}: {e}); refusing to resume") from None
    if pop.shape != (cfg.ga.population, n_genes) or not np.isfinite(pop).all():
        raise UserError(f"{where}: checkpoint population has shape {pop.shape}, the run needs "
                        f"({cfg.ga.population}, {n_genes}) finite genes; refusing to resume")
    if opt.generation != meta.get("generation") or not 0 <= opt.generation <= 10**9:
        raise UserError(f"{where}: checkpoint generation {opt.generation} does not match its "
                        f"metadata ({meta.get('generation')!r}); refusing to resume")
    return opt


def _resume_records(meta: dict, out: Path, generation: int) -> tuple[list[dict], dict | None]:
    """History rows and best record as they were at the checkpoint."""
    try:
        history = [{k: str(r[k]) for k in HISTORY_COLUMNS} for r in meta["history"]]
        best = json.loads(meta["best"]) if meta["best"] else None
    except (KeyError, TypeError, ValueError) as e:
        raise UserError(f"{out / 'checkpoint.json'}: checkpoint lacks its history/best record "
                        f"({type(e).__name__}: {e}); refusing to resume") from None
    if [int(r["generation"]) for r in history] != list(range(generation)):
        raise UserError(f"{out / 'checkpoint.json'}: checkpoint history does not cover generations "
                        f"0..{generation - 1}; refusing to resume")
    return history, best


def resume_command(cfg: Config, out: Path, stored_generations: int | None = None) -> str:
    import shlex
    cmd = f"animata evolve {shlex.quote(cfg.run.scenario)} --out {shlex.quote(str(out))} --resume"
    if stored_generations is not None and cfg.run.generations != stored_generations:
        cmd += f" --generations {cfg.run.generations}"
    return cmd


def evolve(cfg: Config, out: Path, resume: bool = False, force: bool = False, progress: bool = True,
           log=print, explicit: dict | None = None, keep_lock: bool = False) -> RunResult:
    """Run (or, with resume, continue) the generations loop in `out`.

    The directory's lock (animata.rundir_lock) is held from the first write to the return; with
    `keep_lock` a successful call returns still holding it (RunResult.lock: release it with
    rundir_lock.release), so that what follows (the final render) runs under the same lock.

    Everything that can be refused is checked before the first write: the directory, the
    checkpoint (format, checksums, configuration, optimizer state), the creature and scenario,
    the memory estimate. `explicit` holds the options the user gave (section -> key -> value);
    on resume any that contradicts the stored config is refused.
    """
    out = Path(out)
    check_dir(out, resume, force)
    if resume:
        state, meta = load_checkpoint(out)
        cfg = _resume_config(cfg, out, meta, explicit)
    world = world_for(cfg, out if resume else None)
    estimate_memory(cfg, world)
    if resume:
        _restore_checked(cfg, state, meta, world, out)
    # Everything checked: take the directory's lock (held for the run's life), then check again
    # under it, since another process may have changed the directory in between.
    lock = _lock_dir(out)
    res = None
    try:
        res = _evolve_locked(cfg, out, resume, force, progress, log, explicit, world)
        if keep_lock:
            res.lock = lock
        return res
    finally:
        if res is None or not keep_lock:
            rundir_lock.release(lock)


def _lock_dir(out: Path):
    """Create the run directory if needed and take its lock (UserError naming a live holder)."""
    if not out.is_dir():
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise UserError(f"output directory {out} cannot be created ({e.strerror})") from None
    return rundir_lock.acquire(out)


def _evolve_locked(cfg: Config, out: Path, resume: bool, force: bool, progress: bool, log,
                   explicit: dict | None, world: World) -> RunResult:
    check_dir(out, resume, force)
    stored_generations = None
    if resume:
        state, meta = load_checkpoint(out)
        cfg = _resume_config(cfg, out, meta, explicit)
        stored_generations = config_mod.read_toml(out / "config.toml").get("run", {}).get("generations")
        opt = _restore_checked(cfg, state, meta, world, out)
        history, best = _resume_records(meta, out, opt.generation)
    else:
        opt = make_optimizer(cfg, world)
        history, best = [], None
        init_dir(out, force)
        if cfg.run.creature:
            atomic_write_text(out / "creature.xml", world.creature.xml)
        if _is_scenario_file(cfg.run.scenario):
            atomic_write(out / "scenario.toml", Path(cfg.run.scenario).read_bytes())
        atomic_write_text(out / "config.toml", cfg.to_toml())
    from animata.evaluate.base import make_evaluator
    n_ind = len(opt.ask())
    evaluator = make_evaluator(lambda: world_for(cfg, out), cfg, n_ind)
    from animata.progress import GenerationProgress
    bar = GenerationProgress(cfg.run.generations, opt.generation, cfg.episode.steps / cfg.episode.control_hz,
                             enabled=progress)
    sim_steps = n_ind * len(world.scenario.patterns) * cfg.episode.steps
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
                i = int(np.argmax(res.fitness))
                if best is None or res.fitness[i] > best["fitness"]:
                    best = {"fitness": float(res.fitness[i]), "generation": g,
                            "pattern_fitness": (res.V[i] * res.L[i]).sum(axis=1).tolist(),
                            "V": res.V[i].tolist(), "L": res.L[i].tolist(),
                            "genome": genomes[i].tolist(), "n_genes": genomes.shape[1],
                            "scenario": cfg.run.scenario, "optimizer": cfg.run.optimizer}
                best_text = json.dumps(best)
                try:
                    atomic_write_text(out / "history.csv", _history_text(history))
                    atomic_write_text(out / "best.json", best_text)
                    if g == 0:  # the baseline that analysis compares the evolved best with
                        atomic_write_text(out / "generation0.json", best_text)
                    # the checkpoint carries history and best too: a resume needs nothing else
                    save_checkpoint(out, opt.state(), {"config_sha": _config_sha(cfg), "generation": opt.generation,
                                                       "generations": cfg.run.generations,  # the target (status)
                                                       "history": [{k: str(v) for k, v in r.items()} for r in history],
                                                       "best": best_text})
                except OSError as e:
                    raise UserError(f"cannot write to {out} ({e.strerror}) after generation {g}; the last "
                                    f"checkpoint is intact: resume with {resume_command(cfg, out, stored_generations)}") from None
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
        done = _saved_generations(out)
        log(_interrupted_message(interrupted, done, bool(intr is not None and intr.cut),
                                 resume_command(cfg, out, stored_generations)))
    return RunResult(out, done, opt.best_fitness, interrupted)


def _config_sha(cfg: Config) -> str:
    import hashlib
    d = cfg.to_dict()
    for k in ("generations", "workers", "engine"):  # may change on resume without changing results
        d["run"].pop(k)
    # keys added later: at the value older runs ran with they stay out, so those runs still resume
    for (section, key), old in config_mod.LEGACY.items():
        if d[section].get(key) == old:
            d[section].pop(key)
    return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()


def memory_estimate(cfg: Config, world: World) -> dict[str, int]:
    """Bytes a run's evaluation needs, by part, from the compiled model and the controller layout.

    - per thread: one MjData (mujoco.batch keeps one per thread; its nbuffer + arena, as allocated);
    - per simulation: its state row (mj_stateSize of mjSTATE_INTEGRATION) and the derived fields
      the loop binds (site/body poses, plus geom poses and velocities when a fluid acts, and the
      water model's per-geom temporaries);
    - per controller row (simulation x creature): its copy of the ANN weights, the ANN and CPG
      activations and the sensor arrays, with numpy temporaries (factor 4);
    - per individual: the optimizer's population, parents, children and the run loop's copy.
    Checked against the peak RSS of real evaluations in tests/test_checkpoint.py.
    """
    import mujoco
    m = world.model
    d = mujoco.MjData(m)
    f8 = 8
    threads = cfg.run.workers or (os.cpu_count() or 1)
    n_pat, n_cre = len(world.scenario.patterns), world.n_creatures
    nsim = cfg.ga.population * n_pat
    rows = nsim * n_cre
    lay = layout_for(world, cfg)
    state = mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_INTEGRATION) * f8
    bound = (m.nsite * 12 + m.nbody * 3) * f8 + len(mujoco.mjtWarning.__members__) * 2 * 4
    if world.scenario.has_water or world.scenario.air_density > 0:
        bound += (m.ngeom * 12 + m.nbody * 12 + m.nbody * 6) * f8
    if world.scenario.has_water:  # the water model's per-geom buoyancy/drag temporaries
        bound += m.ngeom * 64 * f8
    n_lights = max(len(world.scenario.all_lights(p)) for p in range(n_pat)) + n_cre - 1
    act = lay.n_inputs + lay.hidden + lay.n_outputs + 6 * world.n_dof + world.n_sensors * (n_lights * 5 + 12)
    row = (lay.n_genes + 4 * act) * f8
    ind = 4 * lay.n_genes * f8
    opt = 0
    if cfg.run.optimizer == "cmaes":
        from animata.evolve.cmaes import DIAGONAL_ABOVE
        if cfg.cmaes.diagonal == "false" or (cfg.cmaes.diagonal == "auto" and lay.n_genes <= DIAGONAL_ABOVE):
            opt = 3 * lay.n_genes ** 2 * f8  # covariance, eigenvectors and a temporary
    return {"threads": threads * (d.nbuffer + d.narena), "simulations": nsim * (state + bound),
            "controller": rows * row, "optimizer": cfg.ga.population * ind + opt, "nsim": nsim}


def available_memory() -> int | None:
    """Bytes this process may still allocate: MemAvailable, capped by a cgroup limit if any."""
    avail = None
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                avail = int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    if avail is None:
        try:
            avail = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_AVPHYS_PAGES")
        except (ValueError, OSError):
            return None
    try:
        lim = Path("/sys/fs/cgroup/memory.max").read_text().strip()
        cur = int(Path("/sys/fs/cgroup/memory.current").read_text().strip())
        if lim != "max":
            avail = min(avail, int(lim) - cur)
    except (OSError, ValueError):
        pass
    return avail


def estimate_memory(cfg: Config, world: World, limit_fraction: float = 0.8) -> int:
    """Refuse up front a run whose simulations would not fit in memory; return the estimate (bytes)."""
    parts = memory_estimate(cfg, world)
    nsim = parts.pop("nsim")
    est = sum(parts.values())
    avail = available_memory()
    if avail is not None and est > limit_fraction * avail:
        if parts["threads"] >= max(parts["simulations"], parts["controller"], parts["optimizer"]):
            threads = cfg.run.workers or (os.cpu_count() or 1)
            raise UserError(f"run would need about {est / 2**30:.1f} GiB, most of it for {threads} physics threads "
                            f"(one MuJoCo workspace each), but only {avail / 2**30:.1f} GiB is available; "
                            f"reduce run.workers (--workers; this machine has {os.cpu_count()} cores)")
        raise UserError(f"run would need about {est / 2**30:.1f} GiB for {nsim} simulations "
                        f"({cfg.ga.population} individuals x {len(world.scenario.patterns)} patterns) but only "
                        f"{avail / 2**30:.1f} GiB is available; reduce ga.population or the creature/scenario size")
    return est
