"""`animata study run NAME`: every seed x stage of a study, resumable at any point, with the
time-to-bar checks on the held-out tests every `check_every` generations.

Layout of the study folder (default runs/studies/NAME):

    seed-S/STAGE/      an ordinary run folder (`animata evolve ... --out` it; `animata analyze` reads it)
    seed-S/checks.json every check: stage, generation, the training's wall and CPU seconds and
                       evaluations so far (all stages), the check's own cost, each test's figures
    seed-S/final.json  the last stage's best measured on every test, with the paths for the figure
    seed-S/picks/      with [[validation]]: the best genome of each check of the last stage, the one
                       the validation chose copied to the last stage's selected.json and tested

The search runs in its own process (`animata evolve`), chunk by chunk: to generation k, 2k, ...
(`--resume --generations`), which continues bit for bit as one run would; between chunks this
process replays the best genome on the held-out tests. The checks never feed the search, and their
cost is counted apart. A Ctrl-C or SIGTERM reaches the evolve child too (same process group): it
saves its generation and stops; rerunning `study run` skips what is finished and resumes the rest.
"""
from __future__ import annotations

import csv
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from animata.errors import UserError
from animata.storage import atomic_write_text

CHECKS = "checks.json"
FINAL = "final.json"
PICKS = "picks"


def validation_score(results: dict, tests) -> tuple[int, float]:
    """(validation bars held, summed margin): a bar's margin is how far past its threshold the value is,
    in units of the threshold (clipped to [-1, 1]), so that ties between checks that hold as many bars
    go to the one that holds them by more."""
    held, margin = 0, 0.0
    for t in tests:
        metrics = results[t.name]["metrics"]
        for b in t.bars:
            x = metrics.get(b.metric)
            held += b.holds(x)
            if x is None or not isinstance(x, (int, float)) or math.isnan(x):
                margin -= 1.0
                continue
            lim = b.max if b.max is not None else b.min
            m = (lim - x) if b.max is not None else (x - lim)
            margin += max(-1.0, min(1.0, m / max(abs(lim), 1e-9)))
    return held, margin


def pick(checks: list[dict], stage_name: str) -> dict | None:
    """The check of the stage whose validation score is highest (a later check wins a tie): the final
    genome. None when no check of the stage has a validation."""
    cands = [c for c in checks if c["stage"] == stage_name and "validation" in c]
    if not cands:
        return None
    return max(cands, key=lambda c: (tuple(c["validation_score"]), c["generation"]))


def stage_dir(out: Path, seed: int, stage) -> Path:
    return out / f"seed-{seed}" / stage.name


def stage_overrides(study, stage, seed: int) -> dict:
    o: dict = {"run": {"scenario": stage.scenario, "seed": seed}}
    for key, value in stage.set.items():
        section, name = key.split(".")
        o.setdefault(section, {})[name] = value
    if stage.generations:
        o["run"]["generations"] = stage.generations
    return o


def stage_config(study, stage, seed: int):
    """The resolved config the stage's run will have (its recipe, preset and sets): what the report
    prints and where the generation count of the chunks comes from."""
    from animata import config
    from animata.world import scenario as scenario_mod
    sc = scenario_mod.load(stage.scenario)
    return config.build(stage.preset or None, None, stage_overrides(study, stage, seed), scenario_defaults=sc.config)


def _history(run_dir: Path) -> list[dict]:
    p = run_dir / "history.csv"
    if not p.is_file():
        return []
    with open(p, newline="") as fh:
        return list(csv.DictReader(fh))


def _read_json(p: Path, default):
    try:
        return json.loads(p.read_text())
    except (OSError, ValueError):
        return default


def _evolve_cmd(study, stage, seed: int, run_dir: Path, target: int, resume: bool, init_from: str | None,
                engine: str | None, workers: int | None, address: str | None, device: str | None = None) -> list[str]:
    cmd = [sys.executable, "-m", "animata", "evolve", stage.scenario, "--seed", str(seed), "--out", str(run_dir),
           "--generations", str(target), "--no-render", "--no-progress"]
    if resume:
        cmd.append("--resume")
    else:
        if stage.preset:
            cmd += ["--preset", stage.preset]
        for key, value in stage.set.items():
            import tomli_w
            text = tomli_w.dumps({"v": value}).split("=", 1)[1].strip()
            cmd += ["--set", f"{key}={text}"]
        if init_from:
            cmd += ["--init-from", init_from]
        if engine:
            cmd += ["--engine", engine]
            if address and engine == "ray":
                cmd += ["--address", address]
            if device and engine == "warp":
                cmd += ["--device", device]
    if workers is not None:
        cmd += ["--workers", str(workers)]
    return cmd


def _run_child(cmd: list[str], log) -> tuple[int, float, float]:
    """Run one evolve child to its end: (exit code, wall s, CPU s of the child and its threads)."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines: list[str] = []
    try:
        for line in proc.stdout:
            lines.append(line.rstrip("\n"))
            if len(lines) > 50:
                lines.pop(0)
    except KeyboardInterrupt:
        pass  # handled at the wait below
    try:
        _, status, ru = os.wait4(proc.pid, 0)
    except KeyboardInterrupt:  # Ctrl-C reaches the child too; a SIGTERM to this process alone is passed on
        try:
            proc.send_signal(signal.SIGTERM)
        except ProcessLookupError:
            pass
        _, status, ru = os.wait4(proc.pid, 0)  # it saves its generation and stops
        code = os.waitstatus_to_exitcode(status)
        proc.returncode = code if code in (130, 143) else 130
        return proc.returncode, time.perf_counter() - t0, ru.ru_utime + ru.ru_stime
    proc.returncode = os.waitstatus_to_exitcode(status)
    wall = time.perf_counter() - t0
    if proc.returncode not in (0, 130, 143):
        log("\n".join(lines[-10:]))
    return proc.returncode, wall, ru.ru_utime + ru.ru_stime


def _resolve_init(study, stage, seed: int, out: Path) -> str | None:
    if not stage.init_from:
        return None
    if stage.init_from.startswith("stage:"):
        prev = next(s for s in study.stages if s.name == stage.init_from[6:])
        return str(stage_dir(out, seed, prev))
    from animata.zoo import resolve
    return str(resolve(stage.init_from))


class Interrupted(Exception):
    def __init__(self, code: int, message: str):
        super().__init__(message)
        self.code = code


def run_seed(study, seed: int, out: Path, log=print, engine: str | None = None, workers: int | None = None,
             address: str | None = None, device: str | None = None) -> dict:
    """Every stage of one seed, chunk by chunk, with its checks; returns the final measurement."""
    from animata.study.measure import measure
    seed_dir = out / f"seed-{seed}"
    seed_dir.mkdir(parents=True, exist_ok=True)
    checks = _read_json(seed_dir / CHECKS, [])
    done_at = {(c["stage"], c["generation"]) for c in checks}
    cost = _read_json(seed_dir / "cost.json", {})
    for stage in study.stages:
        run_dir = stage_dir(out, seed, stage)
        total = stage_config(study, stage, seed).run.generations
        every = study.check_every or total
        targets = sorted({min(total, g) for g in range(every, total + every, every)})
        init = _resolve_init(study, stage, seed, out)
        for target in targets:
            hist = _history(run_dir)
            if len(hist) < target:
                resume = (run_dir / "checkpoint.json").is_file()
                if not resume and run_dir.exists() and any(run_dir.iterdir()):
                    if hist:
                        raise UserError(f"{run_dir} holds a run without a checkpoint: move it away to rerun this stage")
                    # a start that died before its first generation: nothing of value, start afresh
                    import shutil
                    shutil.rmtree(run_dir)
                log(f"study {study.name}: seed {seed}, stage {stage.name}: generations {len(hist)} -> {target}")
                rc, wall, cpu = _run_child(_evolve_cmd(study, stage, seed, run_dir, target, resume, init, engine,
                                                       workers, address, device), log)
                c = cost.setdefault(stage.name, {"wall_s": 0.0, "cpu_s": 0.0, "chunks": []})
                got = len(_history(run_dir))
                c["wall_s"] += wall
                c["cpu_s"] += cpu
                from animata.study.report import commit
                c["chunks"].append({"to_generation": got, "wall_s": round(wall, 3), "cpu_s": round(cpu, 3),
                                    "commit": commit()})
                atomic_write_text(seed_dir / "cost.json", json.dumps(cost, indent=1))
                if rc in (130, 143):
                    raise Interrupted(rc, f"study {study.name}: interrupted in seed {seed}, stage {stage.name}; "
                                          f"{got} generations of it are saved in {run_dir}; "
                                          f"rerun 'animata study run {study.name}' to resume")
                if rc != 0 or got < target:
                    raise UserError(f"study {study.name}: seed {seed}, stage {stage.name} failed (exit {rc}) "
                                    f"at generation {got} of {target}; see {run_dir}")
            if (stage.name, target) not in done_at and study.check_every:
                t0, c0 = time.perf_counter(), time.process_time()
                res = {t.name: measure(t, run_dir) for t in study.tests}
                rec = {"stage": stage.name, "generation": target,
                       "check_wall_s": round(time.perf_counter() - t0, 3), "check_cpu_s": round(time.process_time() - c0, 3),
                       "tests": {k: {"metrics": v["metrics"], "passes": v["passes"]} for k, v in res.items()},
                       "passes": all(v["passes"] for v in res.values())}
                if study.validation and stage is study.last_stage:
                    # the genome this check saw, kept: the validation may choose it in the end
                    (seed_dir / PICKS).mkdir(exist_ok=True)
                    atomic_write_text(seed_dir / PICKS / f"{stage.name}-{target}.json", (run_dir / "best.json").read_text())
                    t1, c1 = time.perf_counter(), time.process_time()
                    val = {v.name: measure(v, run_dir) for v in study.validation}
                    rec["validation"] = {k: {"metrics": v["metrics"], "bars": v["bars"], "passes": v["passes"]}
                                         for k, v in val.items()}
                    rec["validation_score"] = list(validation_score(val, study.validation))
                    # it feeds the choice of genome: training cost, not the checks'
                    rec["validation_wall_s"] = round(time.perf_counter() - t1, 3)
                    rec["validation_cpu_s"] = round(time.process_time() - c1, 3)
                checks.append(rec)
                done_at.add((stage.name, target))
                atomic_write_text(seed_dir / CHECKS, json.dumps(checks, indent=1))
    final = _read_json(seed_dir / FINAL, None)
    last = stage_dir(out, seed, study.last_stage)
    best_gen = _read_json(last / "best.json", {}).get("generation")
    chosen = pick(checks, study.last_stage.name) if study.validation else None
    chosen_at = chosen["generation"] if chosen else None
    if final is None or final.get("best_generation") != best_gen or final.get("generations") != len(_history(last)) \
            or final.get("selected_at") != chosen_at:
        genome = "best"
        if chosen is not None:
            text = (seed_dir / PICKS / f"{study.last_stage.name}-{chosen_at}.json").read_text()
            atomic_write_text(last / "selected.json", text)
            genome = "selected"
        t0 = time.perf_counter()
        res = {t.name: measure(t, last, genome) for t in study.tests}
        final = {"seed": seed, "best_generation": best_gen, "generations": len(_history(last)),
                 "measure_wall_s": round(time.perf_counter() - t0, 3), "tests": res,
                 "passes": all(v["passes"] for v in res.values()), "genome": genome, "selected_at": chosen_at}
        if chosen is not None:
            final["selected_generation"] = json.loads(text).get("generation")
            final["validation"] = chosen["validation"]
            final["validation_score"] = chosen["validation_score"]
        atomic_write_text(seed_dir / FINAL, json.dumps(final))
    return final


def run_study(study, out: Path, seeds=None, jobs: int = 1, log=print, engine: str | None = None,
              address: str | None = None, device: str | None = None) -> int:
    """Every seed (or the given ones); jobs > 1 runs that many seeds at once, each in its own
    `animata study run --seed S` process with cores / jobs physics threads."""
    seeds = list(seeds or study.seeds)
    unknown = [s for s in seeds if s not in study.seeds]
    if unknown:
        raise UserError(f"study {study.name} has no seed {unknown[0]} (its seeds: {', '.join(map(str, study.seeds))})")
    out.mkdir(parents=True, exist_ok=True)
    from animata.run.lock import acquire, release
    lock = acquire(out)  # one study run per folder at a time
    try:
        if jobs <= 1:
            for s in seeds:
                run_seed(study, s, out, log, engine=engine, address=address, device=device)
            return 0
        workers = max(1, (os.cpu_count() or 1) // jobs)
        procs: list = []
        pending = list(seeds)
        rc = 0
        while pending or procs:
            while pending and len(procs) < jobs:
                s = pending.pop(0)
                cmd = [sys.executable, "-m", "animata", "study", "run", str(study.path), "--seed", str(s),
                       "--out", str(out), "--workers", str(workers), "--no-lock"]
                if engine:
                    cmd += ["--engine", engine] + (["--address", address] if address else []) + \
                        (["--device", device] if device else [])
                procs.append((s, subprocess.Popen(cmd)))
            time.sleep(0.5)
            for s, p in list(procs):
                if p.poll() is not None:
                    procs.remove((s, p))
                    if p.returncode in (130, 143):
                        rc = p.returncode
                        pending.clear()
                    elif p.returncode != 0:
                        rc = rc or p.returncode
        return rc
    finally:
        release(lock)


def install_signal_handlers() -> None:
    """SIGTERM unwinds like Ctrl-C: the evolve child (same process group) saves and stops by itself."""
    def _term(signum, frame):
        raise KeyboardInterrupt
    signal.signal(signal.SIGTERM, _term)
