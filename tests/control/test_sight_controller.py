"""The steering controller (the default; docs/paper.md, "Sight steers"): phase synapses give each
joint its own phase, posture offsets let the ANN hold a bend, centred inputs let the light through.
Measured on the real simulation: the network still oscillates from Table 3's values, a hand-set
left/right bend turns the body on the ground and in water, a hand-set phase coupling makes a
head-to-tail wave, and random genomes see the light at least 10x more than the literal controller's."""
import math

import numpy as np
import pytest

from animata import config
from animata.analysis.gait import analyze_trajectory, wrap, yaw_of_quat
from animata.analysis.sensitivity import probe, simulate
from animata.config import CPGSection
from animata.control.cpg import CPG
from animata.control.controller import layout_for
from animata.run.replay import simulate_genome
from animata.world.load import load_world
from gait_fixture import cfg_for, handset

C = CPGSection()
DT = 1 / 60


def mixed_output(c: float, s: float, seconds: float = 30.0, b: float = 20.0) -> np.ndarray:
    """Torque signal of neuron 0 of the Table 3 ring with phase synapses (c, s) on every DOF."""
    n = 36
    cpg = CPG(1, n, C.a, C.tr, C.ta, C.inhibitors, DT, C.dt_substeps, C.output_scale)
    cpg.reset(np.where(np.arange(n) % 2 == 0, 0.1, 0.0)[None])
    G, B = np.full((1, n), 1.0), np.full((1, n), b)
    mix = np.concatenate([np.full((1, n), c), np.full((1, n), s)], axis=1)
    return np.array([cpg.step(G, B, mix=mix)[0, 0] for _ in range(int(seconds / DT))])


def phase_at_peak(x: np.ndarray) -> tuple[float, float]:
    """(frequency Hz, phase rad) of the strongest Fourier component."""
    X = np.fft.rfft(x - x.mean())
    k = int(np.argmax(np.abs(X[1:]))) + 1
    return k / (len(x) * DT), float(np.angle(X[k]))


@pytest.mark.parametrize("lag_deg", [45.0, 90.0, 150.0])
def test_phase_synapses_oscillate_from_table3_and_set_each_joints_phase(lag_deg):
    late = slice(-1200, None)  # the last 20 s
    ref = mixed_output(1.0, 0.0)[late]
    phi = math.radians(lag_deg)
    lagged = mixed_output(math.cos(phi), math.sin(phi))[late]
    f_ref, p_ref = phase_at_peak(ref)
    f_lag, p_lag = phase_at_peak(lagged)
    assert 0.3 < f_ref < 3.0, f"the ring must oscillate (period {1 / f_ref:.2f} s)"
    assert f_lag == pytest.approx(f_ref), "mixing changes the phase, not the rhythm"
    assert np.ptp(lagged) > 0.5 and abs(lagged.mean()) < 0.15, "a full swing around zero"
    measured = math.degrees(wrap(p_ref - p_lag))  # positive: the mixed joint swings later
    assert measured == pytest.approx(lag_deg, abs=12.0), f"asked a lag of {lag_deg} deg, measured {measured:.1f}"


@pytest.mark.parametrize("scenario, bend, steps", [("ground", 0.15, 600), ("water", 0.5, 300)])
def test_a_handset_left_right_asymmetry_turns_the_body(scenario, bend, steps):
    cfg = cfg_for(scenario)
    world = load_world(cfg)
    walk = scenario == "ground"
    genomes = np.array([handset(cfg, world, x, 0.5, walk=walk) for x in (-bend, 0.0, bend)])
    r = simulate(world, cfg, genomes, [0.0], steps, blind=False)
    root = r["root"][0, :, 0]  # (bend, T, 7)
    assert not r["unstable"].any()
    yaw = np.unwrap(yaw_of_quat(root[..., 3:7]), axis=-1)
    last = int(round(1 / r["dt"]))
    rate = np.degrees(yaw[:, -last:].mean(axis=1) - yaw[:, 0]) / (steps * r["dt"])  # deg/s
    forward = root[1, -1, 0] - root[1, 0, 0]
    assert forward > 0.2, f"the unbent creature moves forward ({forward:.2f} m)"
    # a negative offset on the spine's yaw hinges bends the body to the left: it turns left (+yaw)
    assert rate[0] > rate[1] + 10.0 and rate[2] < rate[1] - 10.0, f"yaw rates {rate.round(1)} deg/s"
    assert rate[0] > 10.0 and rate[2] < -10.0


def test_a_handset_phase_coupling_makes_a_head_to_tail_wave_that_swims():
    cfg = cfg_for("water")
    world = load_world(cfg)
    traj, res = simulate_genome(world, cfg, handset(cfg, world, 0.0, 0.75), 2, 600)
    c = analyze_trajectory(traj, world.model)["creatures"][0]
    w = c["body_wave"]
    assert w["wave"] == "travelling head-to-tail"
    assert 0.5 <= w["waves_per_body_length"] <= 1.5, w["waves_per_body_length"]
    assert c["toward_bl"] > 0.3, "the head-to-tail wave pushes the creature forward (toward light C)"
    still = simulate_genome(world, cfg, handset(cfg, world, 0.0, 0.0), 2, 600)[0]
    assert analyze_trajectory(still, world.model)["creatures"][0]["body_wave"]["wave"] == "standing"


@pytest.mark.slow
def test_random_genomes_see_the_light_ten_times_more_than_the_literal_controller():
    """Generation 0 (the same random draw for both controllers): seeing minus blind, the heading
    after 5 s differs at least 10x more, and by a median of at least 5 deg."""
    new, old = cfg_for("ground"), cfg_for("ground", "literal")
    out = {}
    for name, cfg in (("new", new), ("literal", old)):
        world = load_world(cfg)
        genomes = np.random.default_rng(0).uniform(-1, 1, (8, layout_for(world, cfg).n_genes))
        out[name] = probe(world, cfg, genomes, 300)
    dh_new = out["new"]["seeing_minus_blind_heading_deg_median"]
    dh_old = out["literal"]["seeing_minus_blind_heading_deg_median"]
    assert dh_new >= 5.0 and dh_new >= 10 * dh_old, f"seeing - blind heading {dh_new:.1f} deg against {dh_old:.1f}"
    ratio = out["new"]["ann_output_change_median"] / out["literal"]["ann_output_change_median"]
    assert ratio >= 5.0, f"ANN output change between bearings only {ratio:.1f}x the literal controller's"


def test_the_blind_probe_zeroes_both_optical_channels():
    """With ann.negative_light_input each eye has a second channel, S_L- of the negative lights: the
    blind view of the bearings probe (the studies' control) zeroes it too, so a blind creature cannot
    tell a destination from an obstacle; seeing, it can."""
    cfg = config.build("quick", overrides={"run": {"scenario": "ground", "workers": 1},
                                           "ann": {"negative_light_input": True}})
    world = load_world(cfg)
    g = np.random.default_rng(11).uniform(-1, 1, (1, layout_for(world, cfg).n_genes))
    runs = {b: simulate(world, cfg, g, [30.0], 120, blind=True, nthread=1, brightness=b) for b in (1.0, -1.0)}
    seeing = [r["root"][0] for r in runs.values()]
    blind = [r["root"][1] for r in runs.values()]
    assert np.array_equal(blind[0], blind[1])
    assert not np.array_equal(seeing[0], seeing[1])
