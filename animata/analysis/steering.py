"""Does the light steer? Compare runs side by side: each run's best, replayed with and without
its optical sensors, pattern by pattern.

    python -m animata.analysis.steering RUN [RUN ...] [--json] [--held-out]

For each run it prints the controller settings that differ between runs (light gain, posture,
temperature), the best fitness, and per pattern: distance gained toward the destination (BL),
the final heading error, and the same two with S_L = 0 (the blind creature). A creature steers
when its final heading error is smaller than the blind one's; it uses the light at all when the
two replays differ. --held-out adds the best genome at start bearings the training never used
(animata.analysis.sensitivity.held_out: yaw +-90 and +-135 deg, 20 s), seeing and blind.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from animata.analysis.gait import analyze_trajectory
from animata.analysis.variants import replay_variant
from animata.control.ann import TEMPERATURE
from animata.run.rundir import RunDir
from animata.world import scenario as scenario_mod


def held_out_row(run: Path) -> dict:
    import numpy as np
    from animata.analysis.sensitivity import HELD_OUT_S, HELD_OUT_YAWS, held_out
    rd = RunDir(run)
    cfg, best = rd.load()
    world = rd.world(cfg)
    rows = held_out(world, cfg, np.asarray(best["genome"], dtype=np.float64), HELD_OUT_YAWS,
                    int(round(HELD_OUT_S / world.dt)))
    he = np.array([[r["heading_error_final_deg"]["seeing"], r["heading_error_final_deg"]["blind"]] for r in rows])
    return {"yaws": rows, "median_seeing": float(np.median(he[:, 0])), "median_blind": float(np.median(he[:, 1])),
            "median_gain": float(np.median(he[:, 1] - he[:, 0]))}


def steering_row(run: Path) -> dict:
    cfg, best = RunDir(run).load()
    n_pat = len(scenario_mod.load(cfg.run.scenario).patterns)
    row = {"run": str(run), "scenario": cfg.run.scenario, "light_gain": cfg.ann.light_gain,
           "posture": cfg.cpg.posture, "temperature": TEMPERATURE,
           "best_fitness": best["fitness"], "generation": best.get("generation"), "patterns": []}
    for p in range(n_pat):
        per = {}
        for label, blind in (("seeing", False), ("blind", True)):
            model, traj, _ = replay_variant(run, p, zero_optical=blind)
            c = analyze_trajectory(traj, model)["creatures"][0]
            per[label] = {"toward_bl": c["toward_bl"], "heading_error_final_deg": c["heading_error_final_deg"],
                          "speed_bl_s": c["speed_bl_s"], "gait": c.get("gait"),
                          "wave": c.get("body_wave", {}).get("wave"),
                          "waves_per_body_length": c.get("body_wave", {}).get("waves_per_body_length")}
        row["patterns"].append({"pattern": traj.meta["pattern_name"], **per})
    return row


def held_out_markdown(rows: list[dict]) -> str:
    yaws = [y["yaw_deg"] for y in rows[0]["held_out"]["yaws"]]
    head = ("| run | " + " | ".join(f"yaw {y:+.0f}: err. deg (blind)" for y in yaws)
            + " | median err. (blind) | median gain over blind |")
    lines = [head, "|" + "---|" * (len(yaws) + 3)]
    for r in rows:
        h = r["held_out"]
        cells = [Path(r["run"]).name] + [f"{y['heading_error_final_deg']['seeing']:.0f} ({y['heading_error_final_deg']['blind']:.0f})"
                                          for y in h["yaws"]]
        cells += [f"{h['median_seeing']:.0f} ({h['median_blind']:.0f})", f"{h['median_gain']:+.0f}"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def markdown(rows: list[dict]) -> str:
    names = [p["pattern"] for p in rows[0]["patterns"]]
    head = ("| run | light gain | posture | T | best fitness | "
            + " | ".join(f"{n}: toward BL (blind) | {n}: final err. deg (blind)" for n in names) + " |")
    lines = [head, "|" + "---|" * (5 + 2 * len(names))]
    for r in rows:
        cells = [Path(r["run"]).name, f"{r['light_gain']:g}", f"{r['posture']:g}", f"{r['temperature']:g}",
                 f"{r['best_fitness']:,.0f}"]
        for p in r["patterns"]:
            s, b = p["seeing"], p["blind"]
            cells += [f"{s['toward_bl']:+.2f} ({b['toward_bl']:+.2f})",
                      f"{s['heading_error_final_deg']:.0f} ({b['heading_error_final_deg']:.0f})"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--held-out", action="store_true", help="also replay at start bearings never trained on")
    a = ap.parse_args(argv)
    rows = [steering_row(r) for r in a.runs]
    if a.held_out:
        for run, row in zip(a.runs, rows):
            row["held_out"] = held_out_row(run)
    if a.json:
        print(json.dumps(rows, indent=1))
    else:
        print(markdown(rows))
        if a.held_out:
            print()
            print(held_out_markdown(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
