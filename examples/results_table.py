"""The results table of README.md and docs/results.md, made from the study files
(animata/studies/*.toml) and their reports (docs/studies/NAME.json, written by
`animata study report NAME`). Nothing in it is typed in.

    python examples/results_table.py                                  # print it
    python examples/results_table.py --write README.md --write docs/results.md

--write replaces what lies between the two marker comments of each file (MARK_BEGIN, MARK_END),
with the report links made relative to that file; a file without both markers is refused in one
line (exit 2) and left as it was.

Columns: the behaviour; its bars (each test of the study file); the seeds that meet every bar
("k of n"; "not run yet" without a report); the held-out figure (each test's first bar metric:
the median over the finished seeds, with the interquartile range); the budget of each stage
(population x generations x episode steps, as the study runs it); the training wall time (the
median seed, and all seeds together); the command, and the report where one exists.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))  # the tree this script sits in, whatever is installed

MARK_BEGIN = "<!-- results-table:begin -->"
MARK_END = "<!-- results-table:end -->"

# short names for the table's first column; a study not named here shows its own name
LABELS = {"ground": "ground: pursuit and flight", "water": "water: swim", "obstacle": "obstacle avoidance",
          "swarm4": "swarm of four", "swarm8": "swarm of eight", "shore-in": "shore: land → water",
          "shore-out": "shore: water → land", "snake": "another creature: the snake"}
ORDER = ["ground", "water", "obstacle", "swarm4", "swarm8", "shore-in", "shore-out", "snake"]


def _num(v) -> str:
    if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
        return "-"
    return f"{v:.3g}"


def _duration(s) -> str:
    if not isinstance(s, (int, float)) or not math.isfinite(s) or s <= 0:
        return "-"
    if s < 90:
        return f"{s:.0f} s"
    if s < 90 * 60:
        return f"{s / 60:.0f} min"
    return f"{int(s // 3600)} h {int(s % 3600 // 60):02d} min"


def _budget(study) -> str:
    from animata.study.runner import stage_config
    parts = []
    for st in study.stages:
        c = stage_config(study, st, study.seeds[0])
        text = f"{c.ga.population} × {c.run.generations} × {c.episode.steps}"
        if c.episode.physics != "standard":
            text += f" ({c.episode.physics} physics)"
        parts.append(text if len(study.stages) == 1 else f"{st.name} {text}")
    return ", then ".join(parts)


def _median_seed(values: list) -> float | None:
    v = sorted(x for x in values if isinstance(x, (int, float)) and x > 0)
    if not v:
        return None
    return v[len(v) // 2] if len(v) % 2 else (v[len(v) // 2 - 1] + v[len(v) // 2]) / 2


def row(study, reports: Path, link_base: Path) -> list[str]:
    rep_json, rep_md = reports / f"{study.name}.json", reports / f"{study.name}.md"
    rep = None
    if rep_json.is_file():
        try:
            rep = json.loads(rep_json.read_text())
        except ValueError as e:
            raise SystemExit(f"results_table: {rep_json} is not valid JSON ({e})")
    bars = "; ".join(f"{t.name}: {', '.join(b.text() for b in t.bars)}" for t in study.tests)
    if rep is None:
        passing, held, wall = "not run yet", "-", "-"
    else:
        passing = f"{rep['passed']} of {rep['seeds']}"
        if rep.get("finished", rep["seeds"]) < rep["seeds"]:
            passing += f" ({rep['finished']} finished)"
        figs = []
        for t in study.tests:
            metric = t.bars[0].metric
            q = rep.get("metrics", {}).get(t.name, {}).get(metric)
            if q and q.get("median") is not None:
                figs.append(f"{t.name}: {metric} {_num(q['median'])} [{_num(q['q1'])}, {_num(q['q3'])}]")
        held = "; ".join(figs) or "-"
        finished = [r for r in rep.get("per_seed", []) if r.get("finished")]
        med = _median_seed([r.get("wall_s") for r in finished])
        wall = "-" if med is None else f"{_duration(med)} a seed, {_duration(rep.get('wall_s'))} in all"
    command = f"`animata study run {study.name}`"
    if rep_md.is_file():
        link = Path(os.path.relpath(rep_md, link_base)).as_posix()
        command += f", [report]({link})"
    return [LABELS.get(study.name, study.name), bars, passing, held, _budget(study), wall, command]


def table(link_base: Path, reports: Path | None = None) -> str:
    from animata.study import spec
    reports = reports or ROOT / "docs" / "studies"
    names = sorted(spec.names(), key=lambda n: (ORDER.index(n) if n in ORDER else len(ORDER), n))
    head = ["behaviour", "bars (held-out tests)", "seeds passing", "held-out figure: median [IQR]",
            "budget: population × generations × steps", "wall time (training)", "command"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for n in names:
        s = spec.load(n)
        if s.arm_of:  # an arm of another study's comparison: docs/optimizers.md, not this table
            continue
        lines.append("| " + " | ".join(row(s, reports, link_base)) + " |")
    return "\n".join(lines)


def splice(text: str, body: str, where: str) -> str:
    """text with what lies between the markers replaced by body; ValueError naming what is missing."""
    if text.count(MARK_BEGIN) != 1 or text.count(MARK_END) != 1:
        raise ValueError(f"{where} needs exactly one '{MARK_BEGIN}' and one '{MARK_END}' line")
    start = text.index(MARK_BEGIN) + len(MARK_BEGIN)
    end = text.index(MARK_END)
    if end < start:
        raise ValueError(f"{where}: '{MARK_END}' comes before '{MARK_BEGIN}'")
    return text[:start] + "\n" + body + "\n" + text[end:]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--write", action="append", default=[], metavar="FILE",
                    help="replace the table between the markers of FILE (repeatable)")
    ap.add_argument("--reports", metavar="DIR", help="where the study reports are (default docs/studies)")
    args = ap.parse_args(argv)
    reports = Path(args.reports).resolve() if args.reports else None
    if not args.write:
        print(table(Path.cwd(), reports))
        return 0
    from animata.storage import atomic_write_text
    new = {}
    for f in args.write:  # every file checked before any is written
        p = Path(f)
        try:
            new[p] = splice(p.read_text(), table(p.resolve().parent, reports), f)
        except (OSError, ValueError) as e:
            print(f"results_table: {e}", file=sys.stderr)
            return 2
    for p, text in new.items():
        atomic_write_text(p, text)
        print(f"results table -> {p}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
