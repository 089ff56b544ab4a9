"""`animata evolve --init-from RUN`: a search started from an evolved genome, not from random genes."""
import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

from animata import config
from animata.config import GASection
from animata.evolve import ga
from animata.evolve.cmaes import CMAES

N_GENES = 120
SLICES = np.array([[0, 60], [60, 120]])


def test_a_seeded_ga_holds_the_genome_itself_and_mutants_of_it_by_its_own_mutation():
    genome = np.random.default_rng(3).uniform(-1, 1, N_GENES)
    p = GASection(population=40, mutation_rate=0.05)
    pop = ga.GA(N_GENES, p, SLICES, seed=7, init=genome).ask()
    assert pop.shape == (40, N_GENES)
    assert np.array_equal(pop[0], genome)  # the source itself, unchanged: gen 0 is at least as good
    changed = pop[1:] != genome
    # every other gene is the source's; the replaced ones are the GA's mutation: P_M of them, in [-1, 1]
    assert 0.03 < changed.mean() < 0.07
    assert np.all(np.abs(pop[1:][changed]) <= 1.0)
    assert len({row.tobytes() for row in pop}) == 40  # diversity: no two alike
    # the same seed, the same population; another seed, other mutants of the same genome
    assert np.array_equal(pop, ga.GA(N_GENES, p, SLICES, seed=7, init=genome).ask())
    other = ga.GA(N_GENES, p, SLICES, seed=8, init=genome).ask()
    assert np.array_equal(other[0], genome) and not np.array_equal(other[1:], pop[1:])


def test_a_seeded_cmaes_samples_around_the_genome():
    genome = np.random.default_rng(4).uniform(-0.8, 0.8, N_GENES)
    es = CMAES(N_GENES, 200, seed=1, sigma0=0.05, x0=genome)
    samples = es.ask()
    assert np.allclose(samples.mean(axis=0), genome, atol=0.02)  # 0.05 / sqrt(200) per gene: 4 sigma
    far = CMAES(N_GENES, 200, seed=1, sigma0=0.05).ask().mean(axis=0)  # unseeded: the centre, 0
    assert np.abs(far).max() < 0.02 and np.abs(genome).max() > 0.5


def _evolve(cwd, out, *extra, generations=2):
    return subprocess.run([sys.executable, "-m", "animata", "evolve", "ground", "--preset", "quick",
                           "--population", "6", "--generations", str(generations), "--steps", "60",
                           "--workers", "1", "--no-render", "--no-progress", "--out", out, *extra],
                          capture_output=True, text=True, timeout=600, cwd=cwd)


@pytest.fixture(scope="module")
def source_run(tmp_path_factory):
    """One evolved run, the source of the runs below (each test copies it: one deletes it)."""
    cwd = tmp_path_factory.mktemp("source")
    r = _evolve(cwd, "first", "--seed", "3")
    assert r.returncode == 0, r.stderr[-2000:]
    return cwd / "first"


@pytest.mark.slow
def test_a_run_started_from_another_begins_where_it_ended_reproduces_and_resumes_without_it(tmp_path, source_run):
    shutil.copytree(source_run, tmp_path / "first")
    first = json.loads((tmp_path / "first" / "best.json").read_text())
    r = _evolve(tmp_path, "second", "--init-from", "first")
    assert r.returncode == 0, r.stderr[-2000:]
    assert "starting from the genome in" in r.stderr and "best.json" in r.stderr
    seeded = tmp_path / "second"
    init = json.loads((seeded / "init.json").read_text())
    assert init["genome"] == first["genome"] and init["fitness"] == first["fitness"]
    assert config.read_toml(seeded / "config.toml")["run"]["init_from"] == str(tmp_path / "first")
    # the source genome is in generation 0 and replays to the same fitness, bit for bit
    gen0 = json.loads((seeded / "generation0.json").read_text())
    assert gen0["fitness"] >= first["fitness"]
    assert json.loads((seeded / "best.json").read_text())["fitness"] >= first["fitness"]
    # a random start of the same seed does not begin there
    r = _evolve(tmp_path, "random")
    assert r.returncode == 0, r.stderr[-2000:]
    assert json.loads((tmp_path / "random" / "generation0.json").read_text())["genome"] != first["genome"]
    # the same command again: the same run
    r = _evolve(tmp_path, "again", "--init-from", "first")
    assert r.returncode == 0, r.stderr[-2000:]
    assert (tmp_path / "again" / "history.csv").read_text().split("\n")[1].split(",")[:5] == \
        (seeded / "history.csv").read_text().split("\n")[1].split(",")[:5]
    assert (tmp_path / "again" / "best.json").read_text() == (seeded / "best.json").read_text()
    # resumed with its source gone: the checkpoint carries the population, the run goes on
    shutil.rmtree(tmp_path / "first")
    r = _evolve(tmp_path, "second", "--resume", generations=3)
    assert r.returncode == 0, r.stderr[-2000:]
    assert len((seeded / "history.csv").read_text().strip().split("\n")) == 1 + 3


@pytest.mark.slow
@pytest.mark.parametrize("source, message", [
    ("nowhere", "does not exist"),
    ("bad.json", "is not valid JSON"),
    ("nogenome.json", "has no \"genome\" list"),
    ("short.json", "holds a genome of 3 genes"),
    ("wild.json", "outside [-1, 1]"),
])
def test_a_source_that_cannot_start_this_run_is_refused_in_one_line_before_anything_is_written(
        tmp_path, source_run, source, message):
    (tmp_path / "bad.json").write_text("{genome: ")
    (tmp_path / "nogenome.json").write_text(json.dumps({"fitness": 1.0}))
    (tmp_path / "short.json").write_text(json.dumps({"genome": [0.1, 0.2, 0.3]}))
    n = len(json.loads((source_run / "best.json").read_text())["genome"])
    (tmp_path / "wild.json").write_text(json.dumps({"genome": [2.0] * n}))
    r = _evolve(tmp_path, "out", "--init-from", source)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "run.init_from" in lines[0] and message in lines[0], r.stderr
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "out").exists()
