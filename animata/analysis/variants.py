"""Replay a run's best genome, as the fitness saw it or in a controlled variant.

* ``scenario``: the same genome in another world (e.g. the ground-trained creature placed in the
  obstacle world). The creature and the controller layout must be the same.
* ``zero_optical``: every optical sensor reads S_L = 0 (and S_L- = 0: the creature is blind: it
  sees neither the destination nor obstacles nor other creatures).
* ``blind_to_others``: the other creatures of a swarm are not perceived (their negative lights
  have brightness 0); the destination and the obstacles still are.
* ``zero_pressure``: the controller reads S_P = 0 (it cannot tell water from air; with
  sensors.medium_sensing = body the bodies' pressure readings are zeroed too); the recorded
  readings keep the true S_P, so the analysis still knows which medium each moment is in.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from animata import config as config_mod
from animata.errors import UserError
from animata.evaluate.episode import Simulator
from animata.run.memory import check_replay_memory
from animata.run.replay import simulate_genome
from animata.run.rundir import RunDir


class _ZeroOptical(Simulator):
    def sense(self, *args, **kwargs):
        reading, pos, axis = super().sense(*args, **kwargs)
        reading = reading.copy()
        reading[..., 0] = 0.0
        if reading.shape[-1] > 3:  # S_L- (ann.negative_light_input) is sight too
            reading[..., 3] = 0.0
        return reading, pos, axis


class _ZeroPressure(Simulator):
    """The controller reads S_P = 0 on every sensor; the trajectory keeps the true S_P, so the
    analysis still splits the episode by the medium the creature is really in."""
    def act(self, weights, reading, *args, **kwargs):
        reading = reading.copy()
        reading[..., 2] = 0.0
        return super().act(weights, reading, *args, **kwargs)

    def medium(self, *args, **kwargs):
        """The body's pressure readings are S_P too (sensors.medium_sensing = body): zeroed alike."""
        p = super().medium(*args, **kwargs)
        return None if p is None else np.zeros_like(p)


class _ZeroOpticalAndPressure(_ZeroPressure, _ZeroOptical):
    pass


def _stored(best: dict, pattern: int):
    """The run's own record of this pattern's fitness (best.json / generation0.json), if any."""
    try:
        return float(best["pattern_fitness"][pattern])
    except (KeyError, IndexError, TypeError, ValueError):
        return None


def replay_variant(run_dir: Path, pattern: int = 0, scenario: str | None = None, zero_optical: bool = False,
                   blind_to_others: bool = False, steps: int | None = None, genome: str = "best",
                   zero_pressure: bool = False):
    """(model, Trajectory, world) of the run's best genome (or the best of generation 0 with
    genome="generation0") under the requested variant."""
    from animata.world import scenario as scenario_mod
    run_dir = Path(run_dir)
    run = RunDir(run_dir)
    cfg, best = run.load()
    if genome != "best":
        best = run.genome_record(genome)
    trained_in = cfg.run.scenario
    if scenario:
        scenario_mod.load(scenario)  # unknown: UserError
        cfg = dataclasses.replace(cfg, run=dataclasses.replace(cfg.run, scenario=scenario))
        world = run.world(cfg, own_scenario=False)  # the other world itself, not the run's copy of its own
    else:
        world = run.world(cfg)
    if blind_to_others:
        world.scenario = dataclasses.replace(world.scenario, perceive_brightness=0.0)
    n = len(world.scenario.patterns)
    if not 0 <= pattern < n:
        raise UserError(f"--pattern must be in [0, {n - 1}] for scenario {world.scenario.name}, got {pattern}")
    check_replay_memory(world, steps or cfg.episode.steps)
    cls = {(False, False): Simulator, (True, False): _ZeroOptical, (False, True): _ZeroPressure,
           (True, True): _ZeroOpticalAndPressure}[(bool(zero_optical), bool(zero_pressure))]
    meta = {"generation": best["generation"], "fitness": best["fitness"], "optimizer": best.get("optimizer", "ga"),
            "run_dir": str(run_dir), "zero_optical": zero_optical, "blind_to_others": blind_to_others,
            "zero_pressure": zero_pressure,
            "trained_in": trained_in, "genome": genome, "stored_pattern_fitness": _stored(best, pattern),
            "evolved_on": config_mod.engine_family(cfg.run.engine)}
    # the same code path as animata.run.replay: the fitness run, bit for bit
    traj, _ = simulate_genome(world, cfg, np.asarray(best["genome"], dtype=np.float64), pattern, steps, meta, cls)
    return world.model, traj, world
