"""`animata analyze DIR --sensitivity`: does the light reach the body? (animata.analysis.sensitivity)"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from animata.analysis.sensitivity import HELD_OUT_S, HELD_OUT_YAWS, PROBE_STEPS, RANDOM_GENOMES


def sensitivity_report(run_dir: Path) -> dict:
    from animata.analysis import sensitivity as sens
    from animata.evaluate.episode import layout_for
    from animata.replay import load_run
    from animata.run import world_for
    cfg, best = load_run(run_dir)
    world = world_for(cfg, run_dir)
    genome = np.asarray(best["genome"], dtype=np.float64)
    layout = layout_for(world, cfg)
    rng = np.random.default_rng(cfg.run.seed)
    r = cfg.ga.init_range
    random = rng.uniform(-r, r, size=(RANDOM_GENOMES, layout.n_genes))
    steps = int(round(HELD_OUT_S * world.dt ** -1))
    held = sens.held_out(world, cfg, genome, HELD_OUT_YAWS, steps)
    he = np.array([[h["heading_error_final_deg"]["seeing"], h["heading_error_final_deg"]["blind"]] for h in held])
    return {"run_dir": str(run_dir), "scenario": cfg.run.scenario, "generation": best.get("generation"),
            "best": sens.probe(world, cfg, genome[None], PROBE_STEPS),
            "random": sens.probe(world, cfg, random, PROBE_STEPS),
            "held_out": {"seconds": HELD_OUT_S, "yaws": held,
                         "heading_error_final_deg_median": {"seeing": float(np.median(he[:, 0])),
                                                            "blind": float(np.median(he[:, 1]))}}}


def _line(name: str, d: dict) -> str:
    return (f"  {name:<7} ANN output change A vs B {d['ann_output_change_median']:.4f} (ripple "
            f"{d['ann_output_ripple_median']:.4f}); torque mean change {d['torque_mean_change_median']:.3f}, "
            f"amplitude {100 * d['torque_amplitude_change_median']:.1f}%, phase {d['torque_phase_change_deg_median']:.0f} deg; "
            f"seeing - blind heading after {d['seconds']:g} s: median {d['seeing_minus_blind_heading_deg_median']:.1f} deg")


def run_sensitivity(args) -> int:
    from animata.cli.analyze import _clean
    r = sensitivity_report(Path(args.run_dir))
    if args.json:
        print(json.dumps(_clean(r), indent=2))
        return 0
    print(f"{r['run_dir']}: scenario {r['scenario']}, generation {r['generation']}")
    print(_line("best", r["best"]))
    print(_line(f"random ({r['random']['genomes']})", r["random"]))
    h = r["held_out"]
    print(f"  start bearings never trained on, {h['seconds']:g} s: final heading error (deg) seeing / blind")
    for y in h["yaws"]:
        e, t = y["heading_error_final_deg"], y["toward_bl"]
        print(f"    yaw {y['yaw_deg']:+5.0f}: {e['seeing']:5.0f} / {e['blind']:5.0f}"
              f"   toward light {t['seeing']:+.2f} / {t['blind']:+.2f} BL")
    m = h["heading_error_final_deg_median"]
    print(f"    median: {m['seeing']:.0f} / {m['blind']:.0f}")
    return 0
