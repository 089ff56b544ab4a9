"""Ray engine on a real local cluster (127.0.0.1 only): same seed -> same history as the local
engine, bit for bit; a Ray actor killed mid-generation costs a retry of its slice, not the run."""
import csv
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

# Before Ray is imported: keep every Ray address on the loopback interface (Ray otherwise swaps
# 127.0.0.1 for the machine's outward address) and run the throwaway test cluster without tokens.
LOOPBACK_ENV = {"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0", "RAY_AUTH_MODE": "disabled",
                "RAY_USAGE_STATS_ENABLED": "0"}
for _k, _v in LOOPBACK_ENV.items():
    os.environ.setdefault(_k, _v)

ray = pytest.importorskip("ray")

from animata import config  # noqa: E402
from animata.evaluate.local import LocalEvaluator  # noqa: E402
from animata.evaluate.ray_engine import RayEvaluator  # noqa: E402
from animata.control.controller import layout_for  # noqa: E402
from animata.evolve import registry  # noqa: E402
from animata.run import evolve  # noqa: E402
from animata.world.load import load_world  # noqa: E402

pytestmark = [pytest.mark.xdist_group("ray"), pytest.mark.ray]
RAY_BIN = Path(sys.executable).with_name("ray")
COLUMNS = ("generation", "best", "mean", "std", "best_so_far", "unstable", "evaluations")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def cluster():
    """A Ray head on 127.0.0.1 with 3 logical CPUs, stopped (its own process group) at the end."""
    port = _free_port()
    tmp = tempfile.mkdtemp(prefix="/tmp/rayt")
    env = dict(os.environ, **LOOPBACK_ENV)
    proc = subprocess.Popen([str(RAY_BIN), "start", "--head", "--node-ip-address=127.0.0.1", f"--port={port}",
                             "--num-cpus=3", "--include-dashboard=false", f"--temp-dir={tmp}",
                             "--disable-usage-stats", "--block"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env, start_new_session=True)
    address = f"127.0.0.1:{port}"
    deadline = time.monotonic() + 120
    while True:
        try:
            ray.init(address=address, log_to_driver=False)
            nodes = [n["NodeManagerAddress"] for n in ray.nodes()]
            ray.shutdown()
            break
        except ConnectionError:
            if proc.poll() is not None or time.monotonic() > deadline:
                os.killpg(proc.pid, signal.SIGKILL)
                raise
            time.sleep(0.5)
    assert nodes == ["127.0.0.1"], nodes
    try:
        yield address
    finally:
        os.killpg(proc.pid, signal.SIGTERM)  # the head and its workers: the group we started
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            pass
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.wait()


def _cfg(**run):
    return config.build("quick", overrides={"run": {"generations": 2, "seed": 11, **run},
                                            "ga": {"population": 6}, "episode": {"steps": 30}})


def _history(d: Path):
    with open(d / "history.csv") as f:
        return [{k: r[k] for k in COLUMNS} for r in csv.DictReader(f)]


def test_ray_engine_gives_the_local_history_bit_for_bit(cluster, tmp_path, monkeypatch):
    monkeypatch.setenv("ANIMATA_RAY_CPUS_PER_ACTOR", "1")  # 3 actors of 2 individuals each
    local = evolve(_cfg(), tmp_path / "local", progress=False)
    remote = evolve(_cfg(engine="ray"), tmp_path / "ray", progress=False, ray_address=cluster)
    assert local.generations == remote.generations == 2
    h_local, h_ray = _history(tmp_path / "local"), _history(tmp_path / "ray")
    assert len(h_local) == 2 and h_local == h_ray
    b_local, b_ray = (json.loads((tmp_path / x / "best.json").read_text()) for x in ("local", "ray"))
    assert b_local["genome"] == b_ray["genome"] and b_local["fitness"] == b_ray["fitness"]
    assert not ray.is_initialized()  # the evaluator disconnected at the end


def test_a_swarm_scored_by_its_weakest_creature_gives_the_local_best_bit_for_bit(cluster, tmp_path, monkeypatch):
    """fitness.creatures = "weakest" through Ray: the same fitness and per-pattern shares as locally."""
    monkeypatch.setenv("ANIMATA_RAY_CPUS_PER_ACTOR", "1")
    over = {"run": {"generations": 1, "seed": 11, "scenario": "swarm"}, "ga": {"population": 4},
            "episode": {"steps": 30}, "fitness": {"creatures": "weakest"}}
    evolve(config.build("quick", overrides=over), tmp_path / "local", progress=False)
    over["run"]["engine"] = "ray"
    evolve(config.build("quick", overrides=over), tmp_path / "ray", progress=False, ray_address=cluster)
    b_local, b_ray = (json.loads((tmp_path / x / "best.json").read_text()) for x in ("local", "ray"))
    assert b_local["genome"] == b_ray["genome"] and b_local["fitness"] == b_ray["fitness"]
    assert b_ray["pattern_fitness"] == b_local["pattern_fitness"]
    assert sum(b_ray["pattern_fitness"]) == pytest.approx(b_ray["fitness"], rel=1e-12)


class _KillFirstActor(RayEvaluator):
    """Kills actor 0 once, right after the first generation's slices were submitted."""

    killed = False

    def _after_submit(self, refs):
        if not self.killed:
            type(self).killed = True
            time.sleep(0.5)  # let actor 0 start its slice
            ray.kill(self.actors[0])


def test_a_killed_actor_costs_a_retry_not_the_run(cluster):
    cfg = _cfg()
    cfg.episode.steps = 120  # long enough for the kill to land while actor 0 is stepping
    world = load_world(cfg)
    results = {}
    for name in ("local", "ray"):
        opt = registry.make(cfg, layout_for(world, cfg))
        if name == "local":
            ev = LocalEvaluator(world, cfg, cfg.ga.population)
        else:
            ev = _KillFirstActor(world, cfg, cfg.ga.population, cluster, n_actors=3, cpus_per_actor=1)
        gens = []
        try:
            for _ in range(2):
                g = opt.ask().copy()
                r = ev.evaluate(g)
                opt.tell(r.fitness)
                gens.append((g, r.fitness.copy(), r.V.copy(), r.L.copy()))
            if name == "ray":
                assert ev.retries == 1 and _KillFirstActor.killed
        finally:
            ev.close()
        results[name] = gens
    for (g0, f0, v0, l0), (g1, f1, v1, l1) in zip(results["local"], results["ray"]):
        assert np.array_equal(g0, g1)
        assert np.array_equal(f0, f1) and np.array_equal(v0, v1) and np.array_equal(l0, l1)


def test_without_ray_the_engine_says_how_to_install_it(tmp_path):
    code = ("import sys; sys.modules['ray'] = None\n"  # import ray now raises ImportError
            "from animata.cli.main import main\n"
            f"sys.exit(main(['evolve', 'ground', '--preset', 'quick', '--population', '4', '--generations', '1',"
            f" '--steps', '5', '--engine', 'ray', '--no-render', '--no-progress', '--out', {str(tmp_path / 'x')!r}]))")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 2
    lines = [line for line in p.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "pip install 'animata[ray]'" in lines[0]


def test_progress_counts_each_finished_slice(cluster):
    """The Ray evaluator reports progress as each remote slice finishes; results are unchanged."""
    cfg = _cfg()
    world = load_world(cfg)
    genomes = registry.make(cfg, layout_for(world, cfg)).ask().copy()
    ev = RayEvaluator(world, cfg, cfg.ga.population, cluster, n_actors=3, cpus_per_actor=1)
    try:
        calls = []
        with_progress = ev.evaluate(genomes, progress=lambda d, t: calls.append((d, t)))
        without = ev.evaluate(genomes)
    finally:
        ev.close()
    total = cfg.ga.population * len(world.scenario.patterns) * cfg.episode.steps
    assert [d for d, _ in calls] == sorted(d for d, _ in calls) and calls[-1] == (total, total)
    assert 1 <= len(calls) <= 3 and all(t == total for _, t in calls)
    assert np.array_equal(with_progress.fitness, without.fitness)
