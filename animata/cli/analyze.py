"""`animata analyze DIR`: replay the best genome of a run and measure its gait (docs/scenarios.md)."""
from __future__ import annotations

import json
import math
from pathlib import Path


def add_parser(sub) -> None:
    p = sub.add_parser("analyze", help="gait metrics of a run's best creature (speed, body wave, duty factors, ...)")
    p.add_argument("run_dir", metavar="DIR", help="run directory (from 'animata evolve')")
    p.add_argument("--pattern", type=int, default=0, help="start pattern to replay (default 0)")
    p.add_argument("--all-patterns", action="store_true", help="analyse every start pattern")
    p.add_argument("--scenario", metavar="NAME", help="replay the genome in another scenario (same creature)")
    p.add_argument("--zero-optical", action="store_true", help="optical sensors read S_L = 0 (blind creature)")
    p.add_argument("--zero-pressure", action="store_true",
                   help="the controller reads S_P = 0 (cannot tell water from air); media still split by the true S_P")
    p.add_argument("--blind-to-others", action="store_true",
                   help="other creatures are not perceived (their negative lights have brightness 0)")
    p.add_argument("--steps", type=int, help="episode length in control steps (default: the run's)")
    p.add_argument("--genome", choices=["best", "generation0", "selected"], default="best",
                   help="which genome to replay: the run's best, the best of generation 0 (the baseline), "
                        "or the one a study chose on its validation cases (selected.json)")
    p.add_argument("--skip", type=float, default=None, metavar="S",
                   help="seconds of start-up left out of the gait metrics (default 1)")
    p.add_argument("--save", metavar="NPZ", help="also save the replayed trajectory")
    p.add_argument("--sensitivity", action="store_true",
                   help="are the eyes connected? light-bearing probes of the best genome and of random "
                        "genomes, and the best genome at start bearings it never trained on (seeing vs blind)")
    p.add_argument("--by-sight", action="store_true",
                   help="every pattern seeing, blind to the others and with the optical sensors zeroed, against "
                        "the bars of docs/results.md: does the creature close in and keep apart (or arrive) by sight?")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.add_argument("--no-progress", action="store_true", help="no progress line (with --all-patterns)")
    p.set_defaults(func=run)


def _check_save(p: Path) -> None:
    """--save: its folder must exist and take a new file; one line otherwise."""
    from animata.errors import UserError
    from animata.storage import unwritable
    if p.is_dir():
        raise UserError(f"--save {p}: is a directory; give a file name (e.g. {p / 'replay.npz'})")
    folder = p.parent if str(p.parent) else Path(".")
    if not folder.is_dir():
        raise UserError(f"--save {p}: folder {folder} does not exist")
    if (why := unwritable(folder)) is not None:
        raise UserError(f"--save {p}: folder {folder} is not writable ({why})")


def _f(v, fmt=".3g", unit=""):
    return "n/a" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:{fmt}}{unit}"


def _gait_lines(c: dict, indent: str = "  ") -> list[str]:
    w = c.get("body_wave", {})
    lags = ", ".join(f"{l:.0f}" for l in w.get("phase_lag_deg", []))
    duty = ", ".join(f"{k} {v:.2f}" for k, v in c.get("duty_factor", {}).items())
    lines = [
        f"{indent}gait               {c.get('gait')}",
        f"{indent}speed              {_f(c.get('speed_bl_s'))} body lengths/s ({_f(c.get('speed_m_s'))} m/s),"
        f" straightness {_f(c.get('straightness'), '.2f')}",
    ]
    if "toward_m" in c:
        lines.append(f"{indent}toward destination {_f(c['toward_m'], '.3f')} m = {_f(c['toward_bl'], '.2f')} body lengths"
                     f" (distance {_f(c['start_distance_m'], '.2f')} -> {_f(c['final_distance_m'], '.2f')} m)")
    if "heading_error_mean_deg" in c:
        lines.append(f"{indent}heading error      mean {_f(c['heading_error_mean_deg'], '.0f')} deg,"
                     f" final {_f(c['heading_error_final_deg'], '.0f')} deg")
    if w.get("reason"):
        lines.append(f"{indent}body wave          not measured: {w['reason']}")
    else:
        lines += [
            f"{indent}body frequency     {_f(w.get('frequency_hz'), '.2f')} Hz (peak shared by"
            f" {_f(100 * w['shared_by'] if w.get('shared_by') is not None else None, '.0f')}% of spine joints),"
            f" stride {_f(c.get('stride_bl_per_cycle'), '.3f')} BL/cycle",
            f"{indent}body wave          {w.get('wave')}: {_f(w.get('waves_per_body_length'), '.2f')} waves/body"
            f" length, collinearity {_f(w.get('collinearity'), '.2f')}",
            f"{indent}spine lags (deg)   [{lags}] (positive: head leads)",
        ]
    lines += [
        f"{indent}duty factors       {duty or 'n/a (no foot* geoms)'}"
        f" (touchdowns {_f(c.get('touchdowns_hz'), '.2f')}/s per foot)",
        f"{indent}under water        {_f(100 * c.get('submerged_fraction', 0), '.0f')}% of frames (head S_P = 1)",
    ]
    if "bodies_above_surface_final" in c:
        out_at = c.get("all_out_at_s")
        lines.append(f"{indent}out of the water   {c['bodies_above_surface_final']} of {c['n_bodies']} bodies at the end,"
                     f" head out {_f(100 * c['head_above_surface_fraction'], '.0f')}% of frames,"
                     f" all out {'at ' + _f(out_at, '.1f') + ' s' if out_at is not None else 'never'}")
    if "cost_of_transport" in c:
        lines.append(f"{indent}cost of transport  {_f(c['cost_of_transport'])}")
    if "obstacle_contact_events" in c:
        lines.append(f"{indent}contacts           obstacles {c['obstacle_contact_events']} events /"
                     f" {c['obstacle_contact_frames']} frames; creatures {c['creature_contact_events']} events /"
                     f" {c['creature_contact_frames']} frames")
    return lines


def text_report(r: dict) -> str:
    head = (f"{r['run_dir']}: scenario {r['scenario']}, pattern {r['pattern']} ({r['pattern_name']}),"
            f" generation {r['generation']}, fitness {_f(r['fitness'], '.5g')}")
    lines = [head]
    check = r.get("fitness_check")
    if check is not None:
        line = (f"replay of pattern {r['pattern']}: fitness {_f(r.get('replay_pattern_fitness'), '.5g')}, "
                f"the run stored {_f(r.get('stored_pattern_fitness'), '.5g')}")
        if check == "mismatch":
            line += (" -- MISMATCH: this replay is not the simulation the run scored"
                     if not r.get("unstable") else "")
        elif check == "match":
            line += " (match)"
        else:
            line += (" (not comparable: the run was scored on MuJoCo Warp, float32; this replay runs MuJoCo's C"
                     " engine, docs/scaling.md)" if r.get("evolved_on") == "warp"
                     else " (not comparable: a variant or another episode length)")
        lines.append(line)
    if r.get("unstable"):
        lines.append("UNSTABLE: the replay diverged (MuJoCo warned, or the genome is not finite); "
                     "the numbers below describe a reset simulation, not a gait")
    if r.get("trained_in") and r["trained_in"] != r["scenario"]:
        lines.append(f"(genome trained in {r['trained_in']})")
    if r.get("zero_optical"):
        lines.append("(optical sensors zeroed)")
    if r.get("blind_to_others"):
        lines.append("(other creatures not perceived)")
    if r.get("zero_pressure"):
        lines.append("(pressure sensors zeroed for the controller)")
    if r.get("gait_from_s") is not None:
        lines.append(f"(speed: centre of mass, net displacement over the whole episode / duration / body length;"
                     f" gait metrics and duty factors from t = {r['gait_from_s']:g} s; docs/scenarios.md)")
    for c in r["creatures"]:
        lines.append(f"creature {c['creature']}:")
        lines += _gait_lines(c)
        for medium, g in c.get("media", {}).items():
            if g.get("analysed"):
                lines.append(f"  in the {medium} ({100 * g['fraction_of_time']:.0f}% of the time; frames {g['frames']}):")
                lines += _gait_lines(g, "    ")
            else:
                lines.append(f"  in the {medium}: {100 * g['fraction_of_time']:.0f}% of the time (too short to analyse)")
    if "swarm" in r:
        s = r["swarm"]
        lines.append(f"swarm: creature-creature contact events {s['creature_contact_events_total']}"
                     f" (frames {s['creature_contact_frames_total']}, each contact counted for both creatures),"
                     f" mean toward destination {s['mean_toward_bl']:.2f} BL (least {s['min_toward_bl']:.2f};"
                     f" {s['creatures_closer']} of {len(s['gaits'])} ended closer), gaits {s['gaits']}")
    return "\n".join(lines)


def _by_sight(args) -> int:
    from animata.analysis import by_sight
    from animata.analysis.report import json_ready
    from animata.errors import UserError
    clash = [f for f, on in (("--zero-optical", args.zero_optical), ("--blind-to-others", args.blind_to_others),
                             ("--zero-pressure", args.zero_pressure), ("--save", args.save),
                             ("--pattern", args.pattern != 0)) if on]
    if clash:
        raise UserError(f"--by-sight replays every pattern in each variant itself; drop {', '.join(clash)}")
    res = by_sight.check_run(args.run_dir, args.scenario, args.steps, args.genome,
                             progress=not args.no_progress and not args.json)
    print(json.dumps(json_ready(res), indent=2) if args.json else by_sight.text(res))
    return 0


def run(args) -> int:
    from animata.analysis.report import analyze_run, json_ready
    from animata.config import MAX_COUNT
    from animata.errors import UserError
    from animata.run.rundir import RunDir
    if args.steps is not None and args.steps < 10:
        raise UserError(f"--steps must be >= 10, got {args.steps}")
    if args.steps is not None and args.steps > MAX_COUNT:
        raise UserError(f"--steps must be <= {MAX_COUNT}, got {args.steps}")
    if args.sensitivity:
        from animata.cli.sensitivity import run_sensitivity
        return run_sensitivity(args)
    if args.by_sight:
        return _by_sight(args)
    if args.skip is not None and (not math.isfinite(args.skip) or args.skip < 0):
        raise UserError(f"--skip must be a finite number of seconds >= 0, got {args.skip}")
    run = RunDir(args.run_dir)
    cfg, _ = run.load()
    steps = args.steps or cfg.episode.steps
    duration = steps / cfg.episode.control_hz
    if args.skip is None:  # the default, 1 s, as far as a short episode allows (as before)
        args.skip = 1.0
    elif args.skip >= duration:
        raise UserError(f"--skip {args.skip:g} s leaves nothing to analyse: the episode lasts {duration:g} s "
                        f"({steps} steps at {cfg.episode.control_hz:g} Hz)")
    if args.save:
        _check_save(Path(args.save))
    if args.all_patterns:
        from animata.world import scenario as scenario_mod
        n = len(scenario_mod.load(args.scenario).patterns if args.scenario else run.scenario(cfg).patterns)
        patterns = list(range(n))
    else:
        patterns = [args.pattern]
    from animata.progress import bar
    results = [analyze_run(args.run_dir, p, args.scenario, args.zero_optical, args.blind_to_others, args.steps,
                           args.skip, args.save if len(patterns) == 1 else None, args.genome,
                           args.zero_pressure)
               for p in bar(patterns, len(patterns) > 1 and not getattr(args, "no_progress", False),
                            desc="analyze", unit="pattern")]
    if args.json:
        data = json_ready(results if args.all_patterns else results[0])
        print(json.dumps(data, indent=2))
    else:
        print("\n\n".join(text_report(r) for r in results))
    return 0
