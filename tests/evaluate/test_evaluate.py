"""The closed loop: seed-only results, replay = evaluation, any creature."""
import csv
import json
from pathlib import Path

import numpy as np
import pytest

from animata import config
from animata.creature.loader import load_creature
from animata.control.controller import layout_for
from animata.evaluate.episode import Simulator
from animata.run.replay import replay_run, simulate_genome
from animata.run import evolve
from animata.world.load import load_world

ROOT = Path(__file__).resolve().parents[2]
TIMING = {"seconds", "evals_per_s"}


def small(**run):
    o = {"run": {"generations": 3, "seed": 7, **run}, "ga": {"population": 6}, "episode": {"steps": 40}}
    return config.build("quick", overrides=o)


def history(d: Path):
    with open(d / "history.csv") as f:
        return [{k: v for k, v in r.items() if k not in TIMING} for r in csv.DictReader(f)]


@pytest.mark.slow
def test_same_seed_same_history_for_1_and_2_workers(tmp_path):
    a = evolve(small(workers=1), tmp_path / "a", progress=False)
    b = evolve(small(workers=2), tmp_path / "b", progress=False)
    assert a.generations == b.generations == 3
    assert history(tmp_path / "a") == history(tmp_path / "b")
    ga, gb = (json.loads((tmp_path / x / "best.json").read_text())["genome"] for x in "ab")
    assert ga == gb
    c = evolve(small(workers=2, seed=8), tmp_path / "c", progress=False)
    assert history(tmp_path / "c") != history(tmp_path / "a")


def test_a_simulations_result_does_not_depend_on_its_batch(tmp_path):
    cfg = small()
    world = load_world(cfg)
    lay = layout_for(world, cfg)
    g = np.random.default_rng(0).uniform(-1, 1, (3, lay.n_genes))
    big = Simulator(world, cfg, 3 * 4, 2).run(g, [0, 1, 2, 3], 40)
    one = Simulator(world, cfg, 4, 1).run(g[1:2], [0, 1, 2, 3], 40)
    assert big.fitness[1] == one.fitness[0]
    assert np.array_equal(big.V[1], one.V[0]) and np.array_equal(big.L[1], one.L[0])


@pytest.mark.slow
def test_replay_reproduces_the_fitness_the_ga_saw(tmp_path):
    evolve(small(), tmp_path / "r", progress=False)
    best = json.loads((tmp_path / "r" / "best.json").read_text())
    total = 0.0
    for p in range(4):
        model, traj = replay_run(tmp_path / "r", p)
        assert traj.meta["pattern_fitness"] == best["pattern_fitness"][p]
        total += traj.meta["pattern_fitness"]
        assert traj.xpos.shape == (41, model.nbody, 3) and np.isfinite(traj.xpos).all()
    assert total == pytest.approx(best["fitness"], rel=1e-12)


@pytest.mark.slow
def test_a_different_creature_evolves(tmp_path):
    snake = ROOT / "examples" / "creatures" / "snake.xml"
    info = load_creature(str(snake))
    cfg = small(creature=str(snake))
    res = evolve(cfg, tmp_path / "s", progress=False)
    assert res.generations == 3 and np.isfinite(res.best_fitness)
    best = json.loads((tmp_path / "s" / "best.json").read_text())
    lay = layout_for(load_world(cfg), cfg)
    assert best["n_genes"] == lay.n_genes
    assert lay.n_dof == len(info.dof_joints) and lay.n_sensors == len(info.sensors)
    assert (tmp_path / "s" / "creature.xml").read_text() == info.xml
