"""The Python API: an experiment in memory, the pieces `animata evolve` runs, to drive by hand.

    import animata
    exp = animata.load("ground", preset="quick", population=12, seed=0)
    for generation in range(2):
        genomes = exp.optimizer.ask()
        result = exp.evaluator.evaluate(genomes)
        exp.optimizer.tell(result.fitness)
    exp.close()

`load` builds the config as the command line does (the preset, then the scenario's own [config],
then the overrides), the world once, the optimizer of run.optimizer (animata.evolve.registry) and
the evaluator of run.engine (animata.evaluate.base), with the run loop's own constructors. So the
same config and seed give the same genomes and fitness as `animata evolve`, generation by
generation; no run directory is written (animata.run.evolve does that).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from animata import config as config_mod
from animata.config import Config
from animata.control.controller import Layout, layout_for
from animata.errors import UserError
from animata.evolve import registry, seeding
from animata.run.loop import check_extra_worlds, evaluator_for
from animata.run.memory import estimate_memory
from animata.world import scenario as scenario_mod
from animata.world.builder import World
from animata.world.load import load_extra_worlds, load_world

# The short override names, the command line's options of `animata evolve`: name -> (section, key).
# Any other key is given as "section.key" (load("ground", **{"cpg.posture": 0.0})).
OPTIONS = {"population": ("ga", "population"), "generations": ("run", "generations"),
           "steps": ("episode", "steps"), "seed": ("run", "seed"), "workers": ("run", "workers"),
           "optimizer": ("run", "optimizer"), "engine": ("run", "engine"), "device": ("run", "device"),
           "creature": ("run", "creature")}


def overrides_table(scenario: str, overrides: dict) -> dict:
    """{"population": 12, "cpg.posture": 0.0} -> {"run": {"scenario": ...}, "ga": {"population": 12}, ...};
    a name that is neither a short option nor SECTION.KEY is refused in one line."""
    out: dict = {"run": {"scenario": scenario}}
    for name, value in overrides.items():
        if name in OPTIONS:
            section, key = OPTIONS[name]
        else:
            section, dot, key = name.partition(".")
            if not dot or not section or not key or "." in key:
                raise UserError(f"unknown override {name!r}: give SECTION.KEY (e.g. 'ga.population') or one of "
                                f"{', '.join(OPTIONS)}")
        if section == "run" and key == "creature" and value:
            value = str(Path(value).resolve())
        out.setdefault(section, {})[key] = value
    return out


@dataclass
class Experiment:
    """What `animata evolve` runs, in memory: ask the optimizer, evaluate, tell it the fitness."""
    config: Config
    world: World  # run.scenario's compiled world, built once
    layout: Layout  # the genome's layout (animata.control.controller)
    optimizer: object  # ask() -> genomes, tell(fitness), best_genome, best_fitness, state()
    evaluator: object  # evaluate(genomes) -> EpisodeResult (.fitness, .V, .L, .unstable), close()
    extra_worlds: list = field(default_factory=list)  # run.extra_scenarios' worlds

    def close(self) -> None:
        """Frees the evaluator's threads, Ray actors or device memory."""
        self.evaluator.close()

    def __enter__(self) -> "Experiment":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def load(scenario: str = "ground", preset: str | None = None, config_file: str | Path | None = None,
         ray_address: str | None = None, **overrides) -> Experiment:
    """The experiment of `animata evolve SCENARIO [--preset P] [--config FILE]` with the overrides
    (short names as the command line's options, or "section.key": see OPTIONS). Refusals are one
    line (UserError), as on the command line."""
    defaults = scenario_mod.load(scenario).config
    cfg = config_mod.build(preset or "paper", config_file, overrides_table(scenario, overrides),
                           scenario_defaults=defaults)
    registry.optimizer_class(cfg.run.optimizer)
    world = load_world(cfg)
    extra = load_extra_worlds(cfg)
    check_extra_worlds(cfg, world, extra)
    for w in (world, *extra):
        estimate_memory(cfg, w)
    layout = layout_for(world, cfg)
    seed = seeding.read_seed(cfg.run.init_from, layout) if cfg.run.init_from else None
    optimizer = registry.make(cfg, layout, seeding.genome_of(seed))
    evaluator = evaluator_for(cfg, world, extra, len(optimizer.ask()), ray_address)
    return Experiment(cfg, world, layout, optimizer, evaluator, extra)


__all__ = ["load", "Experiment", "OPTIONS"]
