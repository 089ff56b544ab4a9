"""`animata analyze DIR --sensitivity`: does the light reach the body? (animata.analysis.sensitivity)"""
from __future__ import annotations

import json
from pathlib import Path


def _line(name: str, d: dict) -> str:
    return (f"  {name:<7} ANN output change A vs B {d['ann_output_change_median']:.4f} (ripple "
            f"{d['ann_output_ripple_median']:.4f}); torque mean change {d['torque_mean_change_median']:.3f}, "
            f"amplitude {100 * d['torque_amplitude_change_median']:.1f}%, phase {d['torque_phase_change_deg_median']:.0f} deg; "
            f"seeing - blind heading after {d['seconds']:g} s: median {d['seeing_minus_blind_heading_deg_median']:.1f} deg")


def run_sensitivity(args) -> int:
    from animata.analysis.report import json_ready
    from animata.analysis.sensitivity import run_report
    r = run_report(Path(args.run_dir))
    if args.json:
        print(json.dumps(json_ready(r), indent=2))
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
