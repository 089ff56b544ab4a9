"""Where a run stands, read without touching it: generations done and aimed at, the best, the
time per generation and left, whether a process is writing it (its lock), how to resume it.

It only reads: history.csv, best.json, config.toml, checkpoint.json's metadata and the run lock
(run.lock: JSON {"pid", "host", "started", "command"}, held with flock(LOCK_EX) by the writer).
"""
from __future__ import annotations

import dataclasses
import json
import math
import time
from pathlib import Path

from animata.errors import UserError
from animata.run import lock
from animata.run.resume import resume_command
from animata.run.rundir import BEST, CHECKPOINT, CONFIG, HISTORY, LOCK, RunDir


def _float(x) -> float:
    try:
        return float(x)
    except (TypeError, ValueError):
        return math.nan


def status(run_dir: Path) -> dict:
    """The state of the run in run_dir as data; UserError if it is not a run directory."""
    run = RunDir(run_dir)
    run_dir = run.path
    if not run_dir.is_dir():
        raise UserError(f"{run_dir} is not a directory")
    if not run.config_file.is_file():
        raise UserError(f"{run_dir} is not an animata run directory (no {CONFIG})")
    try:
        cfg = run.stored_config()
    except (UserError, ValueError, OSError) as e:
        raise UserError(f"{run.config_file} cannot be read ({e})") from None
    rows = run.history_rows()
    done = len(rows)
    target = max(_target(run_dir, cfg.run.generations), done)
    secs = [_float(r.get("seconds")) for r in rows]
    recent = [s for s in secs[-5:] if math.isfinite(s)]
    per_gen = sum(recent) / len(recent) if recent else None
    best = best_error = None
    if (run_dir / BEST).exists():
        try:
            best = json.loads((run_dir / BEST).read_text())
            if not isinstance(best, dict) or not isinstance(best.get("fitness"), (int, float, str)):
                raise ValueError("no fitness")
        except (OSError, ValueError, UnicodeDecodeError) as e:  # damaged: said, not taken for "no best yet"
            best = None
            best_error = f"{run_dir / BEST} is unreadable ({'not valid JSON: truncated or corrupt' if isinstance(e, json.JSONDecodeError) else getattr(e, 'strerror', None) or e})"
    holder = lock.holder(run_dir)
    since = None
    if (run_dir / HISTORY).is_file():
        since = max(0.0, time.time() - (run_dir / HISTORY).stat().st_mtime)
    left_gens = max(0, target - done)
    left = None
    if per_gen is not None:
        left = left_gens * per_gen
        if holder is not None and since is not None and left_gens:
            left = max(0.0, per_gen - since) + (left_gens - 1) * per_gen  # the current one is under way
    if holder is not None:
        state = "running"
    elif done >= target:
        state = "finished"
    elif (not (run_dir / LOCK).exists() and since is not None
          and since < max(60.0, 3 * (per_gen or 0.0))):
        state = "unknown"  # a run without a lock file (older animata) whose history changed just now
    elif run.checkpoint_file.is_file():
        state = "stopped"
    else:
        state = "not started"  # no generation finished: nothing to resume
    return {"run_dir": str(run_dir), "scenario": cfg.run.scenario, "optimizer": cfg.run.optimizer,
            "state": state, "generations_done": done, "generations": target,
            "best": _float(best["fitness"]) if best else None, "best_generation": best.get("generation") if best else None,
            "best_error": best_error,
            "seconds_per_generation": per_gen, "seconds_left": left if state in ("running", "stopped", "unknown") else 0.0 if
            state == "finished" else None,
            "last_generation_s_ago": since, "writer": holder,
            "resume": _resume(cfg, run_dir, target) if state in ("stopped", "unknown") else None}


def _target(run_dir: Path, stored: int) -> int:
    """The generations the run aims at: the last checkpoint's (a resume may have changed it with
    --generations), else config.toml's."""
    try:
        g = json.loads((run_dir / CHECKPOINT).read_text())["meta"]["generations"]
    except (OSError, ValueError, KeyError, TypeError):
        return stored
    return g if isinstance(g, int) and g >= 1 else stored


def _resume(cfg, run_dir: Path, target: int) -> str:
    return resume_command(dataclasses.replace(cfg, run=dataclasses.replace(cfg.run, generations=target)), run_dir,
                          cfg.run.generations)
