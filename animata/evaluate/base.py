"""One protocol for every evaluation back end (local batch, Ray, MuJoCo Warp).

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


def make_evaluator(world, cfg, n_individuals: int, ray_address: str | None = None) -> "Evaluator":
    """The back end named by cfg.run.engine, for the run's world (ray_address: the Ray cluster
    to join, None for a Ray of its own on this machine)."""
    if cfg.run.engine == "warp":
        from animata.evaluate import warp
        warp.require()
        from animata.evaluate.warp.engine import WarpEvaluator
        return WarpEvaluator(world, cfg, n_individuals)
    if cfg.run.engine == "ray":
        from animata.evaluate.ray_engine import RayEvaluator
        return RayEvaluator(world, cfg, n_individuals, address=ray_address)
    from animata.evaluate.local import LocalEvaluator
    return LocalEvaluator(world, cfg, n_individuals)
