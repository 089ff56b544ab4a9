"""Local back end: the whole population x patterns in one mujoco.batch on all cores."""
from __future__ import annotations

import numpy as np

from animata.config import Config
from animata.evaluate.episode import EpisodeResult, Simulator
from animata.world.builder import World


class LocalEvaluator:
    def __init__(self, world: World, cfg: Config, n_individuals: int):
        self.world, self.cfg = world, cfg
        self.patterns = list(range(len(world.scenario.patterns)))
        self.sim = Simulator(world, cfg, n_individuals * len(self.patterns), cfg.run.workers)

    def evaluate(self, genomes: np.ndarray, progress=None) -> EpisodeResult:
        """progress: optional callable(done, total), in simulation control steps."""
        steps, nsim = self.cfg.episode.steps, self.sim.nsim
        tick = None if progress is None else (lambda t: progress(t * nsim, steps * nsim))
        return self.sim.run(genomes, self.patterns, steps, progress=tick)

    def close(self) -> None:
        self.sim = None
