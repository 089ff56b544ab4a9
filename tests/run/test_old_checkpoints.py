"""Run directories written before the run loop was split into animata/run/ (tests/data/pre_split_runs:
two generations of 4 individuals, 20 steps, seed 3, one per optimizer) still resume, bit for bit,
and replay their best genome."""
from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from animata import config

DATA = Path(__file__).resolve().parents[1] / "data" / "pre_split_runs"


def _rows(path: Path) -> list[dict]:
    with path.open() as fh:
        return [{k: v for k, v in r.items() if k not in ("seconds", "evals_per_s")} for r in csv.DictReader(fh)]


@pytest.mark.parametrize("optimizer", ["ga", "cmaes"])
def test_a_checkpoint_written_before_the_split_resumes_bit_for_bit(optimizer, tmp_path):
    from animata.run import evolve
    run = tmp_path / optimizer
    shutil.copytree(DATA / optimizer, run)
    stored = config.from_dict(config.read_toml(run / "config.toml"), "fixture")
    assert stored.run.optimizer == optimizer and stored.run.generations == 2
    stored.run.generations = 3
    res = evolve(stored, run, resume=True, progress=False, log=lambda s: None)
    assert res.generations == 3 and res.interrupted is None
    expected = DATA / f"{optimizer}-expected"
    # the third generation, computed now from the old checkpoint, is the one the old code computed
    assert _rows(run / "history.csv") == _rows(expected / "history.csv")
    got, want = json.loads((run / "best.json").read_text()), json.loads((expected / "best.json").read_text())
    assert np.array_equal(got["genome"], want["genome"])
    # the same genome's fitness: a long float sum whose last bits follow the CPU's SIMD code paths
    # in numpy and MuJoCo (the fixture was written on another CPU model); on one machine it repeats
    # exactly (tests/run/test_reproducibility.py)
    assert got["fitness"] == pytest.approx(want["fitness"], rel=1e-12, abs=0)


def test_a_run_written_before_the_split_replays_its_stored_fitness(tmp_path):
    from animata.run.replay import replay_run
    best = json.loads((DATA / "ga" / "best.json").read_text())
    _, traj = replay_run(DATA / "ga", 0)
    assert traj.meta["pattern_fitness"] == pytest.approx(best["pattern_fitness"][0], rel=1e-12, abs=0)  # CPU: above
