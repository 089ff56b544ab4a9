"""What emerged: the closing summary of `animata evolve` and `animata render`.

Every number comes from `animata.analysis.report.analyze_run`, the code behind `animata analyze
--json`, with its defaults (the run's episode length, 1 s of start-up left out of the gait
metrics): the summary of a run equals `animata analyze DIR --all-patterns --json` for the best
and `... --genome generation0` for the baseline. `summary.json` in the run directory holds the
same values, unrounded.
"""
from __future__ import annotations

import importlib.util
import math
from pathlib import Path

from animata.analysis.report import analyze_run, json_ready
from animata.errors import UserError
from animata.run.rundir import GENERATION0, PRODUCTS, SUMMARY, RunDir


def headline(r: dict, obstacles: bool = False) -> dict:
    """The headline metrics of one analysed pattern (one analyze_run result).

    For several creatures (swarm): their mean speed, displacement and final heading error, their
    gaits, and the contact events summed over creatures."""
    cs = r["creatures"]

    def mean(key):
        v = [c[key] for c in cs if key in c and c[key] is not None]
        return float(sum(v) / len(v)) if v else None

    h = {"pattern": r["pattern"], "pattern_name": r["pattern_name"],
         "gait": "/".join(dict.fromkeys(c["gait"] for c in cs)),  # each gait once, in creature order
         "speed_bl_s": mean("speed_bl_s"), "toward_bl": mean("toward_bl"),
         "heading_error_final_deg": mean("heading_error_final_deg"),
         "pattern_fitness": r.get("pattern_fitness"), "flee": r.get("flee")}
    if obstacles:
        h["obstacle_contact_events"] = int(sum(c["obstacle_contact_events"] for c in cs))
    if len(cs) > 1:
        h["creatures"] = len(cs)
        h["creature_contact_events"] = int(sum(c["creature_contact_events"] for c in cs))
    return h


def collect(run_dir: Path, progress: bool = True) -> dict:
    """The summary of a run as data: the best's and generation 0's best's headline per pattern."""
    run_dir = Path(run_dir)
    run = RunDir(run_dir)
    cfg, best = run.load()
    sc = run.scenario(cfg)
    n = len(sc.patterns)

    has_g0 = (run_dir / GENERATION0).is_file()
    from animata.progress import bar as progress_bar
    bar = progress_bar(total=n * (1 + has_g0), enabled=progress, desc="what emerged: replaying", unit="episode")

    def side(genome: str) -> list[dict]:
        out = []
        for p in range(n):
            out.append(json_ready(headline(analyze_run(run_dir, p, genome=genome), bool(sc.obstacles))))
            bar.update(1)
        return out

    try:
        data = {"run_dir": str(run_dir), "scenario": cfg.run.scenario, "generation": best["generation"],
                "fitness": json_ready(best["fitness"]), "best": side("best")}
        if has_g0:  # a damaged baseline loses the baseline's rows only, said in its place
            try:
                base = run.genome_record("generation0")
                data["generation0"] = {"fitness": json_ready(base["fitness"]), "patterns": side("generation0")}
            except (UserError, ValueError, KeyError, IndexError, TypeError) as e:
                data["generation0_error"] = f"{run / GENERATION0}: {_why(e)}"
    finally:
        bar.close()
    return data


def _why(e: Exception) -> str:
    if isinstance(e, ValueError) and type(e).__name__ == "JSONDecodeError":
        return f"not valid JSON (truncated or corrupt: {e})"
    return f"{type(e).__name__}: {e}" if not isinstance(e, UserError) else str(e)


def _f(v, fmt: str, unit: str = "") -> str:
    return "n/a" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:{fmt}}{unit}"


def row(h: dict) -> str:
    """One pattern's headline as text (the formats of `animata analyze`'s report)."""
    s = (f"{h['gait']:<10} {_f(h['speed_bl_s'], '.3g', ' BL/s'):>11}  "
         f"{_f(h['toward_bl'], '+.2f', ' BL'):>9} {'away from' if h.get('flee') else 'toward'} the light  "
         f"final heading error {_f(h['heading_error_final_deg'], '.0f', ' deg')}")
    if "obstacle_contact_events" in h:
        s += f", obstacle contacts {h['obstacle_contact_events']}"
    if "creature_contact_events" in h:
        s += f", creature contacts {h['creature_contact_events']}"
    return s


def blender_command_exists() -> bool:
    """True when `animata blender` is a registered command of this installation."""
    from animata.cli.main import COMMANDS
    return "blender" in COMMANDS and importlib.util.find_spec(f"animata.cli.{COMMANDS['blender']}") is not None


def open_lines(run_dir: Path, products: dict | None = None) -> list[str]:
    """How to open each product: those in `products` (render's {name: path}; a product it did not
    name, such as one it kept, is taken from run_dir's default file if there is one), all the
    default files found in run_dir with None, nothing with {}."""
    import shlex
    run_dir = Path(run_dir)
    if products is None or products:
        on_disk = {k: str(run_dir / v) for k, v in PRODUCTS.items() if (run_dir / v).exists()}
        products = {**on_disk, **(products or {})}
    ok = {k: v for k, v in products.items() if k in PRODUCTS and isinstance(v, str)
          and not v.startswith(("error:", "skipped:")) and v != "in memory"}
    lines = []
    if "html" in ok:
        lines.append(f"  viewer   open {Path(ok['html']).resolve().as_uri()} in a browser (works offline)")
    if "video" in ok:
        lines.append(f"  video    {ok['video']}")
    if "gltf" in ok:
        how = (f"animata blender {shlex.quote(str(run_dir))}" if blender_command_exists()
               else "Blender: File > Import > glTF 2.0")
        lines.append(f"  glTF     {ok['gltf']}  ({how})")
    if "plots" in ok:
        lines.append(f"  plots    {ok['plots']}/")
    for k, v in products.items():
        if k in PRODUCTS and isinstance(v, str) and v.startswith(("error:", "skipped:")):
            lines.append(f"  {k:<8} {v}")
    return lines


def text(data: dict, open_: list[str] | None = None) -> str:
    g0 = data.get("generation0")
    head = f"what emerged: {data['scenario']}, best of generation {data['generation']}, fitness {_f(data['fitness'], '.5g')}"
    if g0:
        fb, f0 = data["fitness"], g0["fitness"]
        ratio = f", x{fb / f0:.3g}" if fb is not None and f0 and f0 > 0 else ""
        head += f" (generation 0's best {_f(f0, '.5g')}{ratio})"
    lines = [head]
    if data.get("generation0_error"):
        lines.append(f"  (generation 0's best not analysed: {data['generation0_error']})")
    if data["best"] and data["best"][0].get("creatures"):
        lines.append(f"  ({data['best'][0]['creatures']} creatures: their gaits, mean speed, displacement and heading "
                     f"error, contacts summed)")
    for i, h in enumerate(data["best"]):
        lines.append(f"  pattern {h['pattern_name']:<3} {row(h)}")
        if g0:
            lines.append(f"    gen 0     {row(g0['patterns'][i])}")
    if open_ is not None:
        lines.append("open:" if open_ else "open: nothing rendered; write the products with: "
                     f"animata render {data['run_dir']}")
        lines += open_
    return "\n".join(lines)


def summarize(run_dir: Path, products: dict | None = None, write: bool = True, progress: bool = True) -> str:
    """The closing summary's text (written as summary.json too, with write); a run that cannot
    be analysed gets one line saying why instead of the metrics."""
    import json
    try:
        data = collect(run_dir, progress)
    except (UserError, ValueError, KeyError, IndexError) as e:
        return (f"what emerged: not analysed ({_why(e)})\n"
                + "\n".join(["open:"] + open_lines(run_dir, products)))
    out = text(data, open_lines(run_dir, products))
    if write:
        from animata.storage import atomic_write_text
        try:
            atomic_write_text(Path(run_dir) / SUMMARY, json.dumps(data, indent=2) + "\n")
        except OSError as e:  # a full disk, a read-only run rendered elsewhere: the summary is still printed
            out += f"\n  summary  {Path(run_dir) / SUMMARY} not written ({(e.strerror or str(e)).lower()})"
    return out
