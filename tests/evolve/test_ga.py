"""Table 4 operators measured statistically; the GA's ask/tell and state round trip."""
import json

import numpy as np
import pytest

from animata import config
from animata.config import GASection
from animata.control.controller import Layout
from animata.evolve import ga

LAYOUT = Layout(n_sensors=2, n_dof=36, hidden=8)


def test_mutation_replaces_genes_at_rate_pm_with_uniform_values():
    rng = np.random.default_rng(1)
    g = np.full((200, LAYOUT.n_genes), 5.0)  # outside [-1, 1]: replaced genes are recognisable
    out, mask = ga.mutate(g, 0.05, rng)
    n = g.size
    rate = mask.mean()
    sigma = np.sqrt(0.05 * 0.95 / n)
    assert abs(rate - 0.05) < 5 * sigma
    assert np.array_equal(out != 5.0, mask)
    new = out[mask]
    assert new.min() >= -1.0 and new.max() <= 1.0
    assert abs(new.mean()) < 0.02 and new.var() == pytest.approx(1 / 3, rel=0.03)  # U[-1, 1]


def test_genes_reading_replaces_a_fixed_mean_number_of_genes_per_child_whatever_the_length():
    rng = np.random.default_rng(4)
    for n in (100, 1676):
        g = np.full((4000, n), 5.0)
        out = ga.apply_mutation(g, GASection(mutation="genes", mutation_genes=4.0), rng)
        per_child = (out != 5.0).sum(axis=1)
        assert per_child.mean() == pytest.approx(4.0, rel=0.05), n
        assert np.abs(out[out != 5.0]).max() <= 1.0


def test_crossover_swaps_one_output_neurons_synapses_at_rate_pc():
    rng = np.random.default_rng(2)
    slices = LAYOUT.output_neuron_slices()
    pop = rng.uniform(-1, 1, (200, LAYOUT.n_genes))
    total = 0
    trials = 200
    for _ in range(trials):
        out, swaps = ga.crossover(pop, 0.1, slices, rng)
        total += len(swaps)
        for i, j, k in swaps:
            a, b = slices[k]
            assert np.array_equal(out[i, a:b], pop[j, a:b]) and np.array_equal(out[j, a:b], pop[i, a:b])
            keep = np.ones(LAYOUT.n_genes, bool)
            keep[a:b] = False
            assert np.array_equal(out[i, keep], pop[i, keep])
        changed = np.flatnonzero((out != pop).any(axis=1))
        assert set(changed) <= {x for s in swaps for x in s[:2]}
    pairs = trials * 100
    rate = total / pairs
    assert abs(rate - 0.1) < 5 * np.sqrt(0.09 / pairs)


def test_output_neuron_slices_are_the_incoming_synapses_of_the_last_layer():
    s = LAYOUT.output_neuron_slices()
    assert len(s) == LAYOUT.n_outputs == 72
    assert np.all(s[:, 1] - s[:, 0] == LAYOUT.hidden + 1)
    assert s[-1, 1] == LAYOUT.n_ann_genes == LAYOUT.n_genes - LAYOUT.n_dof  # motor synapses follow
    genome = np.arange(LAYOUT.n_genes, dtype=float)[None]
    last = LAYOUT.unpack(genome)[-1][0]  # (n_out, hidden + 1)
    for k in (0, 17, 71):
        assert np.array_equal(last[k], genome[0, s[k, 0]:s[k, 1]])


def test_tournament_prefers_fitter_and_elites_survive():
    rng = np.random.default_rng(3)
    f = np.arange(100, dtype=float)
    picks = ga.tournament(f, 10000, 3, rng)
    # P(pick rank r of n) for the max of 3 uniform draws: mean index about 3/4 of n
    assert picks.mean() == pytest.approx(0.75 * 99, rel=0.03)
    p = GASection(population=20, elite=2)
    opt = ga.GA(LAYOUT.n_genes, p, LAYOUT.output_neuron_slices(), seed=0)
    pop = opt.ask().copy()
    fit = rng.normal(size=20)
    opt.tell(fit)
    best2 = pop[np.argsort(-fit)[:2]]
    assert np.array_equal(opt.ask()[:2], best2)
    assert opt.best_fitness == fit.max() and np.array_equal(opt.best_genome, pop[fit.argmax()])


def test_ga_state_round_trips_through_json_and_continues_identically():
    p = GASection(population=16)
    a = ga.GA(LAYOUT.n_genes, p, LAYOUT.output_neuron_slices(), seed=5)
    rng = np.random.default_rng(0)
    fits = [rng.normal(size=16) for _ in range(4)]
    for f in fits[:2]:
        a.tell(f)
    st = a.state()
    st = {k: (np.array(v) if isinstance(v, np.ndarray) else json.loads(json.dumps(v))) for k, v in st.items()}
    b = ga.GA.from_state(st, config.build("paper", overrides={"ga": {"population": 16}}))
    for f in fits[2:]:
        a.tell(f)
        b.tell(f)
        assert np.array_equal(a.ask(), b.ask())
    assert a.generation == b.generation == 4


def test_seed_determines_the_initial_population():
    p = GASection(population=8)
    s = LAYOUT.output_neuron_slices()
    assert np.array_equal(ga.GA(100, p, s, 1).ask(), ga.GA(100, p, s, 1).ask())
    assert not np.array_equal(ga.GA(100, p, s, 1).ask(), ga.GA(100, p, s, 2).ask())
