"""Is a behaviour there because the creature sees? The run's best genome replayed seeing, blind to
the others (several creatures) and with its optical sensors zeroed, pattern by pattern, against
the bars of docs/results.md ("Complex worlds by sight"):

- several creatures (the swarm): every creature ends closer to the destination than it started,
  and blind to the others they make at least SWARM_CONTACT_RATIO times as many creature-to-creature
  contact events as seeing (0 against 0 shows nothing, so it does not pass);
- one creature (the obstacle course, and any world with a destination): seeing, it ends within
  ARRIVAL_BL body lengths of the destination, and zeroed it fails to arrive or makes more obstacle
  contact events; the world passes when at least ARRIVAL_SHARE of its patterns do.

A measurement, not a test of the code: `animata analyze DIR --by-sight` prints it.
"""
from __future__ import annotations

import math

SWARM_CONTACT_RATIO = 5.0
ARRIVAL_BL = 1.0
ARRIVAL_SHARE = 2 / 3

# the replays each kind of world needs, in the order they are printed
VARIANTS = {"swarm": ("seeing", "blind_to_others", "zero_optical"), "single": ("seeing", "zero_optical")}
_KW = {"seeing": {}, "blind_to_others": {"blind_to_others": True}, "zero_optical": {"zero_optical": True}}


def _final_bl(r: dict) -> float:
    """Mean final distance to the destination, in body lengths."""
    c = r["creatures"]
    return sum(x.get("final_distance_m", math.nan) for x in c) / len(c) / r["body_length_m"]


def swarm_pattern(see: dict, blind: dict, zeroed: dict) -> dict:
    """One pattern's swarm row from three `analyze` reports (seeing, blind to the others, zeroed)."""
    s, b, z = see["swarm"], blind["swarm"], zeroed["swarm"]
    es, eb, ez = (x["creature_contact_events_total"] for x in (s, b, z))
    n = len(see["creatures"])
    apart = eb > 0 and eb >= SWARM_CONTACT_RATIO * es
    closer = s["creatures_closer"] == n
    return {"pattern": see["pattern"], "pattern_name": see["pattern_name"], "creatures": n,
            "contact_events": {"seeing": es, "blind_to_others": eb, "zero_optical": ez},
            # blind / seeing; None where seeing made none (JSON has no infinity): ratio_text says "inf" or "-"
            "contact_ratio": eb / es if es > 0 else None,
            "creatures_closer": s["creatures_closer"], "least_toward_bl": s["min_toward_bl"],
            "mean_toward_bl": {"seeing": s["mean_toward_bl"], "blind_to_others": b["mean_toward_bl"],
                               "zero_optical": z["mean_toward_bl"]},
            "final_bl": {"seeing": _final_bl(see), "blind_to_others": _final_bl(blind),
                         "zero_optical": _final_bl(zeroed)},
            # seeing: the mean share of the second half each creature spends within 1 BL of the destination
            "within_1bl_last_half": sum(c.get("within_1bl_last_half", math.nan) for c in see["creatures"]) / n,
            "every_creature_closer": closer, "apart_by_sight": apart, "passes": bool(closer and apart)}


def single_pattern(see: dict, zeroed: dict) -> dict:
    """One pattern's row for a lone creature from two `analyze` reports (seeing, zeroed)."""
    cs, cz = see["creatures"][0], zeroed["creatures"][0]
    fs, fz = _final_bl(see), _final_bl(zeroed)
    es, ez = cs["obstacle_contact_events"], cz["obstacle_contact_events"]
    arrives = fs <= ARRIVAL_BL
    blind_arrives = fz <= ARRIVAL_BL
    return {"pattern": see["pattern"], "pattern_name": see["pattern_name"], "creatures": 1,
            "final_bl": {"seeing": fs, "zero_optical": fz},
            "closest_bl": {"seeing": cs.get("min_distance_m", math.nan) / see["body_length_m"],
                           "zero_optical": cz.get("min_distance_m", math.nan) / zeroed["body_length_m"]},
            "obstacle_contact_events": {"seeing": es, "zero_optical": ez},
            "within_1bl_last_half": cs.get("within_1bl_last_half"),
            "arrives": arrives, "zeroed_arrives": blind_arrives,
            "passes": bool(arrives and (not blind_arrives or ez > es))}


def verdict(kind: str, rows: list[dict]) -> dict:
    """The world's bar from its pattern rows: every pattern (swarm), or ARRIVAL_SHARE of them."""
    met = sum(r["passes"] for r in rows)
    need = len(rows) if kind == "swarm" else math.ceil(ARRIVAL_SHARE * len(rows) - 1e-9)
    return {"patterns_passing": met, "patterns": len(rows), "needed": need, "bar_met": bool(rows) and met >= need}


def check_run(run_dir, scenario: str | None = None, steps: int | None = None, genome: str = "best",
              progress: bool = False) -> dict:
    """Replay every pattern of the run's (or the given) scenario in each variant; the rows and the bar."""
    from animata.analysis.report import analyze_run
    from animata.errors import UserError
    from animata.progress import bar
    from animata.run.rundir import RunDir
    from animata.world import scenario as scenario_mod
    run = RunDir(run_dir)
    cfg, _ = run.load()
    sc = scenario_mod.load(scenario) if scenario else run.scenario(cfg)
    if not any(l.brightness > 0 for i in range(len(sc.patterns)) for l in sc.all_lights(i)):
        raise UserError(f"--by-sight: scenario {sc.name} has no destination (no light with brightness > 0), "
                        "so there is nothing to arrive at")
    kind = "swarm" if sc.n_creatures > 1 else "single"
    jobs = [(p, v) for p in range(len(sc.patterns)) for v in VARIANTS[kind]]
    reports: dict = {}
    for p, v in bar(jobs, progress, desc="by sight", unit="replay"):
        reports[p, v] = analyze_run(run_dir, p, scenario, steps=steps, genome=genome, **_KW[v])
    row = swarm_pattern if kind == "swarm" else single_pattern
    rows = [row(*(reports[p, v] for v in VARIANTS[kind])) for p in range(len(sc.patterns))]
    first = reports[0, "seeing"]
    return {"run_dir": str(run_dir), "scenario": sc.name, "trained_in": first.get("trained_in"),
            "generation": first.get("generation"), "genome": genome, "kind": kind,
            "steps": steps or cfg.episode.steps, "control_hz": cfg.episode.control_hz,
            "rows": rows, **verdict(kind, rows)}


def ratio_text(events: dict) -> str:
    """The contact ratio blind / seeing as printed: "-" where blind made none (nothing to avoid),
    "inf" where only seeing made none."""
    es, eb = events["seeing"], events["blind_to_others"]
    return "-" if eb == 0 else ("inf" if es == 0 else f"{eb / es:.1f}")


def _f(v, fmt: str) -> str:
    return "n/a" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, fmt)


def text(res: dict) -> str:
    """The report as a table, one pattern a line, and the bar's line."""
    secs = res["steps"] / res["control_hz"]
    out = [f"{res['run_dir']}: best of generation {res['generation']}, replayed in {res['scenario']} for "
           f"{res['steps']} steps ({secs:g} s)"]
    if res["kind"] == "swarm":
        out.append(f"{'pattern':<8} {'contact events':>22} {'ratio':>6} {'closer':>8} {'least BL':>8} "
                   f"{'mean toward BL':>22}  passes")
        out.append(f"{'':<8} {'seeing/blind/zeroed':>22} {'':>6} {'':>8} {'':>8} {'seeing/blind/zeroed':>22}")
        for r in res["rows"]:
            e, m = r["contact_events"], r["mean_toward_bl"]
            ratio = ratio_text(e)
            events = f"{e['seeing']} / {e['blind_to_others']} / {e['zero_optical']}"
            toward = f"{m['seeing']:+.2f} / {m['blind_to_others']:+.2f} / {m['zero_optical']:+.2f}"
            closer = f"{r['creatures_closer']} of {r['creatures']}"
            out.append(f"{r['pattern_name']:<8} {events:>22} {ratio:>6} {closer:>8} {r['least_toward_bl']:>+8.2f} "
                       f"{toward:>22}  {'yes' if r['passes'] else 'no'}")
        rule = (f"every creature ends closer, and blind to the others >= {SWARM_CONTACT_RATIO:g}x the contact "
                "events (0 against 0 does not pass)")
    else:
        out.append(f"{'pattern':<8} {'final BL':>15} {'closest BL':>15} {'obstacle events':>15}  passes")
        out.append(f"{'':<8} {'seeing/zeroed':>15} {'seeing/zeroed':>15} {'seeing/zeroed':>15}")
        for r in res["rows"]:
            f, c, e = r["final_bl"], r["closest_bl"], r["obstacle_contact_events"]
            final = f"{_f(f['seeing'], '.2f')} / {_f(f['zero_optical'], '.2f')}"
            closest = f"{_f(c['seeing'], '.2f')} / {_f(c['zero_optical'], '.2f')}"
            events = f"{e['seeing']} / {e['zero_optical']}"
            out.append(f"{r['pattern_name']:<8} {final:>15} {closest:>15} {events:>15}  {'yes' if r['passes'] else 'no'}")
        rule = (f"seeing ends within {ARRIVAL_BL:g} BL of the destination, and zeroed does not or collides more;"
                f" at least {res['needed']} of {res['patterns']} patterns")
    out.append(f"bar ({rule}): {'met' if res['bar_met'] else 'not met'}, "
               f"{res['patterns_passing']} of {res['patterns']} patterns pass")
    return "\n".join(out)
