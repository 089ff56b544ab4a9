"""The MuJoCo Warp engine (run.engine = "warp") on Warp's CPU device, against MuJoCo's C engine.

Tolerances (docs/scaling.md, "The Warp engine"): MuJoCo Warp computes in float32 and its solver is
its own, so the two engines agree within tolerances, not bit for bit. Measured on these machines
over the first second (60 control periods) of random genomes: root positions within 0.6 mm on the
ground and 1e-6 m in water, joint angles within 0.008 rad; the bounds below are about 8x those.
On the same device the Warp engine repeats itself bit for bit (fixed-order sums, one writer per
value). Kernels compile once into this module's own cache folder (about 40 s), then load in seconds.
"""
from __future__ import annotations

import csv
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mujoco_warp")
pytestmark = [pytest.mark.xdist_group("warp"), pytest.mark.warp]

ROOT = Path(__file__).resolve().parents[2]
ROOT_TOL_M = 5e-3  # root position, first second
JOINT_TOL_RAD = 0.06  # joint angles, first second


@pytest.fixture(scope="module")
def warp_cache(tmp_path_factory) -> Path:
    # one folder for the session's Warp test files: the engine initialises Warp once per process
    cache = Path(os.environ.get("ANIMATA_TEST_WARP_CACHE") or tmp_path_factory.getbasetemp() / "warp-cache")
    os.environ["ANIMATA_WARP_CACHE"] = str(cache)  # read by the engine's first wp.init()
    return cache


def _world(scenario: str, overrides: dict | None = None):
    from animata import config
    from animata.world.load import load_world
    ov = {"run": {"scenario": scenario, "workers": 1}}
    for sec, vals in (overrides or {}).items():
        ov.setdefault(sec, {}).update(vals)
    cfg = config.build("quick", overrides=ov)
    return cfg, load_world(cfg)


def _genomes(cfg, world, n: int, seed: int) -> np.ndarray:
    from animata.control.controller import layout_for
    return np.random.default_rng(seed).uniform(-1.0, 1.0, (n, layout_for(world, cfg).n_genes))


def _both(scenario: str, genomes: np.ndarray, steps: int, cfg, world):
    """(warp result, C result, warp qpos per step, C qpos per step)."""
    from animata.evaluate.episode import Simulator
    from animata.evaluate.warp.engine import WarpSimulator
    n_pat = len(world.scenario.patterns)
    qw: list[np.ndarray] = []
    rw = WarpSimulator(world, cfg, len(genomes), "cpu").run(genomes, steps,
                                                             observe=lambda t, d: qw.append(d.qpos.numpy().copy()))
    sim = Simulator(world, cfg, len(genomes) * n_pat, 1)
    qc: list[np.ndarray] = []
    step = sim.batch.step

    def recording_step(*a, **k):
        out = step(*a, **k)
        qc.append(sim.qpos.copy())
        return out
    sim.batch.step = recording_step
    rc = sim.run(genomes, list(range(n_pat)), steps)
    return rw, rc, np.array(qw), np.array(qc)


@pytest.mark.parametrize("scenario,overrides", [("ground", None), ("water", None),
                                                ("shore", {"cpg": {"medium_synapses": True}})])
def test_trajectory_matches_the_c_engine_over_the_first_second(warp_cache, scenario, overrides):
    """shore with cpg.medium_synapses: pattern A on land runs the land set of phase synapses, B afloat
    the water set; a kernel that mixed them otherwise would part from the C engine at once."""
    cfg, world = _world(scenario, overrides)
    rw, rc, qw, qc = _both(scenario, _genomes(cfg, world, 1, 3), 60, cfg, world)
    assert qw.shape == qc.shape == (60, len(world.scenario.patterns), world.model.nq)
    root = np.abs(qw[:, :, :3] - qc[:, :, :3]).max()
    joints = np.abs(qw[:, :, world.dof_qpos.ravel()] - qc[:, :, world.dof_qpos.ravel()]).max()
    assert root < ROOT_TOL_M, root
    assert joints < JOINT_TOL_RAD, joints
    moved = np.abs(qc[-1, :, :3] - qc[0, :, :3]).max()
    assert moved > 10 * root  # the bodies really moved: agreement is not two resting creatures
    assert not rw.unstable.any() and not rc.unstable.any()
    if scenario == "shore":
        # the two patterns' propulsion nearly cancels in this genome's 1-s sum (5.7 and -4.0), which
        # magnifies the land contact's 1 % into the total: compare each pattern's V
        np.testing.assert_allclose(rw.V, rc.V, rtol=0.05)
    else:
        np.testing.assert_allclose(rw.fitness, rc.fitness, rtol=0.05)


def test_fitness_ranks_of_eight_random_genomes_agree(warp_cache):
    cfg, world = _world("ground")
    g = _genomes(cfg, world, 8, 11)
    rw, rc, _, _ = _both("ground", g, 60, cfg, world)
    from animata.evaluate.warp.bench import spearman
    assert np.isfinite(rw.fitness).all() and np.isfinite(rc.fitness).all()
    assert spearman(rw.fitness, rc.fitness) >= 0.95, (rw.fitness, rc.fitness)
    assert np.argmax(rw.fitness) == np.argmax(rc.fitness)  # the GA's elite is the same individual


def test_water_forces_match_the_c_engines_model(warp_cache):
    """The device fluid kernel against animata.world.water.Water on the same moving, half-submerged
    state (float32 against float64)."""
    import mujoco
    from animata.evaluate.warp.engine import init_warp
    from animata.evaluate.warp.fluids import DeviceFluid
    from animata.world.fluids import fluids
    wp = init_warp()
    import mujoco_warp as mjw
    cfg, world = _world("water")
    m = world.model
    d = mujoco.MjData(m)
    rng = np.random.default_rng(5)
    d.qpos[:] = world.initial_qpos(0)
    d.qpos[world.root_qpos[0] + 2] = world.scenario.water_surface  # the waterline through the body
    d.qvel[:] = rng.normal(0.0, 0.5, m.nv)
    mujoco.mj_forward(m, d)
    water, air = fluids(world)
    ref = water.forces(d.geom_xpos[None], d.geom_xmat[None], d.xpos[None], d.cvel[None], d.subtree_com[None],
                       xipos=d.xipos[None])[0]
    with wp.ScopedDevice("cpu"):
        mm, dd = mjw.put_model(m), mjw.put_data(m, d, nworld=1, nconmax=64, njmax=256)
        mjw.forward(mm, dd)
        DeviceFluid(water, air, m).apply(dd, 1)
        got = dd.xfrc_applied.numpy()[0]
    scale = np.abs(ref).max()
    assert scale > 0.1  # buoyancy and drag of a real state, not zeros
    np.testing.assert_allclose(got, ref, atol=2e-4 * scale)


def test_reactive_water_forces_match_the_c_engines_model(warp_cache):
    """The reactive model (animata.world.reactive) on the device against the C engine's: three control
    periods of a moving, half-submerged body, so that the history (accelerations, momenta) counts."""
    import mujoco
    from animata.evaluate.warp.engine import init_warp
    from animata.evaluate.warp.fluids import DeviceFluid
    from animata.world.fluids import fluids
    wp = init_warp()
    import mujoco_warp as mjw
    cfg, world = _world("water")
    world.scenario.water_model = "reactive"
    m = world.model
    d = mujoco.MjData(m)
    rng = np.random.default_rng(7)
    d.qpos[:] = world.initial_qpos(0)
    d.qpos[world.root_qpos[0] + 2] = world.scenario.water_surface
    d.qvel[:] = rng.normal(0.0, 0.5, m.nv)
    water, air = fluids(world)
    assert water.reactive is not None and water.reactive.t_elem.size == 1
    water.reset()
    with wp.ScopedDevice("cpu"):
        mm = mjw.put_model(m)
        dev = DeviceFluid(water, air, m)
        for period in range(3):
            mujoco.mj_forward(m, d)
            ref = water.forces(d.geom_xpos[None], d.geom_xmat[None], d.xpos[None], d.cvel[None],
                               d.subtree_com[None], xipos=d.xipos[None])[0]
            dd = mjw.put_data(m, d, nworld=1, nconmax=64, njmax=256)
            mjw.forward(mm, dd)
            if period == 0:
                dev.reset()
            dev.apply(dd, 1)
            got = dd.xfrc_applied.numpy()[0]
            scale = np.abs(ref).max()
            assert scale > 0.1
            np.testing.assert_allclose(got, ref, atol=2e-4 * scale)
            d.xfrc_applied[:] = ref
            d.ctrl[:] = rng.uniform(-1.0, 1.0, m.nu)
            for _ in range(world.substeps):
                mujoco.mj_step(m, d)
    # the history mattered: the third period's reactive force is not the first period's (none)
    assert np.abs(water.reactive.F_prev).max() > 1e-3


def test_an_unstable_genome_is_flagged(warp_cache):
    from animata.evaluate.warp.engine import WarpSimulator
    cfg, world = _world("ground")
    g = _genomes(cfg, world, 3, 2)
    g[1, 5] = np.nan  # a non-finite synapse: the physics receives NaN torques
    res = WarpSimulator(world, cfg, 3, "cpu").run(g, 30)
    assert res.unstable.tolist() == [False, True, False]
    assert res.fitness[1] == -np.inf and np.isfinite(res.fitness[[0, 2]]).all()


def test_a_diverging_creature_is_flagged(warp_cache, tmp_path):
    """The real divergence of tests/world/test_unstable.py: the example snake with 30 N*m motors, explicit
    Euler and one substep; the speed limit catches the worlds that blow up."""
    from animata import config
    from animata.control.controller import layout_for
    from animata.evaluate.warp.engine import WarpSimulator
    from animata.evolve import registry
    from animata.world.load import load_world
    xml = (ROOT / "examples" / "creatures" / "snake.xml").read_text()
    (tmp_path / "snake_huge.xml").write_text(re.sub(r'gear="[0-9.]+"', 'gear="30"', xml))
    cfg = config.build("paper-literal", overrides={"run": {"creature": str(tmp_path / "snake_huge.xml"), "seed": 0},
                                                   "ga": {"population": 8}, "episode": {"steps": 40, "substeps": 1,
                                                                                         "integrator": "euler"}})
    world = load_world(cfg)
    res = WarpSimulator(world, cfg, 8, "cpu").run(registry.make(cfg, layout_for(world, cfg)).ask(), 40)
    assert 0 < res.unstable.sum() < 8, res.unstable
    assert np.all(res.fitness[res.unstable] == -np.inf)
    assert np.all(np.isfinite(res.fitness[~res.unstable]))


def _evolve(out: Path, cache: Path, *extra: str) -> subprocess.CompletedProcess:
    args = [sys.executable, "-m", "animata", "evolve", "ground", "--preset", "quick", "--population", "4",
            "--generations", "2", "--steps", "20", "--seed", "3", "--engine", "warp", "--device", "cpu",
            "--no-render", "--no-progress", "--out", str(out), *extra]
    env = {**os.environ, "ANIMATA_WARP_CACHE": str(cache)}
    return subprocess.run(args, capture_output=True, text=True, timeout=600, env=env)


def _history(run: Path) -> list[dict]:
    with (run / "history.csv").open() as fh:
        return [{k: v for k, v in r.items() if k not in ("seconds", "evals_per_s")} for r in csv.DictReader(fh)]


def test_same_seed_same_history_on_the_same_device(warp_cache, tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    for out in (a, b):
        r = _evolve(out, warp_cache)
        assert r.returncode == 0, r.stderr[-3000:]
    ha, hb = _history(a), _history(b)
    assert [int(x["generation"]) for x in ha] == [0, 1]
    assert ha == hb
    ba, bb = json.loads((a / "best.json").read_text()), json.loads((b / "best.json").read_text())
    assert ba["genome"] == bb["genome"] and ba["fitness"] == bb["fitness"]
    assert 'engine = "warp"' in (a / "config.toml").read_text()
    # a Warp run resumes on Warp only: the C engine's physics would change its results
    r = subprocess.run([sys.executable, "-m", "animata", "evolve", "ground", "--engine", "local", "--resume",
                        "--generations", "3", "--no-render", "--no-progress", "--out", str(a)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "--engine warp" in r.stderr, r.stderr
    assert _history(a) == ha  # nothing written
    r = _evolve(a, warp_cache, "--resume", "--generations", "3")
    assert r.returncode == 0, r.stderr[-3000:]
    assert [int(x["generation"]) for x in _history(a)] == [0, 1, 2] and _history(a)[:2] == ha


def test_without_mujoco_warp_the_engine_says_how_to_install_it(tmp_path):
    code = ("import sys; sys.modules['mujoco_warp'] = None\n"
            "from animata.cli.main import main\n"
            f"sys.exit(main(['evolve', 'ground', '--engine', 'warp', '--no-render', '--out', {str(tmp_path / 'r')!r}]))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == 2, r.stderr[-2000:]
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "pip install 'animata[warp]'" in r.stderr
    assert not (tmp_path / "r").exists()


def test_bench_reports_speed_scaling_and_agreement(warp_cache):
    from animata.evaluate.warp.bench import run_warp_bench
    res = run_warp_bench("ground", population=4, steps=20, device="cpu", repeat=1, scaling=[2, 4], scaling_steps=3,
                         naive_sims=2, generations=5, episode_steps=60)
    est = res["run_estimate"]  # the run priced at the Warp closed loop's rate, as the C bench does
    assert est["generation_s"] == pytest.approx(4 * res["setup"]["patterns"] * 60 / res["closed_loop_steps_per_s"])
    assert est["run_s"] == pytest.approx(5 * est["generation_s"])
    for key in ("raw_steps_per_s", "closed_loop_steps_per_s", "naive_steps_per_s", "c_engine_steps_per_s",
                "paper_generation_s"):
        assert res[key] > 0, key
    assert set(res["worlds_per_s"]) == {"2", "4"} and all(v > 0 for v in res["worlds_per_s"].values())
    a = res["agreement"]
    assert a["genomes"] == 4 and a["same_device_identical"] is True
    assert a["fitness_max_rel_diff"] < 0.05 and a["fitness_spearman"] >= 0.8
    assert res["setup"]["device"] == "cpu" and res["setup"]["cuda_graph"] is False
    from animata.evaluate.bench import run_bench
    c = run_bench("ground", population=2, steps=5, threads=[1], repeat=1, naive_sims=2)
    assert set(c) <= set(res), set(c) - set(res)  # the C bench's keys, and more
    assert set(c["setup"]) - set(res["setup"]) <= {"threads", "threads_measured", "timestep", "integrator", "numpy"}


def test_a_worlds_result_does_not_depend_on_the_worlds_beside_it(warp_cache):
    from animata.evaluate.warp.engine import WarpSimulator
    cfg, world = _world("ground")
    g = _genomes(cfg, world, 5, 0)
    two = WarpSimulator(world, cfg, 2, "cpu").run(g[:2], 40)
    five = WarpSimulator(world, cfg, 5, "cpu").run(g, 40)
    assert np.array_equal(two.fitness, five.fitness[:2]) and np.array_equal(two.V, five.V[:2])
    assert np.array_equal(two.L, five.L[:2])
