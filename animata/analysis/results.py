"""Regenerate the numbers and figures of docs/results.md from the run directories.

    python -m animata.analysis.results [--runs runs] [--img docs/img] [--out runs/results.json]

Expects runs/{ground,water,obstacle,swarm,shore} from `animata evolve NAME --out runs/NAME`;
missing runs are skipped. Every number is a replay of a run's best genome (animata analyze).
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from animata.analysis.figures import paths_figure, spine_figure
from animata.analysis.gait import analyze_trajectory
from animata.analysis.variants import replay_variant
from animata.analysis.report import json_ready
from animata.run.rundir import RunDir
from animata.storage import atomic_write_text
from animata.world import scenario as scenario_mod


def _one(run, pattern, **kw):
    model, traj, _ = replay_variant(run, pattern, **kw)
    r = analyze_trajectory(traj, model)
    r["variant"] = {k: v for k, v in kw.items() if v}
    return model, traj, r


def _summary(r: dict) -> dict:
    c = r["creatures"]
    keys = ("gait", "speed_bl_s", "toward_m", "toward_bl", "final_distance_m", "min_distance_m", "within_1bl_last_half",
            "heading_error_mean_deg", "heading_error_final_deg", "mean_duty_factor", "touchdowns_hz",
            "stride_bl_per_cycle", "submerged_fraction", "cost_of_transport", "obstacle_contact_events",
            "obstacle_contact_frames", "creature_contact_events", "creature_contact_frames")
    out = {"pattern": r["pattern_name"], "pattern_fitness": r["pattern_fitness"]}
    out.update({k: c[0].get(k) for k in keys})
    w = c[0]["body_wave"]
    out.update({"frequency_hz": w.get("frequency_hz"), "wave": w.get("wave"),
                "waves_per_body_length": w.get("waves_per_body_length"),
                "mean_phase_lag_deg": w.get("mean_phase_lag_deg"), "collinearity": w.get("collinearity")})
    if "swarm" in r:
        out["swarm"] = r["swarm"]
    if "media" in c[0]:
        out["media"] = {m: ({k: g.get(k) for k in ("fraction_of_time", "gait", "speed_bl_s", "mean_duty_factor",
                                                    "touchdowns_hz")}
                            | ({"frequency_hz": g["body_wave"]["frequency_hz"], "wave": g["body_wave"]["wave"],
                                "waves_per_body_length": g["body_wave"]["waves_per_body_length"]}
                               if g.get("analysed") else {"analysed": False}))
                        for m, g in c[0]["media"].items()}
    return out


def _fmt(v, f=".2f"):
    if v is None:
        return "n/a"
    if isinstance(v, float):
        return format(v, f)
    return str(v)


_COLS = [("pattern", "pattern", "s"), ("gait", "gait", "s"), ("speed_bl_s", "speed BL/s", ".3f"),
         ("toward_bl", "toward dest. BL", ".2f"), ("heading_error_mean_deg", "heading err. mean deg", ".0f"),
         ("heading_error_final_deg", "final deg", ".0f"), ("frequency_hz", "freq Hz", ".2f"),
         ("wave", "wave", "s"), ("collinearity", "collin.", ".2f"), ("waves_per_body_length", "waves/BL", ".2f"),
         ("mean_duty_factor", "duty", ".2f"), ("touchdowns_hz", "steps/s/foot", ".2f"),
         ("stride_bl_per_cycle", "stride BL/cycle", ".3f"), ("cost_of_transport", "CoT", ".2f"),
         ("obstacle_contact_events", "obst. events", "s"), ("creature_contact_events", "creature events", "s")]


def table(rows: list[dict], cols=_COLS) -> str:
    head = "| " + " | ".join(c[1] for c in cols) + " |"
    sep = "|" + "---|" * len(cols)
    body = ["| " + " | ".join(_fmt(r.get(k), f if f != "s" else "") for k, _, f in cols) + " |" for r in rows]
    return "\n".join([head, sep] + body)


def markdown(res: dict) -> str:
    out = []
    for name in ("ground", "water", "obstacle", "swarm", "shore"):
        if name in res:
            out += [f"### {name}", "", table(res[name]["summary"]), ""]
            for s in res[name]["summary"]:
                if s.get("media") and name == "shore":
                    for m, g in s["media"].items():
                        out.append(f"- pattern {s['pattern']}, {m}: " + ", ".join(f"{k} {_fmt(v, '.3g')}" for k, v in g.items()))
            out.append("")
    for key in [k for k in res if k.startswith("obstacle_vs_ground")]:
        out += [f"### {key}", ""]
        rows = []
        for c in res[key]:
            for who in ("obstacle_trained", "ground_trained"):
                r = dict(c[who])
                r["pattern"] = f"{r['pattern']} {who.replace('_', '-')}"
                rows.append(r)
        cols = [("pattern", "pattern / genome", "s"), ("final_distance_m", "final dist. m", ".2f"),
                ("min_distance_m", "min dist. m", ".2f"), ("within_1bl_last_half", "2nd half within 1 BL", ".2f"),
                ("toward_bl", "toward BL", ".2f"),
                ("obstacle_contact_events", "obstacle events", "s"), ("obstacle_contact_frames", "obstacle frames", "s"),
                ("heading_error_mean_deg", "heading err. deg", ".0f"), ("gait", "gait", "s")]
        out += [table(rows, cols), ""]
    for key in [k for k in res if k.startswith("swarm_variants")]:
        out += [f"### {key}", ""]
        rows = []
        for c in res[key]:
            for label, r in c.items():
                sw = r["swarm"]
                rows.append({"pattern": f"{r['pattern']} {label}", "ev": sw["creature_contact_events_total"],
                             "fr": sw["creature_contact_frames_total"], "tw": sw["mean_toward_bl"],
                             "sp": sw["mean_speed_bl_s"], "g": ", ".join(sw["gaits"])})
        cols = [("pattern", "pattern / variant", "s"), ("ev", "creature contact events", "s"),
                ("fr", "creature contact frames", "s"), ("tw", "mean toward BL", ".2f"), ("sp", "mean speed BL/s", ".3f"),
                ("g", "gaits", "s")]
        out += [table(rows, cols), ""]
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", default="runs")
    ap.add_argument("--img", default="docs/img")
    ap.add_argument("--out", default="runs/results.json")
    ap.add_argument("--long-steps", type=int, default=3000, help="episode length of the second comparison")
    a = ap.parse_args(argv)
    runs, img = Path(a.runs), Path(a.img)
    res: dict = {}
    t0 = time.time()
    have = {n: runs / n for n in ("ground", "water", "obstacle", "swarm", "shore") if RunDir(runs / n).is_run()}
    for name, run in have.items():
        n_pat = len(scenario_mod.load(name).patterns)
        res[name] = {"full": [], "summary": []}
        replays = []
        for p in range(n_pat):
            model, traj, r = _one(run, p)
            res[name]["full"].append(r)
            res[name]["summary"].append(_summary(r))
            replays.append((f"pattern {r['pattern_name']}", model, traj))
            if name == "shore":
                paths_figure([(f"pattern {r['pattern_name']}", model, traj)], img / f"shore_{r['pattern_name']}_path.png",
                             f"shore, pattern {r['pattern_name']}: head path (gen {r['generation']})")
        _, model, traj = replays[0]
        if name != "shore":
            paths_figure(replays, img / f"{name}_paths.png", f"{name}: head paths of the best genome, every start pattern")
        spine_figure(traj, img / f"{name}_spine.png", f"{name}, pattern {traj.meta['pattern_name']}: lateral spine "
                     "angles, head (top) to tail")
    # the comparisons, at the run's episode length and at the paper's 3000 steps (50 s)
    for steps in (None, a.long_steps):
        tag = "" if steps is None else f"_{steps}"
        if "obstacle" in have and "ground" in have:
            cmp = []
            for p in range(len(scenario_mod.load("obstacle").patterns)):
                m1, t1, r1 = _one(have["obstacle"], p, steps=steps)
                m2, t2, r2 = _one(have["ground"], p, scenario="obstacle", steps=steps)
                cmp.append({"obstacle_trained": _summary(r1), "ground_trained": _summary(r2)})
                if p == 0:
                    paths_figure([("obstacle-trained", m1, t1), ("ground-trained", m2, t2)],
                                 img / f"obstacle_vs_ground{tag}.png",
                                 f"obstacle world, pattern A, {t1.time[-1]:.0f} s: obstacle- vs ground-trained")
            res[f"obstacle_vs_ground{tag}"] = cmp
        if "swarm" in have:
            cmp = []
            for p in range(len(scenario_mod.load("swarm").patterns)):
                rows = {}
                for label, kw in (("normal", {}), ("zero_optical", {"zero_optical": True}),
                                  ("blind_to_others", {"blind_to_others": True})):
                    m, t, r = _one(have["swarm"], p, steps=steps, **kw)
                    rows[label] = _summary(r)
                    if p == 0:
                        paths_figure([(label.replace("_", " "), m, t)], img / f"swarm_{label}{tag}.png",
                                     f"swarm, pattern A, {t.time[-1]:.0f} s, {label.replace('_', ' ')}")
                cmp.append(rows)
            res[f"swarm_variants{tag}"] = cmp
    res["seconds"] = time.time() - t0
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(Path(a.out), json.dumps(json_ready(res), indent=1))
    atomic_write_text(Path(a.out).with_suffix(".md"), markdown(json_ready(res)))
    print(json.dumps(json_ready({k: (v["summary"] if isinstance(v, dict) and "summary" in v else v)
                             for k, v in res.items()}), indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
