"""The ask/tell interface every optimizer implements.

Evaluation stays outside the algorithm: the run loop asks for a population, evaluates it with
whatever engine the user chose, and tells the fitness back. Fitness is maximised.
State is plain data (numpy arrays and JSON scalars) so checkpoints never need pickle.
"""
from __future__ import annotations

from typing import Protocol

import numpy as np


class Optimizer(Protocol):
    name: str
    generation: int  # number of completed tell() calls

    def ask(self) -> np.ndarray:
        """Return the genomes to evaluate, shape (population, n_genes), float64."""

    def tell(self, fitness: np.ndarray) -> None:
        """Receive the fitness of the genomes of the last ask(), shape (population,)."""

    @property
    def best_genome(self) -> np.ndarray: ...

    @property
    def best_fitness(self) -> float: ...

    def state(self) -> dict:
        """Full state as {name: np.ndarray | int | float | str | list}: enough to resume exactly."""

    @classmethod
    def from_state(cls, state: dict, config) -> "Optimizer":
        """Rebuild an optimizer from state() output (values may come back as numpy arrays)."""
