"""Eq. (11)-(13) on hand-built trajectories with known answers."""
import math

import numpy as np
import pytest

from animata import fitness, sensors


def straight_walk(speed, heading_deg, steps=300, dt=1 / 60, eye_deg=30.0):
    """Two eyes at +-eye_deg about a heading, moving at `speed` along the heading."""
    h = math.radians(heading_deg)
    d = np.array([math.cos(h), math.sin(h), 0.0])
    t = np.arange(steps + 1)[:, None] * dt
    centre = t * speed * d
    pos = np.stack([centre + [0, 0.05, 0], centre - [0, 0.05, 0]], axis=1)  # (T+1, 2, 3)
    axes = np.array([[math.cos(h + s * math.radians(eye_deg)), math.sin(h + s * math.radians(eye_deg)), 0]
                     for s in (1, -1)])
    return pos, np.broadcast_to(axes, (steps + 1, 2, 3))


def accumulate(pos, axes, light, dt=1 / 60):
    V = L = 0.0
    for t in range(len(pos) - 1):
        V += fitness.propulsive_velocity(pos[t], pos[t + 1], axes[t], dt)
        L += fitness.light_term(sensors.light_strength(pos[t], axes[t], light[None]))
    return V, L


def test_walking_straight_at_the_light():
    pos, axes = straight_walk(0.5, 0.0)
    V, L = accumulate(pos, axes, np.array([1e6, 0, 0, 1.0, 0.0]))
    c = math.cos(math.radians(30))
    assert V == pytest.approx(300 * 2 * 0.5 * c, rel=1e-9)
    assert L == pytest.approx(300 * 2 * c, rel=1e-6)


def test_walking_away_from_the_light_scores_no_light():
    pos, axes = straight_walk(0.5, 180.0)
    V, L = accumulate(pos, axes, np.array([1e6, 0, 0, 1.0, 0.0]))
    assert V > 0 and L == 0.0


def test_pattern_sum_of_products():
    V = np.array([[[2.0], [3.0], [1.0], [-1.0]]])
    L = np.array([[[10.0], [-1.0], [0.0], [-4.0]]])
    assert fitness.fitness(V, L)[0] == 2 * 10 - 3 + 0 + 4


def _run_ground(window_s: float, steps: int = 120, seed: int = 3):
    from animata.evaluate.bench import bench_setup
    from animata.evaluate.episode import Simulator
    cfg, w, patterns, genomes, nsim = bench_setup("ground", 3, steps, seed,
                                                  {"episode": {"physics": "fast"}, "fitness": {"propulsion_window": window_s}})
    sim = Simulator(w, cfg, nsim, nthread=1)
    return sim, w, sim.run(genomes, patterns, steps)


@pytest.mark.slow
def test_a_one_period_propulsion_window_is_the_literal_sum_bit_for_bit():
    _, _, lit = _run_ground(0.0)
    _, w, one = _run_ground(1 / 60)
    assert np.array_equal(lit.V, one.V) and np.array_equal(lit.fitness, one.fitness)
    assert np.abs(lit.V).max() > 0.1  # the creatures moved


@pytest.mark.slow
def test_a_whole_episode_window_is_the_net_displacement_along_the_starting_axes():
    import mujoco
    steps = 120
    sim, w, res = _run_ground(steps / 60, steps)
    # independently: the sensors' poses at the start (a fresh MjData at each initial pose) and at
    # the end (the batch's last state)
    d = mujoco.MjData(w.model)
    n_pat = len(w.scenario.patterns)
    for s in range(sim.nsim):
        d.qpos[:] = w.initial_qpos(s % n_pat)
        d.qvel[:] = 0.0
        mujoco.mj_forward(w.model, d)
        sites = w.sensor_sites[0]
        p0 = d.site_xpos[sites]
        axis0 = d.site_xmat[sites].reshape(-1, 3, 3)[:, :, 0]  # the optical axis: the site's x
        p1 = sim.site_xpos[s][sites]
        want = float(((p1 - p0) * axis0).sum() / w.dt)
        got = res.V.reshape(sim.nsim, -1)[s, 0]
        assert abs(got - want) <= 1e-9 * max(1.0, abs(want)), (s, got, want)
    # and it differs from the per-period sum (the bodies wiggle)
    _, _, lit = _run_ground(0.0, steps)
    assert not np.allclose(lit.V, res.V)


def test_a_bad_propulsion_window_is_refused_in_one_line():
    from animata import config
    from animata.errors import UserError
    with pytest.raises(UserError, match="propulsion_window"):
        config.build("quick", overrides={"fitness": {"propulsion_window": -1.0}})
    # the Warp engine computes it too (tests/evaluate/test_warp_fitness.py): no refusal
    on_warp = config.build("quick", overrides={"fitness": {"propulsion_window": 5.0}, "run": {"engine": "warp"}})
    assert on_warp.fitness.propulsion_window == 5.0


def _tiny_run_replays_exactly(tmp_path, episode: dict, scenario: str | None = None) -> tuple[dict, str]:
    """A 1-generation run of 4 with these episode and fitness keys (fast physics); every pattern's replay must
    give best.json's pattern fitness exactly. Returns best.json and the run's config.toml text."""
    import json
    from animata import config
    from animata.run import evolve
    from animata.run.replay import replay_run
    run = {"generations": 1, "seed": 2, "workers": 1} | ({"scenario": scenario} if scenario else {})
    fit = {k: v for k, v in episode.items() if k in config.FitnessSection.__dataclass_fields__}
    cfg = config.build("quick", overrides={"run": run, "ga": {"population": 4, "elite": 1}, "fitness": fit,
                                           "episode": {"physics": "fast"} | {k: v for k, v in episode.items()
                                                                             if k not in fit}})
    evolve(cfg, tmp_path / "r", progress=False)
    best = json.loads((tmp_path / "r" / "best.json").read_text())
    for p in range(len(best["pattern_fitness"])):
        _, traj = replay_run(tmp_path / "r", p)
        assert traj.meta["pattern_fitness"] == best["pattern_fitness"][p]
    return best, (tmp_path / "r" / "config.toml").read_text()


@pytest.mark.slow
def test_a_run_with_a_propulsion_window_replays_its_fitness_exactly(tmp_path):
    best, _ = _tiny_run_replays_exactly(tmp_path, {"steps": 90, "propulsion_window": 0.5})
    assert len(best["pattern_fitness"]) == 4


def bobbing(steps=240, dt=1 / 60, freq=1.5, heave=0.05, pitch_deg=30.0):
    """Two eyes that stay over one spot, rising with the nose up and sinking with the nose down:
    height z = heave sin(wt), pitch (nose up) in phase with the vertical velocity."""
    t = np.arange(steps + 1) * dt
    w = 2 * math.pi * freq
    z = heave * np.sin(w * t)
    pitch = math.radians(pitch_deg) * np.cos(w * t)  # nose up while z rises
    pos = np.zeros((steps + 1, 2, 3))
    pos[:, 0, 1], pos[:, 1, 1] = 0.05, -0.05
    pos[:, :, 2] = z[:, None]
    axes = np.zeros_like(pos)
    axes[..., 0] = np.cos(pitch)[:, None]
    axes[..., 2] = np.sin(pitch)[:, None]
    return pos, axes


def _V(pos, axes, horizontal, dt=1 / 60):
    return sum(fitness.propulsive_velocity(pos[t], pos[t + 1], axes[t], dt, horizontal) for t in range(len(pos) - 1))


def test_bobbing_on_the_spot_earns_propulsion_in_3d_and_none_in_the_horizontal_plane():
    pos, axes = bobbing()
    steps, dt, w, heave, p = 240, 1 / 60, 2 * math.pi * 1.5, 0.05, math.radians(30.0)
    # 3-D: sum over steps and 2 eyes of v_z sin(pitch) dt/dt ~ 2 * integral of heave w cos(wt) sin(p cos(wt)) / dt
    tt = np.arange(steps) * dt
    want = 2 * np.sum(np.diff(heave * np.sin(w * np.arange(steps + 1) * dt)) / dt * np.sin(p * np.cos(w * tt)))
    assert _V(pos, axes, False) == pytest.approx(want, rel=1e-12)
    assert _V(pos, axes, False) > 50.0  # the loophole: a large V without moving
    assert _V(pos, axes, True) == 0.0  # no ground covered, nothing earned


def test_the_horizontal_plane_is_3d_for_a_walk_on_level_ground():
    pos, axes = straight_walk(0.5, 37.0)
    for t in range(len(pos) - 1):  # the same terms, summed in another order: equal to rounding
        assert fitness.propulsive_velocity(pos[t], pos[t + 1], axes[t], 1 / 60, True) == \
            pytest.approx(fitness.propulsive_velocity(pos[t], pos[t + 1], axes[t], 1 / 60), rel=1e-14)


def test_propulsion_plane_is_checked_recorded_and_old_runs_keep_3d():
    from animata import config
    from animata.errors import UserError
    with pytest.raises(UserError, match="propulsion_plane"):
        config.build("quick", overrides={"fitness": {"propulsion_plane": "vertical"}})
    # the Warp engine computes it too (tests/evaluate/test_warp_fitness.py): no refusal
    on_warp = config.build("quick", overrides={"fitness": {"propulsion_plane": "horizontal"}, "run": {"engine": "warp"}})
    assert on_warp.fitness.propulsion_plane == "horizontal"
    assert config.build("quick").fitness.propulsion_plane == "3d"
    assert config.LEGACY[("fitness", "propulsion_plane")] == "3d"


@pytest.mark.slow
def test_a_horizontal_run_scores_differently_from_3d_and_replays_exactly(tmp_path):
    from animata.evaluate.bench import bench_setup
    from animata.evaluate.episode import Simulator
    res = {}
    for plane in ("3d", "horizontal"):
        cfg, w, patterns, genomes, nsim = bench_setup("water", 3, 120, 4, {"episode": {"physics": "fast"},
                                                                           "fitness": {"propulsion_plane": plane}})
        res[plane] = Simulator(w, cfg, nsim, nthread=1).run(genomes, patterns, 120)
    assert np.array_equal(res["3d"].L, res["horizontal"].L)  # the light term is untouched
    assert not np.allclose(res["3d"].V, res["horizontal"].V)  # in water they bob: V differs
    _, toml = _tiny_run_replays_exactly(tmp_path, {"steps": 60, "propulsion_plane": "horizontal"}, "water")
    assert 'propulsion_plane = "horizontal"' in toml


def test_the_arrival_share_is_the_part_of_the_start_distance_closed():
    a = fitness.arrival(np.array([2.0, 2.0, 2.0, 2.0, 0.0, np.nan]), np.array([0.5, 0.0, 3.0, 2.0, 1.0, 1.0]))
    assert a.tolist() == [0.75, 1.0, 0.0, 0.0, 0.0, 0.0]  # further than at the start, or no destination: 0
    V, L = np.array([[[2.0], [3.0]]]), np.array([[[5.0], [7.0]]])
    assert fitness.fitness(V, L, None)[0] == 31.0  # eq. (13) exactly
    assert fitness.fitness(V, L, np.array([[[1.0 + 4 * 0.75], [1.0]]]))[0] == 2 * 5 * 4.0 + 21.0


def _com_distance_on_fresh_data(world):
    """distance(qpos, pattern): the first creature's centre of mass (its root's subtree centre of
    mass after mj_forward on a fresh MjData) to the pattern's brightest positive light, horizontally."""
    import mujoco
    d = mujoco.MjData(world.model)
    root = world.root_body[0]

    def com_distance(qpos, p):
        d.qpos[:] = qpos
        mujoco.mj_forward(world.model, d)
        return float(np.hypot(*(d.subtree_com[root, :2] - _destination_xy(world, p))))
    return com_distance


def _destination_xy(world, p):
    """Pattern p's destination in the ground plane: its brightest positive light, found here on its own."""
    lights = world.lights(p)
    return lights[int(np.argmax(np.where(lights[:, 3] > 0, lights[:, 3], -np.inf))), :2]


@pytest.mark.slow
def test_arrival_weight_scales_each_pattern_by_the_way_its_centre_of_mass_closed(tmp_path):
    """V and L are untouched; f = sum V L (1 + w a), with a measured here on a fresh MjData from the
    start pose and the end state; a run with it records the weight and replays exactly."""
    from animata.evaluate.bench import bench_setup
    from animata.evaluate.episode import Simulator
    res, sims = {}, {}
    for w in (0.0, 3.0):
        cfg, world, patterns, genomes, nsim = bench_setup("obstacle-course", 3, 150, 5,
                                                          {"episode": {"physics": "fast"}, "fitness": {"arrival_weight": w}})
        sims[w] = Simulator(world, cfg, nsim, nthread=1)
        res[w] = sims[w].run(genomes, patterns, 150)
    assert res[0.0].scale is None
    assert np.array_equal(res[0.0].V, res[3.0].V) and np.array_equal(res[0.0].L, res[3.0].L)
    com_distance = _com_distance_on_fresh_data(world)

    a = np.empty((3, len(patterns)))
    for s in range(nsim):
        i, p = divmod(s, len(patterns))
        a[i, p] = max(0.0, 1.0 - com_distance(sims[3.0].qpos[s], p) / com_distance(world.initial_qpos(p), p))
    assert res[3.0].scale[..., 0] == pytest.approx(1.0 + 3.0 * a, abs=1e-12)
    assert (a > 0).any()  # some of these random genomes do get closer in 2.5 s
    want = ((res[0.0].V * res[0.0].L)[..., 0] * (1.0 + 3.0 * a)).sum(axis=1)
    assert res[3.0].fitness == pytest.approx(want, rel=1e-12)
    best, toml = _tiny_run_replays_exactly(tmp_path, {"steps": 90, "arrival_weight": 3.0}, "obstacle-course")
    assert "arrival_weight = 3.0" in toml
    assert best["fitness"] == pytest.approx(sum(best["pattern_fitness"]), rel=1e-12)


@pytest.mark.slow
def test_arrival_measured_as_a_mean_averages_the_share_over_every_control_period(tmp_path):
    """fitness.arrival_measure = "mean": a is the mean over control periods of the share closed after
    each period's physics, read here from the live state on a fresh MjData; V and L are untouched,
    and a run with it replays best.json's pattern fitness exactly."""
    from animata.evaluate.bench import bench_setup
    from animata.evaluate.episode import Simulator
    steps, res = 120, {}
    for measure in ("end", "mean"):
        cfg, world, patterns, genomes, nsim = bench_setup(
            "obstacle-course", 3, steps, 5,
            {"episode": {"physics": "fast"}, "fitness": {"arrival_weight": 3.0, "arrival_measure": measure}})
        sim = Simulator(world, cfg, nsim, nthread=1)
        states = []
        res[measure] = sim.run(genomes, patterns, steps, progress=lambda t: states.append(sim.qpos.copy()))
    assert np.array_equal(res["end"].V, res["mean"].V) and np.array_equal(res["end"].L, res["mean"].L)
    com_distance = _com_distance_on_fresh_data(world)

    assert len(states) == steps
    a_end, a_mean = np.empty((3, len(patterns))), np.zeros((3, len(patterns)))
    for s in range(nsim):
        i, p = divmod(s, len(patterns))
        d0 = com_distance(world.initial_qpos(p), p)
        shares = [max(0.0, 1.0 - com_distance(q[s], p) / d0) for q in states]
        a_mean[i, p], a_end[i, p] = np.mean(shares), shares[-1]
    assert res["mean"].scale[..., 0] == pytest.approx(1.0 + 3.0 * a_mean, abs=1e-12)
    assert res["end"].scale[..., 0] == pytest.approx(1.0 + 3.0 * a_end, abs=1e-12)
    assert (a_mean > 0).any() and not np.allclose(a_mean, a_end)  # the two measures differ
    _, toml = _tiny_run_replays_exactly(tmp_path, {"steps": 90, "arrival_weight": 3.0, "arrival_measure": "mean"},
                                        "obstacle-course")
    assert 'arrival_measure = "mean"' in toml


def test_arrival_weight_is_checked_and_old_runs_keep_eq_13():
    from animata import config
    from animata.errors import UserError
    for bad in (-1.0, float("nan"), 1000.0):
        with pytest.raises(UserError, match="arrival_weight"):
            config.build("quick", overrides={"fitness": {"arrival_weight": bad}})
    # the Warp engine computes it too (tests/evaluate/test_warp_fitness.py): no refusal
    on_warp = config.build("quick", overrides={"fitness": {"arrival_weight": 1.0}, "run": {"engine": "warp"}})
    assert on_warp.fitness.arrival_weight == 1.0
    assert config.build("quick").fitness.arrival_weight == 0.0
    assert config.LEGACY[("fitness", "arrival_weight")] == 0.0
    with pytest.raises(UserError, match="arrival_measure"):
        config.build("quick", overrides={"fitness": {"arrival_measure": "last"}})
    assert config.build("quick").fitness.arrival_measure == "end" == config.LEGACY[("fitness", "arrival_measure")]


def test_propulsion_toward_the_destination_pays_for_ground_gained_and_not_for_walking_on_past():
    """fitness.propulsion_axis = "destination", on hand-built paths: two eyes walking 2 m straight at
    a destination and stopping there earn 2 m per eye; walking on 2 m past it pays it all back (the
    optical axis pays 4 m for that); circling at 0.5 m earns nothing; no destination keeps the axis."""
    dt, goal = 1 / 60, np.array([[2.0, 0.0, 0.3]])

    def v_toward(pos, axes, g=goal):
        return sum(fitness.propulsive_velocity(pos[t], pos[t + 1], fitness.toward(pos[t][None], g, axes[t][None])[0],
                                               dt) for t in range(len(pos) - 1)) * dt

    pos, axes = straight_walk(0.5, 0.0, steps=240)  # 2 m in 4 s
    gained = 2 * (math.hypot(2.0, 0.05) - 0.05)  # each eye is 0.05 m off the line: d_start - d_end
    assert v_toward(pos, axes) == pytest.approx(gained, rel=5e-3)
    stop = np.concatenate([pos, np.repeat(pos[-1:], 120, axis=0)])
    assert v_toward(stop, np.broadcast_to(axes[0], stop.shape)) == pytest.approx(gained, rel=5e-3)
    past, past_axes = straight_walk(0.5, 0.0, steps=480)  # on through it, 2 m beyond
    assert abs(v_toward(past, past_axes)) < 0.02
    assert accumulate(past, past_axes, np.array([2.0, 0.0, 0.3, 1.0, 0.0]))[0] * dt == pytest.approx(
        2 * 4.0 * math.cos(math.radians(30)), rel=1e-6)
    th = np.linspace(0, 2 * math.pi, 361)
    ring = np.stack([2.0 + 0.5 * np.cos(th), 0.5 * np.sin(th), np.zeros_like(th)], axis=-1)[:, None, :]
    tangent = np.stack([-np.sin(th), np.cos(th), np.zeros_like(th)], axis=-1)[:, None, :]
    assert abs(v_toward(ring, tangent)) < 0.01 * 2 * math.pi * 0.5  # under 1 % of its path (chords cut in)
    unit = fitness.toward(pos[:1], goal, axes[:1])
    assert np.allclose(np.linalg.norm(unit, axis=-1), 1.0) and np.all(unit[..., 2] == 0)
    no_goal = fitness.toward(pos[:1], np.full((1, 3), np.nan), axes[:1])
    assert np.array_equal(no_goal, axes[:1])
    at_goal = fitness.toward(np.array([[[2.0, 0.0, 0.1]]]), goal, axes[:1, :1])
    assert np.array_equal(at_goal, np.zeros((1, 1, 3)))


@pytest.mark.slow
def test_propulsion_toward_the_destination_in_an_episode_matches_the_live_sensors(tmp_path):
    """The Simulator's V under propulsion_axis = "destination" (per control period and over
    0.5-s windows) is max(0, sum of each sensor's displacement projected on its horizontal direction
    to the destination at the period's or window's start), recomputed from the live state on a fresh
    MjData; L is untouched; a run with it replays best.json's pattern fitness exactly."""
    import mujoco
    from animata.evaluate.bench import bench_setup
    from animata.evaluate.episode import Simulator
    steps = 120
    for window in (0.0, 0.5):
        res = {}
        for axis in ("optical", "destination"):
            cfg, world, patterns, genomes, nsim = bench_setup(
                "obstacle-course", 3, steps, 5,
                {"episode": {"physics": "fast"}, "fitness": {"propulsion_axis": axis, "propulsion_window": window}})
            sim = Simulator(world, cfg, nsim, nthread=1)
            states = [sim.qpos.copy()]  # replaced by the start state below
            res[axis] = sim.run(genomes, patterns, steps, progress=lambda t: states.append(sim.qpos.copy()))
        assert np.array_equal(res["optical"].L, res["destination"].L)
        d = mujoco.MjData(world.model)
        sites = world.sensor_sites[0]
        win = max(1, round(window * cfg.episode.control_hz))
        dt = 1 / cfg.episode.control_hz
        expect = np.zeros((3, len(patterns)))
        for s in range(nsim):
            i, p = divmod(s, len(patterns))
            goal = _destination_xy(world, p)
            eyes = []
            for q in [world.initial_qpos(p)] + [st[s] for st in states[1:]]:
                d.qpos[:] = q
                mujoco.mj_forward(world.model, d)
                eyes.append(d.site_xpos[sites, :2].copy())
            v = 0.0
            for t0 in range(0, steps, win):
                t1 = min(t0 + win, steps)
                u = goal - eyes[t0]
                u /= np.linalg.norm(u, axis=-1, keepdims=True)
                v += ((eyes[t1] - eyes[t0]) * u).sum() / dt
            expect[i, p] = max(0.0, v)
        assert res["destination"].V[..., 0] == pytest.approx(expect, rel=1e-9, abs=1e-9)
        assert not np.allclose(res["destination"].V, res["optical"].V)
    _, toml = _tiny_run_replays_exactly(tmp_path, {"steps": 90, "propulsion_window": 0.5,
                                                   "propulsion_axis": "destination"}, "obstacle-course")
    assert 'propulsion_axis = "destination"' in toml


def test_propulsion_axis_is_checked_and_old_runs_keep_the_optical_axis():
    from animata import config
    from animata.errors import UserError
    with pytest.raises(UserError, match="propulsion_axis"):
        config.build("quick", overrides={"fitness": {"propulsion_axis": "light"}})
    # the Warp engine computes it too (tests/evaluate/test_warp_fitness.py): no refusal
    on_warp = config.build("quick", overrides={"fitness": {"propulsion_axis": "destination"}, "run": {"engine": "warp"}})
    assert on_warp.fitness.propulsion_axis == "destination"
    assert config.build("quick").fitness.propulsion_axis == "optical"
    assert config.LEGACY[("fitness", "propulsion_axis")] == "optical"


@pytest.mark.slow
def test_a_swarm_scored_by_its_weakest_member_is_n_times_its_worst_creatures_product(tmp_path):
    """fitness.creatures = "weakest": V and L are untouched, each pattern scores n_creatures
    times its worst creature's V L, never more than the sum, and as much as the sum when every
    creature does alike; "sum" is eq. (13) bit for bit; a run with it replays exactly."""
    from animata import config
    from animata.errors import UserError
    from animata.evaluate.bench import bench_setup
    from animata.evaluate.episode import Simulator
    res = {}
    for reading in ("sum", "weakest"):
        cfg, world, patterns, genomes, nsim = bench_setup("swarm", 3, 120, 5,
                                                          {"episode": {"physics": "fast"}, "fitness": {"creatures": reading}})
        res[reading] = Simulator(world, cfg, nsim, nthread=1).run(genomes, patterns, 120)
    s, w = res["sum"], res["weakest"]
    assert np.array_equal(s.V, w.V) and np.array_equal(s.L, w.L)
    vl = s.V * s.L  # (individuals, patterns, 4 creatures)
    assert vl.shape[2] == 4 and not np.allclose(vl.min(axis=2), vl.max(axis=2))  # the creatures differ
    assert np.array_equal(s.fitness, vl.sum(axis=(1, 2)))
    assert w.fitness == pytest.approx((4 * vl.min(axis=2)).sum(axis=1), rel=1e-12)
    assert np.all(w.fitness < s.fitness)
    same = np.repeat(vl[..., :1], 4, axis=2)  # four alike: the two readings agree
    assert fitness.fitness(same, np.ones_like(same), swarm="weakest") == pytest.approx(
        fitness.fitness(same, np.ones_like(same)), rel=1e-12)
    best, toml = _tiny_run_replays_exactly(tmp_path, {"steps": 60, "creatures": "weakest"}, "swarm")
    assert 'creatures = "weakest"' in toml
    assert best["fitness"] == pytest.approx(sum(best["pattern_fitness"]), rel=1e-12)
    with pytest.raises(UserError, match="creatures"):
        config.build("quick", overrides={"fitness": {"creatures": "min"}})
    # the Warp engine computes it too (tests/evaluate/test_warp_fitness.py): no refusal
    on_warp = config.build("quick", overrides={"fitness": {"creatures": "weakest"}, "run": {"engine": "warp"}})
    assert on_warp.fitness.creatures == "weakest"
    assert config.build("quick").fitness.creatures == "sum" == config.LEGACY[("fitness", "creatures")]


def test_crowded_marks_a_creature_with_a_body_within_the_distance_of_another_creatures():
    """Three creatures of two bodies each on the x axis: 0 at x = 0, 0.3; 1 at x = 0.45, 2; 2 at
    x = 5, 5.1. At 0.2 m creatures 0 and 1 crowd each other (0.3 to 0.45 = 0.15 m) and 2 is alone;
    its own bodies, 0.1 m apart, never crowd it. At 0.1 m nobody is crowded; a lone creature never is."""
    pts = np.zeros((1, 3, 2, 3))
    pts[0, :, :, 0] = [[0.0, 0.3], [0.45, 2.0], [5.0, 5.1]]
    assert fitness.crowded(pts, 0.2).tolist() == [[True, True, False]]
    assert fitness.crowded(pts, 0.1).tolist() == [[False, False, False]]
    assert fitness.crowded(pts, 4.7).tolist() == [[True, True, True]]  # 2.0 to 5.0 = 3 m
    assert fitness.crowded(pts[:, :1], 100.0).tolist() == [[False]]
    moved = pts.copy()
    moved[0, 1, 0] = [0.29, 0.1, 0.0]  # diagonal: sqrt(0.01^2 + 0.1^2) from creature 0's body
    assert fitness.crowded(moved, 0.11).tolist() == [[True, True, False]]
    assert fitness.crowded(moved, 0.1).tolist() == [[False, False, False]]


def test_crowding_always_costs_weight_times_share_of_the_magnitude():
    """1 - w q on a positive V L and 1 + w q on a negative one: never a gain from crowding."""
    vl = np.array([2.0, -2.0, 0.0, 5.0])
    q = np.array([0.5, 0.5, 0.5, 0.0])
    k = fitness.crowding_factor(q, 3.0, vl)
    assert (vl * k).tolist() == [2.0 - 3.0, -2.0 - 3.0, 0.0, 5.0]


class _CrowdCounter:
    """Counts, on the state the fitness reads after each control period's physics, which creatures
    are crowded: record(t) for t >= 1 sees period t - 1's end, finish() the last one's."""

    def __init__(self, distance_m):
        self.d, self.n = distance_m, 0

    def _add(self, sim):
        c = fitness.crowded(sim.xipos[:, sim.world.creature_bodies], self.d)
        self.n = self.n + c

    def record(self, sim, t, reading, angle):
        if t >= 1:
            self._add(sim)

    def finish(self, sim, steps):
        self._add(sim)


@pytest.mark.slow
def test_crowding_weight_takes_its_share_from_each_creatures_product_and_leaves_the_motion(tmp_path):
    """fitness.crowding_weight w on the swarm: V and L are those of w = 0 bit for bit (the cost
    never changes the motion), each creature's scale is crowding_factor of the share of control
    periods it ended crowded (counted here independently), the creatures' shares differ, and the
    fitness is never above w = 0's; a run with it replays exactly; bad values are refused."""
    from animata import config
    from animata.errors import UserError
    from animata.evaluate.bench import bench_setup
    from animata.evaluate.episode import Simulator
    res, steps = {}, 120
    for w in (0.0, 2.0):
        cfg, world, patterns, genomes, nsim = bench_setup(
            "swarm", 3, steps, 5, {"episode": {"physics": "fast"}, "fitness": {"crowding_weight": w, "crowding_distance": 2.65}})
        # the ring's neighbours start 2.6 m apart (body to body): 2.65 BL is reached by some, not all
        counter = _CrowdCounter(2.65 * world.creature.length_m)
        res[w] = Simulator(world, cfg, nsim, nthread=1).run(genomes, patterns, steps, recorder=counter)
    off, on = res[0.0], res[2.0]
    assert off.scale is None
    assert np.array_equal(off.V, on.V) and np.array_equal(off.L, on.L)
    share = (counter.n / steps).reshape(on.V.shape)
    assert share.max() < 1.0 and len(np.unique(share)) >= 3  # none always, some never, others in between
    assert np.array_equal(on.scale, fitness.crowding_factor(share, 2.0, off.V * off.L))
    assert np.all(on.fitness <= off.fitness) and np.any(on.fitness < off.fitness)
    best, toml = _tiny_run_replays_exactly(tmp_path, {"steps": 60, "crowding_weight": 2.0,
                                                      "crowding_distance": 2.65}, "swarm")
    assert "crowding_weight = 2.0" in toml
    for bad in ({"crowding_weight": -1.0}, {"crowding_weight": 101.0}, {"crowding_distance": 0.0},
                {"crowding_distance": 11.0}):
        with pytest.raises(UserError, match=next(iter(bad))):
            config.build("quick", overrides={"fitness": bad})
    # the Warp engine computes it too (tests/evaluate/test_warp_fitness.py): no refusal
    on_warp = config.build("quick", overrides={"fitness": {"crowding_weight": 1.0}, "run": {"engine": "warp"}})
    assert on_warp.fitness.crowding_weight == 1.0
    assert config.build("quick").fitness.crowding_weight == 0.0 == config.LEGACY[("fitness", "crowding_weight")]
