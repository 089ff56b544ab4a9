"""A study's held-out tests, measured on one run's best genome, seeing and with a sense zeroed.

Each kind replays the genome in cases the training never used and returns figures (the names bars
test, in METRICS), per-case rows and the creature paths for the report's figure:

- bearings: the creature alone on open ground at start yaws the training never used, a light far
  ahead in one direction (animata/analysis/sensitivity.py); brightness +1 is pursuit (final heading
  error toward the light), -1 is flight (error from the direction straight away from it). The
  control zeroes the optical sensors.
- by_sight: every pattern of a held-out scenario (obstacle placements, swarm lights), against
  animata/analysis/by_sight.py's bars per pattern; the control is what that module replays.
- analyze: every pattern of a held-out scenario through the gait analysis (speed, wave, heading,
  time in water), seeing and with the control's sense zeroed.
"""
from __future__ import annotations

import math

import numpy as np

from animata.errors import UserError

METRICS = {
    "bearings": ("heading_error_deg", "heading_error_deg_control", "heading_gain_deg", "progress_bl",
                 "progress_bl_control"),
    "by_sight": ("pass_share", "final_bl", "final_bl_control", "contact_ratio"),
    "analyze": ("speed_bl_s", "speed_bl_s_control", "speed_gain_bl_s", "travelling_share", "toward_bl", "toward_bl_control",
                "heading_error_deg", "heading_error_deg_control", "heading_gain_deg", "land_share_end",
                "land_share_end_control", "wet_share_end", "wet_share_end_control"),
}
_PARAMS = {"bearings": {"yaws", "seconds", "brightness", "distance"},
           "by_sight": {"scenario", "seconds"},
           "analyze": {"scenario", "seconds"}}


def check_params(kind: str, params: dict, where: str) -> None:
    unknown = set(params) - _PARAMS[kind]
    if unknown:
        raise UserError(f"{where}: unknown key(s) {', '.join(sorted(unknown))} for kind {kind!r} "
                        f"(known: {', '.join(sorted(_PARAMS[kind]))})")
    if kind == "bearings":
        yaws = params.get("yaws")
        if not (isinstance(yaws, list) and yaws and all(isinstance(y, (int, float)) and not isinstance(y, bool)
                                                         and -360 <= y <= 360 for y in yaws)):
            raise UserError(f"{where}: 'yaws' must be a non-empty list of degrees in [-360, 360], got {yaws!r}")
        b = params.get("brightness", 1.0)
        if b not in (1, -1, 1.0, -1.0):
            raise UserError(f"{where}: 'brightness' must be 1 (pursuit) or -1 (flight), got {b!r}")
    else:
        sc = params.get("scenario")
        if not isinstance(sc, str) or not sc:
            raise UserError(f"{where}: kind {kind!r} needs 'scenario' (a held-out scenario file)")
    s = params.get("seconds", 20.0)
    if not (isinstance(s, (int, float)) and not isinstance(s, bool) and 0 < s <= 600):
        raise UserError(f"{where}: 'seconds' must be in (0, 600], got {s!r}")


def _median(xs) -> float:
    xs = [x for x in xs if x is not None and not (isinstance(x, float) and math.isnan(x))]
    return float(np.median(xs)) if xs else math.nan


def measure(test, run_dir, genome: str = "best") -> dict:
    """{"metrics": {...}, "rows": [...], "paths": {"seeing": [...], "control": [...]}, "bars": [...]}"""
    fn = {"bearings": _bearings, "by_sight": _by_sight, "analyze": _analyze}[test.kind]
    out = fn(test, run_dir, genome)
    out["bars"] = [{"bar": b.text(), "metric": b.metric, "value": out["metrics"].get(b.metric),
                    "passes": b.holds(out["metrics"].get(b.metric))} for b in test.bars]
    out["passes"] = all(b["passes"] for b in out["bars"])
    return out


def _bearings(test, run_dir, genome: str) -> dict:
    from animata.analysis.sensitivity import heading_error, simulate, toward_bl
    from animata.run.rundir import RunDir
    if test.control != "optical":
        raise UserError(f"study test {test.name}: kind 'bearings' zeroes the optical sensors only (control = 'optical')")
    run = RunDir(run_dir)
    cfg, best = run.load()
    if genome != "best":
        best = run.genome_record(genome)
    world = run.world(cfg)
    p = test.params
    yaws = [float(y) for y in p["yaws"]]
    bright = float(p.get("brightness", 1.0))
    steps = int(round(float(p.get("seconds", 20.0)) / world.dt))
    r = simulate(world, cfg, np.asarray(best["genome"], dtype=np.float64)[None], yaws, steps, blind=True,
                 brightness=bright, distance=float(p.get("distance", 100.0)))
    last = max(1, int(round(1.0 / r["dt"])))
    he = heading_error(r["root"], r["light_xy"], last)[:, 0]  # (view, yaw): error toward the light
    prog = toward_bl(r["root"], r["light_xy"], r["length_m"])[:, 0]
    if bright < 0:  # flight: the error from straight away, the progress away
        he, prog = 180.0 - he, -prog
    rows = [{"yaw_deg": y, "heading_error_deg": {"seeing": float(he[0, i]), "control": float(he[1, i])},
             "progress_bl": {"seeing": float(prog[0, i]), "control": float(prog[1, i])}} for i, y in enumerate(yaws)]
    metrics = {"heading_error_deg": _median(he[0]), "heading_error_deg_control": _median(he[1]),
               "heading_gain_deg": _median(he[1] - he[0]), "progress_bl": _median(prog[0]),
               "progress_bl_control": _median(prog[1])}
    root = r["root"][:, 0, :, :, :2]  # (view, yaw, T, 2)
    paths = {"seeing": [root[0, i, ::10].tolist() for i in range(len(yaws))],
             "control": [root[1, i, ::10].tolist() for i in range(len(yaws))],
             "lights": [list(map(float, xy)) for xy in r["light_xy"]], "light_brightness": bright,
             "unstable": bool(np.asarray(r["unstable"]).any())}
    return {"metrics": metrics, "rows": rows, "paths": paths}


def _replays(test, run_dir, genome: str, variants: dict) -> tuple[list, dict]:
    """Every pattern of the test's scenario under each variant: (per-pattern {variant: report}, paths)."""
    from animata.analysis.gait import analyze_trajectory
    from animata.analysis.variants import replay_variant
    from animata.world import scenario as scenario_mod
    from animata.analysis.gait import in_water
    from animata.run.rundir import RunDir
    sc = scenario_mod.load(test.params["scenario"])
    cfg, _ = RunDir(run_dir).load()
    steps = max(1, int(round(float(test.params.get("seconds", 20.0)) * cfg.episode.control_hz)))
    reports, paths = [], {v: [] for v in variants}
    for pat in range(len(sc.patterns)):
        per = {}
        for v, kw in variants.items():
            model, traj, world = replay_variant(run_dir, pat, test.params["scenario"], steps=steps, genome=genome, **kw)
            rep = analyze_trajectory(traj, model)
            roots, wet = [], []
            for k in range(world.n_creatures):
                bodies = np.array([i for i in range(model.nbody) if (model.body(i).name or "").startswith(f"c{k}/")])
                roots.append(traj.xpos[::10, bodies[0], :2].tolist())
                last = max(1, int(round(traj.fps)))
                wet.append(float(np.asarray(in_water(traj, bodies, k))[-last:].mean()))
            rep["wet_end"] = wet  # per creature: the share of the last second it spends in water
            per[v] = rep
            paths[v].append(roots)
        reports.append(per)
    paths["lights"] = [[list(map(float, light.pos[:2])) + [float(light.brightness)] for light in sc.all_lights(i)]
                       for i in range(len(sc.patterns))]
    paths["obstacles"] = [[float(o.pos[0]), float(o.pos[1]), float(o.size[0]), float(o.size[1])]
                          for o in getattr(sc, "obstacles", []) if getattr(o, "shape", "box") == "box"]
    return reports, paths


_CONTROL_KW = {"optical": {"zero_optical": True}, "pressure": {"zero_pressure": True},
               "others": {"blind_to_others": True}}


def _by_sight(test, run_dir, genome: str) -> dict:
    from animata.analysis import by_sight
    from animata.world import scenario as scenario_mod
    sc = scenario_mod.load(test.params["scenario"])
    kind = "swarm" if sc.n_creatures > 1 else "single"
    variants = {v: by_sight._KW[v] for v in by_sight.VARIANTS[kind]}
    reports, paths = _replays(test, run_dir, genome, variants)
    fn = by_sight.swarm_pattern if kind == "swarm" else by_sight.single_pattern
    rows = [fn(*(dict(r[v], pattern=p, pattern_name=sc.patterns[p].name) for v in by_sight.VARIANTS[kind]))
            for p, r in enumerate(reports)]
    v = by_sight.verdict(kind, rows)
    metrics = {"pass_share": v["patterns_passing"] / v["patterns"],
               "final_bl": _median(r["final_bl"]["seeing"] for r in rows),
               "final_bl_control": _median(r["final_bl"]["zero_optical"] for r in rows),
               "contact_ratio": _median(r.get("contact_ratio") for r in rows) if kind == "swarm" else math.nan}
    paths = {"seeing": paths["seeing"], "control": paths["zero_optical"], "lights": paths["lights"],
             "obstacles": paths["obstacles"]}
    return {"metrics": metrics, "rows": rows, "paths": paths, "verdict": v}


def _analyze(test, run_dir, genome: str) -> dict:
    reports, paths = _replays(test, run_dir, genome, {"seeing": {}, "control": _CONTROL_KW[test.control]})
    rows = []
    for p, per in enumerate(reports):
        row = {"pattern": p, "pattern_name": per["seeing"].get("pattern_name")}
        for v, rep in per.items():
            c = rep["creatures"][0]
            wet = rep["wet_end"][0]
            row[v] = {"speed_bl_s": c.get("speed_bl_s"), "wave": c.get("body_wave", {}).get("wave"),
                      "toward_bl": c.get("toward_bl"), "heading_error_deg": c.get("heading_error_final_deg"),
                      "submerged_fraction_end": wet}
        rows.append(row)

    def col(v, k):
        return [r[v][k] for r in rows]

    def share(v, pred):
        vals = [r[v]["submerged_fraction_end"] for r in rows]
        ok = [x for x in vals if x is not None and not (isinstance(x, float) and math.isnan(x))]
        return float(np.mean([pred(x) for x in ok])) if ok else math.nan
    he_s, he_c = col("seeing", "heading_error_deg"), col("control", "heading_error_deg")
    metrics = {"speed_bl_s": _median(col("seeing", "speed_bl_s")),
               "speed_bl_s_control": _median(col("control", "speed_bl_s")),
               "speed_gain_bl_s": _median([s - c for s, c in zip(col("seeing", "speed_bl_s"), col("control", "speed_bl_s"))
                                           if s is not None and c is not None]),
               "travelling_share": float(np.mean([w == "travelling head-to-tail" for w in col("seeing", "wave")])),
               "toward_bl": _median(col("seeing", "toward_bl")), "toward_bl_control": _median(col("control", "toward_bl")),
               "heading_error_deg": _median(he_s), "heading_error_deg_control": _median(he_c),
               "heading_gain_deg": _median([c - s for s, c in zip(he_s, he_c) if s is not None and c is not None]),
               "land_share_end": share("seeing", lambda x: x < 0.5), "land_share_end_control": share("control", lambda x: x < 0.5),
               "wet_share_end": share("seeing", lambda x: x >= 0.5), "wet_share_end_control": share("control", lambda x: x >= 0.5)}
    return {"metrics": metrics, "rows": rows, "paths": {"seeing": paths["seeing"], "control": paths["control"],
                                                         "lights": paths["lights"], "obstacles": paths["obstacles"]}}
