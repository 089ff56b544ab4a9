"""`animata evolve SCENARIO`: evolve a controller, then write its animation."""
from __future__ import annotations

import os
import sys
from pathlib import Path

from animata.errors import UserError


def add_parser(sub) -> None:
    from animata.evaluate.base import ENGINES  # the names only: no engine, no optimizer is imported here
    from animata.evolve.registry import OPTIMIZERS
    p = sub.add_parser("evolve", help="evolve a creature in a scenario and render the best")
    p.add_argument("scenario", help="scenario name (see 'animata scenarios') or a scenario .toml file")
    p.add_argument("--preset", help="paper (Tables 3-5, the default), quick (a few minutes), literal or paper-literal "
                   "(the same budgets with the literal controller, docs/paper.md)")
    p.add_argument("--config", metavar="TOML", help="config file (sections as in a run's config.toml)")
    p.add_argument("--population", type=int)
    p.add_argument("--generations", type=int)
    p.add_argument("--steps", type=int, help="control steps per episode (1/60 s each)")
    p.add_argument("--seed", type=int)
    p.add_argument("--workers", type=int, help="physics threads (default: all cores)")
    p.add_argument("--creature", metavar="PATH", help="MJCF creature file (default: built-in salamander)")
    p.add_argument("--init-from", metavar="RUN", help="start the search from a run's best genome (a run directory "
                   "or a genome .json) instead of a random population; the same controller is needed")
    p.add_argument("--extra-scenario", action="append", default=[], metavar="SCENARIO",
                   help="also train the same genome in this scenario (name or .toml; repeatable): its patterns "
                        "add to the fitness (run.extra_scenarios)")
    p.add_argument("--extra-weight", action="append", type=float, default=[], metavar="W",
                   help="what each --extra-scenario's fitness is multiplied by, in order (run.extra_weights; "
                        "default 1 each)")
    p.add_argument("--optimizer", choices=list(OPTIMIZERS))
    p.add_argument("--engine", choices=list(ENGINES),
                   help="local: MuJoCo on all cores (default); ray: a Ray cluster; warp: MuJoCo Warp on one device "
                        "(pip install 'animata[warp]')")
    p.add_argument("--device", help="with --engine warp: cuda:0, cuda:N or cpu (default: a GPU if any, else cpu)")
    p.add_argument("--address", default=None,
                   help="Ray cluster address (with --engine ray; default $ANIMATA_RAY_ADDRESS, else a Ray of its own)")
    p.add_argument("--out", metavar="DIR", help="run directory (default: runs/SCENARIO)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out from its checkpoint")
    p.add_argument("--force", action="store_true", help="overwrite a run already in --out")
    p.add_argument("--no-render", action="store_true", help="skip the video/viewer/glTF/plots at the end")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="any config key, VALUE in TOML syntax (e.g. --set cpg.posture=1.0); repeatable")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=run)


def parse_set(items: list[str]) -> dict:
    """['cpg.posture=1.0', 'run.optimizer="ga"'] -> {'cpg': {'posture': 1.0}, ...}; bad ones refused."""
    import tomllib
    out: dict = {}
    for item in items:
        key, sep, text = item.partition("=")
        section, dot, name = key.strip().partition(".")
        if not sep or not dot or not section or not name or "." in name:
            raise UserError(f"--set {item!r}: expected SECTION.KEY=VALUE, e.g. cpg.posture=1.0")
        try:
            value = tomllib.loads(f"v = {text.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            value = text.strip()  # a bare word is a string: --set run.optimizer=cmaes
        out.setdefault(section, {})[name] = value
    return out


def overrides_from(args) -> dict:
    o: dict = {"run": {"scenario": args.scenario}}
    for key, section, name in (("population", "ga", "population"), ("generations", "run", "generations"),
                               ("steps", "episode", "steps"), ("seed", "run", "seed"),
                               ("workers", "run", "workers"), ("optimizer", "run", "optimizer"),
                               ("engine", "run", "engine"), ("device", "run", "device")):
        v = getattr(args, key)
        if v is not None:
            o.setdefault(section, {})[name] = v
    if args.creature:
        o["run"]["creature"] = str(Path(args.creature).resolve())
    if getattr(args, "init_from", None):
        o["run"]["init_from"] = str(Path(args.init_from).resolve())
    if getattr(args, "extra_scenario", None):
        from animata.world.load import is_scenario_file
        o["run"]["extra_scenarios"] = [str(Path(x).resolve()) if is_scenario_file(x) else x
                                       for x in args.extra_scenario]
    if getattr(args, "extra_weight", None):
        o["run"]["extra_weights"] = list(args.extra_weight)
    for section, vals in parse_set(getattr(args, "set", [])).items():
        for key, v in vals.items():  # --set run.scenario="water" beside the positional ground: which one?
            if key in o.get(section, {}) and o[section][key] != v:
                raise UserError(f"--set {section}.{key}={v!r} contradicts {o[section][key]!r} given by "
                                f"{'the SCENARIO argument' if (section, key) == ('run', 'scenario') else 'its own option'}; "
                                "give it once")
        o.setdefault(section, {}).update(vals)
    return o


def run(args) -> int:
    from animata import config
    from animata.world import scenario as scenario_mod
    if args.resume and args.force:
        raise UserError("--resume and --force contradict each other; choose one")
    if args.out is not None and not args.out.strip():
        raise UserError("--out is empty; give the run directory (default: runs/SCENARIO)")
    defaults = None
    if not args.resume:  # a resumed run uses its own copy of a scenario file and its stored config
        defaults = scenario_mod.load(args.scenario).config  # unknown scenario: refused before anything is written
    overrides = overrides_from(args)
    cfg = config.build(args.preset, args.config, overrides, scenario_defaults=defaults)  # None: no preset given
    # an option for another engine would be ignored without a word: refused (a resume keeps its engine)
    engine_known = not args.resume or args.engine is not None
    if args.device is not None and cfg.run.engine != "warp" and engine_known:
        raise UserError(f"--device {args.device} is for --engine warp; this run uses --engine {cfg.run.engine}")
    if args.address is not None and cfg.run.engine != "ray" and engine_known:
        raise UserError(f"--address {args.address} is for --engine ray; this run uses --engine {cfg.run.engine}")
    if cfg.run.engine == "warp":  # not installed: one line, before anything is written
        from animata.evaluate import warp
        warp.require()
    # what the user asked for explicitly: on --resume, anything that contradicts the run is refused
    explicit: dict = {}
    for part in ((config.PRESETS.get(args.preset, {}) if args.preset else {}),
                 (config.read_toml(args.config) if args.config else {}), overrides):
        for section, vals in part.items():
            explicit.setdefault(section, {}).update(vals)
    if args.creature:
        from animata.creature.loader import load_creature
        load_creature(cfg.run.creature)  # malformed creature: refuse before anything is written
    out = Path(args.out or f"runs/{Path(args.scenario).stem}")
    from animata.run import evolve
    from animata.run import lock as rundir_lock
    res = evolve(cfg, out, resume=args.resume, force=args.force, progress=not args.no_progress,
                 log=lambda s: print(s, file=sys.stderr), explicit=explicit, keep_lock=True,
                 ray_address=(args.address or os.environ.get("ANIMATA_RAY_ADDRESS")) if cfg.run.engine == "ray" else None)
    try:  # the final render runs under the run's lock too
        if res.generations:
            print(f"best fitness {res.best_fitness:.6g} after {res.generations} "
                  f"generation{'s' if res.generations != 1 else ''} -> {out}")
        else:
            print(f"no generation completed -> {out}")
        if res.interrupted:
            import signal
            return 128 + int(getattr(signal, res.interrupted, signal.SIGINT))  # 130 SIGINT, 143 SIGTERM
        rc = 0
        if not args.no_render:
            from animata.cli.render import render_defaults
            rc = render_defaults(out, force=True, progress=not args.no_progress)
        from animata.cli.summary import summarize
        print(summarize(out, {} if args.no_render else None, progress=not args.no_progress), flush=True)  # {}: nothing rendered now
        return rc
    finally:
        rundir_lock.release(res.lock)
