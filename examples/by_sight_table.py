"""The swarm tables of docs/results.md from `animata analyze RUN --by-sight --json` files.

    animata analyze runs/X --by-sight --steps 3000 --json > x-n4.json
    animata analyze runs/X --by-sight --steps 3000 --json --scenario examples/scenarios/swarm-8.toml > x-n8.json
    python examples/by_sight_table.py "runs/X|N=4 trained=x-n4.json" "runs/X|N=8=x-n8.json"

Each argument is LABEL=FILE, where LABEL is "run|world"; one markdown row per pattern, then the
bar's line per file.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

from animata.analysis.by_sight import ratio_text

HEAD = ("| run | world | pattern | contact events seeing / blind to others / optical zeroed | ratio blind/seeing "
        "| least toward BL seeing | creatures closer seeing | mean toward BL seeing / blind / zeroed "
        "| final BL seeing / blind | near | passes |\n|" + "---|" * 11)


def rows(label: str, res: dict) -> list[str]:
    run, world = label.split("|", 1)
    out = []
    for r in res["rows"]:
        e, m, f = r["contact_events"], r["mean_toward_bl"], r["final_bl"]
        ratio = ratio_text(e)
        near = r.get("within_1bl_last_half")
        out.append(f"| {run} | {world} | {r['pattern_name']} | {e['seeing']} / {e['blind_to_others']} / "
                   f"{e['zero_optical']} | {ratio} | {r['least_toward_bl']:+.2f} | {r['creatures_closer']} of "
                   f"{r['creatures']} | {m['seeing']:+.2f} / {m['blind_to_others']:+.2f} / {m['zero_optical']:+.2f} | "
                   f"{f['seeing']:.2f} / {f['blind_to_others']:.2f} | {'n/a' if near is None else f'{near:.2f}'} | "
                   f"{'yes' if r['passes'] else 'no'} |")
    return out


def main(argv: list[str]) -> int:
    if not argv:
        print(__doc__)
        return 2
    body, bars = [], []
    for arg in argv:
        label, _, path = arg.rpartition("=")
        res = json.loads(Path(path).read_text())
        if res.get("kind") != "swarm":
            print(f"{path}: not a swarm report (kind {res.get('kind')!r})", file=sys.stderr)
            return 2
        body += rows(label, res)
        bars.append(f"- {label.replace('|', ', ')}: bar {'met' if res['bar_met'] else 'not met'} "
                    f"({res['patterns_passing']} of {res['patterns']} patterns)")
    print("\n".join([HEAD] + body + [""] + bars))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
