"""The Warp engine's fitness terms and controller options (animata/evaluate/warp/terms.py, kernels.py)
on Warp's CPU device: each term against values worked out by hand on a tiny case, each option
against MuJoCo's C engine on the same genomes, and every built-in scenario and preset run with its
recipe.

Tolerances: as tests/evaluate/test_warp_engine.py (docs/scaling.md, "The Warp engine"), float32 physics of
its own against the C engine's float64 over the first second: per-pattern V within 5 %, root
positions within 5 mm. A factor that counts control periods (crowding) may differ by the periods
where a distance sits on its threshold; its bound allows two of them.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mujoco_warp")
pytestmark = [pytest.mark.warp, pytest.mark.xdist_group("warp")]

ROOT = Path(__file__).resolve().parents[2]
ROOT_TOL_M = 5e-3
V_RTOL = 0.05
SCENARIOS = ("ground", "ground-flight", "water", "obstacle", "obstacle-course", "swarm", "shore")
PRESETS = ("paper", "quick", "literal", "paper-literal")


@pytest.fixture(scope="module")
def wp(tmp_path_factory):
    """Warp on its CPU device, with a kernel cache shared by this session's Warp test files."""
    cache = os.environ.get("ANIMATA_TEST_WARP_CACHE") or str(tmp_path_factory.getbasetemp() / "warp-cache")
    os.environ["ANIMATA_WARP_CACHE"] = cache  # read by the engine's first wp.init()
    from animata.evaluate.warp.engine import init_warp
    warp = init_warp()
    with warp.ScopedDevice("cpu"):
        yield warp


# -- each term by hand ---------------------------------------------------------------------------
def _v3(wp, a):
    return wp.array(np.asarray(a, dtype=np.float32), dtype=wp.vec3)


def _tables(wp, n_ind=1, n_pat=1, n_cre=1, n_sens=1, dt=0.5, goal=None, n_bodies=1):
    from animata.evaluate.warp import terms
    nworld = n_ind * n_pat
    g = np.zeros((nworld, 3)) if goal is None else np.asarray(goal, dtype=float)
    has = np.isfinite(g).all(axis=1)
    i32 = lambda a: wp.array(np.asarray(a, dtype=np.int32))  # noqa: E731
    return terms.Tables(n_ind, n_pat, n_cre, dt,
                        sensor_sites=i32(np.arange(n_cre * n_sens).reshape(n_cre, n_sens)),
                        root_body=i32(np.arange(n_cre) * n_bodies),
                        creature_bodies=i32(np.arange(n_cre * n_bodies).reshape(n_cre, n_bodies)),
                        goal=_v3(wp, np.where(has[:, None], g, 0.0)), has_goal=i32(has & (goal is not None)))


def _frame(wp, tab, n_bodies=1):
    from animata.evaluate.warp import terms
    rows, ns, nw = tab.rows, tab.n_sensors, tab.nworld
    return terms.Frame(site_xpos=wp.zeros((nw, tab.n_creatures * ns), dtype=wp.vec3),
                       xipos=wp.zeros((nw, tab.n_creatures * n_bodies), dtype=wp.vec3),
                       subtree_com=wp.zeros((nw, tab.n_creatures * n_bodies), dtype=wp.vec3),
                       pos0=wp.zeros((rows, ns), dtype=wp.vec3), axis0=wp.zeros((rows, ns), dtype=wp.vec3),
                       reading=wp.zeros((rows, ns, 4), dtype=wp.float32))


def _propulsion(wp, opt, tab, starts, axes, end):
    """V after len(starts) periods: period t starts at starts[t] facing axes[t] and ends at starts[t + 1]
    (the last at end); arrays (nworld, 3), one sensor per world."""
    from animata.evaluate.warp import terms
    f = _frame(wp, tab)
    fit = terms.DeviceFitness(opt, tab, f)
    fit.reset()
    ends = list(starts[1:]) + [end]
    for p0, ax, p1 in zip(starts, axes, ends):
        f.pos0.assign(np.asarray(p0, np.float32).reshape(tab.rows, 1, 3))
        f.axis0.assign(np.asarray(ax, np.float32).reshape(tab.rows, 1, 3))
        f.site_xpos.assign(np.asarray(p1, np.float32).reshape(tab.nworld, 1, 3))
        fit.accumulate()
    return fit.finish()[1]


def test_propulsion_windows_and_plane_by_hand(wp):
    from animata.evaluate.warp.terms import FitnessOptions
    tab = _tables(wp, dt=0.5)
    P = [[(0, 0, 0)], [(1, 0, 1)], [(3, 0, 1)]]
    A = [[(0.6, 0, 0.8)], [(0, 1, 0)], [(0.8, 0, 0.6)]]
    end = [(4, 0, 0.5)]
    # literal: each period on its own start axis
    lit = (1 * 0.6 + 1 * 0.8) / 0.5 + 0.0 + (1 * 0.8 - 0.5 * 0.6) / 0.5
    # 2-period windows: [0, 1] on A0, then [2] (short, closed at the end) on A2
    win3d = (3 * 0.6 + 1 * 0.8) / 0.5 + (1 * 0.8 - 0.5 * 0.6) / 0.5
    win2d = (3 * 0.6) / 0.5 + (1 * 0.8) / 0.5
    assert _propulsion(wp, FitnessOptions(), tab, P, A, end) == pytest.approx([lit], rel=1e-6)
    assert _propulsion(wp, FitnessOptions(window=2), tab, P, A, end) == pytest.approx([win3d], rel=1e-6)
    flat = FitnessOptions(window=2, horizontal=True)
    assert _propulsion(wp, flat, tab, P, A, end) == pytest.approx([win2d], rel=1e-6)
    # a window longer than the episode: one short window from the start pose to the end
    once = (4 * 0.6 + 0.5 * 0.8) / 0.5
    assert _propulsion(wp, FitnessOptions(window=10), tab, P, A, end) == pytest.approx([once], rel=1e-6)


def test_propulsion_toward_the_destination_by_hand(wp):
    """Four worlds: toward the goal at (10, 0), away from it (floored at 0), at the goal's own x, y
    (no direction), and one without a destination (its optical axis, z included)."""
    from animata.evaluate.warp.terms import FitnessOptions
    goal = [(10, 0, 0.1), (10, 0, 0.1), (2, 3, 0.1), (np.nan, np.nan, np.nan)]
    tab = _tables(wp, n_ind=4, dt=0.25, goal=goal)
    start = [[(0, 0, 0)], [(0, 0, 0)], [(2, 3, 1)], [(0, 0, 0)]]
    axis = [[(0, 0, 1)]] * 4
    end = [(2, 5, 3), (-1, 0, 0), (3, 3, 1), (2, 0, 3)]
    V = _propulsion(wp, FitnessOptions(to_destination=True), tab, [start], [axis], end)
    np.testing.assert_allclose(V, [2 / 0.25, 0.0, 0.0, 3 / 0.25], rtol=1e-6)
    # the same motion on the optical axis: z only, and nothing floored
    V = _propulsion(wp, FitnessOptions(), tab, [start], [axis], [(2, 5, 3), (-1, 0, -2), (3, 3, 1), (2, 0, 3)])
    np.testing.assert_allclose(V, [3 / 0.25, -2 / 0.25, 0.0, 3 / 0.25], rtol=1e-6)


def test_light_term_by_hand(wp):
    from animata.evaluate.warp import terms
    tab = _tables(wp, n_sens=2)
    f = _frame(wp, tab)
    fit = terms.DeviceFitness(terms.FitnessOptions(), tab, f)
    fit.reset()
    for s_l in ((0.25, -0.5), (0.75, 0.5)):
        r = np.zeros((1, 2, 4), np.float32)
        r[0, :, 0] = s_l
        r[0, :, 3] = -0.9  # S_L- is not the fitness's
        f.reading.assign(r)
        fit.accumulate()
    fitness, V, L, scale = fit.finish()
    assert L.tolist() == [1.0] and scale is None


def test_cosine_facing_by_hand(wp):
    """One sensor at the origin, a negative light 10 m along +x: facing it -1, facing away +1, side
    on 0 (sensors.light_cosine); the sensor's reading is not used."""
    from animata.evaluate.warp import terms
    tab = _tables(wp, n_ind=3)
    lights = np.tile(np.array([[[10.0, 0.0, 0.0, -1.0, 0.0]]], np.float32), (3, 1, 1))
    tab = terms.Tables(**{**tab.__dict__, "lights": wp.array(lights), "n_lights": 1})
    f = _frame(wp, tab)
    fit = terms.DeviceFitness(terms.FitnessOptions(cosine=True), tab, f)
    fit.reset()
    f.axis0.assign(np.array([(1, 0, 0), (-1, 0, 0), (0, 1, 0)], np.float32).reshape(3, 1, 3))
    f.reading.assign(np.full((3, 1, 4), 0.7, np.float32))
    fit.accumulate()
    L = fit.finish()[2]
    np.testing.assert_allclose(L, [-1.0, 1.0, 0.0], atol=1e-6)


def _arrival(wp, mean: bool):
    """Three worlds: the creature's centre of mass from 4 m off the goal to 3 m, then to 1 m;
    one that overshoots to 5 m beyond the start; one without a destination. Weight 2."""
    from animata.evaluate.warp import terms
    goal = [(4, 0, 0), (4, 0, 0), (np.nan,) * 3]
    tab = _tables(wp, n_ind=3, goal=goal)
    f = _frame(wp, tab)
    fit = terms.DeviceFitness(terms.FitnessOptions(arrival_weight=2.0, arrival_mean=mean), tab, f)
    path = [[(0, 0, 0), (0, 0, 0), (0, 0, 0)], [(1, 0, 0.5), (-1, 0, 0), (1, 0, 0)],
            [(3, 0, 9), (-1, 4, 0), (3, 0, 0)]]
    f.subtree_com.assign(np.asarray(path[0], np.float32).reshape(3, 1, 3))
    fit.reset()
    for com in path[1:]:
        f.subtree_com.assign(np.asarray(com, np.float32).reshape(3, 1, 3))
        fit.accumulate()
    return fit.finish()[3]


def test_arrival_factor_by_hand(wp):
    # end: d = 1 of 4 -> a = 0.75; the overshoot ends sqrt(41) > 4 off -> a = 0; no goal -> a = 0
    np.testing.assert_allclose(_arrival(wp, mean=False), [1 + 2 * 0.75, 1.0, 1.0], rtol=1e-12)
    # mean over the two periods: (0.25 + 0.75) / 2; the overshoot passes 5 m off (a = 0) twice
    np.testing.assert_allclose(_arrival(wp, mean=True), [1 + 2 * 0.5, 1.0, 1.0], rtol=1e-12)


def test_crowding_factor_by_hand(wp):
    """Two creatures of two bodies each: 0.3 m apart in the first period, 1 m in the second (distance
    0.5 m): each is crowded half of the episode, which costs 0.4 x 0.5 of |V L| whatever its sign."""
    from animata.evaluate.warp import terms
    tab = _tables(wp, n_cre=2, n_bodies=2)
    f = _frame(wp, tab, n_bodies=2)
    V, L = wp.array(np.array([2.0, -3.0])), wp.array(np.array([1.0, 1.0]))
    term = terms.Crowding(terms.FitnessOptions(crowding_weight=0.4, crowding_distance=0.5), tab, V, L)
    clock = wp.zeros(1, dtype=wp.int32)
    term.reset(f, clock)
    for second in (1.3, 3.0):
        f.xipos.assign(np.array([[(0, 0, 0), (1, 0, 0), (second, 0, 0), (second + 1, 0, 0)]], np.float32))
        term.accumulate(f, clock)
        clock.assign(clock.numpy() + 1)
    term.finish(f, clock)
    np.testing.assert_allclose(term.factor.numpy(), [1 - 0.4 * 0.5, 1 + 0.4 * 0.5], rtol=1e-12)
    assert term.count.numpy().tolist() == [1.0, 1.0]


@pytest.mark.parametrize("swarm,expected", [("sum", 2 + 2 + 6 - 2 + 0.5), ("weakest", 3 * 0.0 + 3 * -2.0)])
def test_reduction_over_creatures_and_patterns_by_hand(wp, swarm, expected):
    """One individual, two patterns of three creatures; the first creature's V L doubled by a factor."""
    from animata.evaluate.warp import terms
    tab = _tables(wp, n_pat=2, n_cre=3)
    V = wp.array(np.array([1.0, 2.0, 3.0, 3.0, -1.0, 0.5]))
    L = wp.array(np.array([1.0, 1.0, 1.0, 2.0, 2.0, 1.0]))
    factor = wp.array(np.array([2.0, 1.0, 0.0, 1.0, 1.0, 1.0]))
    red = terms.Reduction(terms.FitnessOptions(swarm=swarm), tab, V, L, [factor])
    red.finish(None, None)
    assert red.fitness.numpy().tolist() == [expected]
    assert red.scale.numpy().tolist() == [2.0, 1.0, 0.0, 1.0, 1.0, 1.0]


# -- each option against the C engine ------------------------------------------------------------
def _cfg(scenario: str, preset: str = "quick", recipe: bool = True, **sections):
    """The config `animata evolve SCENARIO --preset PRESET` builds (with the scenario's [config]
    recipe), plus sections {name: {key: value}}; and its world."""
    from animata import config
    from animata.world import scenario as scenario_mod
    from animata.world.load import load_world
    ov = {"run": {"scenario": scenario, "workers": 1}}
    for sec, vals in sections.items():
        ov.setdefault(sec, {}).update(vals)
    cfg = config.build(preset, overrides=ov, scenario_defaults=scenario_mod.load(scenario).config if recipe else None)
    return cfg, load_world(cfg)


def _genomes(cfg, world, n: int, seed: int) -> np.ndarray:
    from animata.control.controller import layout_for
    return np.random.default_rng(seed).uniform(-1.0, 1.0, (n, layout_for(world, cfg).n_genes))


def _both(cfg, world, genomes, steps, observe=None):
    """(Warp result, C result, Warp qpos per period, C qpos per period) of the same genomes."""
    from animata.evaluate.episode import Simulator
    from animata.evaluate.warp.engine import WarpSimulator
    n_pat = len(world.scenario.patterns)
    qw = []

    def see(t, d):
        qw.append(d.qpos.numpy().copy())
        if observe is not None:
            observe(t, d)
    ws = WarpSimulator(world, cfg, len(genomes), "cpu")
    rw = ws.run(genomes, steps, observe=see)
    sim = Simulator(world, cfg, len(genomes) * n_pat, 1)
    qc, step = [], sim.batch.step

    def recording_step(*a, **k):
        out = step(*a, **k)
        qc.append(sim.qpos.copy())
        return out
    sim.batch.step = recording_step
    rc = sim.run(genomes, list(range(n_pat)), steps)
    return rw, rc, np.array(qw), np.array(qc), ws


def _report(case: str, rw, rc, qw=None, qc=None) -> None:
    """The figures docs/scaling.md quotes (`pytest tests/evaluate/test_warp_fitness.py -k c_engine -s` prints them)."""
    v = np.abs(rw.V - rc.V).max() / max(np.abs(rc.V).max(), 1e-9)
    f = np.abs(rw.fitness - rc.fitness).max() / max(np.abs(rc.fitness).max(), 1e-9)
    line = f"[warp vs C] {case}: V {v:.2%}, fitness {f:.2%} of their largest magnitude"
    if rc.scale is not None:
        line += f", scale within {np.abs(rw.scale - rc.scale).max():.2g}"
    if qw is not None:
        line += f", root positions within {np.abs(qw[:, :, :3] - qc[:, :, :3]).max() * 1e3:.2g} mm"
    print("\n" + line)


def _close_v(rw, rc):
    assert not rw.unstable.any() and not rc.unstable.any()
    scale = np.abs(rc.V).max()
    assert scale > 1.0  # the creatures moved: agreement is not two zeros
    np.testing.assert_allclose(rw.V, rc.V, rtol=V_RTOL, atol=0.01 * scale)
    np.testing.assert_allclose(rw.L, rc.L, rtol=V_RTOL, atol=0.01 * np.abs(rc.L).max())


@pytest.mark.parametrize("episode", [
    {"propulsion_window": 0.25, "steps": 35},  # two whole windows of 15 periods and a short one
    {"propulsion_window": 0.25, "propulsion_plane": "horizontal", "steps": 35},
    {"propulsion_axis": "destination", "steps": 30},
], ids=["window", "window-horizontal", "destination"])
def test_propulsion_options_match_the_c_engine(wp, episode):
    cfg, world = _cfg("ground", episode=episode)
    rw, rc, qw, qc, _ = _both(cfg, world, _genomes(cfg, world, 2, 3), cfg.episode.steps)
    _report(f"ground {episode}", rw, rc)
    _close_v(rw, rc)
    if "propulsion_axis" in episode:
        assert (rw.V >= 0).all() and (rc.V == 0).any() == (rw.V == 0).any()
    np.testing.assert_allclose(rw.fitness, rc.fitness, rtol=V_RTOL, atol=0.01 * np.abs(rc.fitness).max())


def test_cosine_facing_matches_the_c_engine(wp):
    cfg, world = _cfg("ground", fitness={"facing": "cosine"}, episode={"steps": 30})
    rw, rc, _, _, _ = _both(cfg, world, _genomes(cfg, world, 2, 3), 30)
    _report("ground facing cosine", rw, rc)
    _close_v(rw, rc)
    np.testing.assert_allclose(rw.fitness, rc.fitness, rtol=V_RTOL, atol=0.01 * np.abs(rc.fitness).max())


@pytest.mark.parametrize("measure", ["end", "mean"])
def test_arrival_factor_matches_the_c_engine(wp, measure):
    cfg, world = _cfg("ground", episode={"arrival_weight": 3.0, "arrival_measure": measure, "steps": 30})
    rw, rc, _, _, _ = _both(cfg, world, _genomes(cfg, world, 2, 3), 30)
    _report(f"ground arrival_weight 3, {measure}", rw, rc)
    _close_v(rw, rc)
    assert rc.scale is not None and rw.scale is not None and (rc.scale > 1.0).any()  # some ground was gained
    np.testing.assert_allclose(rw.scale, rc.scale, atol=0.01)
    np.testing.assert_allclose(rw.fitness, rc.fitness, rtol=V_RTOL, atol=0.01 * np.abs(rc.fitness).max())


def test_the_obstacle_course_recipe_matches_the_c_engine(wp):
    """The course's own fitness readings ([config.episode]): V toward the destination over 5-s
    windows (here one short window: the first half second), floored, and the mean arrival factor."""
    cfg, world = _cfg("obstacle-course", episode={"steps": 30, "physics": "standard"})  # the recipe's fitness keys
    assert cfg.fitness.propulsion_axis == "destination" and cfg.fitness.arrival_measure == "mean"
    g = _genomes(cfg, world, 8, 7)[2:4]  # two whose V toward the destination is positive in most patterns
    rw, rc, _, _, _ = _both(cfg, world, g, 30)
    _report("obstacle-course recipe", rw, rc)
    assert not rw.unstable.any() and not rc.unstable.any()
    assert (rc.V > 0).sum() >= 5 and (rc.V == 0).any()  # both sides of the floor are compared
    np.testing.assert_allclose(rw.V, rc.V, rtol=V_RTOL, atol=0.01 * max(np.abs(rc.V).max(), 1.0))
    np.testing.assert_allclose(rw.scale, rc.scale, atol=0.01)
    np.testing.assert_allclose(rw.fitness, rc.fitness, rtol=V_RTOL, atol=0.01 * max(np.abs(rc.fitness).max(), 1.0))


@pytest.mark.parametrize("swarm", ["sum", "weakest"])
def test_swarm_crowding_and_reduction_match_the_c_engine(wp, swarm):
    """Four creatures on a ring of radius 2 body lengths, around the light: neighbours' heads start
    2.83 body lengths apart and close in, so at 2.8 they are crowded for about half of the first half
    second; weight 1, so the factor is 1 - q for a positive V L, 1 + q for a negative one."""
    cfg, world = _cfg("swarm", episode={"crowding_weight": 1.0, "crowding_distance": 2.8, "swarm_fitness": swarm,
                                        "steps": 30, "physics": "standard"},
                      fitness={"propulsion_axis": "optical"})  # the terms under test, not the swarm's recipe
    rw, rc, _, _, _ = _both(cfg, world, _genomes(cfg, world, 1, 1), 30)
    _report(f"swarm crowding 1 at 2.8, {swarm}", rw, rc)
    _close_v(rw, rc)
    q = np.abs(rc.scale - 1.0)  # the share crowded (1 - q or 1 + q by the sign of V L)
    assert ((q > 0.05) & (q < 0.95)).all()  # crowded, not always
    np.testing.assert_allclose(rw.scale, rc.scale, atol=2 / 30 + 1e-6)
    np.testing.assert_allclose(rw.fitness, rc.fitness, rtol=0.1, atol=0.02 * np.abs(rc.fitness).max())


def _start_pose_readings(world, p: int, threshold: float):
    """The C engine's readings (S_L, S_I, S_P, S_L-) of pattern p's start pose."""
    import mujoco
    from animata.control.policy import readings
    from animata.world.fluids import fluids
    m = world.model
    d = mujoco.MjData(m)
    d.qpos[:] = world.initial_qpos(p)
    mujoco.mj_forward(m, d)
    pos = d.site_xpos[world.sensor_sites]
    mat = d.site_xmat[world.sensor_sites]
    lights = world.lights(p)[None, None]  # (creature, 1, n_lights, 5): one creature
    return readings(pos, mat, lights, fluids(world)[0], threshold, True)[0][0]


def test_negative_light_input_matches_the_c_engine(wp):
    """The obstacle's wall is a negative light ahead of the creature: S_L- is non-zero from the
    first period, and the controller that reads it follows the C engine's trajectory."""
    cfg, world = _cfg("obstacle", ann={"negative_light_input": True})
    rw, rc, qw, qc, ws = _both(cfg, world, _genomes(cfg, world, 2, 4), 30)
    _report("obstacle negative_light_input", rw, rc, qw, qc)
    # Warp's readings of the first period (the start pose) against the C engine's formulas
    ws.run(_genomes(cfg, world, 2, 4), 1)
    got = ws.reading.numpy().reshape(2, len(world.scenario.patterns), world.n_sensors, 4)
    for p in range(len(world.scenario.patterns)):
        ref = _start_pose_readings(world, p, cfg.sensors.pressure_threshold)
        np.testing.assert_allclose(got[0, p], ref, atol=1e-4)
    assert (got[..., 3] < -0.05).any() and (got[..., 3] <= 0).all() and (got[..., 3] >= -1).all()
    assert np.abs(qw[:, :, :3] - qc[:, :, :3]).max() < ROOT_TOL_M
    _close_v(rw, rc)


@pytest.mark.parametrize("light_input, memory", [(True, 0.0), (False, 1.0)])
def test_steering_synapses_match_the_c_engine(wp, light_input, memory):
    """cpg.steering: the genomes' steering synapses (their last n_dof genes) turn the creature as
    the C engine's do, from patterns A and B where the eyes' difference is large from the start;
    also with ann.light_input = false, where they alone see, and with their memory."""
    cfg, world = _cfg("ground", cpg={"steering": 1.0, "steering_memory": memory}, ann={"light_input": light_input})
    genomes = _genomes(cfg, world, 2, 5)
    assert genomes[:, -world.n_dof:].std() > 0.3  # the synapses carry weight
    rw, rc, qw, qc, _ = _both(cfg, world, genomes, 30)
    _report(f"ground steering, light_input {light_input}", rw, rc, qw, qc)
    unsteered = genomes.copy()
    unsteered[:, -world.n_dof:] = 0.0
    q0 = _both(cfg, world, unsteered, 30)[3]
    assert np.abs(q0[:, :, :3] - qc[:, :, :3]).max() > 10 * ROOT_TOL_M, "the synapses change the trajectory"
    assert np.abs(qw[:, :, :3] - qc[:, :, :3]).max() < ROOT_TOL_M
    _close_v(rw, rc)


def test_body_medium_sensing_matches_the_c_engine(wp):
    """The example shore10-body (its recipe reads the phase synapses' mix along the body): each
    period's mix reads the share of the bodies under water, as the C engine's body_medium computes
    it from the same poses. B starts on the ramp's foot with its head under water and part of its
    body above the depth of the threshold: the share is not the head's S_P."""
    from animata.control.policy import body_medium
    from animata.world.fluids import fluids
    cfg, world = _cfg(str(ROOT / "examples" / "scenarios" / "shore10-body.toml"))
    assert cfg.cpg.medium_synapses and cfg.sensors.medium_sensing == "body"
    seen = []
    rw, rc, qw, qc, ws = _both(cfg, world, _genomes(cfg, world, 1, 3), 30,
                               observe=lambda t, d: seen.append(d.xpos.numpy()[:, world.creature_bodies[0]]))
    _report("shore10-body medium_sensing body", rw, rc, qw, qc)
    water = fluids(world)[0]
    # the last period read the pose the one before it left
    ref = body_medium(seen[-2], water, cfg.sensors.pressure_threshold)
    np.testing.assert_allclose(ws.medium.numpy(), ref, atol=1e-6)
    share = np.array([body_medium(x, water, cfg.sensors.pressure_threshold) for x in seen])
    assert (share[:, 0] == 0).all()  # A on land
    assert ((share[:, 1] > 0.5) & (share[:, 1] < 1)).sum() > 10 and (ws.reading.numpy()[1, :, 2] == 1).all()
    assert np.abs(qw[:, :, :3] - qc[:, :, :3]).max() < ROOT_TOL_M
    np.testing.assert_allclose(rw.V, rc.V, rtol=V_RTOL, atol=0.02 * np.abs(rc.V).max())


# -- every scenario and preset -------------------------------------------------------------------
def _runs_finite(scenario: str, preset: str) -> None:
    from animata.evaluate.warp.engine import WarpSimulator
    cfg, world = _cfg(scenario, preset, run={"engine": "warp", "device": "cpu"})
    res = WarpSimulator(world, cfg, 2, "cpu").run(_genomes(cfg, world, 2, 0), 8)
    assert res.fitness.shape == (2,) and np.isfinite(res.fitness).all(), (scenario, preset, res.fitness)
    assert res.V.shape == (2, len(world.scenario.patterns), world.n_creatures)


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_every_scenario_runs_with_its_recipe(wp, scenario):
    _runs_finite(scenario, "quick")


@pytest.mark.slow
@pytest.mark.parametrize("preset", [p for p in PRESETS if p != "quick"])
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_every_scenario_runs_in_every_preset(wp, scenario, preset):
    _runs_finite(scenario, preset)


def test_the_built_in_lists_are_all_of_them():
    from animata import config
    from animata.world import scenario as scenario_mod
    assert set(PRESETS) == set(config.PRESETS)
    assert set(SCENARIOS) == set(scenario_mod.builtin_names())


@pytest.mark.slow
def test_extra_scenarios_run_on_warp(wp, tmp_path):
    """run.extra_scenarios with --engine warp: each world on its own device batch, the fitness their sum."""
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "animata", "evolve", "ground", "--extra-scenario", "water",
                        "--engine", "warp", "--device", "cpu", "--preset", "quick", "--population", "4",
                        "--generations", "1", "--steps", "10", "--seed", "1", "--no-render", "--no-progress",
                        "--out", str(out)], capture_output=True, text=True, timeout=600,
                       env={**os.environ, "ANIMATA_WARP_CACHE": os.environ["ANIMATA_WARP_CACHE"]})
    assert r.returncode == 0, r.stderr[-3000:]
    best = json.loads((out / "best.json").read_text())
    extra = best["extra_scenarios"]
    assert [e["scenario"] for e in extra] == ["water"] and np.isfinite(extra[0]["fitness"])
    assert best["fitness"] == pytest.approx(best["scenario_fitness"] + extra[0]["fitness"], rel=1e-12)
