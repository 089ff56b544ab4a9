"""`animata model`: what a creature is made of."""
from __future__ import annotations

import json


def add_parser(sub) -> None:
    p = sub.add_parser("model", help="describe a creature (built-in salamander or an MJCF file)")
    p.add_argument("--creature", metavar="PATH", default=None, help="MJCF creature file (default: salamander)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.add_argument("--xml", action="store_true", help="print the creature's MJCF")
    p.set_defaults(func=run)


def run(args) -> int:
    from animata.creature.loader import load_creature, summary
    info = load_creature(args.creature)
    if args.xml:
        print(info.xml)
        return 0
    s = summary(info)
    if args.json:
        print(json.dumps(s, indent=2))
    else:
        for k, v in s.items():
            print(f"{k:>16}: {v}")
    return 0
