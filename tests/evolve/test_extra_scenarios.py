"""run.extra_scenarios (`animata evolve SCENARIO --extra-scenario OTHER`): one genome trained in
several worlds at once, eq. (13)'s sum running over the patterns of all of them."""
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from animata import config, fitness
from animata.errors import UserError

ROOT = Path(__file__).resolve().parents[2]
SWARM8 = ROOT / "examples" / "scenarios" / "swarm-8-train.toml"


def _evolve(cwd, out, *extra, generations=2):
    return subprocess.run([sys.executable, "-m", "animata", "evolve", "swarm", "--preset", "quick",
                           "--population", "4", "--generations", str(generations), "--steps", "45",
                           "--seed", "5", "--workers", "1", "--no-render", "--no-progress", "--out", out,
                           "--set", "episode.physics=fast", *extra],
                          capture_output=True, text=True, timeout=900, cwd=cwd)


@pytest.fixture(scope="module")
def mixed(tmp_path_factory):
    """The swarm of four trained together with the eight of swarm-8-train.toml (a copy of it, so
    that a test may change the original)."""
    cwd = tmp_path_factory.mktemp("mixed")
    shutil.copy(SWARM8, cwd / "eight.toml")
    r = _evolve(cwd, "run", "--extra-scenario", "eight.toml", "--extra-weight", "2.5")
    assert r.returncode == 0, r.stderr[-2000:]
    return cwd


def _analyze(run, *args):
    r = subprocess.run([sys.executable, "-m", "animata", "analyze", str(run), "--all-patterns", "--json", *args],
                       capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads(r.stdout)


@pytest.mark.slow
def test_the_fitness_is_the_sum_of_each_worlds_own_and_each_world_replays_its_share_exactly(mixed):
    best = json.loads((mixed / "run" / "best.json").read_text())
    (extra,) = best["extra_scenarios"]
    assert extra["scenario"] == str(mixed / "eight.toml")  # resolved: a resume elsewhere finds it
    assert len(best["pattern_fitness"]) == 2 and len(extra["pattern_fitness"]) == 2  # A and B in both
    # eq. (13) over all four patterns: each world's fitness is its patterns' sum
    assert best["scenario_fitness"] == pytest.approx(sum(best["pattern_fitness"]), rel=1e-12)
    assert extra["fitness"] == pytest.approx(sum(extra["pattern_fitness"]), rel=1e-12)
    assert extra["weight"] == 2.5 and best["fitness"] == best["scenario_fitness"] + 2.5 * extra["fitness"]
    assert extra["fitness"] != 0.0 and best["scenario_fitness"] != 0.0
    # the run's own world: the replay is the fitness run, bit for bit
    own = _analyze(mixed / "run")
    assert [r["replay_pattern_fitness"] for r in own] == best["pattern_fitness"]
    assert all(r["fitness_check"] == "match" for r in own)
    # the extra world (8 creatures), replayed one simulation at a time: the same numbers exactly
    eight = _analyze(mixed / "run", "--scenario", str(mixed / "eight.toml"))
    assert [r["replay_pattern_fitness"] for r in eight] == extra["pattern_fitness"]
    assert [len(r["creatures"]) for r in eight] == [8, 8] and [len(r["creatures"]) for r in own] == [4, 4]


@pytest.mark.slow
def test_the_run_keeps_a_copy_of_each_extra_scenario_and_resumes_bit_for_bit_without_the_original(mixed, tmp_path):
    run = mixed / "run"
    copy = run / "scenario-extra-1.toml"
    assert copy.read_bytes() == SWARM8.read_bytes()
    cfg = config.from_dict(config.read_toml(run / "config.toml"), "config.toml")
    assert cfg.run.extra_scenarios == [str(mixed / "eight.toml")] and cfg.run.extra_weights == [2.5]
    # three generations straight against two, the original deleted, then a resume to three
    straight = _evolve(mixed, str(tmp_path / "straight"), "--extra-scenario", "eight.toml", "--extra-weight", "2.5",
                       generations=3)
    assert straight.returncode == 0, straight.stderr[-2000:]
    shutil.copytree(run, tmp_path / "resumed")
    (mixed / "eight.toml").rename(mixed / "moved.toml")
    try:
        r = subprocess.run([sys.executable, "-m", "animata", "evolve", "swarm", "--out", str(tmp_path / "resumed"),
                            "--resume", "--generations", "3", "--no-render", "--no-progress"],
                           capture_output=True, text=True, timeout=900, cwd=mixed)
    finally:
        (mixed / "moved.toml").rename(mixed / "eight.toml")
    assert r.returncode == 0, r.stderr[-2000:]
    a = json.loads((tmp_path / "straight" / "best.json").read_text())
    b = json.loads((tmp_path / "resumed" / "best.json").read_text())
    assert a == b
    hist = lambda p: [row.split(",")[:6] for row in (p / "history.csv").read_text().splitlines()]
    assert hist(tmp_path / "straight") == hist(tmp_path / "resumed")


@pytest.mark.slow
def test_the_extra_world_changes_what_is_selected(mixed, tmp_path):
    """The same seed without the eight: generation 0 is the same population, scored in one world,
    so its fitness is the mixed run's own-world share of some individual, never the sum."""
    r = _evolve(mixed, str(tmp_path / "alone"), generations=1)
    assert r.returncode == 0, r.stderr[-2000:]
    alone = json.loads((tmp_path / "alone" / "generation0.json").read_text())
    both = json.loads((mixed / "run" / "generation0.json").read_text())
    assert "extra_scenarios" not in alone
    assert both["fitness"] != alone["fitness"]
    if both["genome"] == alone["genome"]:  # the same individual won: its own-world share is the lone score
        assert both["scenario_fitness"] == alone["fitness"]


@pytest.mark.slow
@pytest.mark.parametrize("args, message", [
    (["--extra-scenario", "nosuch"], "unknown scenario 'nosuch'"),
    (["--extra-scenario", "water", "--engine", "ray"], "run.extra_scenarios is supported by --engine local and warp only"),
    (["--set", "run.extra_scenarios=[1]"], "run.extra_scenarios must be a list of scenario names"),
    (["--set", "run.extra_scenarios=\"water\""], "'run.extra_scenarios' must be list"),
    (["--extra-scenario", "water", "--extra-weight", "1", "--extra-weight", "2"],
     "run.extra_weights has 2 weights for 1 run.extra_scenarios"),
    (["--extra-scenario", "water", "--extra-weight", "-1"], "run.extra_weights must be numbers in [0, 1e6]"),
])
def test_bad_extra_scenarios_are_refused_in_one_line_before_anything_is_written(tmp_path, args, message):
    r = _evolve(tmp_path, "out", *args)
    assert r.returncode == 2
    assert message in r.stderr and len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_a_malformed_extra_scenario_file_is_refused_naming_it(tmp_path):
    (tmp_path / "bad.toml").write_text("[[patterns]\nname = 1\n")
    r = _evolve(tmp_path, "out", "--extra-scenario", "bad.toml")
    assert r.returncode == 2 and "bad.toml" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "out").exists()


def test_old_runs_have_no_extra_scenarios_and_keep_their_fingerprint():
    assert config.LEGACY[("run", "extra_scenarios")] == [] == config.LEGACY[("run", "extra_weights")]
    old = config.build("quick").to_dict()
    del old["run"]["extra_scenarios"], old["run"]["extra_weights"]
    assert config.from_dict(old, "old").run.extra_scenarios == [] == config.from_dict(old, "old").run.extra_weights
    with pytest.raises(UserError, match="at most 16"):
        config.build("quick", overrides={"run": {"extra_scenarios": ["water"] * 17}})


def test_eq_11_sums_the_same_whatever_the_memory_layout_of_the_batch():
    """A replay is a batch of one simulation; the fitness run a batch of many. Their sensor arrays
    come from fancy indexing and lie differently in memory; the sum must not depend on it."""
    rng = np.random.default_rng(0)
    sites = np.arange(16).reshape(8, 2)  # 8 creatures x 2 sensors
    for _ in range(50):
        pos = rng.normal(size=(3, 20, 3))
        step = pos + rng.normal(size=pos.shape) * 1e-3
        mat = rng.normal(size=(3, 20, 9))
        for horizontal in (False, True):
            many = fitness.propulsive_velocity(pos[0:3][:, sites], step[0:3][:, sites],
                                               mat[0:3][:, sites][..., [0, 3, 6]], 1 / 60, horizontal)
            for s in range(3):
                one = fitness.propulsive_velocity(pos[s:s + 1][:, sites], step[s:s + 1][:, sites],
                                                  mat[s:s + 1][:, sites][..., [0, 3, 6]], 1 / 60, horizontal)
                contiguous = fitness.propulsive_velocity(np.ascontiguousarray(pos[s][sites]),
                                                         np.ascontiguousarray(step[s][sites]),
                                                         np.ascontiguousarray(mat[s][sites][..., [0, 3, 6]]),
                                                         1 / 60, horizontal)
                assert np.array_equal(one[0], many[s]) and np.array_equal(contiguous, many[s])
