"""Optimizer comparison: the same scenario, seeds and evaluation budget for each optimizer.

Each (optimizer, seed) pair is an ordinary run directory, OUT/<optimizer>-seed<k>/, written by
animata.run.evolve. Every optimizer evaluates ``ga.population`` genomes per generation (the GA's
population, CMA-ES's popsize), so equal population and generations mean equal evaluations.

From the runs' history.csv files this module derives, per run, best-so-far fitness against
cumulative evaluations and cumulative wall time (the sum of the per-generation ``seconds``), and
per optimizer: the final best (median, min, max over seeds) and the evaluations and seconds needed
to reach a fitness threshold (median over seeds, a seed that never reaches it counting as
infinitely late, so the median is "not reached" when most seeds never get there).

Default threshold: half the median, over all runs of all optimizers, of the final best-so-far
fitness (if that median is not positive, the median itself). Give a threshold to override it.
"""
from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from animata import config as config_mod
from animata.analysis.report import json_ready
from animata.errors import UserError
from animata.evolve.registry import OPTIMIZERS
from animata.run.rundir import RUN_MARKERS, RunDir

OUTPUTS = ("compare.csv", "compare.png", "compare.json")
CSV_COLUMNS = ["optimizer", "runs", "evaluations", "final_best_median", "final_best_min", "final_best_max",
               "threshold", "reached", "evals_to_threshold_median", "seconds_to_threshold_median",
               "seconds_total_median", "toward_bl_median"]
# config keys a reused run may differ in without changing its results
_IGNORED = {"run": ("workers", "engine")}


@dataclass
class History:
    """One run's curve: cumulative evaluations, best-so-far fitness and cumulative seconds per generation."""
    optimizer: str
    seed: int
    evaluations: np.ndarray
    best_so_far: np.ndarray
    seconds: np.ndarray
    run_dir: Path | None = None
    toward_bl: float | None = None  # mean over start patterns, from `animata analyze` (optional)
    gaits: list[str] | None = None  # the gait class `animata analyze` gives each start pattern

    @property
    def final_best(self) -> float:
        return float(self.best_so_far[-1]) if len(self.best_so_far) else -math.inf


@dataclass
class Comparison:
    threshold: float
    threshold_rule: str
    summary: dict[str, dict]  # optimizer -> statistics
    runs: list[dict] = field(default_factory=list)

    def to_dict(self) -> dict:
        return {"threshold": self.threshold, "threshold_rule": self.threshold_rule,
                "optimizers": self.summary, "runs": self.runs}


def parse_list(text: str, what: str, conv=str) -> list:
    items = [t.strip() for t in str(text).split(",") if t.strip()]
    if not items:
        raise UserError(f"--{what} must name at least one value")
    try:
        vals = [conv(t) for t in items]
    except ValueError:
        raise UserError(f"--{what} must be a comma-separated list, got {text!r}") from None
    if len(set(vals)) != len(vals):
        raise UserError(f"--{what} lists a value twice: {text!r}")
    return vals


def run_name(optimizer: str, seed: int) -> str:
    return f"{optimizer}-seed{seed}"


def run_configs(scenario: str, optimizers: list[str], seeds: list[int], preset: str = "quick",
                file: str | None = None, population: int | None = None, generations: int | None = None,
                steps: int | None = None, workers: int | None = None) -> list[tuple[str, int, config_mod.Config]]:
    """(optimizer, seed, Config) for every run, identical except for run.optimizer and run.seed."""
    for o in optimizers:
        if o not in OPTIMIZERS:
            raise UserError(f"unknown optimizer {o!r} (known: {', '.join(OPTIMIZERS)})")
    from animata.world import scenario as scenario_mod
    defaults = scenario_mod.load(scenario).config
    out = []
    for o in optimizers:
        for s in seeds:
            ov: dict = {"run": {"scenario": scenario, "seed": int(s), "optimizer": o}}
            for val, sec, key in ((population, "ga", "population"), (generations, "run", "generations"),
                                  (steps, "episode", "steps"), (workers, "run", "workers")):
                if val is not None:
                    ov.setdefault(sec, {})[key] = val
            out.append((o, int(s), config_mod.build(preset, file, ov, scenario_defaults=defaults)))
    return out


def check_out(out: Path, force: bool, resume_runs: bool) -> None:
    """Refuse an output directory that already holds comparison results, unless asked to reuse or overwrite."""
    if force and resume_runs:
        raise UserError("--force and --resume-runs contradict each other; choose one")
    if out.exists() and not out.is_dir():
        raise UserError(f"output path {out} exists and is not a directory")
    if not out.is_dir() or force or resume_runs:
        return
    held = [n for n in OUTPUTS if (out / n).exists()]
    held += [d.name for d in sorted(out.iterdir()) if d.is_dir() and any((d / m).exists() for m in RUN_MARKERS)]
    if held:
        raise UserError(f"{out} already holds comparison results ({', '.join(held[:4])}"
                        f"{', ...' if len(held) > 4 else ''}); use --resume-runs to reuse finished runs "
                        "or --force to overwrite them")


def _comparable(cfg: config_mod.Config) -> dict:
    d = cfg.to_dict()
    for sec, keys in _IGNORED.items():
        for k in keys:
            d[sec].pop(k, None)
    d["run"]["scenario"] = Path(d["run"]["scenario"]).stem
    return d


def run_state(run_dir: Path, cfg: config_mod.Config) -> str:
    """'finished' (a complete run of exactly this configuration), 'partial' (a checkpoint of it to
    resume) or 'none'; UserError if run_dir holds a run of a different configuration."""
    run = RunDir(run_dir)
    if not run.config_file.is_file():
        return "none"  # nothing, or leftovers without a config: started anew (overwritten)
    stored = run.stored_config()
    a, b = _comparable(stored), _comparable(cfg)
    g_stored, g_cfg = a["run"].pop("generations"), b["run"].pop("generations")
    if a != b or g_stored > g_cfg:
        raise UserError(f"{run_dir} holds a run with a different configuration; use --force to overwrite it")
    if len(run.history_rows()) >= cfg.run.generations and run.is_run():
        return "finished"
    return "partial" if run.checkpoint_file.is_file() else "none"


def load_history(run_dir: Path, optimizer: str | None = None, seed: int | None = None,
                 generations: int | None = None) -> History:
    """A run's curve from its history.csv (the first `generations` rows if given)."""
    run = RunDir(run_dir)
    rows = run.history_rows()
    if generations is not None:
        rows = rows[:generations]
    if not rows:
        raise UserError(f"{run_dir}: no history.csv rows")
    ev = np.cumsum([int(r["evaluations"]) for r in rows])
    best = np.array([float(r["best_so_far"]) for r in rows])
    secs = np.cumsum([float(r["seconds"]) for r in rows])
    if optimizer is None or seed is None:
        cfg = config_mod.read_toml(run.config_file).get("run", {})
        optimizer = optimizer or cfg.get("optimizer", "?")
        seed = cfg.get("seed", -1) if seed is None else seed
    return History(optimizer, int(seed), ev, best, secs, Path(run_dir))


def crossing(h: History, threshold: float) -> tuple[float, float]:
    """(cumulative evaluations, cumulative seconds) at the end of the first generation whose
    best-so-far fitness is >= threshold; (inf, inf) if none is."""
    hit = np.nonzero(h.best_so_far >= threshold)[0]
    if not len(hit):
        return math.inf, math.inf
    i = int(hit[0])
    return float(h.evaluations[i]), float(h.seconds[i])


def default_threshold(histories: list[History]) -> tuple[float, str]:
    med = float(np.median([h.final_best for h in histories]))
    if med > 0:
        return 0.5 * med, "half the median final best over all runs"
    return med, "the median final best over all runs (not positive, so not halved)"


def _median(vals: list[float]) -> float:
    """Median with inf for 'never': inf when at least half the values are inf (upper-middle for even n)."""
    v = np.sort(np.asarray(vals, dtype=float))
    return float(v[len(v) // 2]) if len(v) % 2 else float(0.5 * (v[len(v) // 2 - 1] + v[len(v) // 2]))


def summarize(histories: list[History], threshold: float | None = None) -> Comparison:
    if not histories:
        raise UserError("nothing to compare: no runs")
    if threshold is None:
        threshold, rule = default_threshold(histories)
    else:
        threshold, rule = float(threshold), "given"
    summary: dict[str, dict] = {}
    runs = []
    for h in histories:
        e, s = crossing(h, threshold)
        runs.append({"optimizer": h.optimizer, "seed": h.seed, "run_dir": str(h.run_dir) if h.run_dir else None,
                     "generations": int(len(h.evaluations)), "evaluations": int(h.evaluations[-1]),
                     "final_best": h.final_best, "seconds": float(h.seconds[-1]),
                     "evals_to_threshold": e, "seconds_to_threshold": s, "toward_bl": h.toward_bl, "gaits": h.gaits})
    for o in dict.fromkeys(h.optimizer for h in histories):
        rs = [r for r in runs if r["optimizer"] == o]
        fin = [r["final_best"] for r in rs]
        tw = [r["toward_bl"] for r in rs if r["toward_bl"] is not None]
        summary[o] = {
            "runs": len(rs),
            "evaluations": int(np.median([r["evaluations"] for r in rs])),
            "final_best_median": float(np.median(fin)), "final_best_min": float(min(fin)),
            "final_best_max": float(max(fin)),
            "threshold": threshold,
            "reached": sum(math.isfinite(r["evals_to_threshold"]) for r in rs),
            "evals_to_threshold_median": _median([r["evals_to_threshold"] for r in rs]),
            "seconds_to_threshold_median": _median([r["seconds_to_threshold"] for r in rs]),
            "seconds_total_median": float(np.median([r["seconds"] for r in rs])),
            "toward_bl_median": float(np.median(tw)) if tw else None,
        }
    return Comparison(threshold, rule, summary, runs)


def _cell(v, fmt: str = ".6g") -> str:
    if v is None:
        return ""
    if isinstance(v, float) and math.isinf(v):
        return "not reached"
    if isinstance(v, float):
        return f"{v:{fmt}}"
    return str(v)


def csv_text(c: Comparison) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    for o, s in c.summary.items():
        w.writerow([o] + [_cell(s[k]) for k in CSV_COLUMNS[1:]])
    return buf.getvalue()


def table_text(c: Comparison) -> str:
    """The printed table (also pasted into docs/optimizers.md)."""
    head = ["optimizer", "runs", "evals", "final best median [min, max]",
            f"evals to {c.threshold:.4g}", "seconds to it", "reached", "seconds total"]
    has_tw = any(s["toward_bl_median"] is not None for s in c.summary.values())
    if has_tw:
        head.append("toward light (BL)")
    rows = []
    for o, s in c.summary.items():
        r = [o, str(s["runs"]), str(s["evaluations"]),
             f"{s['final_best_median']:.4g} [{s['final_best_min']:.4g}, {s['final_best_max']:.4g}]",
             _cell(s["evals_to_threshold_median"], ".0f"), _cell(s["seconds_to_threshold_median"], ".0f"),
             f"{s['reached']}/{s['runs']}", f"{s['seconds_total_median']:.0f}"]
        if has_tw:
            r.append(_cell(s["toward_bl_median"], ".2f"))
        rows.append(r)
    width = [max(len(x[i]) for x in [head] + rows) for i in range(len(head))]
    line = lambda r: "  ".join(x.ljust(wd) for x, wd in zip(r, width)).rstrip()
    return "\n".join([line(head)] + [line(r) for r in rows]) + \
        f"\nthreshold {c.threshold:.6g} ({c.threshold_rule}); medians over seeds, a seed that never reaches it counts as never"


def json_text(c: Comparison) -> str:
    """JSON of the comparison; 'not reached' (infinite) values are null."""
    return json.dumps(json_ready(c.to_dict()), indent=2)


def _on_grid(h: History, grid: np.ndarray) -> np.ndarray:
    """Best-so-far after the last generation finished by each grid point's evaluation count
    (nan before the first generation)."""
    idx = np.searchsorted(h.evaluations, grid, side="right") - 1
    out = np.where(idx >= 0, h.best_so_far[np.clip(idx, 0, None)], np.nan)
    return out


def plot(histories: list[History], path: Path, threshold: float | None = None, title: str = "") -> None:
    """Best-so-far fitness against evaluations: median line and min-max band over seeds, per optimizer
    (one point per generation, at the evaluations spent when it finished)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7, 4.2), dpi=110)
    colours = {"ga": "tab:blue", "cmaes": "tab:orange"}
    for k, o in enumerate(dict.fromkeys(h.optimizer for h in histories)):
        hs = [h for h in histories if h.optimizer == o]
        grid = np.unique(np.concatenate([h.evaluations for h in hs]))
        Y = np.vstack([_on_grid(h, grid) for h in hs])
        col = colours.get(o, f"C{k + 2}")
        with np.errstate(all="ignore"):
            lo, med, hi = np.nanmin(Y, 0), np.nanmedian(Y, 0), np.nanmax(Y, 0)
        ax.fill_between(grid, lo, hi, color=col, alpha=0.2, linewidth=0)
        ax.plot(grid, med, color=col, linewidth=2, marker="o", markersize=3,
                label=f"{o} (median of {len(hs)} seeds, band min-max)")
    if threshold is not None and math.isfinite(threshold):
        ax.axhline(threshold, color="0.4", linestyle="--", linewidth=1, label=f"threshold {threshold:.4g}")
    ax.set_xlabel("evaluations")
    ax.set_ylabel("best-so-far fitness")
    if title:
        ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    tmp = Path(path).with_name(Path(path).name + ".tmp.png")
    fig.savefig(tmp, format="png")
    plt.close(fig)
    tmp.replace(path)


def toward_light_bl(run_dir: Path) -> tuple[float, list[str]]:
    """Mean over start patterns of the best genome's progress toward the light, in body lengths
    (after the first second, as `animata analyze` measures it), and the gait class per pattern."""
    from animata.analysis.report import analyze_run
    run = RunDir(run_dir)
    n = len(run.scenario(run.stored_config()).patterns)
    creatures = [c for p in range(n) for c in analyze_run(run_dir, pattern=p)["creatures"]]
    return (float(np.mean([c.get("toward_bl", math.nan) for c in creatures])),
            [str(c.get("gait")) for c in creatures])


def run_compare(scenario: str, out: Path, optimizers: list[str], seeds: list[int], preset: str = "quick",
                file: str | None = None, population: int | None = None, generations: int | None = None,
                steps: int | None = None, workers: int | None = None, threshold: float | None = None,
                force: bool = False, resume_runs: bool = False, analyze: bool = False,
                log=print, progress: bool = False) -> tuple[Comparison | None, str | None]:
    """Run (or reuse) every optimizer x seed, then write compare.csv/.json/.png in out.

    Returns (comparison, interrupted): interrupted is the signal name if a run was stopped (then
    nothing is summarised and the comparison is None)."""
    from animata.run import evolve
    from animata.storage import atomic_write_text
    from animata.world import scenario as scenario_mod
    out = Path(out)
    scenario_mod.load(scenario)  # unknown scenario: refuse before anything is written
    check_out(out, force, resume_runs)
    plan = run_configs(scenario, optimizers, seeds, preset, file, population, generations, steps, workers)
    if force:
        for n in OUTPUTS:
            (out / n).unlink(missing_ok=True)
    histories = []
    for k, (o, s, cfg) in enumerate(plan):
        d = out / run_name(o, s)
        state = run_state(d, cfg) if resume_runs else "none"
        if state == "finished":
            how = "reused"
        else:
            resume = state == "partial"
            if progress:  # the run's own progress line follows
                log(f"run {k + 1}/{len(plan)}: {run_name(o, s)}")
            res = evolve(cfg, d, resume=resume, force=force or (resume_runs and not resume),
                         progress=progress, log=log)
            if res.interrupted:
                return None, res.interrupted
            how = "resumed" if resume else "finished"
        h = load_history(d, o, s, cfg.run.generations)
        if analyze:
            h.toward_bl, h.gaits = toward_light_bl(d)
        histories.append(h)
        tw = "" if h.toward_bl is None else f", {h.toward_bl:+.2f} BL toward the light ({'/'.join(h.gaits or [])})"
        log(f"{how} {run_name(o, s)}: best {h.final_best:.6g} after {len(h.evaluations)} generations, "
            f"{int(h.evaluations[-1])} evaluations, {h.seconds[-1]:.0f} s{tw} -> {d}")
    comp = summarize(histories, threshold)
    atomic_write_text(out / "compare.csv", csv_text(comp))
    atomic_write_text(out / "compare.json", json_text(comp))
    n_ev = histories[0].evaluations[-1]
    plot(histories, out / "compare.png", comp.threshold,
         f"{Path(scenario).stem}: {len(seeds)} seed(s), {plan[0][2].ga.population} x "
         f"{plan[0][2].run.generations} = {n_ev} evaluations, {plan[0][2].episode.steps} steps")
    return comp, None
