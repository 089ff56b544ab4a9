"""`animata zoo`: the evolved creatures that ship with animata; `animata zoo add` makes an entry
from a study's runs, by rule."""
from __future__ import annotations

import json
import math
from pathlib import Path


def add_parser(sub) -> None:
    p = sub.add_parser("zoo", help="the evolved creatures that ship with animata (zoo:NAME works as a run folder)",
                       description="Each entry replays exactly: animata render zoo:NAME --out DIR, "
                                   "animata analyze zoo:NAME, animata evolve ... --init-from zoo:NAME.")
    p.add_argument("--json", action="store_true")
    ss = p.add_subparsers(dest="zoo_command")
    a = ss.add_parser("add", help="make an entry from a study's runs: the passing seed with the median held-out figure")
    a.add_argument("name", help="the entry's name")
    a.add_argument("--study", required=True, help="the study (name or .toml)")
    a.add_argument("--out", metavar="DIR", help="the study folder (default runs/studies/STUDY)")
    a.add_argument("--seed", type=int, help="this seed instead of the rule's pick (the provenance says so)")
    a.add_argument("--force", action="store_true", help="replace an existing entry")
    a.add_argument("--test", action="append", help="the entry stands for this test of the study only (repeatable; "
                   "default: every test)")
    a.set_defaults(func=run_add)
    p.set_defaults(func=run_list)


def _figure(prov: dict) -> str:
    test, metrics = next(iter(prov["held_out"].items()))
    bar = prov["bars"][test][0]
    v = bar["value"]
    return f"{test}: {bar['metric']} {'-' if v is None or not math.isfinite(v) else format(v, '.3g')} ({bar['bar']})"


def run_list(args) -> int:
    from animata import zoo
    provs = [zoo.provenance(n) for n in zoo.names()]
    if args.json:
        print(json.dumps(provs))
        return 0
    if not provs:
        print("the zoo is empty")
    for p in provs:
        print(f"zoo:{p['name']:<12} {p['behaviour'].split(';')[0].split('. ')[0]} | held out: {_figure(p)} | "
              f"study {p['study']}: {p['study_seeds_passing']} seeds; seed {p['seed']}")
    return 0


def run_add(args) -> int:
    from animata import zoo
    from animata.errors import UserError
    from animata.study import report, spec
    study = spec.load(args.study)
    out = Path(args.out or f"runs/studies/{study.name}")
    if not out.is_dir():
        raise UserError(f"no study runs in {out}")
    rep = report.collect(study, out)
    dest = zoo.add(args.name, study, out, rep, seed=args.seed, force=args.force, tests=args.test)
    prov = json.loads((dest / zoo.PROVENANCE).read_text())
    if args.seed is not None:
        prov["picked_by"] = "by hand (--seed)"
    else:
        prov["picked_by"] = "rule: the passing seed with the median figure of the first bar"
    (dest / zoo.PROVENANCE).write_text(json.dumps(prov, indent=1))
    print(f"zoo:{args.name} <- seed {prov['seed']} of study {study.name} ({prov['picked_by']}) -> {dest}")
    return 0
