"""Studies: every study file validates; a tiny study runs end to end, is killed midway and resumes to
the same numbers; the report's figures are recomputed from the runs; bad study files are refused in
one line."""
from __future__ import annotations

import csv
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from animata.study import measure, report, runner, spec
from animata.world import scenario as scenario_mod

ANIMATA = [sys.executable, "-m", "animata"]

TINY = """
name = "tiny"
behaviour = "a tiny study for the tests"
seeds = [3, 4]
check_every = 1

[[stages]]
name = "first"
scenario = "ground"
set = { "ga.population" = 4, "episode.steps" = 30 }
generations = 2

[[stages]]
name = "second"
scenario = "ground"
set = { "ga.population" = 4, "episode.steps" = 30 }
generations = 1
init_from = "stage:first"

[[tests]]
name = "pursuit"
kind = "bearings"
control = "optical"
yaws = [60.0, -120.0]
seconds = 1.0
bars = [{ metric = "heading_error_deg", max = 170.0 }, { metric = "progress_bl", min = -1.0 }]
"""


@pytest.mark.parametrize("name", spec.names())
def test_every_study_file_validates(name):
    s = spec.load(name)
    assert len(s.seeds) >= spec.MIN_SEEDS
    for st in s.stages:
        cfg = runner.stage_config(s, st, s.seeds[0])  # the recipe, preset and sets resolve to a valid config
        assert cfg.run.generations >= 1
        if st.scenario.endswith(".toml"):
            assert Path(st.scenario).is_file(), st.scenario
    for t in s.tests:
        if "scenario" in t.params:
            sc = scenario_mod.load(t.params["scenario"])
            assert sc.patterns
            # a test set is never a training set: no stage trains on the held-out file
            assert all(Path(st.scenario).resolve() != Path(t.params["scenario"]).resolve() for st in s.stages)
        for b in t.bars:
            assert b.metric in measure.METRICS[t.kind]


def test_ground_held_out_bearings_are_not_trained_on():
    s = spec.load("ground")
    trained = {p.yaw_deg for p in scenario_mod.load("ground").patterns}
    validation = {90.0, -90.0, 135.0, -135.0}  # the bearings that chose the ground recipe
    for t in s.tests:
        assert not set(t.params["yaws"]) & (trained | validation)


def _bad(tmp_path, text: str) -> subprocess.CompletedProcess:
    p = tmp_path / "bad.toml"
    p.write_text(text)
    return subprocess.run([*ANIMATA, "study", "run", str(p), "--out", str(tmp_path / "out")], capture_output=True,
                          text=True, timeout=120)


@pytest.mark.parametrize("edit, fragment", [
    (("kind = \"bearings\"", "kind = \"teleport\""), "'kind' must be one of"),
    (("metric = \"heading_error_deg\"", "metric = \"happiness\""), "is not measured by kind"),
    (("init_from = \"stage:first\"", "init_from = \"stage:nowhere\""), "names no earlier stage"),
    (("seeds = [3, 4]", "seeds = [3, 3]"), "repeats a seed"),
    (("check_every = 1", "check_every = -1"), "'check_every' must be an integer"),
    (("seconds = 1.0", "seconds = 1.0\nwings = 2"), "unknown key(s) wings"),
])
def test_bad_study_file_is_refused_in_one_line(tmp_path, edit, fragment):
    r = _bad(tmp_path, TINY.replace(*edit))
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and fragment in lines[0], r.stderr
    assert not (tmp_path / "out").exists()  # nothing written


def test_unknown_study_named(tmp_path):
    r = subprocess.run([*ANIMATA, "study", "report", "no-such-study"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "unknown study 'no-such-study'" in r.stderr and "ground" in r.stderr


def _study_file(tmp_path) -> Path:
    p = tmp_path / "tiny.toml"
    p.write_text(TINY)
    return p


def _numbers(out: Path, s) -> dict:
    """What must not depend on an interruption: every history row but its timings, every best genome,
    every check's figures."""
    got = {}
    for seed in s.seeds:
        for st in s.stages:
            d = runner.stage_dir(out, seed, st)
            with open(d / "history.csv", newline="") as fh:
                got[seed, st.name, "history"] = [(r["generation"], r["best"], r["mean"], r["std"], r["best_so_far"])
                                                 for r in csv.DictReader(fh)]
            got[seed, st.name, "best"] = json.loads((d / "best.json").read_text())["genome"]
        checks = json.loads((out / f"seed-{seed}" / runner.CHECKS).read_text())
        got[seed, "checks"] = [(c["stage"], c["generation"], c["tests"]) for c in checks]
        got[seed, "final"] = json.loads((out / f"seed-{seed}" / runner.FINAL).read_text())["tests"]["pursuit"]["metrics"]
    return got


@pytest.mark.slow
def test_tiny_study_killed_midway_resumes_to_the_same_numbers(tmp_path):
    study_path = _study_file(tmp_path)
    s = spec.load(str(study_path))
    whole = tmp_path / "whole"
    r = subprocess.run([*ANIMATA, "study", "run", str(study_path), "--out", str(whole)], capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    # the same study, interrupted as soon as its first chunk has saved a generation. On a loaded
    # machine this test's process may be kept off the CPU until the whole tiny study has finished:
    # then nothing was interrupted, and it tries again in a fresh folder (at most three times)
    for attempt in range(3):
        cut = tmp_path / f"cut{attempt}"
        # SIGINT as at a terminal: a test run started in the background inherits it ignored, and
        # animata leaves an inherited ignore as it is (animata/cli/main.py)
        p = subprocess.Popen([*ANIMATA, "study", "run", str(study_path), "--out", str(cut)], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True, start_new_session=True,
                             preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
        first = cut / "seed-3" / "first" / "history.csv"
        t0 = time.monotonic()
        while not first.is_file() and time.monotonic() - t0 < 300 and p.poll() is None:
            time.sleep(0.05)
        os.killpg(p.pid, signal.SIGINT)  # Ctrl-C at a terminal reaches the whole group
        _, err = p.communicate(timeout=300)
        if not (p.returncode == 0 and (cut / "seed-4" / runner.FINAL).exists()):
            break
    assert p.returncode == 130, err
    assert "rerun 'animata study run" in err or "interrupted" in err
    assert not (cut / "seed-4" / runner.FINAL).exists()  # it stopped, it did not run on
    r = subprocess.run([*ANIMATA, "study", "run", str(study_path), "--out", str(cut)], capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert _numbers(cut, s) == _numbers(whole, s)

    # the report, recomputed here from the run folders
    docs = tmp_path / "docs"
    r = subprocess.run([*ANIMATA, "study", "report", str(study_path), "--out", str(whole), "--docs", str(docs),
                        "--json"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    rep = json.loads((docs / "tiny.json").read_text())
    assert (docs / "tiny.md").is_file() and (docs / "tiny-pursuit.png").stat().st_size > 1000
    finals = {seed: json.loads((whole / f"seed-{seed}" / runner.FINAL).read_text()) for seed in s.seeds}
    assert rep["seeds"] == 2 and rep["passed"] == sum(f["passes"] for f in finals.values())
    assert rep["success_rate"] == rep["passed"] / 2
    for b, bar in zip([b for b in rep["bars"] if b["test"] == "pursuit"], s.tests[0].bars):
        assert b["passed"] == sum(bar.holds(f["tests"]["pursuit"]["metrics"][bar.metric]) for f in finals.values())
    he = [f["tests"]["pursuit"]["metrics"]["heading_error_deg"] for f in finals.values()]
    assert math.isclose(rep["metrics"]["pursuit"]["heading_error_deg"]["median"], float(np.median(he)))
    for row in rep["per_seed"]:
        last = runner.stage_dir(whole, row["seed"], s.last_stage)
        assert row["fitness"] == json.loads((last / "best.json").read_text())["fitness"]
        cost = json.loads((whole / f"seed-{row['seed']}" / "cost.json").read_text())
        assert math.isclose(row["wall_s"], sum(c["wall_s"] for c in cost.values()))
        checks = json.loads((whole / f"seed-{row['seed']}" / runner.CHECKS).read_text())
        first_pass = next((c for c in checks if c["passes"]), None)
        if first_pass is None:
            assert row["time_to_bar_s"] is None
        else:  # the training's wall time up to the first passing check, earlier stages included
            want = 0.0
            for st in s.stages:
                for ch in cost[st.name]["chunks"]:
                    if st.name != first_pass["stage"] or ch["to_generation"] <= first_pass["generation"]:
                        want += ch["wall_s"]
                if st.name == first_pass["stage"]:
                    break
            assert math.isclose(row["time_to_bar_s"], want)
    # the second stage started from the first's best genome
    init = json.loads((runner.stage_dir(whole, 3, s.stages[1]) / "init.json").read_text())
    assert init["genome"] == json.loads((runner.stage_dir(whole, 3, s.stages[0]) / "best.json").read_text())["genome"]


def test_median_with_failures_counts_never_as_never():
    assert report._median_with_failures([10.0, 20.0, None]) == 20.0
    assert report._median_with_failures([10.0, None, None]) is None
    assert report._median_with_failures([10.0, 30.0]) == 20.0


def test_bar_holds():
    b = spec.Bar("x", min=1.0, max=2.0)
    assert b.holds(1.5) and b.holds(1.0) and not b.holds(2.5) and not b.holds(math.nan) and not b.holds(None)


VALIDATED = """
name = "validated"
behaviour = "a tiny study whose final genome the validation chooses"
seeds = [5]
check_every = 1

[[stages]]
name = "walk"
scenario = "ground"
set = { "ga.population" = 4, "episode.steps" = 30 }
generations = 3

[[validation]]
name = "pursuit-validation"
kind = "bearings"
control = "optical"
yaws = [90.0, -135.0]
seconds = 1.0
bars = [{ metric = "heading_error_deg", max = 90.0 }, { metric = "progress_bl", min = 0.01 }]

[[tests]]
name = "pursuit"
kind = "bearings"
control = "optical"
yaws = [60.0, -120.0]
seconds = 1.0
bars = [{ metric = "heading_error_deg", max = 170.0 }]
"""


def test_validation_score_counts_bars_then_margins():
    s = spec.parse(__import__("tomllib").loads(VALIDATED), Path("/tmp/validated.toml"))
    v = s.validation
    held, margin = runner.validation_score({"pursuit-validation": {"metrics": {"heading_error_deg": 45.0,
                                                                              "progress_bl": 0.0}}}, v)
    # 45 <= 90 holds, by half the threshold; 0 >= 0.01 fails, by one threshold (clipped to -1)
    assert held == 1 and math.isclose(margin, 0.5 - 1.0)
    held, margin = runner.validation_score({"pursuit-validation": {"metrics": {"heading_error_deg": float("nan"),
                                                                              "progress_bl": 0.02}}}, v)
    assert held == 1 and math.isclose(margin, -1.0 + 1.0)


def test_pick_takes_the_most_bars_then_the_margin_then_the_later_check():
    checks = [{"stage": "walk", "generation": 1, "validation": {}, "validation_score": [1, 0.9]},
              {"stage": "walk", "generation": 2, "validation": {}, "validation_score": [2, -0.5]},
              {"stage": "walk", "generation": 3, "validation": {}, "validation_score": [2, -0.5]},
              {"stage": "walk", "generation": 4, "validation": {}, "validation_score": [1, 2.0]},
              {"stage": "other", "generation": 5, "validation": {}, "validation_score": [9, 9.0]},
              {"stage": "walk", "generation": 6}]  # no validation: never a candidate
    assert runner.pick(checks, "walk")["generation"] == 3
    assert runner.pick(checks[-1:], "walk") is None


@pytest.mark.parametrize("edit, fragment", [
    (("yaws = [90.0, -135.0]", "yaws = [90.0, 60.0]"), "shares bearing(s) 60 with test pursuit"),
    (("check_every = 1", "check_every = 0"), "[[validation]] needs check_every > 0"),
])
def test_validation_that_is_a_test_case_is_refused(tmp_path, edit, fragment):
    r = _bad(tmp_path, VALIDATED.replace(*edit))
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and fragment in lines[0], r.stderr


def test_ground_validation_is_neither_trained_on_nor_tested():
    s = spec.load("ground")
    trained = {(p.yaw_deg, float(p.lights[0].brightness)) for p in scenario_mod.load("ground").patterns}
    tested = {(float(y), float(t.params["brightness"])) for t in s.tests for y in t.params["yaws"]}
    val = {(float(y), float(v.params["brightness"])) for v in s.validation for y in v.params["yaws"]}
    assert len(s.validation) == 2 and val and not val & (trained | tested)


def test_validation_chooses_the_final_genome_among_the_checks(tmp_path):
    p = tmp_path / "validated.toml"
    p.write_text(VALIDATED)
    s = spec.load(str(p))
    out = tmp_path / "out"
    r = subprocess.run([*ANIMATA, "study", "run", str(p), "--out", str(out)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    seed_dir = out / "seed-5"
    checks = json.loads((seed_dir / runner.CHECKS).read_text())
    assert [c["generation"] for c in checks] == [1, 2, 3]
    for c in checks:  # every check's score is recomputed from its own figures
        assert tuple(c["validation_score"]) == runner.validation_score(c["validation"], s.validation)
    best = max(checks, key=lambda c: (tuple(c["validation_score"]), c["generation"]))
    final = json.loads((seed_dir / runner.FINAL).read_text())
    assert final["selected_at"] == best["generation"] and final["genome"] == "selected"
    last = runner.stage_dir(out, 5, s.last_stage)
    kept = json.loads((seed_dir / runner.PICKS / f"walk-{best['generation']}.json").read_text())
    assert json.loads((last / "selected.json").read_text())["genome"] == kept["genome"]
    # the final test figures are the chosen genome's, replayed again here
    again = measure.measure(s.tests[0], last, "selected")
    assert again["metrics"] == final["tests"]["pursuit"]["metrics"]
    # rerunning changes nothing
    before = (seed_dir / runner.FINAL).read_text()
    r = subprocess.run([*ANIMATA, "study", "run", str(p), "--out", str(out)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0 and (seed_dir / runner.FINAL).read_text() == before
    docs = tmp_path / "docs"
    r = subprocess.run([*ANIMATA, "study", "report", str(p), "--out", str(out), "--docs", str(docs)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    md = (docs / "validated.md").read_text()
    assert "Choice of the final genome on validation cases" in md
    assert f"| 5 | {best['generation']} |" in md
    # a second held-out set, after the runs (examples/fresh_cases.py): the chosen genome's figures
    fresh = tmp_path / "fresh.toml"
    fresh.write_text(VALIDATED[VALIDATED.index("[[tests]]"):].replace('"pursuit"', '"pursuit-fresh"')
                     .replace("[60.0, -120.0]", "[40.0, -100.0]"))
    root = Path(__file__).parents[2]
    script = root / "examples" / "fresh_cases.py"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(x for x in (str(root), os.environ.get("PYTHONPATH")) if x)}
    r = subprocess.run([sys.executable, str(script), str(fresh), "--run", f"{p}={out}", "--json", str(tmp_path / "f.json")],
                       capture_output=True, text=True, timeout=300, env=env)
    assert r.returncode == 0, r.stderr
    got = json.loads((tmp_path / "f.json").read_text())["validated"]
    fresh_test = spec._tests(__import__("tomllib").loads(fresh.read_text())["tests"], "fresh", tmp_path, "tests")[0]
    assert got["per_seed"]["5"]["pursuit-fresh"]["metrics"] == measure.measure(fresh_test, last, "selected")["metrics"]
    assert "1 seeds measured" in r.stdout
    # a case the study already tests (or validates on) is refused, in one line
    fresh.write_text(fresh.read_text().replace("[40.0, -100.0]", "[40.0, -120.0]"))
    r = subprocess.run([sys.executable, str(script), str(fresh), "--run", f"{p}={out}"],
                       capture_output=True, text=True, timeout=300, env=env)
    assert r.returncode == 2 and "shares bearing(s) -120" in r.stderr and len(r.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("arm", [n for n in spec.names() if spec.load(n).arm_of])
def test_an_arm_is_judged_exactly_as_its_study(arm):
    a = spec.load(arm)
    parent = spec.load(a.arm_of)
    assert a.tests == parent.tests and a.validation == parent.validation
    assert a.seeds == parent.seeds and a.check_every == parent.check_every


def test_an_arm_with_validation_but_no_tests_is_refused(tmp_path):
    arm = ('name = "arm"\nbehaviour = "x"\nseeds = [1]\narm_of = "ground"\ncheck_every = 5\n'
           '[[stages]]\nname = "walk"\nscenario = "ground"\n')
    val = VALIDATED[VALIDATED.index("[[validation]]"):VALIDATED.index("[[tests]]")]
    r = _bad(tmp_path, arm + val)
    assert r.returncode == 2 and "takes its validation from 'ground' too" in r.stderr, r.stderr


@pytest.mark.parametrize("name", [n for n in spec.names() if any(t.kind == "bearings" for t in spec.load(n).tests)])
def test_no_stage_trains_on_a_test_or_validation_bearing(name):
    """A bearings study's cases (start yaw, sign of the light) are held out from every training
    pattern of every stage, its arms' extra patterns included."""
    s = spec.load(name)
    cases = {(float(y), float(t.params.get("brightness", 1.0)) > 0) for t in s.tests + s.validation
             for y in t.params.get("yaws", [])}
    for st in s.stages:
        sc = scenario_mod.load(st.scenario)
        trained = {(float(p.yaw_deg), float(p.lights[0].brightness) > 0) for p in sc.patterns if p.lights}
        assert not trained & cases, (st.name, trained & cases)


@pytest.mark.parametrize("name", [n for n in spec.names()
                                  if any(st.init_from.startswith("zoo:") for st in spec.load(n).stages)])
def test_a_stage_that_starts_from_a_zoo_entry_has_its_controller(name):
    """--init-from zoo:NAME takes the entry's genome only: the stage's controller must have as many
    genes, or the run is refused before its first generation."""
    import tomllib
    from animata import zoo
    from animata.control.controller import layout_for
    from animata.world.load import load_world
    for st in spec.load(name).stages:
        if not st.init_from.startswith("zoo:"):
            continue
        cfg = runner.stage_config(spec.load(name), st, 0)
        genome = json.loads((zoo.resolve(st.init_from) / "best.json").read_text())["genome"]
        entry = tomllib.loads((zoo.resolve(st.init_from) / "config.toml").read_text())
        assert layout_for(load_world(cfg), cfg).n_genes == len(genome), (name, st.name)
        assert cfg.cpg.steering == entry["cpg"].get("steering", 0.0)
