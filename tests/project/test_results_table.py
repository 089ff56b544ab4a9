"""examples/results_table.py: one row per study file, figures read from the study reports, and the
tables in README.md and docs/results.md are the ones it makes now (regenerate them with
`python examples/results_table.py --write README.md --write docs/results.md`)."""
from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "examples" / "results_table.py"


def _module():
    spec = importlib.util.spec_from_file_location("results_table", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _between(text: str, mod) -> str:
    return text.split(mod.MARK_BEGIN, 1)[1].split(mod.MARK_END, 1)[0].strip("\n")


def test_one_row_per_study_file():
    from animata.study import spec
    mod = _module()
    names = sorted(p.stem for p in (ROOT / "animata" / "studies").glob("*.toml"))
    behaviours = [n for n in names if not spec.load(n).arm_of]  # the arms belong to docs/optimizers.md
    rows = mod.table(ROOT).splitlines()[2:]
    assert len(rows) == len(behaviours) >= 8
    for n in names:
        assert sum(f"`animata study run {n}`" in r for r in rows) == (0 if n not in behaviours else 1)


def test_readme_and_results_hold_the_current_table():
    mod = _module()
    for f in (ROOT / "README.md", ROOT / "docs" / "results.md"):
        assert _between(f.read_text(), mod) == mod.table(f.parent), (
            f"{f.name}'s results table is out of date: run "
            "python examples/results_table.py --write README.md --write docs/results.md")


def test_a_report_gives_k_of_n_the_median_and_the_link(tmp_path):
    mod = _module()
    from animata.study import spec
    study = spec.load("obstacle")
    reports = tmp_path / "studies"
    reports.mkdir()
    rep = {"seeds": 5, "finished": 4, "passed": 3, "wall_s": 4 * 1800.0,
           "metrics": {"avoidance": {"pass_share": {"median": 0.75, "q1": 0.5, "q3": 1.0, "n": 4}}},
           "per_seed": [{"finished": True, "wall_s": w} for w in (1500.0, 1700.0, 1900.0, 2100.0)]
           + [{"finished": False, "wall_s": 300.0}]}
    (reports / "obstacle.json").write_text(json.dumps(rep))
    row = mod.row(study, reports, tmp_path)
    assert row[2] == "3 of 5 (4 finished)"
    assert row[3] == "avoidance: pass_share 0.75 [0.5, 1]"
    assert row[5] == "30 min a seed, 2 h 00 min in all"  # the median of the four finished seeds: 1,800 s
    assert "[report]" not in row[6]  # no report page, no link
    (reports / "obstacle.md").write_text("# Study `obstacle`\n")
    assert row[6] != mod.row(study, reports, tmp_path)[6]
    assert mod.row(study, reports, tmp_path)[6].endswith("[report](studies/obstacle.md)")
    assert mod.row(study, reports, tmp_path / "docs")[6].endswith("[report](../studies/obstacle.md)")


def test_write_replaces_between_the_markers_and_refuses_a_file_without_them(tmp_path):
    mod = _module()
    good = tmp_path / "page.md"
    good.write_text(f"before\n{mod.MARK_BEGIN}\nold table\n{mod.MARK_END}\nafter\n")
    bare = tmp_path / "bare.md"
    bare.write_text("no markers here\n")
    r = subprocess.run([sys.executable, str(SCRIPT), "--write", str(good), "--write", str(bare)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert len(r.stderr.strip().splitlines()) == 1 and "bare.md" in r.stderr and "Traceback" not in r.stderr
    assert "old table" in good.read_text()  # nothing is written when one file is refused
    assert bare.read_text() == "no markers here\n"
    r = subprocess.run([sys.executable, str(SCRIPT), "--write", str(good)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    text = good.read_text()
    assert text.startswith(f"before\n{mod.MARK_BEGIN}\n| behaviour |") and text.endswith(f"{mod.MARK_END}\nafter\n")
    assert "old table" not in text
