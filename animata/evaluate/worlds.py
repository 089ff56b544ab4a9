"""One genome trained in several worlds at once (run.extra_scenarios).

Each world has its own evaluator (its own batch of simulations, built once); a generation is
evaluated in each in turn, and eq. (13)'s sum runs over the patterns of all of them: the fitness
is the sum of the worlds' fitness, each extra world's times its weight (run.extra_weights), -inf
where any world diverged. Each world's result is computed exactly as it would be alone, so the
replay of a pattern in any one of them reproduces it.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from animata.evaluate.episode import EpisodeResult


class WorldsEvaluator:
    def __init__(self, evaluators: list, sizes: list[int], weights: list[float]):
        """evaluators: run.scenario's first; sizes: each one's simulation steps per generation (its
        share of the progress bar); weights: each one's factor (run.scenario's is 1)."""
        self.evaluators, self.sizes, self.weights = evaluators, sizes, weights

    def evaluate(self, genomes: np.ndarray, progress=None) -> EpisodeResult:
        total, done = sum(self.sizes), 0
        results = []
        for ev, size in zip(self.evaluators, self.sizes):
            tick = None if progress is None else (lambda d, t, base=done: progress(base + d, total))
            results.append(ev.evaluate(genomes, progress=tick))
            done += size
        first = results[0]
        fitness = first.fitness.copy()
        for w, r in zip(self.weights[1:], results[1:]):
            fitness += w * r.fitness
        unstable = np.any([r.unstable for r in results], axis=0)
        fitness = np.where(unstable | ~np.isfinite(fitness), -np.inf, fitness)
        return dataclasses.replace(first, fitness=fitness, unstable=unstable, worlds=tuple(results))

    def close(self) -> None:
        for ev in self.evaluators:
            ev.close()
