"""Getting started: evolve the salamander for two generations from Python, ask / evaluate / tell.

    python examples/00_getting_started.py                     # ground, quick preset, 12 x 200 steps
    python examples/00_getting_started.py --population 6 --steps 60 --seed 3

It prints the best fitness of each generation. The same options given to `animata evolve`
(`animata evolve ground --preset quick --generations 2 --population 12 --steps 200 --seed 0`)
give the same numbers in its history.csv: animata.load builds what that command runs.
"""
import argparse

import numpy as np

import animata

p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
p.add_argument("--scenario", default="ground")
p.add_argument("--population", type=int, default=12)
p.add_argument("--steps", type=int, default=200, help="control steps per episode (1/60 s each)")
p.add_argument("--seed", type=int, default=0)
p.add_argument("--workers", type=int, default=0, help="physics threads (0: all cores)")
args = p.parse_args()

# The quick preset's controller and GA, at a size that takes seconds a generation. Any config key
# can be overridden as "section.key", e.g. **{"cpg.posture": 0.0}.
exp = animata.load(args.scenario, preset="quick", population=args.population, steps=args.steps,
                   seed=args.seed, workers=args.workers)
print(f"{exp.config.run.scenario}: {exp.layout.n_genes} genes, population {exp.config.ga.population}, "
      f"{len(exp.world.scenario.patterns)} start patterns x {exp.config.episode.steps} steps")
with exp:
    for generation in range(2):
        genomes = exp.optimizer.ask()  # (population, genes)
        result = exp.evaluator.evaluate(genomes)  # eq. (13) per individual, and V, L per pattern
        exp.optimizer.tell(result.fitness)
        best = result.fitness[np.isfinite(result.fitness)].max()  # a diverged simulation scores -inf
        print(f"generation {generation}: best fitness {float(best)!r}")
print(f"best so far {float(exp.optimizer.best_fitness)!r}")
