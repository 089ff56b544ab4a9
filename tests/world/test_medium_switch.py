"""The pressure input's path to the CPG (docs/paper.md, "The pressure input's path to the CPG"):
`analyze --zero-pressure` replays a genome whose controller cannot tell water from air, while the
trajectory keeps the true medium. cpg.medium_synapses gives the joints a second set of phase
synapses for the water, picked by the S_P the controller reads. (ann.pressure_gain and
cpg.phase_modulation were retired: docs/retired.md.)"""
from __future__ import annotations

import numpy as np
import pytest

from animata import config
from animata.control.controller import layout_for
from animata.control.policy import Policy
from animata.world.load import load_world


def _cfg(**cpg_ann) -> config.Config:
    ov = {"run": {"scenario": "shore", "workers": 1}, "cpg": {}, "ann": {}}
    for k, v in cpg_ann.items():
        sec, key = k.split("__")
        ov[sec][key] = v
    return config.build("quick", overrides=ov)


def _torques(world, cfg, genome, reading, steps=30, seed=3, medium=None):
    rng = np.random.default_rng(seed)
    angle, omega = rng.normal(0, 0.2, (1, world.n_dof)), rng.normal(0, 1, (1, world.n_dof))
    pol = Policy(world, cfg, 1)
    w, mot = pol.controllers(genome[None], np.array([0]))
    pol.reset()
    return np.stack([pol.act(w, mot, reading, angle, omega, medium=medium) for _ in range(steps)])


def test_medium_synapses_pick_the_land_set_in_air_and_the_water_set_under_water():
    """A genome with two sets of phase synapses drives the joints exactly as the one-set genome with its
    land set when the sensors read S_P = 0, and with its water set when they read S_P = 1, bit for bit;
    the ANN's weights are the same genes in both layouts."""
    cfg_med, cfg_one = _cfg(cpg__medium_synapses=True), _cfg()
    world = load_world(cfg_one)
    lay_med, lay_one = layout_for(world, cfg_med), layout_for(world, cfg_one)
    n = world.n_dof
    assert lay_med.n_genes == lay_one.n_genes + 2 * n and lay_med.n_ann_genes == lay_one.n_ann_genes
    rng = np.random.default_rng(4)
    ann_genes = rng.uniform(-1, 1, lay_one.n_ann_genes)
    land, water = rng.uniform(-1, 1, 2 * n), rng.uniform(-1, 1, 2 * n)
    g_med = np.concatenate([ann_genes, land, water])
    dry = rng.uniform(0, 1, (1, world.n_sensors, 3))
    dry[..., 2] = 0.0
    wet = dry.copy()
    wet[..., 2] = 1.0
    for reading, chosen in ((dry, land), (wet, water)):
        ref = _torques(world, cfg_one, np.concatenate([ann_genes, chosen]), reading)
        got = _torques(world, cfg_med, g_med, reading)
        assert np.array_equal(got, ref)
    # the two media really drive the joints differently, and the default layout is unchanged
    assert np.abs(_torques(world, cfg_med, g_med, dry) - _torques(world, cfg_med, g_med, wet)).max() > 0.05
    assert layout_for(world, config.build("quick")).medium is False


def test_medium_synapses_need_phase_synapses_and_are_off_for_old_runs():
    from animata.errors import UserError
    assert config.build("quick").cpg.medium_synapses is False
    assert config.LEGACY[("cpg", "medium_synapses")] is False
    with pytest.raises(UserError, match="medium_synapses = true needs cpg.phase_synapses"):
        _cfg(cpg__medium_synapses=True, cpg__phase_synapses=False)


def test_the_shore_defaults_to_medium_synapses_and_literal_drops_them():
    from animata.world import scenario as scenario_mod
    defaults = scenario_mod.load("shore").config
    assert config.build("quick", overrides={"run": {"scenario": "shore"}}, scenario_defaults=defaults).cpg.medium_synapses
    lit = config.build("literal", overrides={"run": {"scenario": "shore"}}, scenario_defaults=defaults)
    assert lit.cpg.medium_synapses is False and lit.cpg.phase_synapses is False
    assert not config.build("quick", scenario_defaults=scenario_mod.load("ground").config).cpg.medium_synapses


@pytest.fixture(scope="module")
def tiny_shore_run(tmp_path_factory):
    from animata.run import evolve
    out = tmp_path_factory.mktemp("run") / "shore"
    cfg = config.build("quick", overrides={"run": {"scenario": "shore", "generations": 1, "workers": 1},
                                           "ga": {"population": 2, "elite": 1}, "episode": {"steps": 60},
                                           "cpg": {"medium_synapses": True}})
    evolve(cfg, out, progress=False, log=lambda s: None)
    return out


@pytest.mark.slow
def test_zero_pressure_blinds_the_controller_not_the_record(tiny_shore_run, capsys):
    import json
    from animata.analysis.variants import replay_variant
    from animata.cli.main import main
    best = json.loads((tiny_shore_run / "best.json").read_text())
    _, t, _ = replay_variant(tiny_shore_run, 1)  # pattern B starts in the water: S_P = 1
    assert t.meta["pattern_fitness"] == pytest.approx(best["pattern_fitness"][1], rel=1e-12)
    _, tz, _ = replay_variant(tiny_shore_run, 1, zero_pressure=True)
    assert np.all(t.sensors[0, :, :, 2] == 1.0) and np.all(tz.sensors[0, :, :, 2] == 1.0)  # the true medium
    assert not np.allclose(tz.ctrl, t.ctrl)  # but the controller acted on S_P = 0
    assert main(["analyze", str(tiny_shore_run), "--pattern", "1", "--zero-pressure", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["zero_pressure"] is True and r["fitness_check"] == "not comparable"
    assert r["creatures"][0]["media"]["water"]["fraction_of_time"] > 0.5


@pytest.mark.slow
def test_the_wave_figure_shows_the_heads_true_medium(tiny_shore_run, tmp_path):
    """The kymograph's medium band is the head's true S_P: all water (blue) for pattern B, which
    starts afloat, all land (tan) for the 1-s pattern A on the beach, and it stays the true
    medium when the controller's S_P is zeroed."""
    import matplotlib.image as mpimg
    from animata.analysis.figures import medium_wave_figure
    from animata.analysis.variants import replay_variant

    def share(png, rgb):
        img = mpimg.imread(png)[..., :3]
        return float(np.mean(np.all(np.abs(img - np.array(rgb)) < 0.02, axis=-1)))
    blue, tan = (0.122, 0.467, 0.706), (0.824, 0.706, 0.549)
    shares = {}
    for p in (0, 1):
        _, t, _ = replay_variant(tiny_shore_run, p)
        _, tz, _ = replay_variant(tiny_shore_run, p, zero_pressure=True)
        png = medium_wave_figure([("seeing", t), ("zeroed", tz)], tmp_path / f"w{p}.png", "t")
        shares[p] = share(png, blue), share(png, tan)
    assert shares[0][0] == 0 and shares[0][1] > 0.01, shares  # A: land only
    assert shares[1][1] == 0 and shares[1][0] > 0.01, shares  # B: water only


# -- the medium read along the body (sensors.medium_sensing = body) ---------------------------------

SHORE_BODY = "examples/scenarios/shore10-body.toml"


def _body_cfg(**over) -> config.Config:
    from animata.world import scenario as scenario_mod
    ov = {"run": {"scenario": SHORE_BODY, "workers": 1}}
    for k, v in over.items():
        sec, key = k.split("__")
        ov.setdefault(sec, {})[key] = v
    return config.build("quick", overrides=ov, scenario_defaults=scenario_mod.load(SHORE_BODY).config)


def test_body_medium_is_the_share_of_bodies_deeper_than_the_threshold():
    """Each body reads eq. (3) at its centre: with the surface at 0.4 m and the threshold 981 Pa in
    water of 900 kg/m^3 (11.1 cm), bodies at depths 0.05, 0.10, 0.12 and 0.30 m give 2 of 4."""
    from animata.control.policy import body_medium
    from animata.world.fluids import fluids
    cfg = _body_cfg()
    assert cfg.sensors.medium_sensing == "body" and cfg.cpg.medium_synapses
    water, _ = fluids(load_world(cfg))
    depth_m = cfg.sensors.pressure_threshold / (water.density * water.gravity)
    assert depth_m == pytest.approx(981.0 / (900.0 * 9.81))
    z = 0.4 - np.array([[0.05, 0.10, 0.12, 0.30], [-0.1, 0.0, 0.2, 0.2]])
    pos = np.zeros((2, 4, 3))
    pos[..., 2] = z
    np.testing.assert_array_equal(body_medium(pos, water, cfg.sensors.pressure_threshold), [0.5, 0.5])
    assert np.all(body_medium(pos, None, 981.0) == 0.0)  # no water: the land set


def test_body_medium_mixes_the_two_sets_by_the_share_in_water():
    """Given the body's share p, the joints are driven bit for bit as by a one-set genome whose
    synapses are (1 - p) land + p water, whatever the head's S_P reads."""
    cfg_med = _body_cfg()
    cfg_one = _body_cfg(cpg__medium_synapses=False, sensors__medium_sensing="head")
    world = load_world(cfg_one)
    lay_one = layout_for(world, cfg_one)
    n = world.n_dof
    rng = np.random.default_rng(5)
    ann_genes = rng.uniform(-1, 1, lay_one.n_ann_genes)
    land, water = rng.uniform(-1, 1, 2 * n), rng.uniform(-1, 1, 2 * n)
    g_med = np.concatenate([ann_genes, land, water])
    reading = rng.uniform(0, 1, (1, world.n_sensors, 3))
    reading[..., 2] = 1.0  # the head reads water: the body's share decides alone
    for p in (0.0, 0.25, 1.0):
        ref = _torques(world, cfg_one, np.concatenate([ann_genes, (1.0 - p) * land + p * water]), reading)
        got = _torques(world, cfg_med, g_med, reading, medium=np.array([p]))
        assert np.array_equal(got, ref), p
    # without the body's share the head's S_P = 1 picks the water set
    assert not np.array_equal(_torques(world, cfg_med, g_med, reading),
                              _torques(world, cfg_med, g_med, reading, medium=np.array([0.0])))


def test_the_simulator_reads_the_body_and_zero_pressure_zeroes_it():
    from animata.analysis.variants import _ZeroPressure
    from animata.control.policy import body_medium
    from animata.evaluate.episode import Simulator
    cfg = _body_cfg()
    world = load_world(cfg)
    sims = {}
    for name, cls in (("seeing", Simulator), ("zeroed", _ZeroPressure)):
        sim = cls(world, cfg, 2, 1)
        init = np.stack([world.initial_qpos(p) for p in (0, 1)])
        sim.qpos[:] = init
        import mujoco
        sim.batch.forward(stage=mujoco.mjtStage.mjSTAGE_VEL)
        sims[name] = sim
    p = sims["seeing"].medium()
    xpos = sims["seeing"].xpos[:, world.creature_bodies[0]]
    np.testing.assert_array_equal(p, body_medium(xpos, sims["seeing"].water, cfg.sensors.pressure_threshold))
    assert p[0] == 0.0 and p[1] == 1.0  # A on the land, B on the sea bed 0.25 m down
    assert np.all(sims["zeroed"].medium() == 0.0)
    head = Simulator(world, _body_cfg(sensors__medium_sensing="head"), 2, 1)
    assert head.medium() is None


def test_body_medium_config_is_checked_and_off_for_old_runs():
    from animata.errors import UserError
    assert config.build("quick").sensors.medium_sensing == "head"
    assert config.LEGACY[("sensors", "medium_sensing")] == "head"
    with pytest.raises(UserError, match='sensors.medium_sensing must be "head" or "body"'):
        _body_cfg(sensors__medium_sensing="tail")
    with pytest.raises(UserError, match='medium_sensing = "body" needs cpg.medium_synapses'):
        _body_cfg(cpg__medium_synapses=False)
    assert _body_cfg(run__engine="warp").sensors.medium_sensing == "body"  # the Warp engine reads it too
    from animata.world import scenario as scenario_mod
    lit = config.build("literal", overrides={"run": {"scenario": SHORE_BODY}},
                       scenario_defaults=scenario_mod.load(SHORE_BODY).config)
    assert lit.sensors.medium_sensing == "head" and not lit.cpg.medium_synapses


def test_analysis_splits_the_episode_by_the_bodys_medium(tmp_path):
    """A replay records the depth the bodies switch at; the analysis splits land and water by the
    share of bodies below it, the same in a replay with S_P zeroed (the true medium)."""
    from animata.analysis.gait import in_water
    from animata.analysis.variants import replay_variant
    from animata.run import evolve
    cfg = _body_cfg(run__generations=1, ga__population=2, ga__elite=1, episode__steps=60)
    out = tmp_path / "run"
    evolve(cfg, out, progress=False, log=lambda s: None)
    _, t, _ = replay_variant(out, 1)
    _, tz, _ = replay_variant(out, 1, zero_pressure=True)
    depth_m = 981.0 / (900.0 * 9.81)
    assert t.meta["medium_body_depth_m"] == pytest.approx(depth_m)
    bodies = np.array([i for i, nm in enumerate(t.meta["body_names"]) if nm.startswith("c0/")])
    assert len(bodies) == 17
    share = ((0.4 - t.xpos[:, bodies, 2]) > depth_m).mean(axis=1)
    np.testing.assert_array_equal(in_water(t, bodies), share >= 0.5)
    assert in_water(t, bodies).all() and in_water(tz, bodies).all()  # B starts on the sea bed
    assert not np.allclose(tz.ctrl, t.ctrl)  # the zeroed controller ran the land set
