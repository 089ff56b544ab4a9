"""One protocol for every evaluation back end (local batch, Ray, MuJoCo Warp).

The run loop hands a population of genomes to `evaluate` and gets fitness back; nothing else
of the back end leaks into the GA or the CLI.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Protocol

import numpy as np

from animata.errors import UserError

if TYPE_CHECKING:  # the engines import mujoco when one is made, not when their names are read
    from animata.evaluate.episode import EpisodeResult


class Evaluator(Protocol):
    def evaluate(self, genomes: np.ndarray, progress=None) -> EpisodeResult:
        """progress: optional callable(done, total) in simulation control steps (individuals x
        patterns x control steps), called as the generation advances; it only observes."""

    def close(self) -> None: ...


def _local(world, cfg, n_individuals: int, ray_address: str | None) -> "Evaluator":
    from animata.evaluate.local import LocalEvaluator
    return LocalEvaluator(world, cfg, n_individuals)


def _ray(world, cfg, n_individuals: int, ray_address: str | None) -> "Evaluator":
    from animata.evaluate.ray_engine import RayEvaluator
    return RayEvaluator(world, cfg, n_individuals, address=ray_address)


def _warp(world, cfg, n_individuals: int, ray_address: str | None) -> "Evaluator":
    from animata.evaluate import warp
    warp.require()
    from animata.evaluate.warp.engine import WarpEvaluator
    return WarpEvaluator(world, cfg, n_individuals)


# The evaluation back ends by name (run.engine, --engine): "local" and "ray" run MuJoCo's C engine
# (their results are identical), "warp" runs MuJoCo Warp in float32 (its results agree with them
# within tolerances, docs/scaling.md). The config's check and the command line's choices read it.
ENGINES = {"local": _local, "ray": _ray, "warp": _warp}


def engine_factory(name: str):
    """The factory (world, cfg, n_individuals, ray_address) -> Evaluator of the engine `name`."""
    try:
        return ENGINES[name]
    except (KeyError, TypeError):
        raise UserError(f"unknown engine {name!r} (run.engine; known: {', '.join(ENGINES)})") from None


def make_evaluator(world, cfg, n_individuals: int, ray_address: str | None = None) -> "Evaluator":
    """The back end named by cfg.run.engine, for the run's world (ray_address: the Ray cluster
    to join, None for a Ray of its own on this machine)."""
    return engine_factory(cfg.run.engine)(world, cfg, n_individuals, ray_address)
