"""The fitness terms (animata/fitness/terms.py): each against values computed by hand on tiny arrays,
and against the vectorised functions they are made of; and the terms the config builds."""
from __future__ import annotations

import math

import numpy as np
import pytest

from animata import config, fitness
from animata.fitness import terms as T

DT = 1 / 60


def episode(n_ind=1, n_pat=1, n_cre=1, n_sens=1, steps=1, lights=None, distance=None, bodies=None, length=1.0):
    nsim = n_ind * n_pat
    lights = np.zeros((nsim, 1, 5)) if lights is None else lights
    return T.Episode(n_ind, n_pat, n_cre, n_sens, steps, DT, lights, distance, bodies, length)


def run(terms, ep, periods):
    """periods: [(pos0, axis0, pos1, reading)] for all simulations at once; returns the Tally."""
    T.reset(terms, ep)
    for t, (pos0, axis0, pos1, reading) in enumerate(periods):
        T.accumulate(terms, ep, T.Step(t, slice(None), pos0, axis0, pos1, reading))
    return T.finish(terms, ep)


def one_sensor(p0, a0, p1, s_l=0.0):
    """(pos0, axis0, pos1, reading) of one simulation, one creature, one sensor."""
    arr = lambda v: np.asarray(v, float).reshape(1, 1, 1, 3)  # noqa: E731
    return arr(p0), arr(a0), arr(p1), np.array([s_l, 1.0, 0.0]).reshape(1, 1, 1, 3)


def test_propulsion_of_one_metre_along_the_axis_in_one_period_is_one_metre_per_period():
    tally = run([T.Propulsion(), T.Facing(), T.Reduction()], episode(),
                [one_sensor([0, 0, 0], [1, 0, 0], [1, 0, 0], s_l=0.5)])
    assert tally.V[0, 0, 0] == pytest.approx(60.0, rel=1e-12)  # 1 m / (1/60 s)
    assert tally.L[0, 0, 0] == 0.5 and tally.fitness[0] == pytest.approx(30.0, rel=1e-12)
    # sideways: nothing; backwards: negative
    side = run([T.Propulsion()], episode(), [one_sensor([0, 0, 0], [1, 0, 0], [0, 1, 0])])
    back = run([T.Propulsion()], episode(), [one_sensor([0, 0, 0], [1, 0, 0], [-0.5, 0, 0])])
    assert side.V[0, 0, 0] == 0.0 and back.V[0, 0, 0] == pytest.approx(-30.0, rel=1e-12)


def test_a_window_pays_the_net_displacement_and_a_circle_earns_nothing():
    """A sensor walking a 1 m square, its axis along each side: per period it earns 4 x 60; over
    one window of four periods its net displacement is 0, so it earns 0."""
    corners = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 0]]
    axes = [[1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]]
    periods = [one_sensor(corners[t], axes[t], corners[t + 1]) for t in range(4)]
    per_period = run([T.Propulsion(window=1)], episode(steps=4), periods)
    window = run([T.Propulsion(window=4)], episode(steps=4), periods)
    assert per_period.V[0, 0, 0] == pytest.approx(240.0, rel=1e-12)
    assert window.V[0, 0, 0] == pytest.approx(0.0, abs=1e-9)
    # two windows of two periods: each pays its net displacement along its opening axis
    two = run([T.Propulsion(window=2)], episode(steps=4), periods)
    # window 1: (1, 1) - (0, 0) along x = 1 m; window 2: (0, 0) - (1, 1) along -x = 1 m
    assert two.V[0, 0, 0] == pytest.approx(120.0, rel=1e-12)
    # a last window cut short by the episode's end still closes: 3 periods, window 2
    short = run([T.Propulsion(window=2)], episode(steps=3), periods[:3])
    assert short.V[0, 0, 0] == pytest.approx(60.0 + 60.0, rel=1e-12)  # (1,1) along x, then (0,1)-(1,1) along -x


def test_the_horizontal_plane_pays_no_height():
    """Rising 1 m with the optical axis pitched up 45 degrees: sin 45 x 60 in 3-D, 0 on the ground plane."""
    s = math.sqrt(0.5)
    period = one_sensor([0, 0, 0], [s, 0, s], [0, 0, 1])
    assert run([T.Propulsion()], episode(), [period]).V[0, 0, 0] == pytest.approx(60 * s, rel=1e-12)
    assert run([T.Propulsion(horizontal=True)], episode(), [period]).V[0, 0, 0] == 0.0


def test_propulsion_toward_the_destination_uses_the_line_to_it_and_is_floored_at_zero():
    """The destination 10 m ahead on x, the optical axis on y: walking 1 m on x earns 60 toward the
    destination and 0 along the optics; walking 1 m away earns -60, floored to 0."""
    lights = np.array([[[10.0, 0.0, 0.15, 1.0, 0.0]]])
    to = run([T.Propulsion(destination=True)], episode(lights=lights), [one_sensor([0, 0, 0], [0, 1, 0], [1, 0, 0])])
    optical = run([T.Propulsion()], episode(lights=lights), [one_sensor([0, 0, 0], [0, 1, 0], [1, 0, 0])])
    away = run([T.Propulsion(destination=True)], episode(lights=lights), [one_sensor([0, 0, 0], [0, 1, 0], [-1, 0, 0])])
    assert to.V[0, 0, 0] == pytest.approx(60.0, rel=1e-12) and optical.V[0, 0, 0] == 0.0
    assert away.V[0, 0, 0] == 0.0
    # no positive light: the optical axis is kept
    dark = run([T.Propulsion(destination=True)], episode(lights=-lights), [one_sensor([0, 0, 0], [1, 0, 0], [1, 0, 0])])
    assert dark.V[0, 0, 0] == pytest.approx(60.0, rel=1e-12)


def test_facing_sums_the_light_over_periods_and_sensors():
    reading = np.array([[0.5, 1, 0], [0.25, 1, 0]], float).reshape(1, 1, 2, 3)
    pos = np.zeros((1, 1, 2, 3))
    tally = run([T.Facing()], episode(n_sens=2, steps=2), [(pos, pos, pos, reading)] * 2)
    assert tally.L[0, 0, 0] == 1.5


@pytest.mark.parametrize("axis, br, want", [
    ((1, 0, 0), -1.0, -1.0),   # facing a negative light: as eq. (12) has it
    ((-1, 0, 0), -1.0, 1.0),   # facing straight away from it: +1 (eq. (12)'s S_L gives 0)
    ((0, 1, 0), -1.0, 0.0),    # side on
    ((-1, 0, 0), 1.0, -1.0),   # turned away from a destination costs as much
    ((0.6, 0.8, 0), 1.0, 0.6),  # 53 deg off a destination: its cosine
])
def test_cosine_facing_is_the_cosine_over_the_full_circle_times_br(axis, br, want):
    lights = np.array([[[10.0, 0.0, 0.0, br, 0.0]]])  # 10 m along +x from the sensor at the origin
    p = np.zeros((1, 1, 1, 3))
    a = np.asarray(axis, float).reshape(1, 1, 1, 3)
    reading = np.array([0.0, 1.0, 0.0]).reshape(1, 1, 1, 3)  # what the sensor read is not used
    tally = run([T.Facing(cosine=True)], episode(lights=lights), [(p, a, p, reading)])
    assert tally.L[0, 0, 0] == pytest.approx(want, abs=1e-12)


def test_cosine_facing_pays_flight_and_sensed_facing_does_not():
    """A real episode of pattern D (a negative light ahead): the same genomes' L under the two
    readings. The full-circle cosine is never below eq. (12)'s S_L for a negative light (behind, S_L
    is 0 and the cosine positive) and never above it for a positive one (pattern C)."""
    from animata.control.controller import layout_for
    from animata.evaluate.episode import Simulator
    from animata.world.load import load_world
    got = {}
    for facing in ("sensed", "cosine"):
        cfg = config.build("quick", overrides={"run": {"scenario": "ground", "workers": 1},
                                               "fitness": {"facing": facing}})
        w = load_world(cfg)
        g = np.random.default_rng(5).uniform(-1, 1, (6, layout_for(w, cfg).n_genes))
        got[facing] = Simulator(w, cfg, len(g) * 2, nthread=1).run(g, [2, 3], 240)  # C, D
    s, c = got["sensed"], got["cosine"]
    assert np.array_equal(s.V, c.V)  # the same motion: only L differs
    assert (c.L[:, 1] >= s.L[:, 1] - 1e-9).all() and (c.L[:, 0] <= s.L[:, 0] + 1e-9).all()
    assert (c.L[:, 1] > s.L[:, 1] + 1e-6).any()  # some of them turn far enough for it to differ


def test_arrival_half_way_scales_by_one_plus_half_the_weight():
    """The creature's centre of mass from 2 m to 1 m of the destination: a = 0.5 when time is up;
    after periods at 1.5 m and 1 m, the mean of a is (0.25 + 0.5) / 2."""
    lights = np.array([[[0.0, 0.0, 0.15, 1.0, 0.0]]])
    where = iter([2.0, 1.5, 1.0, 1.0])  # the start, after each of two periods, at the end

    def distance(goal, sims):
        assert np.array_equal(goal, lights[sims, 0, :3])  # the brightest positive light
        return np.full((1, 1), next(where))
    period = one_sensor([0, 0, 0], [1, 0, 0], [0, 0, 0])
    ep = episode(steps=2, lights=lights, distance=distance)
    terms = [T.Propulsion(), T.Facing(), T.Arrival(3.0, mean=True)]
    assert run(terms, ep, [period] * 2).scale[0, 0, 0] == pytest.approx(1 + 3 * 0.375, rel=1e-12)
    where = iter([2.0, 1.0])  # the start, the end
    end = run([T.Arrival(3.0, mean=False)], episode(steps=2, lights=lights, distance=distance), [period] * 2)
    assert end.scale[0, 0, 0] == pytest.approx(2.5, rel=1e-12)


def test_crowding_of_two_creatures_at_a_known_distance():
    """Two creatures' bodies 0.1 m apart in one of two periods and 5 m apart in the other; at 0.2
    body lengths of 1 m both are crowded half the episode: weight 1 takes half of V L's magnitude,
    from a positive and from a negative product alike."""
    near = np.array([[[[0, 0, 0.1]], [[0.1, 0, 0.1]]]], float)  # (1 sim, 2 creatures, 1 body, 3)
    far = np.array([[[[0, 0, 0.1]], [[5.0, 0, 0.1]]]], float)
    frames = iter([near, far])
    ep = episode(n_cre=2, steps=2, bodies=lambda sims: next(frames))
    pos0 = np.zeros((1, 2, 1, 3))
    axis = np.broadcast_to([1.0, 0, 0], (1, 2, 1, 3))
    pos1 = pos0.copy()
    pos1[0, 0, 0, 0], pos1[0, 1, 0, 0] = 1.0, -1.0  # creature 0 forward 1 m, creature 1 back 1 m
    reading = np.zeros((1, 2, 1, 3))
    reading[..., 0] = 0.5
    terms = [T.Propulsion(), T.Facing(), T.Crowding(1.0, 0.2), T.Reduction()]
    tally = run(terms, ep, [(pos0, axis, pos1, reading), (pos0, axis, pos0, reading)])
    assert tally.V[0, 0].tolist() == [60.0, -60.0] and tally.L[0, 0].tolist() == [1.0, 1.0]
    assert tally.scale[0, 0].tolist() == [0.5, 1.5]  # 60 -> 30, -60 -> -90: each loses 30
    assert tally.fitness[0] == pytest.approx(30.0 - 90.0, rel=1e-12)


def test_the_reduction_over_creatures_and_patterns():
    """Eq. (13): products summed over creatures and patterns, or n_creatures times the weakest
    creature's in each pattern."""
    V = np.array([[[2.0, 5.0], [1.0, -1.0]]])  # (1 individual, 2 patterns, 2 creatures)
    L = np.array([[[1.0, 1.0], [3.0, 2.0]]])
    for how, want in (("sum", 2 + 5 + 3 - 2), ("weakest", 2 * 2 + 2 * -2)):
        tally = T.Tally(V=V, L=L)
        T.Reduction(how).finish(episode(n_pat=2, n_cre=2), tally)
        assert tally.fitness[0] == want


def test_the_terms_give_the_vectorised_functions_bit_for_bit_whether_or_not_the_batch_is_split():
    """Random trajectories of 3 individuals x 2 patterns x 2 creatures x 2 sensors over 7 periods:
    the terms, stepped as one part or as two (as the simulator's overlap does), against the sums
    written out with animata.fitness's functions."""
    rng = np.random.default_rng(5)
    n_ind, n_pat, n_cre, n_sens, steps = 3, 2, 2, 2, 7
    nsim = n_ind * n_pat
    pos = rng.normal(size=(steps + 1, nsim, n_cre, n_sens, 3))
    axes = rng.normal(size=(steps, nsim, n_cre, n_sens, 3))
    axes /= np.linalg.norm(axes, axis=-1, keepdims=True)
    s_l = rng.uniform(-1, 1, size=(steps, nsim, n_cre, n_sens))
    bodies = rng.uniform(0, 0.6, size=(steps, nsim, n_cre, 3, 3))
    dist = rng.uniform(0.1, 3.0, size=(steps + 2, nsim, n_cre))
    lights = np.tile(np.array([[[1.0, 2.0, 0.1, 1.0, 0.0]]]), (nsim, 1, 1))
    fit = config.FitnessSection(propulsion_window=3 * DT, propulsion_axis="destination", arrival_weight=2.0,
                                arrival_measure="mean", crowding_weight=0.7, crowding_distance=0.3,
                                creatures="weakest")
    # by hand, with the functions
    goal = fitness.destinations(lights)
    V, L, crowd, a_sum = (np.zeros((nsim, n_cre)) for _ in range(4))
    for t in range(steps):
        if t % 3 == 0:
            p0, a0 = pos[t], fitness.toward(pos[t], goal, axes[t])
        if (t + 1) % 3 == 0 or t + 1 == steps:
            V += fitness.propulsive_velocity(p0, pos[t + 1], a0, DT)
        L += fitness.light_term(s_l[t])
        crowd += fitness.crowded(bodies[t], 0.3)
        a_sum += fitness.arrival(dist[0], dist[t + 1])
    shape = (n_ind, n_pat, n_cre)
    V, L = np.maximum(V.reshape(shape), 0.0), L.reshape(shape)
    scale = (1 + 2.0 * a_sum / steps).reshape(shape)
    scale = scale * fitness.crowding_factor((crowd / steps).reshape(shape), 0.7, V * L)
    want = fitness.fitness(V, L, scale, "weakest")

    for cuts in ([slice(0, nsim)], [slice(0, 2), slice(2, nsim)]):
        clock = {"t": 0}

        def distance(g, sims):
            return dist[clock["t"]][sims]

        ep = T.Episode(n_ind, n_pat, n_cre, n_sens, steps, DT, lights, distance,
                       lambda sims: bodies[clock["t"] - 1][sims], 1.0)
        terms = T.build(fit, n_cre, DT)
        assert [type(x).__name__ for x in terms] == ["Propulsion", "Facing", "Arrival", "Crowding", "Reduction"]
        T.reset(terms, ep)
        for t in range(steps):
            clock["t"] = t + 1  # what the terms read after period t's physics
            for s in cuts:
                reading = np.stack([s_l[t][s], np.ones_like(s_l[t][s]), np.zeros_like(s_l[t][s])], axis=-1)
                T.accumulate(terms, ep, T.Step(t, s, pos[t][s], axes[t][s], pos[t + 1][s], reading))
        clock["t"] = steps + 1  # unused by the mean measure
        got = T.finish(terms, ep)
        assert np.array_equal(got.V, V) and np.array_equal(got.L, L)
        assert np.array_equal(got.scale, scale) and np.array_equal(got.fitness, want)


def test_the_defaults_build_eq_11_to_13_only():
    names = lambda terms: [type(x).__name__ for x in terms]  # noqa: E731
    fit = config.Config().fitness
    assert names(T.build(fit, 4, DT)) == ["Propulsion", "Facing", "Reduction"]
    prop = T.build(fit, 1, DT)[0]
    assert (prop.window, prop.horizontal, prop.destination) == (1, False, False)
    crowd = config.FitnessSection(crowding_weight=1.0)
    assert "Crowding" not in names(T.build(crowd, 1, DT))  # one creature is never crowded
    assert "Crowding" in names(T.build(crowd, 2, DT))
    assert T.build(config.FitnessSection(propulsion_window=0.5), 1, DT)[0].window == 30


def test_the_simulator_holds_no_fitness_branch():
    """Simulator.run steps the world and calls the terms: no fitness option is read there."""
    import inspect

    from animata.evaluate.episode import Simulator
    src = inspect.getsource(Simulator.run)
    for word in ("window", "to_goal", "arrival", "crowd", "swarm", "propulsion", "horizontal", "cfg.fitness."):
        assert word not in src.replace("self.cfg.fitness, n_cre", ""), word
