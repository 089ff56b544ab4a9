"""CMA-ES behind the ask/tell interface: it optimises, stays in bounds, and resumes bit for bit."""
from __future__ import annotations

import io
import json
import random

import numpy as np
import pytest

from animata.errors import UserError
from animata.evolve.cmaes import CMAES


def to_jsonable(state: dict) -> dict:
    out = {}
    for k, v in state.items():
        if isinstance(v, np.ndarray):
            out[k] = v.tolist()
        elif isinstance(v, np.generic):
            out[k] = v.item()
        else:
            out[k] = v
    return out


def via_json(state: dict) -> dict:
    return json.loads(json.dumps(to_jsonable(state)))


def via_npz(state: dict) -> dict:
    buf = io.BytesIO()
    np.savez(buf, **{k: np.asarray(v) for k, v in state.items()})
    buf.seek(0)
    with np.load(buf, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def sphere_fitness(target):
    def f(X):
        return -np.sum((X - target) ** 2, axis=1)
    return f


def run(opt, fitness, generations, log):
    for _ in range(generations):
        X = opt.ask()
        log.append(X)
        opt.tell(fitness(X))
    return opt


@pytest.mark.parametrize("n_genes,population", [(50, 20), (1000, 40)])
def test_improves_on_shifted_sphere(n_genes, population):
    target = np.linspace(-0.6, 0.6, n_genes)
    f = sphere_fitness(target)
    opt = CMAES(n_genes, population, seed=3)
    gen0_best = None
    for g in range(10):
        fit = f(opt.ask())
        opt.tell(fit)
        if g == 0:
            gen0_best = float(fit.max())
    assert opt.generation == 10
    # at x0 = 0 the fitness is -sum(target^2); after 10 generations the best-ever error shrinks
    assert gen0_best < 0 and opt.best_fitness <= 0
    # measured with seed 3: 50-D -8.03 -> -4.26, 1000-D (sep-CMA) -190.6 -> -136.3
    factor = 0.65 if n_genes == 50 else 0.8
    assert opt.best_fitness > factor * gen0_best, (gen0_best, opt.best_fitness)
    assert np.isclose(f(opt.best_genome[None, :])[0], opt.best_fitness)


def test_converges_in_50_dims():
    target = np.linspace(-0.6, 0.6, 50)
    f = sphere_fitness(target)
    opt = CMAES(50, 20, seed=3)
    for _ in range(160):
        opt.tell(f(opt.ask()))
    assert opt.best_fitness > -1e-3, opt.best_fitness  # -6.2 at x0; measured -2.6e-4


@pytest.mark.parametrize("via", [via_json, via_npz])
@pytest.mark.parametrize("n_genes", [10, 300])
def test_resume_equals_uninterrupted(via, n_genes):
    f = sphere_fitness(np.linspace(-0.5, 0.7, n_genes))
    straight = []
    a = run(CMAES(n_genes, 12, seed=7), f, 6, straight)

    resumed = []
    b = run(CMAES(n_genes, 12, seed=7), f, 3, resumed)
    b = CMAES.from_state(via(b.state()))
    assert b.generation == 3
    run(b, f, 3, resumed)

    assert len(straight) == len(resumed) == 6
    for x, y in zip(straight, resumed):
        assert np.array_equal(x, y)
    assert a.best_fitness == b.best_fitness
    assert np.array_equal(a.best_genome, b.best_genome)
    assert a.sigma == b.sigma
    assert np.array_equal(a.mean, b.mean)
    assert a.diagonal is b.diagonal is (n_genes > 200)


@pytest.mark.slow
@pytest.mark.parametrize("n_genes", [8, 250])
def test_resume_every_generation_over_a_long_run(n_genes):
    # 40 generations span many lazy eigendecompositions (full) and diagonal-decoding updates
    f = sphere_fitness(np.full(n_genes, 0.3))
    straight = []
    a = run(CMAES(n_genes, 10, seed=11), f, 40, straight)
    b = CMAES(n_genes, 10, seed=11)
    resumed = []
    for g in range(40):
        b = CMAES.from_state(via_json(b.state()) if g % 2 else via_npz(b.state()))
        run(b, f, 1, resumed)
    assert all(np.array_equal(x, y) for x, y in zip(straight, resumed))
    assert a.best_fitness == b.best_fitness
    assert a.generation == b.generation == 40


@pytest.mark.parametrize("n_genes", [20, 300])
def test_resume_between_ask_and_tell(n_genes):
    f = sphere_fitness(np.full(n_genes, -0.4))
    straight = []
    a = run(CMAES(n_genes, 10, seed=5), f, 5, straight)
    b = CMAES(n_genes, 10, seed=5)
    resumed = []
    run(b, f, 2, resumed)
    X = b.ask()
    b = CMAES.from_state(via_json(b.state()))
    assert np.array_equal(b.ask(), X)  # the pending population comes back
    resumed.append(X)
    b.tell(f(X))
    run(b, f, 2, resumed)
    assert all(np.array_equal(x, y) for x, y in zip(straight, resumed))
    assert a.best_fitness == b.best_fitness


def test_resume_before_first_ask():
    f = sphere_fitness(np.zeros(6) + 0.2)
    straight, resumed = [], []
    run(CMAES(6, 8, seed=2), f, 3, straight)
    b = CMAES.from_state(via_npz(CMAES(6, 8, seed=2).state()))
    run(b, f, 3, resumed)
    assert all(np.array_equal(x, y) for x, y in zip(straight, resumed))


def test_state_is_plain_data():
    opt = run(CMAES(30, 10, seed=1), sphere_fitness(np.zeros(30)), 2, [])
    for k, v in opt.state().items():
        assert isinstance(v, (np.ndarray, int, float, str, list)), (k, type(v))
        if isinstance(v, np.ndarray):
            assert v.dtype.kind in "biuf", (k, v.dtype)


def test_bounds_respected_even_when_optimum_is_outside():
    # the unconstrained optimum is at 3.0, far outside [-1, 1]: genomes pile up at the bound
    f = sphere_fitness(np.full(40, 3.0))
    opt = CMAES(40, 16, seed=4)
    for _ in range(100):
        X = opt.ask()
        assert X.shape == (16, 40) and X.dtype == np.float64
        assert X.min() >= -1.0 and X.max() <= 1.0
        opt.tell(f(X))
    assert opt.best_genome.min() > 0.9  # it found the corner it was pushed to
    assert opt.best_fitness > -162.0  # the best reachable is 40 * (3 - 1)^2 = -160


def test_custom_bounds():
    opt = CMAES(5, 8, seed=0, sigma0=2.0, bounds=(0.0, 0.5))
    for _ in range(5):
        X = opt.ask()
        assert X.min() >= 0.0 and X.max() <= 0.5
        opt.tell(-X.sum(axis=1))


def test_diagonal_chosen_for_large_genomes():
    from cma.sampler import GaussFullSampler, GaussStandardConstant
    small, large = CMAES(200, 10, seed=0), CMAES(201, 10, seed=0)
    assert small.diagonal is False and large.diagonal is True
    assert isinstance(small._es.sm, GaussFullSampler)
    assert isinstance(large._es.sm, GaussStandardConstant)  # sep-CMA: O(n) per sample
    assert CMAES(10, 10, seed=0, diagonal=True).diagonal is True
    assert CMAES(300, 10, seed=0, diagonal=False).diagonal is False


def test_same_seed_same_sequence_different_seed_different():
    f = sphere_fitness(np.zeros(15))
    a, b, c = [], [], []
    run(CMAES(15, 10, seed=9), f, 4, a)
    run(CMAES(15, 10, seed=9), f, 4, b)
    run(CMAES(15, 10, seed=10), f, 4, c)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not np.array_equal(a[0], c[0])


def test_global_rngs_untouched():
    np.random.seed(1234)
    random.seed(1234)
    np_before, py_before = np.random.get_state(), random.getstate()
    opt = run(CMAES(12, 4, seed=0), sphere_fitness(np.zeros(12)), 3, [])  # small pop: mirrors off
    CMAES.from_state(via_json(opt.state()))
    np_after = np.random.get_state()
    assert np_before[0] == np_after[0] and np.array_equal(np_before[1], np_after[1])
    assert np_before[2:] == np_after[2:]
    assert random.getstate() == py_before


def test_interleaved_instances_do_not_share_randomness():
    f = sphere_fitness(np.zeros(10))
    alone = []
    run(CMAES(10, 8, seed=1), f, 3, alone)
    x, y = CMAES(10, 8, seed=1), CMAES(10, 8, seed=1)
    together = []
    for _ in range(3):
        X = x.ask()
        y.tell(f(y.ask()))
        together.append(X)
        x.tell(f(X))
    assert all(np.array_equal(p, q) for p, q in zip(alone, together))


def test_ask_is_idempotent_until_tell_and_tell_checks_input():
    opt = CMAES(4, 6, seed=0)
    X = opt.ask()
    assert np.array_equal(opt.ask(), X)
    with pytest.raises(ValueError):
        opt.tell(np.zeros(5))
    with pytest.raises(ValueError):
        opt.tell(np.array([0.0, 1.0, np.nan, 0.0, 0.0, 0.0]))
    opt.tell(np.zeros(6))
    with pytest.raises(RuntimeError):
        opt.tell(np.zeros(6))


def test_best_is_best_ever_not_last_generation():
    opt = CMAES(3, 6, seed=0)
    X = opt.ask()
    opt.tell(np.array([5.0, 1.0, 0.0, 0.0, 0.0, 0.0]))
    opt.ask()
    opt.tell(np.full(6, -10.0))
    assert opt.best_fitness == 5.0
    assert np.array_equal(opt.best_genome, X[0])


def test_bad_config_and_bad_state_are_user_errors():
    with pytest.raises(UserError):
        CMAES(0, 10, seed=0)
    with pytest.raises(UserError):
        CMAES(5, 1, seed=0)
    with pytest.raises(UserError):
        CMAES(5, 10, seed=0, x0=np.full(5, 2.0))
    st = CMAES(5, 10, seed=0).state()
    st["format"] = "something-else"
    with pytest.raises(UserError):
        CMAES.from_state(st)
    st = CMAES(5, 10, seed=0).state()
    del st["rng_state"]
    with pytest.raises(UserError):
        CMAES.from_state(st)


def test_resume_through_the_project_checkpoint_files(tmp_path):
    # the run loop's checkpoint: arrays to npz, everything else to json (non-finite floats as text)
    from animata.storage import load_checkpoint, save_checkpoint
    f = sphere_fitness(np.full(30, 0.25))
    straight, resumed = [], []
    run(CMAES(30, 10, seed=8), f, 6, straight)
    b = CMAES(30, 10, seed=8)
    save_checkpoint(tmp_path, b.state(), {})  # before any tell: best_fitness is -inf
    b = CMAES.from_state(load_checkpoint(tmp_path)[0])
    assert b.best_fitness == -np.inf
    run(b, f, 3, resumed)
    save_checkpoint(tmp_path, b.state(), {})
    b = CMAES.from_state(load_checkpoint(tmp_path)[0])
    run(b, f, 3, resumed)
    assert all(np.array_equal(x, y) for x, y in zip(straight, resumed))
