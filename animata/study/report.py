"""`animata study report NAME`: the study's runs read back into a table per seed, medians and
interquartile ranges, the bars' k of n, the controls side by side, the time to bar, the cost, the
commit, and a figure of every seed's paths on the held-out cases, seeing and with the sense zeroed.

Everything here is recomputed from the run folders (history.csv, best.json, checks.json,
final.json, cost.json): nothing is typed in.
"""
from __future__ import annotations

import csv
import json
import math
import subprocess
from pathlib import Path

import numpy as np

from animata.storage import atomic_write, atomic_write_text
from animata.study.runner import CHECKS, FINAL, stage_dir


def _shown_set(sets: dict, study_path) -> dict:
    """A stage's set as its study file writes it: a creature path relative to the study file (the
    spec resolves it to an absolute one, which names the machine the report was made on)."""
    out = dict(sets)
    c = out.get("run.creature")
    if isinstance(c, str) and c:
        try:
            out["run.creature"] = str(Path(c).relative_to(Path(study_path).parent))
        except ValueError:
            out["run.creature"] = Path(c).name
    return out


def _json(p: Path, default=None):
    try:
        return json.loads(p.read_text())
    except (OSError, ValueError):
        return default


def _rows(p: Path) -> list[dict]:
    try:
        with open(p, newline="") as fh:
            return list(csv.DictReader(fh))
    except OSError:
        return []


def commit() -> str:
    try:
        r = subprocess.run(["git", "rev-parse", "--short=12", "HEAD"], capture_output=True, text=True, timeout=10,
                           cwd=Path(__file__).resolve().parent)
        if r.returncode == 0:
            dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], capture_output=True,
                                   text=True, timeout=10, cwd=Path(__file__).resolve().parent).stdout.strip()
            return r.stdout.strip() + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        pass
    from animata import __version__
    return f"animata {__version__}"


def _cumulative(study, seed_dir: Path, out: Path, seed: int, stage_name: str, generation: int, cost: dict) -> dict:
    """Training wall s, CPU s and evaluations from the study's start to (stage, generation)."""
    wall = cpu = evals = 0.0
    for st in study.stages:
        c = cost.get(st.name, {"chunks": []})
        hist = _rows(stage_dir(out, seed, st) / "history.csv")
        if st.name == stage_name:
            for ch in c["chunks"]:
                if ch["to_generation"] <= generation:
                    wall += ch["wall_s"]
                    cpu += ch["cpu_s"]
            evals += sum(float(h["evaluations"]) for h in hist[:generation])
            break
        wall += c.get("wall_s", 0.0)
        cpu += c.get("cpu_s", 0.0)
        evals += sum(float(h["evaluations"]) for h in hist)
    return {"wall_s": wall, "cpu_s": cpu, "evaluations": evals}


def _quartiles(xs: list) -> dict:
    v = [x for x in xs if isinstance(x, (int, float)) and math.isfinite(x)]
    if not v:
        return {"median": None, "q1": None, "q3": None, "n": 0}
    q1, med, q3 = np.percentile(v, [25, 50, 75])
    return {"median": float(med), "q1": float(q1), "q3": float(q3), "n": len(v)}


def _median_with_failures(xs: list) -> float | None:
    """The median over every seed, a seed that never met the bar counting as never (infinite):
    None when half or more never did."""
    v = sorted(math.inf if x is None else x for x in xs)
    if not v:
        return None
    m = float(np.median(v)) if all(math.isfinite(x) for x in v) else (
        v[len(v) // 2] if len(v) % 2 else (v[len(v) // 2 - 1] + v[len(v) // 2]) / 2)
    return m if math.isfinite(m) else None


def collect(study, out: Path) -> dict:
    seeds = []
    for seed in study.seeds:
        seed_dir = out / f"seed-{seed}"
        final = _json(seed_dir / FINAL)
        checks = _json(seed_dir / CHECKS, [])
        cost = _json(seed_dir / "cost.json", {})
        last = stage_dir(out, seed, study.last_stage)
        best = _json(last / "best.json", {})
        hist = _rows(last / "history.csv")
        row = {"seed": seed, "finished": final is not None, "fitness": best.get("fitness"),
               "generations": len(hist), "best_generation": best.get("generation")}
        row["wall_s"] = sum(c.get("wall_s", 0.0) for c in cost.values())
        row["cpu_s"] = sum(c.get("cpu_s", 0.0) for c in cost.values())
        row["check_wall_s"] = sum(c.get("check_wall_s", 0.0) for c in checks)
        row["check_cpu_s"] = sum(c.get("check_cpu_s", 0.0) for c in checks)
        first = next((c for c in checks if c["passes"]), None)
        if first is not None:
            cum = _cumulative(study, seed_dir, out, seed, first["stage"], first["generation"], cost)
            row.update({"time_to_bar_s": cum["wall_s"], "cpu_to_bar_s": cum["cpu_s"],
                        "evaluations_to_bar": cum["evaluations"], "bar_at": f"{first['stage']}:{first['generation']}"})
        else:
            row.update({"time_to_bar_s": None, "cpu_to_bar_s": None, "evaluations_to_bar": None, "bar_at": None})
        row["checks"] = [{"stage": c["stage"], "generation": c["generation"], "passes": c["passes"]} for c in checks]
        # the validation chose the genome: its cost is the training's
        row["validation_wall_s"] = sum(c.get("validation_wall_s", 0.0) for c in checks)
        row["validation_cpu_s"] = sum(c.get("validation_cpu_s", 0.0) for c in checks)
        row["selected_at"] = (final or {}).get("selected_at")
        row["validation_score"] = (final or {}).get("validation_score")
        row["validation_by_check"] = [{"generation": c["generation"], "score": c["validation_score"]}
                                      for c in checks if "validation_score" in c]
        if final is not None:
            row["tests"] = {k: {"metrics": v["metrics"], "bars": v["bars"], "passes": v["passes"]}
                            for k, v in final["tests"].items()}
            row["passes"] = final["passes"]
        else:
            row["tests"], row["passes"] = {}, False
        seeds.append(row)
    finished = [r for r in seeds if r["finished"]]
    bars = []
    for t in study.tests:
        for i, b in enumerate(t.bars):
            passed = sum(1 for r in finished if r["tests"].get(t.name, {}).get("bars", [{}] * (i + 1))[i].get("passes"))
            bars.append({"test": t.name, "bar": b.text(), "seeds": len(finished), "passed": passed})
    metrics = {}
    for t in study.tests:
        names = sorted({m for r in finished for m in r["tests"].get(t.name, {}).get("metrics", {})})
        metrics[t.name] = {m: _quartiles([r["tests"][t.name]["metrics"].get(m) for r in finished]) for m in names}
    passing = sum(r["passes"] for r in finished)
    made_with = sorted({ch["commit"] for seed in study.seeds
                        for c in _json(out / f"seed-{seed}" / "cost.json", {}).values()
                        for ch in c.get("chunks", []) if ch.get("commit")})
    return {"study": study.name, "behaviour": study.behaviour, "commit": commit(),
            "runs_made_at": made_with or None,
            "stages": [{"name": s.name, "scenario": Path(s.scenario).name if s.scenario.endswith(".toml") else s.scenario,
                        "preset": s.preset, "set": _shown_set(s.set, study.path), "generations": s.generations,
                        "init_from": s.init_from}
                       for s in study.stages],
            "tests": [{"name": t.name, "kind": t.kind, "control": t.control,
                       "params": {k: (Path(v).name if k == "scenario" else v) for k, v in t.params.items()},
                       "bars": [b.text() for b in t.bars]} for t in study.tests],
            "validation": [{"name": t.name, "kind": t.kind,
                            "params": {k: (Path(v).name if k == "scenario" else v) for k, v in t.params.items()},
                            "bars": [b.text() for b in t.bars]} for t in study.validation],
            "validation_wall_s": sum(r["validation_wall_s"] for r in seeds),
            "seeds": len(study.seeds), "finished": len(finished), "passed": passing,
            "success_rate": passing / len(study.seeds) if study.seeds else 0.0,
            "time_to_bar_s": _median_with_failures([r["time_to_bar_s"] for r in seeds]),
            "cpu_to_bar_s": _median_with_failures([r["cpu_to_bar_s"] for r in seeds]),
            "check_every": study.check_every,
            "wall_s": sum(r["wall_s"] for r in seeds), "cpu_s": sum(r["cpu_s"] for r in seeds),
            "check_wall_s": sum(r["check_wall_s"] for r in seeds),
            "bars": bars, "metrics": metrics, "per_seed": seeds}


def _fmt(v, f=".3g") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return format(v, f) if isinstance(v, (int, float)) else str(v)


def markdown(rep: dict, figures: list[str]) -> str:
    out = [f"# Study `{rep['study']}`", "", rep["behaviour"], "",
           f"Made by `animata study run {rep['study']}` (runs at "
           f"{', '.join(f'`{c}`' for c in rep['runs_made_at']) if rep.get('runs_made_at') else 'an unrecorded commit'}) "
           f"and `animata study report {rep['study']}` at commit `{rep['commit']}`. **{rep['passed']} of {rep['seeds']} seeds meet every bar** "
           f"({rep['finished']} finished). Median time to bar: {_fmt(rep['time_to_bar_s'], '.0f')} s of wall time "
           f"(checked every {rep['check_every']} generations; a seed that never meets it counts as never).", ""]
    out += ["## Stages", "", "| stage | scenario | preset | set | generations | starts from |", "|---|---|---|---|---|---|"]
    for s in rep["stages"]:
        sets = ", ".join(f"`{k}={v}`" for k, v in s["set"].items()) or "-"
        out.append(f"| {s['name']} | {s['scenario']} | {s['preset'] or '-'} | {sets} | {s['generations'] or 'recipe'} | "
                   f"{s['init_from'] or 'random'} |")
    out += ["", "## Held-out tests and bars", ""]
    for t in rep["tests"]:
        params = ", ".join(f"{k} = {v}" for k, v in t["params"].items())
        out.append(f"- **{t['name']}** ({t['kind']}; {params}); control: the same genome with the "
                   f"{'other creatures unseen' if t['control'] == 'others' else t['control'] + ' sense zeroed'}. "
                   f"Bars: {'; '.join(t['bars'])}.")
    out += ["", "| bar | seeds | passed |", "|---|---|---|"]
    for b in rep["bars"]:
        out.append(f"| {b['test']}: {b['bar']} | {b['seeds']} | {b['passed']} |")
    if rep.get("validation"):
        out += ["", "## Choice of the final genome on validation cases", "",
                "At every check of the last stage the best genome is also measured on these cases, which no test "
                "uses; the final genome is the check's that holds the most validation bars (ties: the larger "
                "summed margin, then the later check). Its cost counts as training.", ""]
        for v in rep["validation"]:
            params = ", ".join(f"{k} = {x}" for k, x in v["params"].items())
            out.append(f"- **{v['name']}** ({v['kind']}; {params}). Bars: {'; '.join(v['bars'])}.")
        out += ["", "| seed | chosen at generation | validation bars held, margin | score at each check | validation wall s |",
                "|---|---|---|---|---|"]
        for r in rep["per_seed"]:
            sc = r.get("validation_score")
            per = ", ".join(f"{c['generation']}: {c['score'][0]}" for c in r.get("validation_by_check", []))
            out.append(f"| {r['seed']} | {_fmt(r.get('selected_at'))} | "
                       f"{f'{sc[0]}, {sc[1]:.2f}' if sc else '-'} | {per or '-'} | {_fmt(r.get('validation_wall_s'), '.0f')} |")
    out += ["", "## Per seed", ""]
    for t in rep["tests"]:
        ms = sorted(rep["metrics"].get(t["name"], {}))
        out += [f"### {t['name']}", "", "| seed | fitness | " + " | ".join(ms) + " | passes |",
                "|---|---|" + "---|" * len(ms) + "---|"]
        for r in rep["per_seed"]:
            tm = r["tests"].get(t["name"], {})
            vals = " | ".join(_fmt(tm.get("metrics", {}).get(m)) for m in ms)
            out.append(f"| {r['seed']} | {_fmt(r['fitness'], '.4g')} | {vals} | "
                       f"{'yes' if tm.get('passes') else ('no' if tm else 'not run')} |")
        q = rep["metrics"].get(t["name"], {})
        out.append("| median [IQR] | | " + " | ".join(
            f"{_fmt(q[m]['median'])} [{_fmt(q[m]['q1'])}, {_fmt(q[m]['q3'])}]" for m in ms) + " | |")
        out.append("")
    out += ["## Time to bar and cost", "", "| seed | generations | wall s | CPU s | checks' wall s | time to bar s | "
            "CPU to bar s | evaluations to bar | met at |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rep["per_seed"]:
        out.append(f"| {r['seed']} | {r['generations']} | {_fmt(r['wall_s'], '.0f')} | {_fmt(r['cpu_s'], '.0f')} | "
                   f"{_fmt(r['check_wall_s'], '.0f')} | {_fmt(r['time_to_bar_s'], '.0f')} | {_fmt(r['cpu_to_bar_s'], '.0f')} | "
                   f"{_fmt(r['evaluations_to_bar'], '.0f')} | {r['bar_at'] or 'never'} |")
    out += ["", f"Success rate {rep['success_rate']:.2f}; median time to bar {_fmt(rep['time_to_bar_s'], '.0f')} s; "
            f"total training {rep['wall_s']:.0f} s wall, {rep['cpu_s']:.0f} s CPU; checks {rep['check_wall_s']:.0f} s wall.", ""]
    for f in figures:
        out += [f"![{Path(f).stem}]({Path(f).name})", ""]
    return "\n".join(out)


def figure(study, out: Path, test, path: Path) -> bool:
    """Every seed's paths on the test's held-out cases: seeing (left) and control (right)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    finals = [(s, _json(out / f"seed-{s}" / FINAL)) for s in study.seeds]
    finals = [(s, f) for s, f in finals if f and test.name in f["tests"]]
    if not finals:
        return False
    fig, axes = plt.subplots(len(finals), 2, figsize=(9, 3.2 * len(finals)), squeeze=False)
    for row, (seed, f) in enumerate(finals):
        paths = f["tests"][test.name]["paths"]
        for col, view in enumerate(("seeing", "control")):
            ax = axes[row, col]
            cases = paths[view]
            colors = plt.cm.viridis(np.linspace(0, 0.9, max(1, len(cases))))
            for i, case in enumerate(cases):
                tracks = case if test.kind != "bearings" else [case]
                for tr in tracks:
                    a = np.asarray(tr)
                    if a.size:
                        ax.plot(a[:, 0], a[:, 1], color=colors[i], lw=1.2)
                        ax.plot(a[-1, 0], a[-1, 1], "o", color=colors[i], ms=3)
            if test.kind == "bearings":
                ax.annotate("", xy=(1.0, 0), xytext=(0.0, 0), arrowprops={"arrowstyle": "->",
                            "color": "green" if paths.get("light_brightness", 1) > 0 else "red"})
            else:
                for lights in paths.get("lights", []):
                    for x, y, br in lights:
                        ax.plot(x, y, "*", color="green" if br > 0 else "red", ms=9)
                for x, y, sx, sy in paths.get("obstacles", []):
                    ax.add_patch(plt.Rectangle((x - sx, y - sy), 2 * sx, 2 * sy, color="0.6"))
            ax.set_aspect("equal", adjustable="datalim")
            ax.set_title(f"seed {seed}: {'seeing' if view == 'seeing' else 'control (' + test.control + ' zeroed)'}",
                         fontsize=10)
            ax.set_xlabel("x (m)")
            ax.set_ylabel("y (m)")
    fig.suptitle(f"{study.name} / {test.name}: centre paths on the held-out cases", fontsize=11)
    fig.tight_layout()
    import io
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=80)
    plt.close(fig)
    atomic_write(path, buf.getvalue())
    return True


def write(study, out: Path, docs: Path) -> dict:
    rep = collect(study, out)
    docs.mkdir(parents=True, exist_ok=True)
    figs = []
    for t in study.tests:
        p = docs / f"{study.name}-{t.name}.png"
        if figure(study, out, t, p):
            figs.append(str(p))
    rep["figures"] = [Path(f).name for f in figs]
    from animata.analysis.report import json_ready
    atomic_write_text(docs / f"{study.name}.json", json.dumps(json_ready(rep), indent=1))
    atomic_write_text(docs / f"{study.name}.md", markdown(rep, figs))
    return rep


def compare(studies: list, outs: list[Path]) -> tuple[list[dict], str]:
    """Studies side by side (the arms of one comparison): finished seeds, success rate, median time,
    CPU and evaluations to bar, total cost; (rows, markdown)."""
    rows = []
    for s, out in zip(studies, outs):
        rep = collect(s, out) if out.is_dir() else None
        if rep is None:
            rows.append({"study": s.name, "finished": 0, "seeds": len(s.seeds), "success_rate": None,
                         "time_to_bar_s": None, "cpu_to_bar_s": None, "evaluations_to_bar": None, "wall_s": 0.0})
            continue
        evals = _median_with_failures([r["evaluations_to_bar"] for r in rep["per_seed"]])
        rows.append({"study": s.name, "finished": rep["finished"], "seeds": rep["seeds"], "passed": rep["passed"],
                     "success_rate": rep["success_rate"], "time_to_bar_s": rep["time_to_bar_s"],
                     "cpu_to_bar_s": rep["cpu_to_bar_s"], "evaluations_to_bar": evals, "wall_s": rep["wall_s"]})
    md = ["| arm | seeds finished | passing | success rate | median time to bar s | median CPU to bar s | "
          "median evaluations to bar | training wall s |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        md.append(f"| {r['study']} | {r['finished']} of {r['seeds']} | {r.get('passed', '-')} | {_fmt(r['success_rate'], '.2f')} | "
                  f"{_fmt(r['time_to_bar_s'], '.0f')} | {_fmt(r['cpu_to_bar_s'], '.0f')} | {_fmt(r['evaluations_to_bar'], '.0f')} | "
                  f"{_fmt(r['wall_s'], '.0f')} |")
    return rows, "\n".join(md)
