"""The paper's real-coded GA (section 3, Table 4): operators as pure functions, and an ask/tell GA.

- Mutation: a gene is replaced by U[-1, 1]; which genes depends on the reading `ga.mutation`
  (docs/paper.md): each gene with probability P_M (= 0.05), or on average `ga.mutation_genes`
  genes per child.
- Crossover: chromosomes are paired at random; a pair is crossed with probability P_C (= 0.1) by
  choosing one output neuron of the ANN and swapping its incoming synapses between the two.
- Selection (paper silent): tournament of size k; elitism (paper silent): the best `elite`
  individuals pass unchanged. See docs/paper.md.
All randomness comes from one numpy Generator whose state is part of the GA state.
"""
from __future__ import annotations

import json

import numpy as np

from animata.config import Config, GASection


def mutate(genomes: np.ndarray, rate: float, rng: np.random.Generator, low: float = -1.0,
           high: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Return (mutated copy, mask of replaced genes)."""
    mask = rng.random(genomes.shape) < rate
    out = genomes.copy()
    out[mask] = rng.uniform(low, high, size=int(mask.sum()))
    return out, mask


def apply_mutation(genomes: np.ndarray, params: GASection, rng: np.random.Generator) -> np.ndarray:
    """The configured reading of the paper's mutation (ga.mutation)."""
    if params.mutation == "genes":
        return mutate(genomes, min(1.0, params.mutation_genes / genomes.shape[1]), rng)[0]
    return mutate(genomes, params.mutation_rate, rng)[0]


def crossover(genomes: np.ndarray, rate: float, neuron_slices: np.ndarray,
              rng: np.random.Generator) -> tuple[np.ndarray, list[tuple[int, int, int]]]:
    """Swap one output neuron's incoming synapses within random pairs, each with probability `rate`.

    Returns (copy, list of (i, j, neuron) swaps made).
    """
    out = genomes.copy()
    order = rng.permutation(len(genomes))
    swaps = []
    for i, j in zip(order[0::2], order[1::2]):
        if rng.random() < rate:
            k = int(rng.integers(len(neuron_slices)))
            a, b = neuron_slices[k]
            out[i, a:b], out[j, a:b] = genomes[j, a:b], genomes[i, a:b]
            swaps.append((int(i), int(j), k))
    return out, swaps


def tournament(fitness: np.ndarray, n: int, k: int, rng: np.random.Generator) -> np.ndarray:
    """Indices of n parents, each the fittest of k uniformly drawn contestants (ties: lowest index)."""
    contestants = rng.integers(len(fitness), size=(n, k))
    return contestants[np.arange(n), np.argmax(fitness[contestants], axis=1)]


def elites(fitness: np.ndarray, n: int) -> np.ndarray:
    """Indices of the n best (stable sort: ties keep the lower index)."""
    return np.argsort(-fitness, kind="stable")[:n]


class GA:
    name = "ga"

    def __init__(self, n_genes: int, params: GASection, neuron_slices: np.ndarray, seed: int,
                 init: np.ndarray | None = None):
        self.params = params
        self.slices = np.asarray(neuron_slices)
        self.rng = np.random.default_rng(seed)
        r = params.init_range
        if init is None:  # the paper: genes drawn uniformly
            self.population = self.rng.uniform(-r, r, size=(params.population, n_genes))
        else:  # started from a genome (run.init_from): it, unchanged, and mutants of it by the GA's own mutation
            init = np.asarray(init, dtype=np.float64).reshape(1, n_genes)
            mutants = apply_mutation(np.repeat(init, params.population - 1, axis=0), params, self.rng)
            self.population = np.concatenate([init, mutants])
        self.generation = 0
        self._best_genome = self.population[0].copy()
        self._best_fitness = -np.inf

    @classmethod
    def from_config(cls, cfg: Config, n_genes: int, neuron_slices: np.ndarray,
                    init: np.ndarray | None = None) -> "GA":
        """The run's GA (the registry's constructor shape)."""
        return cls(n_genes, cfg.ga, neuron_slices, cfg.run.seed, init)

    @staticmethod
    def memory_bytes(n_genes: int, cfg: Config) -> int:
        """Nothing beyond the population (counted by the run's estimate for every optimizer)."""
        return 0

    def ask(self) -> np.ndarray:
        return self.population

    def tell(self, fitness: np.ndarray) -> None:
        p = self.params
        fitness = np.asarray(fitness, dtype=np.float64)
        i = int(np.argmax(fitness))
        if fitness[i] > self._best_fitness:
            self._best_fitness = float(fitness[i])
            self._best_genome = self.population[i].copy()
        keep = self.population[elites(fitness, p.elite)]
        parents = self.population[tournament(fitness, p.population - p.elite, p.tournament, self.rng)]
        children, _ = crossover(parents, p.crossover_rate, self.slices, self.rng)
        children = apply_mutation(children, p, self.rng)
        self.population = np.concatenate([keep, children])
        self.generation += 1

    @property
    def best_genome(self) -> np.ndarray:
        return self._best_genome

    @property
    def best_fitness(self) -> float:
        return self._best_fitness

    def state(self) -> dict:
        return {"name": self.name, "generation": self.generation, "population": self.population,
                "best_genome": self._best_genome, "best_fitness": self._best_fitness,
                "neuron_slices": self.slices, "rng": json.dumps(self.rng.bit_generator.state)}

    @classmethod
    def from_state(cls, state: dict, cfg: Config) -> "GA":
        ga = cls.__new__(cls)
        ga.params = cfg.ga
        ga.slices = np.asarray(state["neuron_slices"], dtype=np.int64)
        ga.rng = np.random.default_rng()
        ga.rng.bit_generator.state = json.loads(str(state["rng"]))
        ga.population = np.asarray(state["population"], dtype=np.float64).copy()
        ga.generation = int(state["generation"])
        ga._best_genome = np.asarray(state["best_genome"], dtype=np.float64).copy()
        ga._best_fitness = float(state["best_fitness"])
        return ga
