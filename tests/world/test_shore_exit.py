"""The measurement behind docs/results.md, "why water -> land fails": a push the size of a swim's
thrust cannot beach the salamander, a push of about 10 N can (examples/shore_push.py)."""
import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _push_module():
    spec = importlib.util.spec_from_file_location("shore_push", ROOT / "examples" / "shore_push.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_near_start_is_afloat_under_water_0_7_m_off_the_waterline():
    from animata.world import scenario as scenario_mod
    sc = scenario_mod.load(str(ROOT / "examples" / "scenarios" / "shore-b-near.toml"))
    (b,) = sc.patterns
    assert b.name == "B" and sc.has_water and b.start_z < sc.water_surface
    waterline_x = (0.5 - sc.water_surface) / 0.36397  # the ramp falls tan(20 deg) from (0, 0.5)
    assert 0.6 < b.start[0] - waterline_x < 0.8
    assert sc.config["cpg"]["medium_synapses"] is True


@pytest.mark.parametrize("force,out", [(0.5, False), (10.0, True)])
def test_a_swim_sized_push_leaves_it_in_the_water_and_ten_newtons_beach_it(force, out):
    push = _push_module().push
    head_x, head_z, above, _ = push(force, 12.0, 1000.0)
    assert head_x < 1.0  # it moved toward the beach either way
    if out:
        assert above >= 5 and head_z > 0.43 and head_x < 0.3  # a third of it out, head at the waterline
    else:
        assert above == 0 and head_z < 0.4 and head_x > 0.4  # stopped under water on the ramp


def test_the_open_water_glide_at_0_2_n_is_as_slow_as_the_evolved_swimmers():
    _, _, _, glide = _push_module().push(0.2, 6.0, 1000.0, start_x=6.0)
    assert 0.05 < glide < 0.15  # m/s; the evolved swimmers cover 0.05-0.14 m/s


# The gentler beach (docs/results.md, "Can it climb the beach?"): its geometry, the dry ramps, and
# why the creature there is denser than the water.

SC = ROOT / "examples" / "scenarios"


def _world(name: str, water_density: float | None = None):
    import dataclasses

    from animata import config
    from animata.world import scenario as scenario_mod
    from animata.world.load import load_world
    path = str(SC / name)
    cfg = config.build("quick", overrides={"run": {"scenario": path}, "episode": {"physics": "fast"}},
                       scenario_defaults=scenario_mod.load(path).config)
    world = load_world(cfg)
    if water_density is not None:
        world.scenario = dataclasses.replace(world.scenario, water_density=water_density)
    return cfg, world


def _ground_z(world, x: float, y: float = 2.0) -> float:
    """Height of the terrain under (x, y), by the side view's ray cast (y off the creature)."""
    import numpy as np

    from animata.analysis.figures import ground_profile
    return float(ground_profile(world.model, np.array([x]), y)[0])


@pytest.mark.parametrize("name,deg", [("ramp-dry-10.toml", 10.0), ("shore10.toml", 10.0),
                                      ("shore10-b-near.toml", 10.0), ("ramp-dry-20.toml", 20.0)])
def test_the_beaches_fall_at_their_angle_from_the_land_to_the_sea_bed(name, deg):
    import math
    _, world = _world(name)
    slope = math.tan(math.radians(deg))
    assert _ground_z(world, -0.5) == pytest.approx(0.5, abs=1e-6)  # the land
    for x in (0.2, 0.8, 1.3):
        assert _ground_z(world, x) == pytest.approx(0.5 - slope * x, abs=1e-4)
    assert _ground_z(world, 0.5 / slope + 0.3) == pytest.approx(0.0, abs=1e-6)  # the sea bed


def test_the_dry_ramps_have_no_water_and_the_same_start_and_light():
    from animata.world import scenario as scenario_mod
    a, b = (scenario_mod.load(str(SC / n)) for n in ("ramp-dry-20.toml", "ramp-dry-10.toml"))
    assert not a.has_water and not b.has_water
    (pa,), (pb,) = a.patterns, b.patterns
    assert pa.start == pb.start and pa.lights == pb.lights and pa.yaw_deg == pb.yaw_deg == 180.0


def test_the_shallows_start_is_on_the_sea_bed_0_7_m_off_the_waterline_and_reads_land():
    import math
    cfg, world = _world("shore10-b-near.toml")
    sc = world.scenario
    (b,) = sc.patterns
    waterline_x = (0.5 - sc.water_surface) / math.tan(math.radians(10.0))
    assert 0.6 < b.start[0] - waterline_x < 0.8
    depth = sc.water_surface - _ground_z(world, b.start[0])
    assert 0.10 < depth < 0.14  # 12 cm of water at the start
    # S_P = 1 only 10 cm or more under the surface (981 Pa of gauge pressure)
    assert cfg.sensors.pressure_threshold == pytest.approx(1000.0 * 9.81 * 0.1)
    assert sc.water_density == 900.0


def _bed_force(water_density: float, seconds: float = 3.0) -> tuple[float, float]:
    """(normal force of the sea bed on a passive creature at the shallows start, its weight), N."""
    import mujoco
    import numpy as np

    from animata.world.fluids import apply_forces, fluids
    _, world = _world("shore10-b-near.toml", water_density)
    water, air = fluids(world)
    m, d = world.model, mujoco.MjData(world.model)
    d.qpos[:] = world.initial_qpos(0)
    mujoco.mj_forward(m, d)
    mine = set(int(g) for g in world.creature_geoms[0])
    xfrc = np.zeros((1, m.nbody, 6))
    f6 = np.zeros(6)
    total = []
    steps = int(round(seconds / world.dt))
    for k in range(steps):
        xfrc[:] = 0.0
        apply_forces(water, air, xfrc, d.geom_xpos[None], d.geom_xmat[None], d.xpos[None], d.cvel[None],
                     d.subtree_com[None], d.xipos[None])
        d.xfrc_applied[:] = xfrc[0]
        mujoco.mj_step(m, d, nstep=world.substeps)
        if k >= steps - int(round(1.0 / world.dt)):  # the last second, at rest
            n = 0.0
            for i in range(d.ncon):
                c = d.contact[i]
                if (int(c.geom1) in mine) != (int(c.geom2) in mine):  # creature against terrain
                    mujoco.mj_contactForce(m, d, i, f6)
                    n += f6[0]
            total.append(n)
    weight = float(sum(m.body_mass[b] for b in world.creature_bodies[0])) * 9.81
    return float(np.mean(total)), weight


def test_a_creature_denser_than_the_water_presses_on_the_sea_bed_a_neutral_one_does_not():
    import math
    dense, weight = _bed_force(900.0)
    neutral, _ = _bed_force(1000.0)
    # 11 % denser: its weight less the buoyancy, on a 10-degree bed, is about 0.1 of its weight
    expected = (1.0 - 900.0 / 1000.0) * weight * math.cos(math.radians(10.0))
    assert dense == pytest.approx(expected, rel=0.3)
    assert neutral < 0.25 * expected  # afloat: next to nothing for the feet to push against


def test_out_of_water_counts_bodies_above_the_surface():
    import numpy as np

    from animata.analysis.gait import out_of_water
    z = np.full((10, 3), 0.3)
    z[4:, 0] = 0.5           # the head out from frame 4
    z[6:, 1] = 0.5
    z[8:, 2] = 0.5           # every body out from frame 8
    z[9, 2] = 0.3            # and the tail back in at the end
    r = out_of_water(z, 0.4, fps=2.0)
    assert r == {"bodies_above_surface_final": 2, "n_bodies": 3, "head_above_surface_fraction": 0.6,
                 "all_out_at_s": 4.0}
    assert out_of_water(np.full((5, 3), 0.3), 0.4, 2.0)["all_out_at_s"] is None


def test_the_side_view_reads_the_beach_under_the_water_and_the_creature():
    import math

    import numpy as np

    from animata.analysis.figures import ground_profile
    _, world = _world("shore10.toml")
    xs = np.array([-0.5, 0.3, 1.0, 2.0, 3.5])
    want = np.array([0.5, *(0.5 - math.tan(math.radians(10.0)) * xs[1:4]), 0.0])
    # through the drawn water surface (z = 0.4, no contacts), and at y = 0 through pattern A's creature
    for y in (2.0, 0.0):
        assert np.allclose(ground_profile(world.model, xs, y), want, atol=1e-4)
