"""A row's controller output must not depend on how many rows are computed together: this is
what makes results independent of population slicing, threads and engines (and replays exact)."""
import numpy as np

from animata.control import ann
from animata.control.cpg import CPG


def test_ann_rows_are_independent_of_batch_size():
    rng = np.random.default_rng(0)
    layers = [rng.normal(size=(300, 8, 79)), rng.normal(size=(300, 72, 9))]
    x = rng.normal(size=(300, 78))
    ref = ann.forward(layers, x, 1.0)
    for r in (1, 2, 3, 7, 64, 299):
        out = ann.forward([np.ascontiguousarray(l[-r:]) for l in layers], np.ascontiguousarray(x[-r:]), 1.0)
        assert np.array_equal(out, ref[-r:]), r


def test_cpg_rows_are_independent_of_batch_size():
    rng = np.random.default_rng(1)
    n = 36
    g, b = rng.uniform(0, 1, (50, n)), rng.uniform(12, 40, (50, n))
    x0 = np.where(np.arange(n) % 2 == 0, 0.1, 0.0)

    def run(rows):
        c = CPG(rows, n, 1.070772, 1.181958, 0.153337, 10, 1 / 60, 4, 0.03)
        c.reset(np.broadcast_to(x0, (rows, n)))
        return np.array([c.step(g[-rows:], b[-rows:]) for _ in range(30)])

    ref = run(50)
    for r in (1, 2, 5, 49):
        assert np.array_equal(run(r), ref[:, -r:]), r


def test_water_forces_of_a_simulation_do_not_depend_on_its_batch():
    """The salamander in water, 48 perturbed states: forces computed together equal, bit for bit,
    the same states computed one by one (a BLAS product summing per body did not)."""
    import mujoco
    from mujoco import batch as mjbatch

    from animata import config
    from animata.world.load import load_world
    from animata.world.water import Water
    world = load_world(config.build("quick", overrides={"run": {"scenario": "water"}}))
    m, n = world.model, 48
    water = Water(m, world.scenario.water_surface, bodies=world.creature_bodies.ravel().tolist())
    rng = np.random.default_rng(3)
    b = mjbatch.Batch(m, n, 1)
    b.bind("qpos")[:] = world.initial_qpos(0)
    b.bind("qpos")[:, 2] += rng.uniform(0.0, 1.5, n)  # some near or across the surface
    b.bind("qvel")[:] = rng.normal(scale=0.5, size=(n, m.nv))
    b.forward(stage=mujoco.mjtStage.mjSTAGE_VEL)
    views = {k: b.bind(k) for k in ("geom_xpos", "geom_xmat", "xpos", "cvel", "subtree_com", "xipos")}
    together = water.forces(**views)
    apart = np.concatenate([water.forces(**{k: v[i:i + 1] for k, v in views.items()}) for i in range(n)])
    assert np.abs(together).max() > 1.0
    assert np.array_equal(together, apart)


def test_reactive_water_forces_of_a_simulation_do_not_depend_on_its_batch():
    """The same with the reactive model, over two calls (its history): all 48 together, halves as
    the evaluator's overlap calls it (rows=), and one by one, all bit for bit the same."""
    import mujoco
    from mujoco import batch as mjbatch

    from animata import config
    from animata.world.fluids import fluids
    from animata.world.load import load_world
    world = load_world(config.build("quick", overrides={"run": {"scenario": "water"}}))
    world.scenario.water_model = "reactive"
    m, n = world.model, 48
    rng = np.random.default_rng(4)
    b = mjbatch.Batch(m, n, 1)
    b.bind("qpos")[:] = world.initial_qpos(0)
    b.bind("qpos")[:, 2] += rng.uniform(0.0, 1.5, n)
    qvel = b.bind("qvel")
    states = [rng.normal(scale=0.5, size=(n, m.nv)) for _ in range(2)]
    views = {k: b.bind(k) for k in ("geom_xpos", "geom_xmat", "xpos", "cvel", "subtree_com", "xipos")}
    ways = {"together": [slice(0, n)], "halves": [slice(0, 20), slice(20, n)],
            "apart": [slice(i, i + 1) for i in range(n)]}
    out = {}
    for name, parts in ways.items():
        water, _ = fluids(world)
        water.reset()
        for q in states:
            qvel[:] = q
            b.forward(stage=mujoco.mjtStage.mjSTAGE_VEL)
            got = np.concatenate([water.forces(**{k: v[p] for k, v in views.items()}, rows=p) for p in parts])
        out[name] = got
    assert np.abs(out["together"]).max() > 1.0
    assert np.array_equal(out["together"], out["halves"])
    assert np.array_equal(out["together"], out["apart"])
