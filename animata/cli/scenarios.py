"""`animata scenarios`: the built-in worlds."""
from __future__ import annotations

import json


def add_parser(sub) -> None:
    p = sub.add_parser("scenarios", help="list the built-in scenarios")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)


def run(args) -> int:
    from animata.world import scenario
    rows = []
    for name in scenario.builtin_names():
        sc = scenario.load(name)
        rows.append({"name": name, "description": sc.description, "patterns": len(sc.patterns),
                     "creatures": sc.n_creatures, "water": sc.has_water, "obstacles": len(sc.obstacles)})
    if args.json:
        print(json.dumps(rows, indent=2))
    else:
        width = max((len(r["name"]) for r in rows), default=0)
        for r in rows:
            print(f"{r['name']:<{width}} {r['description']}")
    return 0
