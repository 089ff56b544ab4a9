"""Measure finished study runs on cases their study never names: a second, fresh test set.

    python examples/fresh_cases.py animata/studies/heldout/ground-fresh.toml \\
        --run ground=/path/to/studies/ground --run ground-steer-only=/path/to/studies/ground-steer-only

The cases file holds [[tests]] tables as a study file does. Each is refused if it shares a bearing
or a scenario with a study's tests or validation, since those chose the recipe or the genome. Each
seed's final genome is measured (the one the validation chose, where the study has validation).
The script prints k of n seeds per bar and per case, and, with --json, writes the figures.
"""
import argparse
import json
import math
import sys
from pathlib import Path

from animata.config import read_toml
from animata.errors import UserError
from animata.study import runner, spec
from animata.study.measure import measure
from animata.storage import atomic_write_text


def fresh_tests(path: Path, study) -> tuple:
    """The [[tests]] of `path`, checked against the study's tests, validation and training bearings."""
    data = read_toml(path)
    tests = spec._tests(data.get("tests"), str(path), path.parent, "tests")
    spec._disjoint(tests, study.tests, f"{path} against {study.name}'s tests")
    if study.validation:
        spec._disjoint(tests, study.validation, f"{path} against {study.name}'s validation")
    return tests


def measure_study(study, out: Path, tests) -> dict:
    rows = {}
    for seed in study.seeds:
        final = out / f"seed-{seed}" / runner.FINAL
        if not final.is_file():
            continue
        genome = json.loads(final.read_text()).get("genome", "best")
        last = runner.stage_dir(out, seed, study.last_stage)
        rows[seed] = {t.name: measure(t, last, genome) for t in tests}
    return rows


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("cases", type=Path, help="a TOML file of [[tests]] tables")
    p.add_argument("--run", action="append", required=True, metavar="STUDY=DIR",
                   help="a study and the folder its runs are in (repeatable)")
    p.add_argument("--json", type=Path, help="write the figures here")
    a = p.parse_args()
    report = {}
    for item in a.run:
        name, _, folder = item.partition("=")
        study = spec.load(name)
        tests = fresh_tests(a.cases, study)
        rows = measure_study(study, Path(folder), tests)
        n = len(rows)
        print(f"{study.name}: {n} seeds measured")
        every = sum(all(r[t.name]["passes"] for t in tests) for r in rows.values())
        print(f"  every fresh bar: {every} of {n} seeds")
        for t in tests:
            for b in t.bars:
                held = sum(b.holds(r[t.name]["metrics"].get(b.metric)) for r in rows.values())
                vals = sorted(r[t.name]["metrics"].get(b.metric, math.nan) for r in rows.values())
                print(f"  {t.name}: {b.text()}: {held} of {n}   (per seed {', '.join(f'{v:.1f}' for v in vals)})")
        report[study.name] = {"seeds": n, "passed": every,
                        "per_seed": {str(s): {k: {"metrics": v["metrics"], "passes": v["passes"], "rows": v["rows"]}
                                              for k, v in r.items()} for s, r in rows.items()}}
    if a.json:
        atomic_write_text(a.json, json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except UserError as e:
        print(f"fresh_cases: {e}", file=sys.stderr)
        sys.exit(2)
