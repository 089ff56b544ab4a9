"""`make gpu-check`: what a machine with an NVIDIA GPU can show in one sitting (8 minutes on one H100).

    python scripts/gpu_check.py [--device cuda:0] [--tiny] [--out DIR]

1. the Warp bench at the paper's generation size and scaled to 1,000 and 5,000 individuals;
2. the agreement of the Warp engine with the C engine on every built-in scenario;
3. one study's time to bar on the device (the ground study's first seed, Warp engine).

Every figure comes from the project's own commands (`animata bench --engine warp --json`,
`animata study run/report`), run as subprocesses; the script prints one JSON summary at the end and
writes it to DIR/gpu-check.json. --tiny shrinks every size so that the same script runs on Warp's
CPU device in a test (tests/evaluate/test_gpu_check.py).
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

ANIMATA = [sys.executable, "-m", "animata"]

def _scenarios() -> list[str]:
    """Every built-in scenario, as `animata scenarios` lists them."""
    from animata.world.scenario import builtin_names
    return list(builtin_names())


TINY_STUDY = """
name = "gpu-tiny"
behaviour = "the ground study's pursuit test at a tiny size, on the Warp engine"
seeds = [0]
check_every = 1
[[stages]]
name = "walk"
scenario = "ground"
set = {{ "ga.population" = {pop}, "episode.steps" = {steps} }}
generations = {gens}
[[tests]]
name = "pursuit"
kind = "bearings"
control = "optical"
yaws = [60.0, -60.0, 120.0, -120.0, 160.0, -160.0]
seconds = {secs}
bars = [{{ metric = "heading_error_deg", max = 30.0 }}, {{ metric = "heading_gain_deg", min = 30.0 }}]
"""


def _run(cmd: list[str], timeout: float) -> tuple[int, str, float]:
    t0 = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    if r.returncode != 0:
        print(r.stderr[-2000:], file=sys.stderr)
    return r.returncode, r.stdout, time.perf_counter() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cuda:0")
    ap.add_argument("--tiny", action="store_true", help="tiny sizes (a test on Warp's CPU device)")
    ap.add_argument("--out", default="runs/gpu-check")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    tiny = args.tiny
    summary: dict = {"device": args.device, "tiny": tiny}
    # 1. the bench: one paper generation's size and the scaling
    pop, steps, scaling, sc_steps = (4, 20, "8,16", 10) if tiny else (200, 3000, "1000,5000", 300)
    rc, text, secs = _run([*ANIMATA, "bench", "--engine", "warp", "--device", args.device, "--population", str(pop),
                           "--steps", str(steps), "--repeat", "1", "--scaling", scaling, "--scaling-steps", str(sc_steps),
                           "--json"], timeout=3600)
    summary["bench"] = {"rc": rc, "wall_s": secs, "result": json.loads(text) if rc == 0 else None}
    # 2. agreement on every built-in scenario
    agree = {}
    for sc in _scenarios():
        rc, text, secs = _run([*ANIMATA, "bench", "--engine", "warp", "--device", args.device, "--scenario", sc,
                               "--population", "2" if tiny else "16", "--steps", "10" if tiny else "300", "--repeat", "1",
                               "--scaling", "2" if tiny else "16", "--scaling-steps", "5", "--json"], timeout=1800)
        res = json.loads(text) if rc == 0 else {}
        agree[sc] = {"rc": rc, "wall_s": secs, "agreement": res.get("agreement")}
    summary["agreement"] = agree
    # 3. one study's time to bar on the device
    study = out / "gpu-study.toml"
    study.write_text(TINY_STUDY.format(pop=4, steps=30, gens=1, secs=1.0) if tiny
                     else TINY_STUDY.format(pop=200, steps=600, gens=30, secs=20.0).replace("gpu-tiny", "gpu-ground"))
    runs = out / "study"
    rc, _, secs = _run([*ANIMATA, "study", "run", str(study), "--out", str(runs), "--engine", "warp",
                        "--device", args.device], timeout=3600)
    rep = {}
    if rc == 0:
        rc2, text, _ = _run([*ANIMATA, "study", "report", str(study), "--out", str(runs), "--docs", str(out), "--json"],
                            timeout=600)
        rep = json.loads(text) if rc2 == 0 else {}
    summary["study"] = {"rc": rc, "wall_s": secs, "time_to_bar_s": rep.get("time_to_bar_s"),
                        "success_rate": rep.get("success_rate")}
    (out / "gpu-check.json").write_text(json.dumps(summary, indent=1))
    print(json.dumps(summary))
    ok = summary["bench"]["rc"] == 0 and all(a["rc"] == 0 for a in agree.values()) and summary["study"]["rc"] == 0
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
