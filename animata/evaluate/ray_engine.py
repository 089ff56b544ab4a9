"""Ray back end: the population cut into contiguous slices, one per actor, beyond one machine.

Each actor (`@ray.remote class`) rebuilds the world from plain data: the resolved config
(cfg.to_dict()), the scenario as data (or its built-in name) and, for a custom creature, its MJCF
text; no user file and no pickled object of the user's crosses the wire. The actor keeps its
Simulator (one mujoco.batch of its slice x patterns) alive across generations. Results are
gathered in slice order. Every controller row is computed on its own, so a simulation's result
does not depend on which slice or machine ran it: same seed -> the same history as the local
engine, bit for bit (tests/evaluate/test_ray_engine.py). A worker that dies mid-generation costs a retry
of its slice on a fresh actor, not the run.

Cluster: `address` (the command line's `--address ADDR`) connects to a running cluster; without
it a local Ray is started on this machine's cores. Actor size: ANIMATA_RAY_CPUS_PER_ACTOR CPUs and
physics threads per actor (default 2: one MuJoCo half steps while Python runs the other's
controller, docs/scaling.md); run.workers > 0 sets it too.
"""
from __future__ import annotations

import dataclasses
import hashlib
import os
import sys
import typing

import numpy as np

from animata.config import Config
from animata.errors import UserError
from animata.evaluate.episode import EpisodeResult
from animata.world.builder import World

INSTALL_HINT = "the Ray engine needs Ray: pip install 'animata[ray]'"
MAX_RETRIES = 3


def _import_ray():
    try:
        import ray
    except ImportError:
        raise UserError(INSTALL_HINT) from None
    return ray


# -- the world as plain data ------------------------------------------------------------------
def _rebuild(cls, data):
    """A dataclass instance from dataclasses.asdict() output (nested dataclasses, tuples, lists)."""
    hints = typing.get_type_hints(cls)
    kw = {}
    for f in dataclasses.fields(cls):
        if f.name not in data:
            continue
        kw[f.name] = _value(hints[f.name], data[f.name])
    return cls(**kw)


def _value(tp, v):
    if v is None:
        return None
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if dataclasses.is_dataclass(tp):
        return _rebuild(tp, v)
    if origin is list:
        return [_value(args[0], x) for x in v] if args else list(v)
    if origin is tuple:
        return tuple(v)
    if origin in (typing.Union, getattr(__import__("types"), "UnionType", None)):
        for a in args:
            if a is not type(None) and (dataclasses.is_dataclass(a) or typing.get_origin(a) in (list, tuple)):
                return _value(a, v)
        return v
    return v


def world_spec(world, cfg: Config) -> dict:
    """What an actor needs to rebuild `world`: config, scenario data, creature text, fingerprint."""
    spec = {"config": cfg.to_dict(), "creature_xml": world.creature.xml if cfg.run.creature else None,
            "creature_name": os.path.basename(world.creature.path or "creature.xml") if cfg.run.creature else None,
            "scenario": dataclasses.asdict(world.scenario), "fingerprint": fingerprint(world)}
    # the scenario as data, built-in ones too: a resumed run's world is its saved copy, which may
    # differ from the built-in of the same name on the nodes
    return spec


def fingerprint(world) -> str:
    """SHA-256 of the compiled model (MJB), the start states and lights: equal worlds, equal hash."""
    import mujoco
    m = world.model
    buf = np.zeros(mujoco.mj_sizeModel(m), dtype=np.uint8)
    mujoco.mj_saveModel(m, None, buf)
    h = hashlib.sha256(buf.tobytes())
    for p in range(len(world.scenario.patterns)):
        h.update(np.ascontiguousarray(world.initial_qpos(p), dtype=np.float64).tobytes())
        h.update(np.ascontiguousarray(world.lights(p), dtype=np.float64).tobytes())
    return h.hexdigest()


def build_from_spec(spec: dict):
    """(cfg, world) rebuilt from world_spec() data, checked against the driver's fingerprint."""
    import tempfile
    from animata import config as config_mod
    from animata.creature.loader import load_creature
    from animata.world import scenario as scenario_mod
    from animata.world.builder import build_world
    cfg = config_mod.from_dict(spec["config"], "ray driver")
    if spec["scenario"] is not None:
        sc = _rebuild(scenario_mod.Scenario, spec["scenario"])
    else:
        sc = scenario_mod.load(cfg.run.scenario)
    if spec["creature_xml"] is not None:
        with tempfile.TemporaryDirectory(prefix="animata-creature-") as d:
            path = os.path.join(d, spec["creature_name"] or "creature.xml")
            with open(path, "w", encoding="utf-8") as fh:
                fh.write(spec["creature_xml"])
            creature = load_creature(path)
    else:
        creature = load_creature(None)
    world = build_world(sc, creature, cfg.episode.substeps, cfg.episode.integrator, cfg.episode.control_hz,
                        cfg.episode.physics)
    if fingerprint(world) != spec["fingerprint"]:
        raise RuntimeError("the world rebuilt on a Ray worker differs from the driver's (different "
                           "animata/MuJoCo versions on the nodes, or a creature that needs files of its own)")
    return cfg, world


class SliceWorker:
    """Actor body: one slice of the population, its Simulator kept alive across generations."""

    def __init__(self, spec: dict, n_individuals: int, nthread: int):
        from animata.evaluate.episode import Simulator
        self.cfg, self.world = build_from_spec(spec)
        self.patterns = list(range(len(self.world.scenario.patterns)))
        self.sim = Simulator(self.world, self.cfg, n_individuals * len(self.patterns), nthread)

    def evaluate(self, genomes: np.ndarray):
        r = self.sim.run(np.asarray(genomes, dtype=np.float64), self.patterns, self.cfg.episode.steps)
        return r.fitness, r.V, r.L, r.unstable, r.scale

    def pid(self) -> int:
        return os.getpid()


def _slices(n: int, parts: int) -> list[slice]:
    edges = np.linspace(0, n, min(parts, n) + 1).round().astype(int)
    return [slice(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:])]


class RayEvaluator:
    """Evaluator protocol (animata.evaluate.base) on Ray actors."""

    def __init__(self, world: World, cfg: Config, n_individuals: int, address: str | None = None,
                 n_actors: int | None = None, cpus_per_actor: int | None = None):
        if not address and "ray" not in sys.modules:
            # A Ray of our own on this machine: keep it on the loopback interface (Ray otherwise
            # binds its ports to the machine's outward address). Read by Ray at import time.
            os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
        ray = _import_ray()
        self.ray = ray
        self.cfg, self.n = cfg, n_individuals
        self._owns = False
        if not ray.is_initialized():
            try:
                if address:
                    ray.init(address=address, log_to_driver=False)
                else:
                    ray.init(num_cpus=os.cpu_count() or 1, include_dashboard=False, log_to_driver=False)
            except ConnectionError as e:
                raise UserError(f"cannot connect to the Ray cluster at {address}: {e}") from None
            self._owns = True
        self.spec = world_spec(world, cfg)
        self.n_patterns = len(world.scenario.patterns)
        cpus = int(ray.cluster_resources().get("CPU", 1))
        per = cpus_per_actor or int(os.environ.get("ANIMATA_RAY_CPUS_PER_ACTOR", 0)) or cfg.run.workers or 2
        self.per = max(1, min(per, cpus))
        self.slices = _slices(n_individuals, n_actors or max(1, cpus // self.per))
        self._actor_cls = ray.remote(num_cpus=self.per, max_restarts=0)(SliceWorker)
        self.actors = [self._new_actor(i) for i in range(len(self.slices))]
        self.retries = 0  # slices re-run on a fresh actor (a worker died)

    def _new_actor(self, i: int):
        s = self.slices[i]
        return self._actor_cls.remote(self.spec, s.stop - s.start, self.per)

    def _after_submit(self, refs: list) -> None:
        """Called once per generation after the slices are submitted (tests inject failures here)."""

    def evaluate(self, genomes: np.ndarray, progress=None) -> EpisodeResult:
        """progress: optional callable(done, total) in simulation control steps, called as each
        slice finishes (the workers are remote: their steps are not seen one by one)."""
        ray = self.ray
        genomes = np.ascontiguousarray(genomes, dtype=np.float64)
        assert len(genomes) == self.n, "population size differs from the one the actors were built for"
        refs = [a.evaluate.remote(genomes[s]) for a, s in zip(self.actors, self.slices)]
        self._after_submit(refs)
        if progress is not None:
            self._report(refs, progress)
        parts = []
        for i, s in enumerate(self.slices):
            for attempt in range(MAX_RETRIES + 1):
                try:
                    parts.append(ray.get(refs[i]))
                    break
                except (ray.exceptions.RayActorError, ray.exceptions.WorkerCrashedError,
                        ray.exceptions.ObjectLostError) as e:
                    if attempt == MAX_RETRIES:
                        raise RuntimeError(f"slice {i} failed on {MAX_RETRIES + 1} actors: {e}") from e
                    print(f"animata: Ray worker of slice {i} died ({type(e).__name__}); "
                          f"retrying its {s.stop - s.start} individuals on a fresh actor", file=sys.stderr)
                    self.retries += 1
                    try:
                        ray.kill(self.actors[i])
                    except Exception:
                        pass
                    self.actors[i] = self._new_actor(i)
                    refs[i] = self.actors[i].evaluate.remote(genomes[s])
        fit, V, L, bad = (np.concatenate([p[k] for p in parts]) for k in range(4))
        scale = None if parts[0][4] is None else np.concatenate([p[4] for p in parts])
        return EpisodeResult(fitness=fit, V=V, L=L, unstable=bad, scale=scale)

    def _report(self, refs: list, progress) -> None:
        """Call progress as slices finish (a failed slice counts as finished; it is retried below)."""
        per = self.n_patterns * self.cfg.episode.steps
        size = {r.hex(): (s.stop - s.start) * per for r, s in zip(refs, self.slices)}
        total, done, pending = self.n * per, 0, list(refs)
        while pending:
            ready, pending = self.ray.wait(pending, num_returns=1)
            done += sum(size[r.hex()] for r in ready)
            progress(done, total)

    def close(self) -> None:
        ray = self.ray
        for a in getattr(self, "actors", []):
            try:
                ray.kill(a)
            except Exception:
                pass
        self.actors = []
        if self._owns and ray.is_initialized():
            ray.shutdown()
            self._owns = False
