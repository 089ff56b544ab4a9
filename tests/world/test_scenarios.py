"""The built-in scenarios: geometry as documented, S_P at known depths, finite and reproducible episodes."""
from __future__ import annotations

import tomllib
from pathlib import Path

import mujoco
import numpy as np
import pytest

from animata import config
from animata.creature.loader import load_creature
from animata.errors import UserError
from animata.evaluate.episode import Simulator
from animata.run.replay import simulate_genome
from animata.world import scenario as scenario_mod
from animata.world.builder import build_world

NAMES = scenario_mod.builtin_names()
EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "scenarios"
STEPS = 30


@pytest.fixture(scope="module")
def creature():
    return load_creature(None)


def _cfg(name, steps=STEPS):
    return config.build("quick", overrides={"run": {"scenario": name}, "episode": {"steps": steps}})


def _world(name, creature):
    return build_world(scenario_mod.load(name), creature)


def _genomes(world, cfg, n, seed=0):
    from animata.control.controller import layout_for
    return np.random.default_rng(seed).uniform(-1, 1, (n, layout_for(world, cfg).n_genes))


def test_the_papers_experiments_and_the_shore_are_built_in():
    assert {"ground", "water", "obstacle", "swarm", "shore"} <= set(NAMES)


def test_cli_lists_every_scenario(capsys):
    from animata.cli.main import main
    assert main(["scenarios", "--json"]) == 0
    import json
    rows = {r["name"]: r for r in json.loads(capsys.readouterr().out)}
    assert set(rows) == set(NAMES)
    assert rows["water"]["water"] and rows["shore"]["water"] and not rows["ground"]["water"]
    assert rows["obstacle"]["obstacles"] >= 1
    assert rows["swarm"]["creatures"] >= 4


def test_water_world_has_a_visual_surface_without_contacts(creature):
    w = _world("water", creature)
    g = mujoco.mj_name2id(w.model, mujoco.mjtObj.mjOBJ_GEOM, "water")
    assert g >= 0
    assert w.model.geom_contype[g] == 0 and w.model.geom_conaffinity[g] == 0
    assert w.model.geom_pos[g][2] + w.model.geom_size[g][2] == pytest.approx(w.scenario.water_surface)
    assert w.model.opt.density == 0.0 and w.model.opt.viscosity == 0.0  # no MuJoCo fluid anywhere
    assert mujoco.mj_name2id(_world("ground", creature).model, mujoco.mjtObj.mjOBJ_GEOM, "water") == -1


def _sense_at(world, cfg, qpos):
    sim = Simulator(world, cfg, 1, 1)
    sim.qpos[:] = qpos[None]
    sim.qvel[:] = 0
    sim.batch.forward(stage=mujoco.mjtStage.mjSTAGE_VEL)
    reading, pos, _ = sim.sense(world.lights(0)[None])
    return reading[0, 0], pos[0, 0]  # (nsens, 3), (nsens, 3)


@pytest.mark.parametrize("depth", [-0.3, -0.05, 0.05, 0.5, 1.5])
def test_pressure_sensor_at_known_depths(creature, depth):
    """S_P (eq. 3, threshold 0 Pa) is 1 exactly when the sensor is below the surface."""
    w = _world("water", creature)
    cfg = _cfg("water")
    qpos = w.initial_qpos(2)  # pattern C: level, facing +x
    surface = w.scenario.water_surface
    # put the sensors (both at the same height on the level head) at the given depth
    reading, pos = _sense_at(w, cfg, qpos)
    qpos[w.root_qpos[0] + 2] += (surface - depth) - pos[0, 2]
    reading, pos = _sense_at(w, cfg, qpos)
    assert pos[:, 2] == pytest.approx(surface - depth, abs=1e-6)
    assert np.all(reading[:, 2] == (1.0 if depth > 0 else 0.0))


def test_start_poses_match_the_scenario_designs(creature):
    cfg = _cfg("water")
    # water: the whole creature starts under water, far from the floor
    w = _world("water", creature)
    for p in range(len(w.scenario.patterns)):
        d = mujoco.MjData(w.model)
        d.qpos[:] = w.initial_qpos(p)
        mujoco.mj_forward(w.model, d)
        z = d.xpos[w.creature_bodies[0]][:, 2]
        assert z.max() < w.scenario.water_surface - 0.5 and z.min() > 0.5
    # shore: pattern A starts dry on land (S_P = 0), pattern B in the water (S_P = 1)
    s = _world("shore", creature)
    ra, pa = _sense_at(s, cfg, s.initial_qpos(0))
    rb, pb = _sense_at(s, cfg, s.initial_qpos(1))
    assert np.all(ra[:, 2] == 0) and np.all(rb[:, 2] == 1)
    assert pa[:, 2].min() > s.scenario.water_surface and pb[:, 2].max() < s.scenario.water_surface
    # obstacle: the wall lies between every start and the destination
    o = scenario_mod.load("obstacle")
    ob = o.obstacles[0]
    assert ob.brightness < 0
    for pat in o.patterns:
        goal = np.array(pat.lights[0].pos[:2])
        start = np.array(pat.start)
        tt = (ob.pos[0] - start[0]) / (goal[0] - start[0])
        y_at_wall = start[1] + tt * (goal[1] - start[1])
        assert 0 < tt < 1 and abs(y_at_wall - ob.pos[1]) < ob.size[1]
    # swarm: at least 4 creatures, perceived as negative lights, none overlapping at the start
    sw = _world("swarm", creature)
    assert sw.n_creatures >= 4 and sw.scenario.perceive_brightness < 0
    d = mujoco.MjData(sw.model)
    d.qpos[:] = sw.initial_qpos(0)
    mujoco.mj_forward(sw.model, d)
    owner = np.full(sw.model.ngeom, -1)
    for k, gs in enumerate(sw.creature_geoms):
        owner[gs] = k
    assert not any(owner[c.geom1] >= 0 and owner[c.geom2] >= 0 and owner[c.geom1] != owner[c.geom2]
                   for c in d.contact[: d.ncon])


def test_swarm_creatures_see_each_other_as_negative_lights(creature):
    w = _world("swarm", creature)
    sim = Simulator(w, _cfg("swarm"), 1, 1)
    sim.qpos[:] = w.initial_qpos(0)[None]
    sim.batch.forward(stage=mujoco.mjtStage.mjSTAGE_VEL)
    lights = sim._lights(w.lights(0)[None])  # (1, ncre, n_static + ncre - 1, 5)
    n = w.n_creatures
    assert lights.shape[2] == len(w.lights(0)) + n - 1
    others = lights[0, :, len(w.lights(0)):]
    assert np.all(others[..., 3] == w.scenario.perceive_brightness)
    assert np.allclose(others[..., 4], w.scenario.perceive_radius * w.creature.length_m)
    root = sim.xpos[0, w.root_body]
    assert np.allclose(others[0, :, :3], root[1:])  # creature 0 sees creatures 1..n-1 at their heads


@pytest.mark.parametrize("name", NAMES)
def test_scenario_loads_and_steps_with_finite_state(name, creature):
    w = _world(name, creature)
    cfg = _cfg(name)
    pats = list(range(len(w.scenario.patterns)))
    g = _genomes(w, cfg, 2)
    sim = Simulator(w, cfg, len(g) * len(pats), 1)
    res = sim.run(g, pats, STEPS)
    assert np.isfinite(res.fitness).all() and not res.unstable.any()
    assert np.isfinite(sim.qpos).all() and np.isfinite(sim.qvel).all()


@pytest.mark.parametrize("name", NAMES)
def test_contract_same_seed_same_trajectory_finite_observations(name, creature):
    """Every listed scenario: a replay is bit-for-bit repeatable and its observations are in range."""
    w = _world(name, creature)
    cfg = _cfg(name)
    genome = _genomes(w, cfg, 1, seed=3)[0]
    t1, r1 = simulate_genome(w, cfg, genome, 0, STEPS)
    t2, r2 = simulate_genome(_world(name, creature), cfg, genome, 0, STEPS)
    for f in ("qpos", "xpos", "ctrl", "cpg", "sensors", "contacts"):
        a, b = getattr(t1, f), getattr(t2, f)
        assert np.array_equal(a, b), f
        assert np.isfinite(a).all(), f
    assert r1.fitness[0] == r2.fitness[0] and np.isfinite(r1.fitness[0])
    s = t1.sensors
    assert (np.abs(s[..., 0]) <= 1).all() and (np.abs(s[..., 1]) <= 1).all()
    assert set(np.unique(s[..., 2])) <= {0.0, 1.0}
    assert (np.abs(t1.ctrl) <= 1 + 1e-12).all()
    assert t1.creature_contacts.shape == (STEPS + 1, w.n_creatures)


def test_scenario_toml_validation_of_the_new_fields():
    base = {"name": "x", "patterns": [{"start_z": 1.0, "lights": [{"pos": [1, 0, 0], "falloff": 0.5}]}],
            "obstacles": [{"shape": "box", "pos": [1, 0, 0], "size": [1, 1, 1], "brightness": -1, "falloff": 2.0}]}
    sc = scenario_mod.parse(base, "t")
    assert sc.patterns[0].start_z == 1.0 and sc.patterns[0].lights[0].falloff == 0.5
    assert [l.falloff for l in sc.all_lights(0)] == [0.5, 2.0]
    with pytest.raises(UserError, match="falloff"):
        scenario_mod.parse({"name": "x", "patterns": [{"lights": [{"pos": [1, 0, 0], "falloff": -1}]}]}, "t")
    with pytest.raises(UserError, match="start_z"):
        scenario_mod.parse({"name": "x", "patterns": [{"start_z": "deep"}]}, "t")


def _body_frame(pattern, point) -> np.ndarray:
    """A world point (x, y) in the frame of a pattern's start: x ahead, y to the left."""
    yaw = np.radians(pattern.yaw_deg)
    d = np.asarray(point[:2], dtype=float) - np.asarray(pattern.start, dtype=float)
    return np.array([np.cos(yaw) * d[0] + np.sin(yaw) * d[1], -np.sin(yaw) * d[0] + np.cos(yaw) * d[1]])


def test_obstacle_course_needs_sight_and_its_held_out_placements_are_new():
    """Seen from the creature, every training pattern puts the destination and the wall somewhere
    else (so one open-loop route cannot serve them all), the wall blocks the straight way in three,
    and the held-out file's placements are none of the training ones."""
    course = scenario_mod.load("obstacle-course")
    held = scenario_mod.load(str(EXAMPLES / "obstacle-course-heldout.toml"))
    wall = course.obstacles[0]
    assert wall.brightness < 0 and held.obstacles[0].pos == wall.pos and held.obstacles[0].size == wall.size

    def placement(sc, pat):
        return np.concatenate([_body_frame(pat, pat.lights[0].pos), _body_frame(pat, sc.obstacles[0].pos)])

    train = [placement(course, p) for p in course.patterns]
    assert len(train) == 4
    for i in range(4):
        for j in range(i + 1, 4):
            assert np.linalg.norm(train[i] - train[j]) > 0.3
    blocked = 0
    for pat in course.patterns:
        start, goal = np.array(pat.start), np.array(pat.lights[0].pos[:2])
        t = (wall.pos[0] - start[0]) / (goal[0] - start[0])
        blocked += abs(start[1] + t * (goal[1] - start[1]) - wall.pos[1]) < wall.size[1]
    assert blocked >= 3
    for pat in held.patterns:
        assert min(np.linalg.norm(placement(held, pat) - t) for t in train) > 0.1


def test_obstacle_course_defaults_to_the_fitness_that_met_its_bar_and_the_command_line_wins():
    """The course's [fitness] sets V toward the destination over 5-s windows and the mean arrival
    factor (docs/results.md, "Propulsion toward the destination"), under every preset; `--set`
    still wins, and the paper's own obstacle world keeps eq. (11)-(13) as written."""
    course = scenario_mod.load("obstacle-course").config
    want = {"propulsion_window": 5.0, "propulsion_axis": "destination", "arrival_weight": 3.0,
            "arrival_measure": "mean"}
    for preset in (None, *config.PRESETS):
        fit = config.build(preset, scenario_defaults=course).fitness
        assert {k: getattr(fit, k) for k in want} == want, preset
    fit = config.build("quick", overrides={"fitness": {"propulsion_axis": "optical", "arrival_weight": 0.0}},
                       scenario_defaults=course).fitness
    assert (fit.propulsion_axis, fit.arrival_weight, fit.propulsion_window) == ("optical", 0.0, 5.0)
    fit = config.build("quick", scenario_defaults=scenario_mod.load("obstacle").config).fitness
    assert (fit.propulsion_axis, fit.arrival_weight, fit.propulsion_window) == ("optical", 0.0, 0.0)


def test_a_preset_on_the_command_line_wins_over_the_scenarios_controller_but_not_its_fitness():
    """Precedence, lowest first: defaults, the scenario's recipe, --preset, --config, --set. The
    course asks for ann.light_gain = 8; `--preset literal` is the literal controller there too
    (it ran gain 8 when the scenario came after the preset), and no preset leaves the course's 8.
    Presets hold no fitness key, so the course's [fitness] stays (checked above)."""
    course = scenario_mod.load("obstacle-course").config
    assert course["ann"] == {"light_gain": 8.0}
    lit = config.build("literal", scenario_defaults=course)
    assert (lit.ann.light_gain, lit.ann.inputs, lit.cpg.posture, lit.cpg.phase_synapses) == (1.0, "raw", 0.0, False)
    assert config.build(None, scenario_defaults=course).ann.light_gain == 8.0
    assert config.build("quick", scenario_defaults=course).ann.light_gain == 8.0  # quick is a budget only
    assert config.build("literal", overrides={"ann": {"light_gain": 3.0}}, scenario_defaults=course).ann.light_gain == 3.0
    assert all("fitness" not in p for p in config.PRESETS.values())
    # the shore's second set of phase synapses has nothing to act on in the literal controller
    shore = config.build("literal", scenario_defaults=scenario_mod.load("shore").config)
    assert shore.cpg.medium_synapses is False and shore.cpg.phase_synapses is False


def test_a_scenario_gives_its_fitness_in_its_own_table_or_in_the_old_place(tmp_path):
    """[fitness] in a scenario file, and the same keys under [config.episode] (where scenarios
    wrote them before the [fitness] section existed), give the same config."""
    text = (Path(scenario_mod.__file__).parent.parent / "scenarios" / "obstacle-course.toml").read_text()
    text = text[:text.index("[config.run]")]  # the recipe's budget tables (one [config.episode] among them) off
    assert "[fitness]" in text and "[config.episode]" not in text
    old = text.replace("[fitness]", "[config.episode]")
    (tmp_path / "old.toml").write_text(old.replace("arrival_weight = 3.0", "arrival_weight = 3.0\nswarm_fitness = \"weakest\""))
    (tmp_path / "new.toml").write_text(text.replace("arrival_weight = 3.0", "arrival_weight = 3.0\ncreatures = \"weakest\""))
    a = config.build(None, scenario_defaults=scenario_mod.load(str(tmp_path / "old.toml")).config)
    b = config.build(None, scenario_defaults=scenario_mod.load(str(tmp_path / "new.toml")).config)
    assert a == b and a.fitness.creatures == "weakest" and a.fitness.propulsion_window == 5.0


def test_obstacle_course_near_is_the_course_with_a_destination_brighter_near_by():
    """examples/scenarios/obstacle-course-near(-heldout).toml: the same wall, starts and
    destinations as the course and its held-out file, but each destination is two half lights, one
    of them falling off beyond 0.5 m. Eq. (1) then reads 0.5 cos from afar and cos within 0.5 m."""
    from animata.sensors import light_strength
    pairs = [(scenario_mod.load("obstacle-course"), scenario_mod.load(str(EXAMPLES / "obstacle-course-near.toml"))),
             (scenario_mod.load(str(EXAMPLES / "obstacle-course-heldout.toml")),
              scenario_mod.load(str(EXAMPLES / "obstacle-course-near-heldout.toml")))]
    for base, near in pairs:
        assert [o.pos for o in near.obstacles] == [o.pos for o in base.obstacles]
        assert len(near.patterns) == len(base.patterns)
        for pb, pn in zip(base.patterns, near.patterns):
            assert (pn.start, pn.yaw_deg) == (pb.start, pb.yaw_deg)
            assert [l.pos for l in pn.lights] == [pb.lights[0].pos] * 2
            assert sorted((l.brightness, l.falloff) for l in pn.lights) == [(0.5, 0.0), (0.5, 0.5)]
            goal = np.array(pn.lights[0].pos)
            rows = np.array([[*l.pos, l.brightness, l.falloff] for l in pn.lights])
            for r, want in ((2.6, 0.5 + 0.5 * (0.5 / 2.6) ** 2), (1.0, 0.625), (0.5, 1.0), (0.2, 1.0)):
                eye = goal - np.array([r, 0.0, 0.0])  # level with the light, looking straight at it
                s = light_strength(eye, np.array([1.0, 0.0, 0.0]), rows)
                assert s == pytest.approx(want, abs=1e-12)
                side = light_strength(eye, np.array([np.cos(np.pi / 3), np.sin(np.pi / 3), 0.0]), rows)
                assert side == pytest.approx(want * 0.5, abs=1e-12)  # 60 deg off axis: cos = 0.5


def test_water_density_scales_the_buoyancy_and_is_validated(creature):
    """world.water_density: the lift on the resting, fully submerged creature of the water scenario is
    rho g V, so 950 kg/m^3 gives exactly 0.95 of the default 1000 (at which it balances the
    creature's weight: the paper's bodies are 1000 kg/m^3). Out-of-range values are refused."""
    from animata.world.fluids import fluids
    text = scenario_mod.source("water")[0].read_text()
    lift = {}
    for rho in (1000.0, 950.0):
        data = tomllib.loads(text)
        # buoyancy alone: the reactive model would add the added mass's response to the imbalance
        data["water"] = {"model": "resistive"}
        if rho != 1000.0:
            data["world"]["water_density"] = rho
        w = build_world(scenario_mod.parse(data, "t"), creature)
        water, _ = fluids(w)
        assert water.density == rho
        d = mujoco.MjData(w.model)
        d.qpos[:] = w.initial_qpos(0)
        mujoco.mj_forward(w.model, d)
        f = water.forces(d.geom_xpos[None], d.geom_xmat[None], d.xpos[None], d.cvel[None], d.subtree_com[None],
                         xipos=d.xipos[None])
        lift[rho] = float(f[0, :, 2].sum())
    weight = float(w.model.body_mass[w.creature_bodies[0]].sum()) * 9.81
    assert lift[950.0] / lift[1000.0] == pytest.approx(0.95, rel=1e-9)
    assert lift[1000.0] == pytest.approx(weight, rel=0.02)
    with pytest.raises(UserError, match="water_density"):
        scenario_mod.parse({"name": "x", "world": {"water_surface": 1.0, "water_density": 50.0},
                            "patterns": [{"lights": []}]}, "t")


def test_swarm_8_train_is_the_ring_of_eight_on_the_swarms_own_lights_only():
    """examples/scenarios/swarm-8-train.toml trains as eight: swarm-8.toml's creatures on the
    built-in swarm's lights, and none of the held-out lights (swarm-8's H1, swarm-heldout's)."""
    train, eight = scenario_mod.load(str(EXAMPLES / "swarm-8-train.toml")), scenario_mod.load(str(EXAMPLES / "swarm-8.toml"))
    swarm, held = scenario_mod.load("swarm"), scenario_mod.load(str(EXAMPLES / "swarm-heldout.toml"))
    ring = ("n_creatures", "spacing", "layout", "perceive_brightness", "perceive_radius", "gravity",
            "floor_friction", "air_density", "obstacles", "terrain")
    assert [getattr(train, k) for k in ring] == [getattr(eight, k) for k in ring] and train.n_creatures == 8

    def lights(sc):
        return [tuple(l.pos) for p in sc.patterns for l in p.lights]
    assert lights(train) == lights(swarm)
    unseen = set(lights(eight)) - set(lights(swarm))
    assert unseen and set(lights(held)) and not (set(lights(train)) & (unseen | set(lights(held))))
