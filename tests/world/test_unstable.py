"""Unstable physics: a simulation that diverges (MuJoCo's bad-qacc warning and auto-reset,
non-finite state) gives its individual the worst fitness (-inf), is counted in history.csv's
`unstable` column, and the run goes on.

The unstable setup is real, not simulated: the example snake with every motor's gear (peak
torque) raised to 30 N*m, the explicit Euler integrator and one physics substep per control
period. Most of a random population of the literal controller (6 of 8 at seed 0) blows up within
a few steps: caught by MuJoCo's warnings or by the speed limit episode.max_speed."""
from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def unstable(tmp_path_factory) -> tuple[Path, Path]:
    d = tmp_path_factory.mktemp("unstable")
    xml = (ROOT / "examples" / "creatures" / "snake.xml").read_text()
    import re
    huge = re.sub(r'gear="[0-9.]+"', 'gear="30"', xml)
    assert huge != xml
    (d / "snake_huge.xml").write_text(huge)
    (d / "unstable.toml").write_text('[episode]\nintegrator = "euler"\nsubsteps = 1\n')
    return d / "unstable.toml", d / "snake_huge.xml"


def test_diverging_individuals_get_minus_inf(unstable):
    from animata import config
    from animata.evaluate.local import LocalEvaluator
    from animata.control.controller import layout_for
    from animata.evolve import registry
    from animata.world.load import load_world
    cfg_file, creature = unstable
    cfg = config.build("paper-literal", cfg_file, {"run": {"creature": str(creature), "workers": 1, "seed": 0},
                                           "ga": {"population": 8}, "episode": {"steps": 40}})
    world = load_world(cfg)
    res = LocalEvaluator(world, cfg, 8).evaluate(registry.make(cfg, layout_for(world, cfg)).ask())
    assert 0 < res.unstable.sum() < 8, res.unstable  # some, not all, diverge
    assert np.all(res.fitness[res.unstable] == -np.inf)
    assert np.all(np.isfinite(res.fitness[~res.unstable]))


@pytest.mark.slow
@pytest.mark.parametrize("optimizer", ["ga", "cmaes"])
def test_run_completes_and_counts_unstable(unstable, optimizer, tmp_path):
    cfg_file, creature = unstable
    out = tmp_path / "run"
    args = [sys.executable, "-m", "animata", "evolve", "ground", "--preset", "paper-literal", "--config", str(cfg_file), "--creature",
            str(creature), "--population", "8", "--steps", "40", "--seed", "0", "--workers", "1",
            "--optimizer", optimizer, "--no-render", "--no-progress", "--out", str(out)]
    r = subprocess.run([*args, "--generations", "2"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "Traceback" not in r.stderr
    # resuming an unstable run (its checkpoint holds -inf fitness values) works as well
    r = subprocess.run([*args, "--generations", "3", "--resume"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    with (out / "history.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert [int(x["generation"]) for x in rows] == [0, 1, 2]
    counts = [int(x["unstable"]) for x in rows]
    assert sum(counts) > 0, counts
    assert all(0 <= c <= 8 for c in counts)
    assert all(int(x["evaluations"]) == 8 for x in rows)
    best = json.loads((out / "best.json").read_text())
    assert np.isfinite(best["fitness"])  # the best is never a diverged individual
    assert rows[-1]["best_so_far"] == f"{best['fitness']:.6g}"
