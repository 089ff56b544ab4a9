"""Exact reproducibility: the same seed and config give the same history (every column but the
timing ones) and the same best genome, bit for bit, whatever the number of physics threads, for
the GA and for CMA-ES. Each run is a real `animata evolve` process."""
from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

TIMING = ("seconds", "evals_per_s")


def evolve(out: Path, *extra) -> Path:
    r = subprocess.run([sys.executable, "-m", "animata", "evolve", "ground", "--population", "6", "--steps", "25",
                        "--generations", "3", "--no-render", "--no-progress", "--out", str(out), *map(str, extra)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    return out


def results(d: Path) -> tuple[list[dict], dict]:
    with (d / "history.csv").open() as fh:
        rows = [{k: v for k, v in r.items() if k not in TIMING} for r in csv.DictReader(fh)]
    return rows, json.loads((d / "best.json").read_text())


@pytest.mark.parametrize("optimizer", ["ga", "cmaes"])
def test_same_seed_same_run_for_1_and_2_workers(optimizer, tmp_path):
    a = results(evolve(tmp_path / "a", "--seed", 7, "--workers", 1, "--optimizer", optimizer))
    c = results(evolve(tmp_path / "c", "--seed", 7, "--workers", 2, "--optimizer", optimizer))
    assert len(a[0]) == 3
    assert a == c  # a second run, with two physics threads
    assert a[1]["genome"] == c[1]["genome"] and len(a[1]["genome"]) == a[1]["n_genes"]
    # the config the run recorded is the same too (workers aside, which do not change results)
    ca = (tmp_path / "a" / "config.toml").read_text()
    cc = (tmp_path / "c" / "config.toml").read_text()
    assert ca.replace("workers = 1", "workers = 2") == cc
    # and the test can fail: another seed gives another run
    d = results(evolve(tmp_path / "d", "--seed", 8, "--workers", 1, "--optimizer", optimizer))
    assert d[1]["genome"] != a[1]["genome"]
    assert [r["mean"] for r in d[0]] != [r["mean"] for r in a[0]]


def test_swarm_scenario_reproduces_across_thread_counts(tmp_path):
    """Several creatures per simulation (rows shared by one controller) and air drag."""
    def run(out, workers):
        r = subprocess.run([sys.executable, "-m", "animata", "evolve", "swarm", "--population", "4", "--steps", "20",
                            "--generations", "2", "--seed", "2", "--workers", str(workers), "--no-render",
                            "--no-progress", "--out", str(out)], capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr
        return results(out)
    assert run(tmp_path / "w1", 1) == run(tmp_path / "w2", 2)
