"""What a resume checks before it continues a run: its stored config wins, the checkpoint must be
this configuration's and restore into a whole optimizer, its history must cover its generations.
Every refusal is one line (UserError) and comes before anything is written."""
from __future__ import annotations

import hashlib
import json
import shlex
from pathlib import Path

import numpy as np

from animata import config as config_mod
from animata.config import Config
from animata.control.controller import layout_for
from animata.errors import UserError
from animata.evolve import registry
from animata.run.rundir import HISTORY_COLUMNS, RunDir
from animata.storage import load_checkpoint
from animata.world.builder import World

# run-section keys a resume may change: they do not change the results
RESUMABLE_KEYS = ("generations", "workers", "engine", "device")


def config_sha(cfg: Config) -> str:
    """The fingerprint a checkpoint carries of the configuration that wrote it."""
    d = cfg.to_dict()
    for k in RESUMABLE_KEYS:  # may change on resume without changing results
        d["run"].pop(k, None)
    if config_mod.engine_family(cfg.run.engine) == "warp":  # other physics: another configuration
        d["run"]["physics_engine"] = "warp"
    # keys added later: at the value older runs ran with they stay out, so those runs still resume
    for (section, key), old in config_mod.LEGACY.items():
        if d[section].get(key) == old:
            d[section].pop(key)
    # keys that moved are fingerprinted in their old place, so checkpoints from before the move resume
    for (old_sec, old_key), (sec, key) in config_mod.RENAMED.items():
        if key in d[sec]:
            d[old_sec][old_key] = d[sec].pop(key)
    for sec in {new[0] for new in config_mod.RENAMED.values()}:
        if not d[sec]:
            del d[sec]
    # ann.temperature, retired at the value every run had (docs/retired.md), was in every fingerprint
    d["ann"]["temperature"] = config_mod.RETIRED_KEYS[("ann", "temperature")]
    return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()


def _same(key: str, given, stored) -> bool:
    if key in ("scenario", "creature") and isinstance(given, str) and isinstance(stored, str):
        if key == "scenario":
            return Path(given).stem == Path(stored).stem
        return (given and stored and Path(given).resolve() == Path(stored).resolve()) or given == stored
    return given == stored


def resume_config(cfg: Config, run: RunDir, meta: dict, explicit: dict | None) -> Config:
    """The run's stored config (it wins), refusing explicit options that contradict it."""
    stored = run.stored_config()
    for section, vals in config_mod.upgrade(explicit or {}, "--resume").items():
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
    given_run = (explicit or {}).get("run", {})
    engine = cfg.run.engine if explicit is None or "engine" in given_run else stored.run.engine
    if config_mod.engine_family(engine) != config_mod.engine_family(stored.run.engine):
        raise UserError(f"--resume: the run was evolved on the {stored.run.engine!r} engine and its physics "
                        f"differs from {engine!r}'s (docs/scaling.md); resume it with --engine {stored.run.engine}, "
                        "or start anew with --force")
    stored.run.workers, stored.run.engine = cfg.run.workers, engine
    if explicit is None or "device" in given_run:
        stored.run.device = cfg.run.device
    if meta.get("config_sha") != config_sha(stored):
        raise UserError(f"{run}: checkpoint belongs to a different configuration than {run.config_file}; "
                        "refusing to resume")
    check_copies(run, meta)
    return stored


def check_copies(run: RunDir, meta: dict) -> None:
    """Refuse a resume whose saved scenario or creature copy changed since the checkpoint (the
    generations so far were evaluated in the world the checkpoint names). Checkpoints written
    before copies were fingerprinted carry none and are not checked."""
    then = meta.get("copies_sha")
    if not isinstance(then, dict):
        return
    now = run.copies_sha()
    for name in sorted(set(then) | set(now)):
        if then.get(name) != now.get(name):
            what = "was removed" if name not in now else "was added" if name not in then else "was edited"
            raise UserError(f"--resume: {run / name} {what} since the checkpoint (the run's generations were "
                            f"evaluated in the world it held); restore it, or start anew with --force")


def restore_checked(cfg: Config, state: dict, meta: dict, world: World, run: RunDir):
    """The optimizer from a checkpoint, or UserError: never a half-restored optimizer."""
    where = run.checkpoint_file
    kind = registry.state_name(state)
    if kind != cfg.run.optimizer:
        raise UserError(f"{where}: checkpoint was written by optimizer {kind!r} but the run uses "
                        f"{cfg.run.optimizer!r}; refusing to resume")
    try:
        opt = registry.restore(state, cfg)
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


def resume_records(meta: dict, run: RunDir, generation: int) -> tuple[list[dict], dict | None]:
    """History rows and best record as they were at the checkpoint."""
    try:
        history = [{k: str(r[k]) for k in HISTORY_COLUMNS} for r in meta["history"]]
        best = json.loads(meta["best"]) if meta["best"] else None
    except (KeyError, TypeError, ValueError) as e:
        raise UserError(f"{run.checkpoint_file}: checkpoint lacks its history/best record "
                        f"({type(e).__name__}: {e}); refusing to resume") from None
    if [int(r["generation"]) for r in history] != list(range(generation)):
        raise UserError(f"{run.checkpoint_file}: checkpoint history does not cover generations "
                        f"0..{generation - 1}; refusing to resume")
    return history, best


def checkpoint_meta(cfg: Config, generation: int, history: list[dict], best_text: str,
                    copies_sha: dict | None = None) -> dict:
    """What a checkpoint carries beside the optimizer state: a resume needs nothing else
    (copies_sha: RunDir.copies_sha, the fingerprints of the world's saved copies)."""
    return {"config_sha": config_sha(cfg), "generation": generation, "copies_sha": copies_sha or {},
            "generations": cfg.run.generations,  # the target (status)
            "history": [{k: str(v) for k, v in r.items()} for r in history], "best": best_text}


def saved_generations(run: RunDir) -> int:
    """Generations the checkpoint on disk holds (0 when there is none or it does not load)."""
    try:
        return int(load_checkpoint(run.path)[1]["generation"])
    except (UserError, KeyError, TypeError, ValueError, OSError):
        return 0


def resume_command(cfg: Config, out: Path, stored_generations: int | None = None) -> str:
    cmd = f"animata evolve {shlex.quote(cfg.run.scenario)} --out {shlex.quote(str(out))} --resume"
    if stored_generations is not None and cfg.run.generations != stored_generations:
        cmd += f" --generations {cfg.run.generations}"
    return cmd
