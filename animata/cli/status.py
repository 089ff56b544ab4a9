"""`animata status DIR`: where a run stands: generation, best, time per generation, time left,
whether a process is writing it (its run lock), and how to resume it if it stopped early.

It only reads: history.csv, best.json, config.toml and the run lock (run.lock: JSON
{"pid", "host", "started", "command"}, held with flock(LOCK_EX) by the process writing the run).
"""
from __future__ import annotations

import csv
import json
import math
import os
import time
from pathlib import Path

from animata.errors import UserError

LOCK_FILE = "run.lock"


def add_parser(sub) -> None:
    p = sub.add_parser("status", help="where a run stands: generation, best, time left, running or not, how to resume",
                       description="Report on the run in DIR (running or finished) without touching it.")
    p.add_argument("run_dir", metavar="DIR", type=Path, help="run directory (from 'animata evolve')")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=run)


def lock_holder(run_dir: Path) -> dict | None:
    """The process holding the run's lock ({"pid", "host", "started", "command"}), or None.

    Uses animata.rundir_lock.holder where that module exists; otherwise reads the lock by its
    contract: a shared flock that cannot be had means a live process holds it exclusively."""
    try:
        from animata.rundir_lock import holder
    except ImportError:
        return _holder_by_contract(Path(run_dir))
    return holder(Path(run_dir))


def _holder_by_contract(run_dir: Path) -> dict | None:
    import fcntl
    try:
        fd = os.open(run_dir / LOCK_FILE, os.O_RDONLY)
    except OSError:
        return None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except OSError:  # held
            try:
                info = json.loads((run_dir / LOCK_FILE).read_text())
            except (OSError, ValueError):
                info = None
            return info if isinstance(info, dict) else {"pid": None, "host": None, "started": None, "command": None}
        fcntl.flock(fd, fcntl.LOCK_UN)
        return None
    finally:
        os.close(fd)


def _history(path: Path) -> list[dict]:
    try:
        with path.open() as fh:
            return list(csv.DictReader(fh))
    except OSError:
        return []


def _float(x) -> float:
    try:
        return float(x)
    except (TypeError, ValueError):
        return math.nan


def status(run_dir: Path) -> dict:
    """The state of the run in run_dir as data; UserError if it is not a run directory."""
    from animata import config as config_mod
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise UserError(f"{run_dir} is not a directory")
    if not (run_dir / "config.toml").is_file():
        raise UserError(f"{run_dir} is not an animata run directory (no config.toml)")
    try:
        cfg = config_mod.from_dict(config_mod.read_toml(run_dir / "config.toml"), str(run_dir / "config.toml"))
    except (UserError, ValueError, OSError) as e:
        raise UserError(f"{run_dir / 'config.toml'} cannot be read ({e})") from None
    rows = _history(run_dir / "history.csv")
    done = len(rows)
    target = max(_target(run_dir, cfg.run.generations), done)
    secs = [_float(r.get("seconds")) for r in rows]
    recent = [s for s in secs[-5:] if math.isfinite(s)]
    per_gen = sum(recent) / len(recent) if recent else None
    best = None
    try:
        best = json.loads((run_dir / "best.json").read_text())
    except (OSError, ValueError):
        pass
    holder = lock_holder(run_dir)
    since = None
    if (run_dir / "history.csv").is_file():
        since = max(0.0, time.time() - (run_dir / "history.csv").stat().st_mtime)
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
    elif (not (run_dir / LOCK_FILE).exists() and since is not None
          and since < max(60.0, 3 * (per_gen or 0.0))):
        state = "unknown"  # a run without a lock file (older animata) whose history changed just now
    elif (run_dir / "checkpoint.json").is_file():
        state = "stopped"
    else:
        state = "not started"  # no generation finished: nothing to resume
    return {"run_dir": str(run_dir), "scenario": cfg.run.scenario, "optimizer": cfg.run.optimizer,
            "state": state, "generations_done": done, "generations": target,
            "best": _float(best["fitness"]) if best else None, "best_generation": best.get("generation") if best else None,
            "seconds_per_generation": per_gen, "seconds_left": left if state in ("running", "stopped", "unknown") else 0.0 if
            state == "finished" else None,
            "last_generation_s_ago": since, "writer": holder,
            "resume": _resume(cfg, run_dir, target) if state in ("stopped", "unknown") else None}


def _target(run_dir: Path, stored: int) -> int:
    """The generations the run aims at: the last checkpoint's (a resume may have changed it with
    --generations), else config.toml's."""
    try:
        g = json.loads((run_dir / "checkpoint.json").read_text())["meta"]["generations"]
    except (OSError, ValueError, KeyError, TypeError):
        return stored
    return g if isinstance(g, int) and g >= 1 else stored


def _resume(cfg, run_dir: Path, target: int) -> str:
    import dataclasses
    from animata.run import resume_command
    return resume_command(dataclasses.replace(cfg, run=dataclasses.replace(cfg.run, generations=target)), run_dir,
                          cfg.run.generations)


def text(s: dict) -> str:
    from animata.progress import duration
    best = (f"best {s['best']:.6g} (generation {s['best_generation']})" if s["best"] is not None
            and math.isfinite(s["best"]) else "no best yet")
    lines = [f"{s['run_dir']}: {s['scenario']}, {s['optimizer']}: {s['generations_done']} of {s['generations']} "
             f"generations done, {best}"]
    if s["seconds_per_generation"] is not None:
        lines.append(f"time per generation {s['seconds_per_generation']:.1f} s (mean of the last "
                     f"{min(5, s['generations_done'])}), time left {duration(s['seconds_left'])}"
                     if s["state"] in ("running", "stopped", "unknown") else
                     f"time per generation {s['seconds_per_generation']:.1f} s (mean of the last "
                     f"{min(5, s['generations_done'])})")
    w = s["writer"]
    if s["state"] == "running":
        who = f"pid {w.get('pid')}" + (f" on {w['host']}" if w.get("host") else "")
        started = w.get("started")
        if isinstance(started, (int, float)) and not isinstance(started, bool):  # unix time
            started = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(started))
        since = f" since {started}" if started else ""
        cmd = f": {w['command']}" if w.get("command") else ""
        ago = (f"; last generation finished {duration(s['last_generation_s_ago'])} ago"
               if s["last_generation_s_ago"] is not None else "")
        lines.append(f"running: {who}{since}{cmd}{ago}")
    elif s["state"] == "finished":
        lines.append("finished; no process is writing it")
    elif s["state"] == "stopped":
        lines.append(f"stopped early after {s['generations_done']} of {s['generations']} generations; no process is "
                     f"writing it. Resume with: {s['resume']}")
    elif s["state"] == "unknown":
        lines.append(f"no run lock ({LOCK_FILE}) to tell whether a process is writing it; its last generation "
                     f"finished {duration(s['last_generation_s_ago'])} ago. If it stopped, resume with: {s['resume']}")
    else:
        lines.append("no generation finished and no process is writing it (nothing to resume; start it anew "
                     "with --force)")
    return "\n".join(lines)


def run(args) -> int:
    s = status(args.run_dir)
    if args.json:
        from animata.cli.analyze import _clean
        print(json.dumps(_clean(s), indent=2))
    else:
        print(text(s))
    return 0
