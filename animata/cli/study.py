"""`animata study list | run NAME | report NAME`: one behaviour over many seeds, held out and controlled."""
from __future__ import annotations

import json
import sys
from pathlib import Path

from animata.errors import UserError


def add_parser(sub) -> None:
    p = sub.add_parser("study", help="run and report a study: a behaviour over many seeds, on held-out cases",
                       description="A study (animata/studies/NAME.toml) trains every seed through its stages, "
                                   "checks the held-out tests every few generations, and reports k of n seeds.")
    ss = p.add_subparsers(dest="study_command", required=True)
    ls = ss.add_parser("list", help="the studies and what each shows")
    ls.add_argument("--json", action="store_true")
    ls.set_defaults(func=run_list)
    r = ss.add_parser("run", help="run every seed x stage (resumes what is there)")
    r.add_argument("name", help="a study name (see 'animata study list') or a study .toml file")
    r.add_argument("--out", metavar="DIR", help="study folder (default runs/studies/NAME)")
    r.add_argument("--seed", type=int, action="append", help="only this seed (repeatable)")
    r.add_argument("--jobs", type=int, default=1, help="seeds run at once (default 1; each gets cores / jobs threads)")
    r.add_argument("--workers", type=int, help="physics threads per run (default: all cores)")
    r.add_argument("--engine", choices=["local", "ray", "warp"], help="evaluation engine of every run (default local)")
    r.add_argument("--device", help="with --engine warp: cuda:0, cuda:N or cpu")
    r.add_argument("--address", help="Ray cluster address (with --engine ray)")
    r.add_argument("--no-lock", action="store_true", help=argparse_suppress())
    r.set_defaults(func=run_run)
    rep = ss.add_parser("report", help="write docs/studies/NAME.md and NAME.json from the runs")
    rep.add_argument("name")
    rep.add_argument("--out", metavar="DIR", help="study folder (default runs/studies/NAME)")
    rep.add_argument("--docs", metavar="DIR", default="docs/studies", help="where the report goes (default docs/studies)")
    rep.add_argument("--json", action="store_true", help="print the report's JSON")
    rep.set_defaults(func=run_report)
    c = ss.add_parser("compare", help="studies side by side (the arms of one comparison): success rate, time to bar")
    c.add_argument("names", nargs="+")
    c.add_argument("--root", metavar="DIR", default="runs/studies", help="where the study folders are (default runs/studies)")
    c.add_argument("--json", action="store_true")
    c.set_defaults(func=run_compare)


def argparse_suppress():
    import argparse
    return argparse.SUPPRESS


def _out(args, study) -> Path:
    return Path(args.out or f"runs/studies/{study.name}")


def run_list(args) -> int:
    from animata.study import spec
    rows = [spec.load(n) for n in spec.names()]
    if args.json:
        print(json.dumps([{"name": s.name, "behaviour": s.behaviour, "seeds": list(s.seeds),
                           "stages": [st.name for st in s.stages], "tests": [t.name for t in s.tests]} for s in rows]))
        return 0
    for s in rows:
        print(f"{s.name:<20} {len(s.seeds)} seeds, {len(s.stages)} stage(s): {s.behaviour}")
    return 0


def run_run(args) -> int:
    from animata.study import runner, spec
    study = spec.load(args.name)
    if args.jobs < 1 or args.jobs > 64:
        raise UserError(f"--jobs must be in [1, 64], got {args.jobs}")
    if args.workers is not None and args.workers < 0:
        raise UserError(f"--workers must be >= 0, got {args.workers}")
    out = _out(args, study)
    runner.install_signal_handlers()
    log = lambda s: print(s, file=sys.stderr, flush=True)  # noqa: E731
    try:
        if args.no_lock:  # a child of a --jobs run: the parent holds the study folder's lock
            for s in args.seed or study.seeds:
                runner.run_seed(study, s, out, log, engine=args.engine, workers=args.workers, address=args.address,
                                device=args.device)
            rc = 0
        else:
            rc = runner.run_study(study, out, args.seed, args.jobs, log, engine=args.engine, address=args.address,
                                  device=args.device) \
                if args.workers is None else _with_workers(runner, study, out, args, log)
    except runner.Interrupted as e:
        print(f"animata: {e}", file=sys.stderr)
        return e.code
    except KeyboardInterrupt:
        print(f"animata: study {study.name} interrupted; what finished is saved in {out}; "
              f"rerun 'animata study run {args.name}' to resume", file=sys.stderr)
        return 130
    if rc == 0:
        print(f"study {study.name}: every run finished -> {out}; next: animata study report {args.name}"
              + (f" --out {args.out}" if args.out else ""))
    return rc


def _with_workers(runner, study, out, args, log) -> int:
    from animata.run.lock import acquire, release
    out.mkdir(parents=True, exist_ok=True)
    lock = acquire(out)
    try:
        for s in args.seed or study.seeds:
            runner.run_seed(study, s, out, log, engine=args.engine, workers=args.workers, address=args.address,
                                device=args.device)
    finally:
        release(lock)
    return 0


def run_report(args) -> int:
    from animata.study import report, spec
    study = spec.load(args.name)
    out = _out(args, study)
    if not out.is_dir():
        raise UserError(f"no study runs in {out}: run 'animata study run {args.name}' first")
    rep = report.write(study, out, Path(args.docs))
    if args.json:
        from animata.analysis.report import json_ready
        print(json.dumps(json_ready({k: v for k, v in rep.items() if k != "per_seed"})))
    else:
        print(f"study {study.name}: {rep['passed']} of {rep['seeds']} seeds meet every bar "
              f"({rep['finished']} finished); success rate {rep['success_rate']:.2f}; median time to bar "
              f"{'-' if rep['time_to_bar_s'] is None else format(rep['time_to_bar_s'], '.0f') + ' s'}")
        for b in rep["bars"]:
            print(f"  {b['test']}: {b['bar']}: {b['passed']} of {b['seeds']}")
        print(f"-> {Path(args.docs) / (study.name + '.md')}")
    return 0


def run_compare(args) -> int:
    from animata.study import report, spec
    studies = [spec.load(n) for n in args.names]
    rows, md = report.compare(studies, [Path(args.root) / s.name for s in studies])
    if args.json:
        from animata.analysis.report import json_ready
        print(json.dumps(json_ready(rows)))
    else:
        print(md)
    return 0
