"""`animata bench`: evaluator speed next to the physics limit and the naive way, side by side."""
from __future__ import annotations

import json
import sys

from animata.errors import UserError


def _positive_ints(values: list[str], option: str) -> list[int]:
    """['1', '2,4'] -> [1, 2, 4]; anything else refused in one line naming the option."""
    out = []
    for v in values:
        for part in str(v).split(","):
            if part.strip():
                try:
                    n = int(part)
                except ValueError:
                    raise UserError(f"{option} takes positive integers, got {part!r}") from None
                if n < 1:
                    raise UserError(f"{option} takes positive integers, got {n}")
                out.append(n)
    return out


def add_parser(sub) -> None:
    p = sub.add_parser("bench", help="measure evaluation speed: raw physics, closed loop, naive loop, threads")
    p.add_argument("--scenario", default="ground", help="scenario name or .toml file (default: ground)")
    p.add_argument("--population", type=int, default=50, help="individuals (x the scenario's patterns)")
    p.add_argument("--steps", type=int, default=200, help="control steps per episode (1/60 s each)")
    p.add_argument("--threads", nargs="+", default=None, metavar="N",
                   help="physics thread counts to compare, e.g. --threads 1 2 (default: 1 and all cores)")
    p.add_argument("--repeat", type=int, default=2, help="interleaved repetitions; the best is kept")
    p.add_argument("--naive-sims", type=int, default=None, help="simulations the naive reference runs")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="any config key, as for evolve (e.g. --set episode.substeps=2); repeatable")
    p.add_argument("--generations", type=int, default=None, metavar="G",
                   help="also estimate the wall time of G generations of --population at this rate")
    p.add_argument("--episode-steps", type=int, default=None, metavar="S",
                   help="with --generations: control steps per episode of that run (default: --steps)")
    p.add_argument("--engine", choices=["local", "warp"], default="local",
                   help="local: MuJoCo's C engine (default); warp: the MuJoCo Warp engine, beside the C engine")
    p.add_argument("--device", default="", help="with --engine warp: cuda:0, cuda:N or cpu (default: a GPU if any)")
    p.add_argument("--scaling", default="200,1000,5000", metavar="N,N,...",
                   help="with --engine warp: populations whose worlds/s are measured (default 200,1000,5000)")
    p.add_argument("--scaling-steps", type=int, default=20, help="with --engine warp: steps per scaling run")
    p.add_argument("--json", action="store_true", help="print the figures as JSON")
    p.set_defaults(func=run)


def run(args) -> int:
    from animata.world import scenario as scenario_mod
    scenario_mod.load(args.scenario)  # unknown scenario: one line, exit 2
    for name in ("population", "steps", "repeat"):
        if getattr(args, name) < 1:
            raise UserError(f"--{name} must be >= 1")
    for name in ("generations", "episode_steps"):
        if getattr(args, name) is not None and getattr(args, name) < 1:
            raise UserError(f"--{name.replace('_', '-')} must be >= 1")
    if args.episode_steps is not None and args.generations is None:
        raise UserError("--episode-steps needs --generations")
    if args.population < 2:
        raise UserError("--population must be >= 2")
    threads = _positive_ints(args.threads, "--threads") if args.threads else None
    from animata.cli.evolve import parse_set
    overrides = parse_set(args.set)
    from animata.evaluate.bench import bench_config, format_text, run_bench
    bench_config(args.scenario, args.population, args.steps, args.seed, overrides)  # bad key: one line
    if args.engine == "warp":
        return _run_warp(args, overrides)
    res = run_bench(args.scenario, args.population, args.steps, threads, args.repeat, args.naive_sims,
                    args.seed, log=None if args.json else (lambda s: print(s, file=sys.stderr)),
                    overrides=overrides, generations=args.generations, episode_steps=args.episode_steps)
    print(json.dumps(res, indent=2) if args.json else format_text(res))
    return 0


def _run_warp(args, overrides: dict) -> int:
    from animata import config
    from animata.evaluate import warp
    warp.require()
    if args.scaling_steps < 1:
        raise UserError("--scaling-steps must be >= 1")
    pops = _positive_ints([args.scaling], "--scaling")
    config.validate(config.build("paper", overrides={"run": {"engine": "warp", "device": args.device}}))
    from animata.evaluate.warp.bench import format_text, run_warp_bench
    res = run_warp_bench(args.scenario, args.population, args.steps, args.device, args.repeat, pops,
                         args.scaling_steps, args.naive_sims, args.seed,
                         log=None if args.json else (lambda s: print(s, file=sys.stderr)), overrides=overrides,
                         generations=args.generations, episode_steps=args.episode_steps)
    print(json.dumps(res, indent=2) if args.json else format_text(res))
    return 0
