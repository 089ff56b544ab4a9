"""The ask/tell interface every optimizer implements.

Evaluation stays outside the algorithm: the run loop asks for a population, evaluates it with
whatever engine the user chose, and tells the fitness back. Fitness is maximised.
State is plain data (numpy arrays and JSON scalars) so checkpoints never need pickle; its key
"name" names the optimizer. Optimizers are made and restored by name (animata.evolve.registry).
"""
from __future__ import annotations

from typing import Protocol

import numpy as np


class Optimizer(Protocol):
    name: str
    generation: int  # number of completed tell() calls

    @classmethod
    def from_config(cls, cfg, n_genes: int, neuron_slices: np.ndarray,
                    init: np.ndarray | None = None) -> "Optimizer":
        """A new optimizer for a run of cfg (seed cfg.run.seed) over n_genes genes; neuron_slices:
        the (start, stop) gene range of each output neuron's incoming synapses; init: a genome to
        start the search from (run.init_from, animata.evolve.seeding), None for a random start."""

    @staticmethod
    def memory_bytes(n_genes: int, cfg) -> int:
        """Bytes it keeps beyond the population (for the run's memory estimate)."""

    def ask(self) -> np.ndarray:
        """Return the genomes to evaluate, shape (population, n_genes), float64."""

    def tell(self, fitness: np.ndarray) -> None:
        """Receive the fitness of the genomes of the last ask(), shape (population,)."""

    @property
    def best_genome(self) -> np.ndarray: ...

    @property
    def best_fitness(self) -> float: ...

    def state(self) -> dict:
        """Full state as {key: np.ndarray | int | float | str | list}, with "name": enough to resume exactly."""

    @classmethod
    def from_state(cls, state: dict, cfg) -> "Optimizer":
        """Rebuild an optimizer from state() output (values may come back as numpy arrays)."""
