"""The zoo: evolved creatures that ship with animata, one entry per study, each a minimal run folder
(config.toml, best.json, scenario.toml, provenance.json) that replays exactly.

`zoo:NAME` is accepted wherever a run folder is (render, analyze, blender, evolve --init-from). An
entry is chosen by rule (`animata zoo add`): among the study's seeds that meet every bar, the one
with the median held-out figure of the study's first bar. Its provenance records the study, stage,
seed, commit, fitness and held-out figures; tests replay every entry on its study's held-out tests,
seeing and with the sense zeroed, and assert the bars (tests/zoo/test_zoo.py).
"""
from __future__ import annotations

import json
import math
import shutil
import tomllib
from pathlib import Path

import tomli_w

from animata.errors import UserError

ZOO_DIR = Path(__file__).resolve().parent
PREFIX = "zoo:"
PROVENANCE = "provenance.json"
# what an entry holds: the run's own files that a replay reads
ENTRY_FILES = ("config.toml", "best.json", "scenario.toml", "creature.xml")


def names() -> list[str]:
    return sorted(p.name for p in ZOO_DIR.iterdir() if (p / PROVENANCE).is_file())


def is_zoo(text) -> bool:
    return isinstance(text, str) and text.startswith(PREFIX)


def resolve(text: str) -> Path:
    """`zoo:NAME` -> the entry's folder; UserError naming the known entries for an unknown one."""
    name = text[len(PREFIX):]
    if name not in names():
        raise UserError(f"unknown zoo entry '{name}' (known: {', '.join(names()) or 'none'}; see 'animata zoo')")
    return ZOO_DIR / name


def run_path(text) -> Path:
    """A run folder argument: `zoo:NAME` resolved, anything else as a path."""
    return resolve(text) if is_zoo(str(text)) else Path(text)


def provenance(name: str) -> dict:
    return json.loads((resolve(PREFIX + name) / PROVENANCE).read_text())


def materialize(name: str, out: Path) -> Path:
    """Copy the entry into a new run folder `out` (for the products `animata render` writes there)."""
    src = resolve(PREFIX + name)
    if out.exists() and any(out.iterdir()):
        from animata.run.rundir import RunDir
        if not RunDir(out).is_run() or json.loads((out / "best.json").read_text()).get("genome") != \
                json.loads((src / "best.json").read_text())["genome"]:
            raise UserError(f"refusing to write zoo:{name} into {out}: it holds something else (choose an empty --out)")
        return out
    out.mkdir(parents=True, exist_ok=True)
    from animata.storage import atomic_write
    for f in ENTRY_FILES + (PROVENANCE,):
        if (src / f).is_file():
            atomic_write(out / f, (src / f).read_bytes())
    return out


def _passes(row: dict, tests: list[str] | None) -> bool:
    if tests is None:
        return bool(row.get("passes"))
    return all(row.get("tests", {}).get(t, {}).get("passes") for t in tests)


def pick(study_report: dict, tests: list[str] | None = None) -> int | None:
    """The seed the zoo takes from a study report: among those that meet every bar (of `tests` only,
    where given), the one with the median value of the first such test's first bar metric (the lower
    of the two middle ones for an even count). None when no seed passes."""
    spec = next(t for t in study_report["tests"] if tests is None or t["name"] in tests)
    test, metric = spec["name"], spec["bars"][0].split(" ")[0]
    passing = [(r["tests"][test]["metrics"][metric], r["seed"]) for r in study_report["per_seed"] if _passes(r, tests)]
    passing = [(v, s) for v, s in passing if isinstance(v, (int, float)) and math.isfinite(v)]
    if not passing:
        return None
    passing.sort()
    return passing[(len(passing) - 1) // 2][1]


def add(name: str, study, out: Path, report: dict, seed: int | None = None, force: bool = False,
        tests: list[str] | None = None) -> Path:
    """Make (or replace, with force) the zoo entry `name` from the study's run of `seed` (default:
    pick()). tests: the entry stands for these tests of the study only (default: all of them)."""
    from animata.run.rundir import RunDir
    from animata.study.runner import stage_dir
    known = [t.name for t in study.tests]
    for t in tests or []:
        if t not in known:
            raise UserError(f"study {study.name} has no test {t!r} (its tests: {', '.join(known)})")
    seed = pick(report, tests) if seed is None else seed
    if seed is None:
        raise UserError(f"study {study.name}: no seed meets every bar{' of ' + ', '.join(tests) if tests else ''}, "
                        "so there is nothing for the zoo")
    row = next(r for r in report["per_seed"] if r["seed"] == seed)
    src = stage_dir(out, seed, study.last_stage)
    cfg, best = RunDir(src).load()
    from animata.study.runner import FINAL
    final = json.loads((out / f"seed-{seed}" / FINAL).read_text())
    chosen = final.get("genome", "best")  # "selected": the genome the study's validation chose, which it tested
    if chosen != "best":
        best = RunDir(src).genome_record(chosen)
    dest = ZOO_DIR / name
    if dest.exists() and not force:
        raise UserError(f"zoo entry {name} exists (use --force to replace it)")
    tmp = ZOO_DIR / f".{name}.tmp"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    for f in ENTRY_FILES:
        if (src / f).is_file():
            shutil.copyfile(src / f, tmp / f)
    if chosen != "best":  # the entry's best.json is the genome the held-out figures are of
        shutil.copyfile(src / f"{chosen}.json", tmp / "best.json")
    # the entry replays its copies of the creature and scenario (RunDir.world): its files name them by
    # their file alone, not by the folder of the machine the study ran on
    conf = tomllib.loads((tmp / "config.toml").read_text())
    record = json.loads((tmp / "best.json").read_text())
    for key, short in (("creature", lambda p: p.name), ("scenario", lambda p: p.stem)):
        value = conf["run"].get(key)
        if value and Path(value).is_absolute():
            conf["run"][key] = short(Path(value))
            if record.get(key) == value:
                record[key] = conf["run"][key]
    (tmp / "config.toml").write_text(tomli_w.dumps(conf))
    (tmp / "best.json").write_text(json.dumps(record))
    prov = {"name": name, "study": study.name, "behaviour": study.behaviour, "stage": study.last_stage.name,
            "seed": seed, "commit": report["commit"], "fitness": best["fitness"], "generation": best["generation"],
            "scenario": cfg.run.scenario if not cfg.run.scenario.endswith(".toml") else Path(cfg.run.scenario).name,
            "tests": tests or known,
            "held_out": {t: v["metrics"] for t, v in row["tests"].items() if t in (tests or known)},
            "bars": {t: v["bars"] for t, v in row["tests"].items() if t in (tests or known)},
            "study_seeds_passing": f"{sum(_passes(r, tests) for r in report['per_seed'])} of {report['seeds']}",
            "config": "config.toml", "genome": "the last stage's best" if chosen == "best" else
            f"chosen on the study's validation cases at generation {final.get('selected_at')}"}
    (tmp / PROVENANCE).write_text(json.dumps(prov, indent=1))
    if dest.exists():
        shutil.rmtree(dest)
    tmp.rename(dest)
    return dest
