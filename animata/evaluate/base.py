"""One protocol for every evaluation back end (local batch, Ray; a GPU batch could be added).

The run loop hands a population of genomes to `evaluate` and gets fitness back; nothing else
of the back end leaks into the GA or the CLI.
"""
from __future__ import annotations

from typing import Protocol

import numpy as np

from animata.evaluate.episode import EpisodeResult


class Evaluator(Protocol):
    def evaluate(self, genomes: np.ndarray, progress=None) -> EpisodeResult:
        """progress: optional callable(done, total) in simulation control steps (individuals x
        patterns x control steps), called as the generation advances; it only observes."""

    def close(self) -> None: ...


def make_evaluator(world_factory, cfg, n_individuals: int) -> "Evaluator":
    """The back end named by cfg.run.engine."""
    if cfg.run.engine == "ray":
        from animata.evaluate.ray_engine import RayEvaluator
        return RayEvaluator(world_factory, cfg, n_individuals)
    from animata.evaluate.local import LocalEvaluator
    return LocalEvaluator(world_factory(), cfg, n_individuals)
