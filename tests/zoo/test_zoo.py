"""The zoo keeps its creatures alive: every entry replays on its study's held-out tests, seeing and
with the sense zeroed, and meets the study's bars; zoo:NAME stands for a run folder; the entry is
picked by rule."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

from animata import zoo
from animata.run.rundir import RunDir
from animata.study import measure, spec

ANIMATA = [sys.executable, "-m", "animata"]


@pytest.mark.parametrize("name", zoo.names())
def test_entry_meets_its_study_bars_on_held_out_cases(name):
    prov = zoo.provenance(name)
    study = spec.load(prov["study"])
    entry = zoo.resolve(f"zoo:{name}")
    cfg, best = RunDir(entry).load()
    assert best["fitness"] == prov["fitness"] and best["generation"] == prov["generation"]
    for test in (t for t in study.tests if t.name in prov["tests"]):
        got = measure.measure(test, entry)  # seeing and with the test's sense zeroed
        failed = [b for b in got["bars"] if not b["passes"]]
        assert not failed, f"zoo:{name} no longer meets {test.name}: {failed}"
        # the replay is the one the study measured: the same figures. Bit for bit on the machine that
        # measured them; another CPU rounds MuJoCo's last bits differently and a 20-s walk grows that
        # (seen: 3e-6 relative on AMD), so 1e-3 here, still far below what another genome would give
        for k, v in prov["held_out"][test.name].items():
            assert got["metrics"][k] == pytest.approx(v, rel=1e-3, abs=1e-3, nan_ok=True), k


@pytest.mark.parametrize("name", zoo.names())
def test_entry_provenance_is_complete(name):
    prov = zoo.provenance(name)
    for key in ("study", "stage", "seed", "commit", "fitness", "generation", "tests", "held_out", "bars",
                "study_seeds_passing"):
        assert key in prov, key
    assert (zoo.resolve(f"zoo:{name}") / "config.toml").is_file()


def test_pick_takes_the_passing_seed_with_the_median_figure():
    def row(seed, v, ok):
        return {"seed": seed, "passes": ok, "tests": {"t": {"metrics": {"m": v}}}}
    rep = {"tests": [{"name": "t", "bars": ["m <= 30"]}],
           "per_seed": [row(0, 5.0, True), row(1, 1.0, False), row(2, 20.0, True), row(3, 12.0, True),
                        row(4, 9.0, False)]}
    assert zoo.pick(rep) == 3  # passing: 5, 12, 20 -> the median 12
    rep["per_seed"] = [row(0, 5.0, True), row(2, 20.0, True)]
    assert zoo.pick(rep) == 0  # an even count: the lower middle one
    rep["per_seed"] = [row(0, 5.0, False)]
    assert zoo.pick(rep) is None
    rep["per_seed"] = [row(0, 5.0, False), row(1, 7.0, False)]
    rep["per_seed"][0]["tests"]["t"]["passes"] = True  # it meets the bars of test t, not of every test
    assert zoo.pick(rep, ["t"]) == 0 and zoo.pick(rep) is None


def test_unknown_zoo_entry_is_one_line(tmp_path):
    for cmd in (["analyze", "zoo:unicorn", "--json"], ["render", "zoo:unicorn", "--out", str(tmp_path / "o")],
                ["evolve", "ground", "--init-from", "zoo:unicorn", "--out", str(tmp_path / "e")]):
        r = subprocess.run([*ANIMATA, *cmd], capture_output=True, text=True, timeout=120)
        assert r.returncode == 2, (cmd, r.stderr)
        assert r.stderr.strip().count("\n") == 0 and "unknown zoo entry 'unicorn'" in r.stderr, r.stderr
    assert not (tmp_path / "o").exists() and not (tmp_path / "e").exists()


def test_zoo_lists_every_entry():
    r = subprocess.run([*ANIMATA, "zoo", "--json"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert sorted(p["name"] for p in json.loads(r.stdout)) == zoo.names()


@pytest.mark.skipif(not zoo.names(), reason="the zoo holds no entry yet")
def test_render_of_a_zoo_entry_needs_out_and_writes_there(tmp_path):
    name = zoo.names()[0]
    r = subprocess.run([*ANIMATA, "render", f"zoo:{name}", "--no-video", "--quiet"], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 2 and "give --out DIR" in r.stderr
    before = sorted(p.name for p in zoo.resolve(f"zoo:{name}").iterdir())
    out = tmp_path / "seen"
    r = subprocess.run([*ANIMATA, "render", f"zoo:{name}", "--out", str(out), "--no-video", "--quiet"],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert (out / "viewer.html").stat().st_size > 100_000 and (out / "best.glb").is_file()
    assert sorted(p.name for p in zoo.resolve(f"zoo:{name}").iterdir()) == before  # the entry is untouched
