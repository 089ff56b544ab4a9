"""Fuzzing what a user can hand `animata evolve`: a scenario TOML, config values (--set) and
command-line options, drawn by hypothesis (derandomized: the same examples every run, no example
database). Every input must either run one tiny generation (exit 0, a complete run directory) or
be refused with exit 2 and one line: never a traceback, never another exit code, and never a
changed file in an existing run directory (one in --out's default place, runs/ground, and one
beside it).
"""
from __future__ import annotations

import hashlib
import math
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

pytestmark = pytest.mark.slow

NASTY_FLOATS = [math.nan, math.inf, -math.inf, 0.0, -0.0, -9.81, 9.81, 1e12, -1e12, 1e308, -1.0, 0.5, 2.0]


def floats(lo: float = -20.0, hi: float = 20.0):
    return st.one_of(st.sampled_from(NASTY_FLOATS), st.floats(lo, hi, allow_nan=False))


def vec(n: int):
    return st.lists(floats(), min_size=n, max_size=n)


light = st.fixed_dictionaries({"pos": st.one_of(vec(3), vec(2))},
                              optional={"brightness": floats(-1.5, 1.5), "falloff": floats(-1, 5)})
pattern = st.fixed_dictionaries({}, optional={
    "name": st.text("ABCxyz", max_size=3), "start": vec(2), "start_z": floats(-1, 3), "yaw_deg": floats(-360, 360),
    "lights": st.lists(light, max_size=2)})
solid = st.fixed_dictionaries({"pos": vec(3)}, optional={
    "shape": st.sampled_from(["box", "cylinder", "sphere", "cone"]), "size": st.lists(floats(-1, 2), max_size=3),
    "brightness": floats(-1.5, 1.5)})
world = st.fixed_dictionaries({}, optional={
    "gravity": floats(), "air_density": floats(-1, 1000), "floor": st.booleans(), "floor_size": floats(-1, 500),
    "floor_friction": floats(-1, 3), "water_surface": floats(-2, 3), "terrain": st.lists(solid, max_size=1)})
scenario = st.fixed_dictionaries({"name": st.text("abc", min_size=0, max_size=4)}, optional={
    "world": world, "patterns": st.lists(pattern, max_size=3), "obstacles": st.lists(solid, max_size=2),
    "creatures": st.fixed_dictionaries({}, optional={"count": st.sampled_from([0, 1, 2, 65]),
                                                     "layout": st.sampled_from(["row", "ring", "heap"])}),
    "unknown": st.just(1)})

# --set values: per key, first the ones that are fine, then out of range, of the wrong type or absurd
SET_VALUES = {
    "ann.hidden": ([0, 2], [-1, 2**70, "x"]), "ann.temperature": ([4.0], [1.0, 0.0, -1.0, math.nan]),
    "ann.light_gain": ([1.0, 8.0], [0.0, 1e9]), "cpg.posture": ([0.0, 1.0], [-1.0, 6.0]),
    "cpg.inhibitors": ([0, 2], [3, -2]), "cpg.dt_substeps": ([1, 2], [0]), "episode.substeps": ([0, 1, 2], [-1, 2**70]),
    "episode.control_hz": ([60.0, 1.0, 1e4], [0.0, -60.0, math.inf]),
    "episode.integrator": (["euler", "rk4"], ["magic"]), "episode.max_speed": ([20.0, 1e-9], [0.0]),
    "ga.elite": ([0, 1], [-1, 10]), "ga.tournament": ([1, 3], [0, 2**70]),
    "ga.mutation_rate": ([0.0, 1.0], [1.5, math.nan]), "ga.init_range": ([1.0, 1e300], [0.0]),
    "run.optimizer": (["ga", "cmaes"], ["de"]), "cmaes.sigma0": ([0.3], [0.0, -1.0]),
    "sensors.omega_max": ([10.0], [0.0]), "nosuch.key": ([], [1]), "ga.nosuch": ([], [1]),
}


def set_value(key: str, v) -> str:
    if isinstance(v, str):
        return f"{key}={v}"
    if isinstance(v, float) and not math.isfinite(v):
        return f"{key}={'nan' if math.isnan(v) else ('inf' if v > 0 else '-inf')}"
    return f"{key}={v!r}"


def sets(which: int):
    keys = sorted(k for k in SET_VALUES if SET_VALUES[k][which])
    return st.lists(st.sampled_from(keys).flatmap(
        lambda k: st.sampled_from(SET_VALUES[k][which]).map(lambda v: set_value(k, v))), min_size=1, max_size=2)


good_light = st.fixed_dictionaries({"pos": st.lists(st.floats(-5, 5), min_size=3, max_size=3)},
                                   optional={"brightness": st.floats(-1, 1), "falloff": st.floats(0, 2)})
good_pattern = st.fixed_dictionaries({"lights": st.lists(good_light, min_size=1, max_size=1)}, optional={
    "start": st.lists(st.floats(-5, 5), min_size=2, max_size=2), "start_z": st.floats(0.1, 1.0),
    "yaw_deg": st.floats(-180, 180)})
good_scenario = st.fixed_dictionaries({"name": st.just("fuzz"), "patterns": st.lists(good_pattern, min_size=1,
                                                                                     max_size=2)}, optional={
    "world": st.fixed_dictionaries({}, optional={"gravity": st.floats(0, 20), "floor_friction": st.floats(0, 2),
                                                 "water_surface": st.floats(0.05, 2.0)}),
    "creatures": st.fixed_dictionaries({}, optional={"count": st.integers(1, 2)})})
# One input at a time is broken (or none): each example is a tiny run that works, or one that
# differs from it in one place; every part is broken in a few examples of its own.
VALID = {"scenario": st.one_of(st.sampled_from(["ground", "water"]), good_scenario.map(tomli_w.dumps)),
         "population": st.integers(3, 5), "steps": st.integers(1, 30), "workers": st.sampled_from([0, 1, 2]),
         "seed": st.integers(0, 2**63 - 1), "set": st.one_of(st.just([]), sets(0)), "out": st.just("fresh")}
WILD = {"world": world, "patterns": st.lists(pattern, max_size=3), "obstacles": st.lists(solid, max_size=2),
        "creatures": st.fixed_dictionaries({}, optional={"count": st.sampled_from([0, 1, 2, 65]),
                                                         "layout": st.sampled_from(["row", "ring", "heap"]),
                                                         "spacing": floats(-1, 5)}),
        "name": st.sampled_from(["", 3]), "unknown": st.just(1)}
# a working scenario with one of its parts replaced by a wild one
mutated = st.tuples(good_scenario, st.sampled_from(sorted(WILD))).flatmap(
    lambda t: WILD[t[1]].map(lambda v: {**t[0], t[1]: v}))
BROKEN = {"scenario-file": st.one_of(mutated, scenario).map(tomli_w.dumps), "scenario-text": st.text(max_size=40),
          "scenario-name": st.sampled_from(["atlantis", "nowhere/scenario.toml"]),
          "population": st.sampled_from([0, 1, -3, 2**63, 2**70, 10**7]),
          "steps": st.sampled_from([0, -1, 2**70, 10**9 + 1]), "workers": st.sampled_from([-1, 10**6]),
          "seed": st.sampled_from([-1, 2**63]), "set": sets(1), "out": st.sampled_from(["", "existing"])}
PARTS = ["none-builtin", "none-file", *BROKEN]


def user_input(broken: str):
    parts = dict(VALID)
    if broken == "none-builtin":
        parts["scenario"] = st.sampled_from(["ground", "water", "swarm"])
    elif broken == "none-file":
        parts["scenario"] = good_scenario.map(tomli_w.dumps)
    elif broken.startswith("scenario"):
        parts["scenario"] = BROKEN[broken]
    else:
        parts[broken] = BROKEN[broken]
    return st.fixed_dictionaries(parts)


def snapshot(d: Path) -> dict[str, str]:
    return {str(p.relative_to(d)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(d.rglob("*")) if p.is_file()}


def animata(*args, cwd) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "animata", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, timeout=600, env=dict(os.environ, PYTHONUNBUFFERED="1"))


@pytest.fixture(scope="module")
def place(tmp_path_factory) -> Path:
    """A folder holding a finished run where `--out` defaults to (runs/ground) and another one."""
    t = tmp_path_factory.mktemp("fuzz")
    r = animata("evolve", "ground", "--population", "3", "--steps", "10", "--generations", "1", "--workers", "1",
                "--no-render", "--no-progress", "--out", "runs/ground", cwd=t)
    assert r.returncode == 0, r.stderr
    shutil.copytree(t / "runs" / "ground", t / "existing")
    return t


@pytest.mark.parametrize("broken", PARTS)
def test_any_input_runs_or_is_refused_in_one_line(place, broken):
    @settings(max_examples=6, derandomize=True, database=None, deadline=None,
              suppress_health_check=[HealthCheck.too_slow])
    @given(case=user_input(broken))
    def check(case):
        one_input(place, dict(case, broken=broken))
    check()


def one_input(place: Path, case: dict) -> None:
    before = {d: snapshot(place / d) for d in ("runs/ground", "existing")}
    work = Path(tempfile.mkdtemp(dir=place, prefix="case-"))
    src = case["scenario"]
    if src in ("ground", "water", "swarm", "atlantis", "nowhere/scenario.toml"):
        sc = src
    else:
        (work / "scenario.toml").write_text(src)
        sc = work / "scenario.toml"
    target = {"fresh": work / "run", "": "", "existing": place / "existing"}[case["out"]]
    argv = ["evolve", sc, "--population", case["population"], "--steps", case["steps"], "--workers",
            case["workers"], "--seed", case["seed"], "--generations", "1", "--no-render", "--no-progress",
            "--out", target]
    for s in case["set"]:
        argv += ["--set", s]
    r = animata(*argv, cwd=place)
    text = r.stdout + r.stderr
    if os.environ.get("FUZZ_LOG"):
        print("FUZZ", r.returncode, case["broken"], r.stderr.strip().splitlines()[-1:] if r.stderr.strip() else "")
    assert "Traceback" not in text, (argv, text[-3000:])
    assert r.returncode in (0, 2), (argv, r.returncode, text[-3000:])
    if r.returncode == 2:
        err = [line for line in r.stderr.splitlines() if line.strip() and not line.startswith("animata: warning:")]
        assert len(err) == 1 and err[0].startswith("animata: error: "), (argv, r.stderr)
        assert not (work / "run").exists(), (argv, "a refused input created its run directory")
    else:
        assert not case["broken"].startswith(("out", "population", "steps", "workers", "seed")), \
            (argv, "an input that should have been refused ran")
        assert (work / "run" / "checkpoint.json").is_file() and (work / "run" / "history.csv").is_file()
    assert {d: snapshot(place / d) for d in before} == before, (argv, "an existing run directory changed")
    shutil.rmtree(work)
