"""The steering synapses (cpg.steering; docs/paper.md, "Steering synapses"): one evolved weight per
DOF from the eyes' left-right difference D = sum_s side_s S_L,s to the joint's torque offset. By
hand, D is odd under the body's mirror and under Br -> -Br; on the real simulation, a hand-set
walker with steering synapses on its spine turns toward a light on either side and away from a
negative one, and with its optical sensors zeroed it walks exactly as without the synapses."""
import numpy as np
import pytest

from animata.analysis.sensitivity import heading_error, simulate
from animata.control.controller import layout_for
from animata.control.policy import remembered, steering_offsets
from animata.creature.loader import builtin_xml, load_creature
from animata.world.load import load_world
from gait_fixture import cfg_for, handset


def test_steering_offsets_by_hand_and_their_symmetries():
    rng = np.random.default_rng(0)
    k = rng.uniform(-1, 1, (5, 36))
    s_l = rng.uniform(-1, 1, (5, 2))
    side = np.array([1.0, -1.0])
    o = steering_offsets(k, s_l, side, 1.5)
    assert np.allclose(o, 1.5 * k * (s_l[:, :1] - s_l[:, 1:])), "gain k_i (S_L,left - S_L,right)"
    assert np.array_equal(steering_offsets(k, s_l[:, ::-1], side, 1.5), -o), "the light mirrored: the other way"
    assert np.array_equal(steering_offsets(k, -s_l, side, 1.5), -o), "a negative light: the other way"
    assert not steering_offsets(k, np.zeros_like(s_l), side, 1.5).any(), "zeroed eyes: no offset"
    # a sensor on the midline adds nothing
    mid = steering_offsets(k, np.c_[s_l, rng.uniform(-1, 1, 5)], np.array([1.0, -1.0, 0.0]), 1.5)
    assert np.array_equal(mid, o)


def test_each_sensor_knows_its_side(tmp_path):
    assert load_creature().sensor_side == [1.0, -1.0]  # sensor_left at +y, sensor_right at -y
    xml = builtin_xml().replace('<site name="sensor_left"', '<site name="sensor_mid" pos="0.06 0 0.015"/>\n'
                                '      <site name="sensor_left"', 1)
    f = tmp_path / "three_eyes.xml"
    f.write_text(xml)
    info = load_creature(str(f))
    assert dict(zip(info.sensors, info.sensor_side)) == {"sensor_mid": 0.0, "sensor_left": 1.0,
                                                          "sensor_right": -1.0}


def test_the_layout_gives_one_steering_synapse_per_dof_last():
    cfg = cfg_for("ground", cpg={"steering": 1.0})
    world = load_world(cfg)
    lay, plain = layout_for(world, cfg), layout_for(world, cfg_for("ground"))
    assert lay.n_genes == plain.n_genes + world.n_dof
    g = np.arange(lay.n_genes, dtype=float)[None]
    syn = lay.synapses(g)
    assert np.array_equal(syn[0, :plain.n_motor_genes], g[0, lay.n_ann_genes:lay.n_ann_genes + plain.n_motor_genes])
    assert np.array_equal(syn[0, -world.n_dof:], g[0, -world.n_dof:])


@pytest.mark.parametrize("brightness", [1.0, -1.0])
def test_steering_synapses_turn_a_walker_to_a_light_on_either_side_and_from_a_negative_one(brightness):
    cfg = cfg_for("ground", cpg={"steering": 1.0})
    world = load_world(cfg)
    joint = {j: i for i, j in enumerate(world.creature.dof_joints)}
    spine = np.array([joint[f"spine{k}_z"] for k in range(1, 9)])
    straight = handset(cfg, world, 0.0, walk=True)
    steered = straight.copy()
    # a light to the right (D < 0) needs a bend to the right: a positive offset on the spine's yaw
    # hinges (test_sight_controller: a negative one turns the body left)
    steered[len(steered) - world.n_dof + spine] = -0.3
    yaws, steps = [45.0, -45.0, 90.0, -90.0], 900
    r = simulate(world, cfg, np.array([straight, steered]), yaws, steps, blind=True, brightness=brightness)
    assert not r["unstable"].any()
    last = int(round(1 / r["dt"]))
    he = heading_error(r["root"], r["light_xy"], last)  # (view, genome, yaw): degrees from the light
    if brightness < 0:
        he = 180.0 - he  # flight: degrees from straight away
    assert (he[0, 1] < 25.0).all(), f"the steered walker ends within 25 deg at every bearing: {he[0, 1].round(1)}"
    assert he[0, 0].max() > 60.0, f"without the synapses it does not: {he[0, 0].round(1)}"
    # blind, the steered walker is the straight one: the synapses read only the eyes
    assert np.allclose(r["root"][1, 1], r["root"][1, 0], rtol=0, atol=1e-12)
    assert np.allclose(r["root"][1, 0], r["root"][0, 0], rtol=0, atol=1e-12), "the straight walker is blind anyway"


def _policy(rows: int, seed: int, **sections):
    """A Policy of `rows` rows running one random genome, its controller, and an upright reading
    with nothing seen and still joints to feed it."""
    from animata.control.policy import Policy
    cfg = cfg_for("ground", **sections)
    world = load_world(cfg)
    policy = Policy(world, cfg, rows)
    genome = np.random.default_rng(seed).uniform(-1, 1, (1, layout_for(world, cfg).n_genes))
    weights, synapses = policy.controllers(genome, np.zeros(rows, dtype=np.int64))
    policy.reset()
    reading = np.zeros((rows, world.n_sensors, 3))
    reading[..., 1] = 1.0  # upright
    return policy, weights, synapses, reading, np.zeros((rows, world.n_dof))


@pytest.mark.parametrize("light_input", [True, False])
def test_without_light_input_only_the_synapses_see(light_input):
    """ann.light_input = false: the ANN's outputs do not depend on S_L, and the torques still do
    (through the steering synapses)."""
    policy, weights, synapses, reading, still = _policy(2, 1, cpg={"steering": 1.0}, ann={"light_input": light_input})
    reading[0, :, 0], reading[1, :, 0] = [0.9, 0.2], [0.2, 0.9]  # a light to the left, then to the right
    torque = policy.act(weights, synapses, reading, still, still)
    out = policy.last_outputs
    assert np.abs(torque[0] - torque[1]).max() > 0.01, "the eyes turn the joints either way"
    if light_input:
        assert np.abs(out[0] - out[1]).max() > 1e-3, "the ANN sees the light too"
    else:
        assert np.array_equal(out[0], out[1]), "the ANN cannot tell the two lights apart"


def test_the_memory_holds_the_last_difference_while_nothing_is_seen_and_fades():
    fade = float(np.exp(-1 / 60 / 0.5))  # memory 0.5 s at 60 Hz
    last = np.array([0.4, -0.4, 0.4])
    s_l = np.array([[0.7, 0.1], [0.0, 0.0], [0.0, 0.0]])  # the first row sees a light, the others nothing
    d = np.array([0.6, 0.0, 0.0])
    np.testing.assert_array_equal(remembered(d, s_l, last, fade), [0.6, -0.4 * fade, 0.4 * fade])
    x = np.array([1.0])
    for _ in range(30):  # half a second of nothing seen: 1/e of the last difference
        x = remembered(np.zeros(1), np.zeros((1, 2)), x, fade)
    assert x[0] == pytest.approx(np.exp(-1.0), rel=1e-12)
    # a negative light is seen as well as a positive one: S_L < 0 is not "nothing"
    np.testing.assert_array_equal(remembered(np.array([-0.3]), np.array([[-0.5, -0.2]]), np.array([0.9]), fade), [-0.3])


def test_the_policy_remembers_a_light_that_left_the_view_for_its_time_constant():
    """Through Policy.act: 10 periods of a light to the left, then 60 of nothing seen; the torques
    of the policy with memory differ from those of the one without while the memory lasts."""
    torques, lasts = {}, {}
    for tau in (0.0, 0.5):
        policy, weights, synapses, reading, still = _policy(1, 2, cpg={"steering": 1.0, "steering_memory": tau},
                                                            ann={"light_input": False})
        out, last = [], []
        for t in range(70):
            reading[0, :, 0] = [0.9, 0.3] if t < 10 else [0.0, 0.0]
            out.append(policy.act(weights, synapses, reading, still, still)[0])
            last.append(policy.last_d[0])
        torques[tau], lasts[tau] = np.array(out), np.array(last)
    np.testing.assert_array_equal(torques[0.0][:10], torques[0.5][:10])  # the same while the light is seen
    assert lasts[0.5][9] == pytest.approx(0.6)
    fade = np.exp(-(1 / 60) / 0.5)
    np.testing.assert_allclose(lasts[0.5][10:], 0.6 * fade ** np.arange(1, 61), rtol=1e-12)
    assert np.abs(torques[0.5][10:20] - torques[0.0][10:20]).max() > 0.01, "the memory turns the joints"
