"""`animata compare SCENARIO`: race the optimizers on the same scenario, seeds and evaluation budget."""
from __future__ import annotations

import sys
from pathlib import Path


def add_parser(sub) -> None:
    p = sub.add_parser("compare", help="run each optimizer on the same seeds and budget; plot and tabulate",
                       description="Run every optimizer for every seed (same population and generations, "
                                   "so the same number of evaluations) in DIR/<optimizer>-seed<k>/, then write "
                                   "DIR/compare.png, compare.csv and compare.json. The default threshold is half "
                                   "the median final best over all runs (docs/optimizers.md).")
    p.add_argument("scenario", help="scenario name (see 'animata scenarios') or a scenario .toml file")
    p.add_argument("--optimizers", default="ga,cmaes", help="comma-separated (default ga,cmaes)")
    p.add_argument("--seeds", default="0,1,2", help="comma-separated seeds (default 0,1,2)")
    p.add_argument("--preset", default="quick", help="config preset (default quick)")
    p.add_argument("--config", metavar="TOML", help="config file applied after the preset")
    p.add_argument("--population", type=int, help="genomes per generation, for every optimizer")
    p.add_argument("--generations", type=int)
    p.add_argument("--steps", type=int, help="control steps per episode (1/60 s each)")
    p.add_argument("--threshold", type=float, help="fitness to reach (default: half the median final best)")
    p.add_argument("--workers", type=int, help="physics threads (default: all cores)")
    p.add_argument("--out", metavar="DIR", help="output directory (default runs/compare-SCENARIO)")
    p.add_argument("--force", action="store_true", help="overwrite runs and results already in DIR")
    p.add_argument("--resume-runs", action="store_true",
                   help="reuse finished runs in DIR (same configuration) and resume unfinished ones")
    p.add_argument("--analyze", action="store_true",
                   help="also replay each run's best and report its progress toward the light (body lengths)")
    p.add_argument("--json", action="store_true", help="print the comparison as JSON instead of a table")
    p.add_argument("--no-progress", action="store_true", help="no live progress line on a terminal")
    p.set_defaults(func=run)


def run(args) -> int:
    from animata.analysis.compare import json_text, parse_list, run_compare, table_text
    from animata.progress import mode
    optimizers = parse_list(args.optimizers, "optimizers")
    seeds = parse_list(args.seeds, "seeds", int)
    out = Path(args.out or f"runs/compare-{Path(args.scenario).stem}")
    comp, interrupted = run_compare(args.scenario, out, optimizers, seeds, args.preset, args.config,
                                    args.population, args.generations, args.steps, args.workers,
                                    args.threshold, args.force, args.resume_runs, args.analyze,
                                    log=lambda s: print(s, file=sys.stderr, flush=True),
                                    progress=mode(not args.no_progress) == "bar")
    if interrupted:
        import signal
        print(f"comparison interrupted; continue it with --resume-runs --out {out}", file=sys.stderr)
        return 128 + int(getattr(signal, interrupted, signal.SIGINT))
    print(json_text(comp) if args.json else table_text(comp))
    if not args.json:
        print(f"-> {out / 'compare.png'}, {out / 'compare.csv'}, {out / 'compare.json'}")
    return 0
