"""CMA-ES on a real (small) scenario: the same run loop, and the fitness improves within a few generations."""
import csv

from animata import config
from animata.run import evolve
import pytest

pytestmark = pytest.mark.slow


def test_cmaes_improves_fitness_on_the_ground_within_a_few_generations(tmp_path):
    cfg = config.build("quick", overrides={"run": {"optimizer": "cmaes", "generations": 5, "seed": 1, "workers": 2},
                                           "ga": {"population": 10}, "episode": {"steps": 90}})
    res = evolve(cfg, tmp_path / "c", progress=False)
    rows = list(csv.DictReader(open(tmp_path / "c" / "history.csv")))
    first, last = float(rows[0]["best"]), float(rows[-1]["best_so_far"])
    assert len(rows) == 5 and all(int(r["evaluations"]) == 10 for r in rows)
    assert last > first, (first, last)
    assert float(rows[-1]["mean"]) > float(rows[0]["mean"])  # the whole distribution moved up
    assert abs(res.best_fitness - last) <= 1e-5 * abs(last)  # history.csv keeps 6 significant digits
