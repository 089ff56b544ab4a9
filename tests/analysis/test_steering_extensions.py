"""The two steering extensions:
cpg.posture > 0, an ANN output per DOF that offsets the CPG's torque so the body can hold a bend;
ann.light_gain != 1, the optical reading S_L amplified on its way into the ANN (not in the fitness).
Both are off by default (the paper's literal controller)."""
import numpy as np
import pytest

from animata import config
from animata.config import CPGSection
from animata.control.controller import Layout
from animata.control.cpg import CPG
from animata.errors import UserError
from animata.control.controller import layout_for
from animata.evaluate.episode import Simulator
from animata.run.resume import config_sha
from animata.world.load import load_world

C = CPGSection()


def torque_signal(offset: float, n=36, seconds=30.0, dt=1 / 60):
    cpg = CPG(1, n, C.a, C.tr, C.ta, C.inhibitors, dt, C.dt_substeps, C.output_scale)
    cpg.reset(np.where(np.arange(n) % 2 == 0, 0.1, 0.0)[None])
    G, B, O = np.full((1, n), 1.0), np.full((1, n), 20.0), np.full((1, n), offset)
    return np.array([cpg.step(G, B, offset=O if offset else None)[0].copy() for _ in range(int(seconds / dt))])


def test_offset_shifts_the_torque_mean_and_keeps_the_oscillation():
    late = slice(-900, None)  # the last 15 s, many whole periods
    zero, up, down = (torque_signal(o)[late, 0] for o in (0.0, 0.6, -0.6))
    assert abs(zero.mean()) < 0.1, f"no offset: near zero-mean, got {zero.mean():.3f}"
    assert up.mean() > zero.mean() + 0.25 and down.mean() < zero.mean() - 0.25
    assert up.mean() == pytest.approx(-down.mean(), abs=0.15)  # tanh is odd
    for s in (up, down):
        assert np.ptp(s) > 0.5, "the joint must still swing around its new mean"


def test_posture_adds_one_ann_output_per_dof_and_maps_it_symmetrically():
    plain, post = Layout(2, 36, 8), Layout(2, 36, 8, posture=True)
    assert plain.n_genes == 1316 and plain.n_outputs == 72
    assert post.n_outputs == 108 and post.n_genes == 1316 + 36 * 9
    cpg = CPGSection(posture=1.5)
    v = np.concatenate([np.full((1, 72), 0.5), [[0.0, 0.5, 1.0] * 12]], axis=1)
    g, b, o = post.cpg_parameters(v, cpg)
    assert g.shape == b.shape == o.shape == (1, 36)
    assert np.allclose(o[0, :3], [-1.5, 0.0, 1.5])
    assert plain.cpg_parameters(v[:, :72], cpg)[2] is None


def test_neutral_extensions_keep_the_config_hash_of_older_runs():
    """Runs made before the keys existed still resume: posture 0 and light gain 1 leave the hash alone."""
    cfg = config.build("literal")  # every extension at its neutral value
    d = cfg.to_dict()
    d["cpg"].pop("posture")
    d["ann"].pop("light_gain")
    older = config.from_dict(d, "older run")
    assert older.ann.light_gain == 1.0 and older.cpg.posture == 0.0  # what that run ran with
    changed = config.Config()
    changed.ann.light_gain = 8.0  # should the default ever change, stored runs keep their value
    d8 = changed.to_dict()
    d8["ann"].pop("light_gain")
    assert config.from_dict(d8, "older run").ann.light_gain == 1.0
    assert config_sha(older) == config_sha(cfg)
    assert config_sha(config.build("quick", overrides={"cpg": {"posture": 1.0}})) != config_sha(cfg)
    assert config_sha(config.build("quick", overrides={"ann": {"light_gain": 2.0}})) != config_sha(cfg)


def test_bad_posture_or_light_gain_is_refused():
    with pytest.raises(UserError, match="cpg.posture"):
        config.build("quick", overrides={"cpg": {"posture": -1.0}})
    with pytest.raises(UserError, match="ann.light_gain"):
        config.build("quick", overrides={"ann": {"light_gain": 0.0}})


def test_light_gain_changes_what_the_ann_reads_not_the_fitness():
    """Same genome, same pose: the first period's L (eq. 12, from S_L) is identical with gain 1
    and 8, the torques differ, and gain 1 is bit for bit the literal controller (a run stored
    before the key existed)."""
    base = {"run": {"scenario": "ground"}, "episode": {"steps": 1}}
    cfgs = {g: config.build("quick", overrides={**base, "ann": {"light_gain": g}}) for g in (1.0, 8.0)}
    d = config.build("quick", overrides=base).to_dict()
    d["ann"].pop("light_gain")
    paper = config.from_dict(d, "older run")
    world = load_world(paper)
    genome = np.random.default_rng(4).uniform(-1, 1, (1, layout_for(world, paper).n_genes))
    out = {}
    for key, cfg in (("paper", paper), *cfgs.items()):
        sim = Simulator(world, cfg, 1, 1)
        res = sim.run(genome, [2], 1)
        out[key] = (res.L.copy(), sim.ctrl.copy())
    assert np.array_equal(out["paper"][0], out[1.0][0]) and np.array_equal(out["paper"][1], out[1.0][1])
    assert np.array_equal(out[1.0][0], out[8.0][0]) and out[1.0][0].sum() > 0.5  # the light is ahead
    assert not np.array_equal(out[1.0][1], out[8.0][1])


def _spine_yaw_angle(offset_sign: float, gain_bias: float, scenario: str, steps=240) -> float:
    """Mean spine yaw hinge angle (rad) at the end, when those hinges' posture output is driven
    to v = 1 (sign +1), 0.5 (0) or 0 (-1) and every other output sits mid-range."""
    cfg = config.build("quick", overrides={"cpg": {"posture": 1.0}, "ann": {"hidden": 0},
                                           "run": {"scenario": scenario}})
    world = load_world(cfg)
    lay = layout_for(world, cfg)
    n = world.n_dof
    genome = np.zeros(lay.n_genes)
    rows = genome[:lay.n_ann_genes].reshape(lay.n_outputs, lay.n_inputs + 1)  # a view
    rows[:n, -1] = gain_bias  # -40: g -> 0, the CPG falls silent; 0: g = g_max / 2, it oscillates
    yaw = np.array([j.startswith("spine") and j.endswith("_z") for j in world.creature.dof_joints])
    rows[2 * n:, -1] = np.where(yaw, 40.0 * offset_sign, 0.0)
    genome[lay.n_ann_genes:] = 1.0  # motor synapses
    sim = Simulator(world, cfg, 1, 1)
    sim.run(genome[None], [2], steps)
    return float(sim.qpos[0, world.dof_qpos[0][yaw]].mean())


@pytest.mark.parametrize("scenario", ["ground", "water"])
@pytest.mark.parametrize("gain_bias", [-40.0, 0.0])
def test_the_offsets_sign_bends_the_spine_that_way(scenario, gain_bias):
    """Held still or oscillating, on land or in water: +o bends the spine one way, -o the other,
    and no offset leaves it straight on average. This bend is what a sensor can steer with."""
    bent = {s: _spine_yaw_angle(s, gain_bias, scenario) for s in (1.0, 0.0, -1.0)}
    assert bent[1.0] > 0.3 and bent[-1.0] < -0.3, bent
    assert abs(bent[0.0]) < 0.15, bent


def test_set_option_parses_toml_values_and_bare_words():
    from animata.cli.evolve import parse_set
    assert parse_set(["cpg.posture=1.0", "run.optimizer=cmaes", "ga.population = 12"]) == {
        "cpg": {"posture": 1.0}, "run": {"optimizer": "cmaes"}, "ga": {"population": 12}}


def test_a_posture_run_replays_to_the_fitness_it_was_selected_with(tmp_path):
    import json
    from animata.run.replay import replay_run
    from animata.run import evolve
    cfg = config.build("quick", overrides={"run": {"generations": 2, "seed": 5, "scenario": "water"},
                                           "ga": {"population": 6}, "episode": {"steps": 40},
                                           "cpg": {"posture": 1.0, "phase_synapses": False}})
    evolve(cfg, tmp_path / "r", progress=False)
    best = json.loads((tmp_path / "r" / "best.json").read_text())
    assert best["n_genes"] == layout_for(load_world(cfg), cfg).n_genes == 1316 + 36 * 9
    for p in range(4):
        _, traj = replay_run(tmp_path / "r", p)
        assert traj.meta["pattern_fitness"] == best["pattern_fitness"][p]


def test_a_scenario_sets_its_own_config_defaults_and_the_command_line_wins(tmp_path):
    from animata.world import scenario as scenario_mod
    # A scenario file's [config] table gives defaults; the built-in swarm no longer needs one
    # (the default controller reads the light at gain 8 everywhere).
    src = (scenario_mod.builtin_dir() / "swarm.toml").read_text()
    path = tmp_path / "swarm-gain3.toml"
    path.write_text(src.replace('name = "swarm"', 'name = "swarm-gain3"') + "\n[config.ann]\nlight_gain = 3.0\n")
    swarm, ground, own = scenario_mod.load("swarm"), scenario_mod.load("ground"), scenario_mod.load(str(path))
    # the built-in swarm's [config] is its recipe's budget, physics and fitness, no controller key; the
    # ground's recipe wires the eyes through the steering synapses, and leaves the light's gain alone
    assert "ann" not in swarm.config and "light_gain" not in ground.config["ann"]
    assert ground.config["cpg"] == {"steering": 1.0} and ground.config["ann"] == {"light_input": False}
    assert own.config["ann"] == {"light_gain": 3.0}
    assert config.build("quick", scenario_defaults=own.config).ann.light_gain == 3.0
    assert config.build("quick", scenario_defaults=ground.config).ann.light_gain == config.ANNSection().light_gain
    # a preset on the command line sits above the recipe: the literal controller has no synapses
    literal = config.build("literal", scenario_defaults=ground.config)
    assert (literal.cpg.steering, literal.ann.light_input) == (0.0, True)
    given = config.build("quick", overrides={"ann": {"light_gain": 2.0}}, scenario_defaults=own.config)
    assert given.ann.light_gain == 2.0
