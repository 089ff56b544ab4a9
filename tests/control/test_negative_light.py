"""ann.negative_light_input: each eye also reads S_L-, eq. (1) over the negative lights alone."""
import math
import json
import subprocess
import sys

import numpy as np
import pytest

from animata import config, sensors
from animata.errors import UserError

EYE = np.zeros(3), np.array([1.0, 0.0, 0.0])  # at the origin, looking along +x


def _lights(*rows):
    return np.array([list(r) + [0.0] * (5 - len(r)) for r in rows], dtype=np.float64)


def test_s_l_minus_sums_the_negative_lights_ahead_and_s_l_stays_eq_1():
    """A destination straight ahead (Br 1), an obstacle 45 deg off (Br -0.5), one behind (Br -0.8):
    S_L = 1 - 0.5 cos 45, S_L- = -0.5 cos 45; the light behind is not seen by either."""
    pos, axis = EYE
    lights = _lights((1, 0, 0, 1.0), (1, 1, 0, -0.5), (-1, 0, 0, -0.8))
    s_l, s_neg = sensors.light_strengths(pos, axis, lights)
    assert s_l == pytest.approx(1 - 0.5 * math.cos(math.pi / 4), abs=1e-12)
    assert s_neg == pytest.approx(-0.5 * math.cos(math.pi / 4), abs=1e-12)
    assert s_l == sensors.light_strength(pos, axis, lights)
    # three others straight ahead at -0.6: the sum is clipped to -1 in both; the destination no longer
    # shows in S_L (1 - 1.8 -> -0.8) but S_L- still says how crowded the view is
    lights = _lights((1, 0, 0, 1.0), *[(2 + k, 0, 0, -0.6) for k in range(3)])
    s_l, s_neg = sensors.light_strengths(pos, axis, lights)
    assert s_l == pytest.approx(-0.8) and s_neg == -1.0
    # no negative light: S_L- is exactly 0 whatever the positive ones read
    s_l, s_neg = sensors.light_strengths(pos, axis, _lights((1, 0.2, 0, 0.7)))
    assert s_neg == 0.0 and s_l > 0.6


def test_s_l_of_light_strengths_is_light_strength_bit_for_bit():
    rng = np.random.default_rng(0)
    pos, axis = rng.normal(size=(50, 6, 3)), rng.normal(size=(50, 6, 3))
    axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
    lights = np.concatenate([rng.normal(size=(50, 1, 7, 3)), rng.uniform(-1, 1, (50, 1, 7, 1)),
                             rng.uniform(0, 0.5, (50, 1, 7, 1))], axis=-1)
    s_l, s_neg = sensors.light_strengths(pos, axis, lights)
    assert np.array_equal(s_l, sensors.light_strength(pos, axis, lights))
    assert np.all(s_neg <= 0) and np.all(s_neg >= -1) and np.any(s_neg < -0.1)


def _swarm(negative, pop=3, steps=90, overrides=None):
    from animata.evaluate.bench import bench_setup
    extra = {"episode": {"physics": "fast"}, "ann": {"negative_light_input": negative}}
    for k, v in (overrides or {}).items():
        extra.setdefault(k, {}).update(v)
    return bench_setup("swarm", pop, steps, 5, extra)


@pytest.mark.slow
def test_a_genome_widened_with_zero_s_l_minus_synapses_is_the_same_controller():
    """The swarm of four: a genome without S_L- and the same genome widened (zero synapses from S_L-)
    score the same V and L; giving the S_L- synapses weight changes them (the input is live); the
    readings' S_L column is the same with and without the fourth one."""
    from animata.control.controller import layout_for
    from animata.evaluate.episode import Simulator
    cfg0, world0, patterns, genomes, nsim = _swarm(False)
    cfg1, world1, _, _, _ = _swarm(True)
    narrow, wide = layout_for(world0, cfg0), layout_for(world1, cfg1)
    assert wide.n_inputs == narrow.n_inputs + world0.n_sensors
    assert wide.n_genes == narrow.n_genes + cfg0.ann.hidden * world0.n_sensors
    widened = np.stack([wide.with_negative_input(g) for g in genomes])
    assert widened.shape == (len(genomes), wide.n_genes)
    a = Simulator(world0, cfg0, nsim, nthread=1).run(genomes, patterns, 90)
    b = Simulator(world1, cfg1, nsim, nthread=1).run(widened, patterns, 90)
    assert np.allclose(a.V, b.V, rtol=1e-9, atol=1e-12) and np.allclose(a.L, b.L, rtol=1e-9, atol=1e-12)
    assert np.any(a.L != 0)
    # weight on S_L-: the first hidden neuron's synapses from it (the columns before the bias)
    r, c = wide.shapes[0]
    live = widened.copy()
    first = live[:, :r * c].reshape(len(live), r, c)
    first[:, :, -1 - world0.n_sensors:-1] = 1.0
    d = Simulator(world1, cfg1, nsim, nthread=1).run(live, patterns, 90)
    assert not np.allclose(a.V, d.V, rtol=1e-6)
    # the readings: S_L the same, S_L- in [-1, 0] and not all zero (the others are in view)
    r0 = _readings(Simulator(world0, cfg0, nsim, nthread=1), genomes, patterns)
    r1 = _readings(Simulator(world1, cfg1, nsim, nthread=1), widened, patterns)
    assert r0.shape[-1] == 3 and r1.shape[-1] == 4
    assert np.allclose(r0, r1[..., :3], rtol=1e-9, atol=1e-12)
    assert np.all(r1[..., 3] <= 0) and np.all(r1[..., 3] >= -1) and np.any(r1[..., 3] < -0.01)


class _Readings:
    """A recorder that keeps every control period's sensor readings."""
    def __init__(self):
        self.frames = []

    def record(self, sim, t, reading, angle):
        self.frames.append(reading.copy())

    def finish(self, sim, steps):
        pass


def _readings(sim, genomes, patterns, steps=30):
    rec = _Readings()
    sim.run(genomes, patterns, steps, recorder=rec)
    return np.stack(rec.frames)


def test_zeroed_sight_zeroes_s_l_minus_and_blind_to_the_others_leaves_it_zero():
    """A tiny swarm run with the input: replayed blind to the others, S_L- is 0 everywhere (the
    swarm's only negative lights are the others) and the run differs from seeing; the optical
    variant zeroes both readings."""
    import dataclasses
    from animata.analysis.variants import _ZeroOptical
    from animata.evaluate.episode import Simulator
    cfg, world, patterns, genomes, nsim = _swarm(True)
    r = _readings(_ZeroOptical(world, cfg, nsim, nthread=1), genomes, patterns)
    assert r.shape[-1] == 4 and np.all(r[..., 0] == 0) and np.all(r[..., 3] == 0)
    seeing = Simulator(world, cfg, nsim, nthread=1).run(genomes, patterns, 90)
    world.scenario = dataclasses.replace(world.scenario, perceive_brightness=0.0)
    r = _readings(Simulator(world, cfg, nsim, nthread=1), genomes, patterns)
    assert np.all(r[..., 3] == 0) and np.any(r[..., 0] != 0)
    blind = Simulator(world, cfg, nsim, nthread=1).run(genomes, patterns, 90)
    assert not np.allclose(seeing.V, blind.V, rtol=1e-6)


def _evolve(cwd, out, *extra):
    return subprocess.run([sys.executable, "-m", "animata", "evolve", "ground", "--preset", "quick",
                           "--population", "6", "--generations", "1", "--steps", "60", "--seed", "2",
                           "--workers", "1", "--no-render", "--no-progress", "--out", out, *extra],
                          capture_output=True, text=True, timeout=600, cwd=cwd)


@pytest.mark.slow
def test_a_run_without_the_input_seeds_one_with_it_and_keeps_its_fitness(tmp_path):
    """--init-from a run made without S_L-: the genome is widened with zero synapses, so generation
    0 of the new run holds a controller at least as fit as the source; init.json says so."""
    r = _evolve(tmp_path, "plain")
    assert r.returncode == 0, r.stderr[-2000:]
    source = json.loads((tmp_path / "plain" / "best.json").read_text())
    r = _evolve(tmp_path, "wide", "--init-from", "plain", "--set", "ann.negative_light_input=true")
    assert r.returncode == 0, r.stderr[-2000:]
    assert "its S_L- synapses start at 0" in r.stderr
    init = json.loads((tmp_path / "wide" / "init.json").read_text())
    assert "widened" in init and len(init["genome"]) > len(source["genome"])
    gen0 = json.loads((tmp_path / "wide" / "generation0.json").read_text())
    assert gen0["fitness"] >= source["fitness"] * (1 - 1e-9)
    assert config.read_toml(tmp_path / "wide" / "config.toml")["ann"]["negative_light_input"] is True
    # the other way round (a genome with the input for a run without it) is refused in one line
    r = _evolve(tmp_path, "narrow", "--init-from", "wide")
    assert r.returncode == 2 and "holds a genome of" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "narrow").exists()


def test_the_key_is_checked_recorded_and_taken_by_warp():
    assert config.build("quick").ann.negative_light_input is False
    assert config.LEGACY[("ann", "negative_light_input")] is False
    with pytest.raises(UserError, match="negative_light_input"):
        config.build("quick", overrides={"ann": {"negative_light_input": 1}})
    # the Warp engine reads it too (tests/evaluate/test_warp_fitness.py): no refusal
    assert config.build("quick", overrides={"ann": {"negative_light_input": True},
                                            "run": {"engine": "warp"}}).ann.negative_light_input is True
