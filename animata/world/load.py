"""Config -> World: the creature, the scenario and the compiled world of a run, built once.

A run directory keeps copies of a creature file and of a scenario file it was started with
(animata.run.rundir names them); given those copies, they win over the original paths, so that
editing or deleting an original cannot change a resumed run or a replay.
"""
from __future__ import annotations

from pathlib import Path

from animata import config as config_mod
from animata.config import Config
from animata.creature.loader import CreatureInfo, load_creature
from animata.world import scenario as scenario_mod
from animata.world.builder import World, build_world


def is_scenario_file(name: str) -> bool:
    """True when run.scenario names a file (a .toml or a path), False for a built-in name."""
    return name.endswith(".toml") or "/" in name


def creature_for(cfg: Config, saved: Path | None = None) -> CreatureInfo:
    """The run's creature: the saved copy of a creature file, if there is one, wins over the original."""
    if saved is not None and saved.is_file() and cfg.run.creature:
        return load_creature(str(saved))
    return load_creature(cfg.run.creature or None)


def scenario_named(name: str, saved: Path | None = None) -> scenario_mod.Scenario:
    """The scenario `name` (a built-in or a file), or the run's saved copy of it if there is one."""
    if saved is not None and saved.is_file():
        src = name if is_scenario_file(name) else f"scenario {name}"
        return scenario_mod.parse(config_mod.read_toml(saved), src)
    return scenario_mod.load(name)


def scenario_for(cfg: Config, saved: Path | None = None) -> scenario_mod.Scenario:
    """The run's scenario: the run's saved copy (if any) wins over the file or the built-in of that
    name, so that a run replays and resumes in the world it was made in even after a built-in
    scenario changes (runs made before built-ins were copied have no copy and read the built-in)."""
    return scenario_named(cfg.run.scenario, saved)


def scenario_bytes(name_or_path: str) -> bytes:
    """The text of a scenario file, or of the built-in scenario of that name (what a run saves)."""
    from animata.storage import read_input
    return read_input(scenario_mod.source(name_or_path)[0], "scenario file").encode()


def _build(cfg: Config, scenario: scenario_mod.Scenario, creature_copy: Path | None) -> World:
    return build_world(scenario, creature_for(cfg, creature_copy), cfg.episode.substeps,
                       cfg.episode.integrator, cfg.episode.control_hz, cfg.episode.physics)


def load_world(cfg: Config, creature_copy: Path | None = None, scenario_copy: Path | None = None) -> World:
    """The compiled world of cfg (with a run's saved copies of its creature and scenario files)."""
    return _build(cfg, scenario_for(cfg, scenario_copy), creature_copy)


def load_extra_worlds(cfg: Config, creature_copy: Path | None = None,
                      scenario_copies: list[Path] | None = None) -> list[World]:
    """The worlds of run.extra_scenarios, in order, with the run's creature (and the run's saved
    copies of those scenarios, which win over the originals as run.scenario's copy does)."""
    copies = scenario_copies or [None] * len(cfg.run.extra_scenarios)
    return [_build(cfg, scenario_named(name, saved), creature_copy)
            for name, saved in zip(cfg.run.extra_scenarios, copies, strict=True)]
