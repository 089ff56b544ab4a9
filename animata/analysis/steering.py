"""Does the light steer? Compare runs side by side: each run's best, replayed with and without
its optical sensors, pattern by pattern.

    python -m animata.analysis.steering RUN [RUN ...] [--json]

For each run it prints the controller settings that differ between runs (light gain, posture,
temperature), the best fitness, and per pattern: distance gained toward the destination (BL),
the final heading error, and the same two with S_L = 0 (the blind creature). A creature steers
when its final heading error is smaller than the blind one's; it uses the light at all when the
two replays differ.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from animata.analysis.gait import analyze_trajectory
from animata.analysis.variants import replay_variant
from animata.replay import load_run
from animata.world import scenario as scenario_mod


def steering_row(run: Path) -> dict:
    cfg, best = load_run(run)
    n_pat = len(scenario_mod.load(cfg.run.scenario).patterns)
    row = {"run": str(run), "scenario": cfg.run.scenario, "light_gain": cfg.ann.light_gain,
           "posture": cfg.cpg.posture, "temperature": cfg.ann.temperature,
           "best_fitness": best["fitness"], "generation": best.get("generation"), "patterns": []}
    for p in range(n_pat):
        per = {}
        for label, blind in (("seeing", False), ("blind", True)):
            model, traj, _ = replay_variant(run, p, zero_optical=blind)
            c = analyze_trajectory(traj, model)["creatures"][0]
            per[label] = {"toward_bl": c["toward_bl"], "heading_error_final_deg": c["heading_error_final_deg"],
                          "speed_bl_s": c["speed_bl_s"]}
        row["patterns"].append({"pattern": traj.meta["pattern_name"], **per})
    return row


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
    a = ap.parse_args(argv)
    rows = [steering_row(r) for r in a.runs]
    print(json.dumps(rows, indent=1) if a.json else markdown(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
