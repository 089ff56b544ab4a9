"""`animata status DIR`: where a run stands (animata.run.status), as text or JSON."""
from __future__ import annotations

import json
import math
import time
from pathlib import Path

from animata.run.rundir import LOCK


def add_parser(sub) -> None:
    p = sub.add_parser("status", help="where a run stands: generation, best, time left, running or not, how to resume",
                       description="Report on the run in DIR (running or finished) without touching it.")
    p.add_argument("run_dir", metavar="DIR", type=Path, help="run directory (from 'animata evolve')")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=run)


def text(s: dict) -> str:
    from animata.progress import duration
    best = (f"best {s['best']:.6g} (generation {s['best_generation']})" if s["best"] is not None
            and math.isfinite(s["best"]) else s["best_error"] if s.get("best_error") else "no best yet")
    lines = [f"{s['run_dir']}: {s['scenario']}, {s['optimizer']}: {s['generations_done']} of {s['generations']} "
             f"generations done, {best}"]
    if s["seconds_per_generation"] is not None:
        lines.append(f"time per generation {s['seconds_per_generation']:.1f} s (mean of the last "
                     f"{min(5, s['generations_done'])}), time left {duration(s['seconds_left'])}"
                     if s["state"] in ("running", "stopped", "unknown") else
                     f"time per generation {s['seconds_per_generation']:.1f} s (mean of the last "
                     f"{min(5, s['generations_done'])})")
    w = s["writer"]
    if s["state"] == "running":
        who = f"pid {w.get('pid')}" + (f" on {w['host']}" if w.get("host") else "")
        started = w.get("started")
        if isinstance(started, (int, float)) and not isinstance(started, bool):  # unix time
            started = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(started))
        since = f" since {started}" if started else ""
        cmd = f": {w['command']}" if w.get("command") else ""
        ago = (f"; last generation finished {duration(s['last_generation_s_ago'])} ago"
               if s["last_generation_s_ago"] is not None else "")
        lines.append(f"running: {who}{since}{cmd}{ago}")
    elif s["state"] == "finished":
        lines.append("finished; no process is writing it")
    elif s["state"] == "stopped":
        lines.append(f"stopped early after {s['generations_done']} of {s['generations']} generations; no process is "
                     f"writing it. Resume with: {s['resume']}")
    elif s["state"] == "unknown":
        lines.append(f"no run lock ({LOCK}) to tell whether a process is writing it; its last generation "
                     f"finished {duration(s['last_generation_s_ago'])} ago. If it stopped, resume with: {s['resume']}")
    else:
        lines.append("no generation finished and no process is writing it (nothing to resume; start it anew "
                     "with --force)")
    return "\n".join(lines)


def run(args) -> int:
    from animata.analysis.report import json_ready
    from animata.run.status import status
    s = status(args.run_dir)
    if args.json:
        print(json.dumps(json_ready(s), indent=2))
    else:
        print(text(s))
    return 0
