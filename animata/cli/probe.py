"""`animata probe SCENARIO`: are a controller's eyes connected, before any evolution?

Random genomes (the first of a GA's generation 0 at the seed) of the configured controller, each
started with the light 45 deg to its right (A) and to its left (B), seeing and blind: the ANN
output change between A and B, the torque change it causes, and the seeing-minus-blind heading
difference after 5 s (animata.analysis.sensitivity). `animata analyze DIR --sensitivity` gives
the same for an evolved run.
"""
from __future__ import annotations

import json

import numpy as np


def add_parser(sub) -> None:
    p = sub.add_parser("probe", help="how much the light changes what random controllers do (seeing vs blind)")
    p.add_argument("scenario", help="scenario name or .toml file")
    p.add_argument("--preset", default="quick", help="config preset (default quick; literal = the literal controller)")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="any config key, VALUE in TOML syntax; repeatable")
    p.add_argument("--genomes", type=int, default=16, help="random genomes (default 16)")
    p.add_argument("--seconds", type=float, default=5.0, help="episode length (default 5 s)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=run)


def run(args) -> int:
    from animata import config
    from animata.analysis.sensitivity import probe
    from animata.analysis.report import json_ready
    from animata.cli.evolve import parse_set
    from animata.cli.sensitivity import _line
    from animata.errors import UserError
    from animata.control.controller import layout_for
    from animata.world.load import load_world
    from animata.world import scenario as scenario_mod
    if not 1 <= args.genomes <= 1000:
        raise UserError(f"--genomes must be in [1, 1000], got {args.genomes}")
    if not 0.5 <= args.seconds <= 600:
        raise UserError(f"--seconds must be in [0.5, 600], got {args.seconds}")
    overrides = parse_set(args.set)
    overrides.setdefault("run", {}).update({"scenario": args.scenario, "seed": args.seed})
    cfg = config.build(args.preset, overrides=overrides,
                       scenario_defaults=scenario_mod.load(args.scenario).config)
    world = load_world(cfg)
    r = cfg.ga.init_range
    genomes = np.random.default_rng(cfg.run.seed).uniform(-r, r, size=(args.genomes, layout_for(world, cfg).n_genes))
    out = probe(world, cfg, genomes, int(round(args.seconds / world.dt)))
    if args.json:
        print(json.dumps(json_ready(out), indent=2))
    else:
        print(f"{args.scenario}, preset {args.preset} {' '.join(args.set)}")
        print(_line(f"random ({args.genomes})", out))
        he = out["final_heading_error_deg_median"]
        print(f"  final heading error median: seeing {he['seeing']:.0f} deg, blind {he['blind']:.0f} deg")
    return 0
