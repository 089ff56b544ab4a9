"""The reactive (added-mass) water, animata.world.reactive, against independent references:
the analytic added mass of a cylinder and the drag balance of a towed body, MuJoCo's own ellipsoid
fluid model, the stability of a light body and of the salamander, and the resistive model kept
bit for bit (a reference made on the commit before the reactive forces)."""

import json
import sys
from pathlib import Path

import mujoco
import mujoco.batch
import numpy as np
import pytest

from animata.world.water import Water

RHO = 1000.0
DT = 1.0 / 240.0
VIEWS = ("geom_xpos", "geom_xmat", "xpos", "cvel", "subtree_com")
REFERENCE = Path(__file__).resolve().parents[1] / "data" / "water_resistive_reference.json"


def _model(geom: str, density: float = 0.0, body: str = "") -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(
        f'<mujoco><option timestep="{DT}" gravity="0 0 0" integrator="implicitfast" density="{density}" '
        f'viscosity="0"/><worldbody><body pos="0 0 -1" {body}><freejoint/>{geom}</body></worldbody></mujoco>')


class Run:
    """One body in a batch of one, forces once per control period (1/60 s), as the evaluator."""

    def __init__(self, model, water, qvel=None):
        self.b = mujoco.batch.Batch(model, 1, 1)
        self.v = {k: self.b.bind(k) for k in VIEWS}
        self.xfrc, self.qvel = self.b.bind("xfrc_applied"), self.b.bind("qvel")
        if qvel is not None:
            self.qvel[:] = qvel
        self.water = water
        self.b.forward(stage=mujoco.mjtStage.mjSTAGE_VEL)
        if water is not None:
            water.reset()

    def period(self, push=None):
        self.xfrc[:] = 0.0 if self.water is None else self.water.forces(**self.v)
        if push is not None:
            self.xfrc[0, 1, :3] += push
        self.b.step(nstep=4, stage=mujoco.mjtStage.mjSTAGE_VEL)

    @property
    def warned(self) -> bool:
        return bool(np.asarray(self.b.warning)[..., 1].any())


R, H = 0.02, 0.2  # a cylinder of radius 2 cm, 40 cm long, lying along x
CYL = f'<geom type="cylinder" size="{R} {H}" euler="0 90 0" density="1000"/>'


def test_cylinder_pushed_sideways_accelerates_as_its_mass_plus_its_added_mass():
    m = _model(CYL)
    mass, ma = float(m.body_mass[1]), RHO * np.pi * R * R * 2 * H
    acc = {}
    for reactive in (False, True):
        w = Water(m, 0.0, drag_normal=0.0, drag_tangent=0.0, linear_speed=0.0, reactive=reactive)
        run, F = Run(m, w), 0.5
        v = []
        for _ in range(60):
            run.period(np.array([0.0, F, 0.0]))
            v.append(run.qvel[0, 1])
        acc[reactive] = (v[59] - v[29]) / 0.5  # after the first period (no history yet)
        assert not run.warned
    assert acc[True] == pytest.approx(F / (mass + ma), rel=1e-5)  # F = (m + m_a) a, m_a = rho pi r^2 l (float32)
    assert acc[False] == pytest.approx(F / mass, rel=1e-9)  # resistive water has no added mass


def test_cylinder_pushed_along_its_axis_has_no_added_mass():
    m = _model(CYL)
    w = Water(m, 0.0, drag_normal=0.0, drag_tangent=0.0, linear_speed=0.0, reactive=True)
    run = Run(m, w)
    v = []
    for _ in range(60):
        run.period(np.array([0.5, 0.0, 0.0]))
        v.append(run.qvel[0, 0])
    assert (v[59] - v[29]) / 0.5 == pytest.approx(0.5 / m.body_mass[1], rel=1e-5)  # slender: none along


def test_towed_cylinder_reaches_the_drag_balance_on_the_added_mass_time_scale():
    m = _model(CYL)
    mass, ma = float(m.body_mass[1]), RHO * np.pi * R * R * 2 * H
    k = 0.5 * RHO * 1.0 * (2 * R * 2 * H)  # 1/2 rho Cn A
    F = 0.4
    vt = np.sqrt(F / k)  # drag balance with v_lin = 0
    w = Water(m, 0.0, drag_normal=1.0, drag_tangent=0.0, linear_speed=0.0, reactive=True)
    run = Run(m, w)
    v = []
    for _ in range(600):
        run.period(np.array([0.0, F, 0.0]))
        v.append(run.qvel[0, 1])
    assert v[-1] == pytest.approx(vt, rel=1e-3)
    # (m + m_a) dv/dt = F - k v^2: v = vt tanh(t k vt / (m + m_a)); with m alone it would be twice as fast
    t = np.arange(1, 601) / 60.0
    exact = vt * np.tanh(t * k * vt / (mass + ma))
    early = slice(5, 30)
    assert np.max(np.abs(np.array(v)[early] - exact[early])) < 0.03 * vt
    assert not run.warned


def _kappa(r):
    """MuJoCo's (Tuckerman's) kappa_i of an ellipsoid of semi-axes r (docs: computation/fluid.rst)."""
    s = np.linspace(-40.0, 40.0, 400001)  # lambda = exp(s): the integrand's long tail, resolved
    lam = np.exp(s)
    out = []
    for i in range(3):
        j, k = (i + 1) % 3, (i + 2) % 3
        f = r[0] * r[1] * r[2] / np.sqrt((r[i] ** 2 + lam) ** 3 * (r[j] ** 2 + lam) * (r[k] ** 2 + lam))
        out.append(np.trapezoid(f * lam, s))
    return np.array(out)


A, B = 0.2, 0.02  # a slender ellipsoid (aspect 10) along x
ELL = f'<geom type="ellipsoid" size="{A} {B} {B}" density="1000"'


def test_sideways_glide_decays_as_under_mujocos_ellipsoid_model_with_its_added_mass():
    """MuJoCo's ellipsoid model (blunt drag 0.5 = our Cn / 2 broadside, no lift) leaves out the
    acceleration term of the added mass, so its body carries m + m_A,y (Tuckerman) as inertia."""
    V = 4.0 / 3.0 * np.pi * A * B * B
    kap = _kappa(np.array([A, B, B]))
    mA = RHO * V * kap / (2.0 - kap)
    mj = _model(f'{ELL} mass="{RHO * V + mA[1]}" fluidshape="ellipsoid" fluidcoef="0.5 0 0 0 0"/>', density=RHO)
    ours = _model(f'{ELL}/>')
    w = Water(ours, 0.0, drag_normal=1.0, drag_tangent=0.0, linear_speed=0.0, reactive=True, slices=8)
    q0 = np.array([0.0, 1.0, 0.0, 0.0, 0.0, 0.0])
    a, b = Run(ours, w, q0), Run(mj, None, q0)
    va, vb = [], []
    for _ in range(120):
        a.period()
        b.period()
        va.append(a.qvel[0, 1])
        vb.append(b.qvel[0, 1])
    va, vb = np.array(va), np.array(vb)
    assert vb[-1] < 0.3  # the glide really decays
    # strip theory (rho pi b^2 per length, rho V in all) against Tuckerman's 3-D m_A,y = 0.96 rho V, and
    # our first period without history: measured within 0.035 m/s (in the first period), 1 % at 2 s
    assert np.max(np.abs(va - vb)) < 0.04
    assert va[-1] == pytest.approx(vb[-1], rel=0.03)
    assert not a.warned and not b.warned


def test_munk_moment_equals_mujocos_ellipsoid_model():
    """A slender body gliding at 30 degrees incidence, not turning: the couple (m_A v) x v turns it
    broadside. Ours (lateral added mass only) against MuJoCo's (Tuckerman's m_A,x and m_A,y)."""
    V = 4.0 / 3.0 * np.pi * A * B * B
    kap = _kappa(np.array([A, B, B]))
    mA = RHO * V * kap / (2.0 - kap)
    q = np.array([np.cos(np.pi / 6), np.sin(np.pi / 6), 0.0, 0.0, 0.0, 0.0])
    mj = _model(f'{ELL} fluidshape="ellipsoid" fluidcoef="0 0 0 0 0"/>', density=RHO)
    d = mujoco.MjData(mj)
    d.qvel[:] = q
    mujoco.mj_forward(mj, d)
    tz_mj = d.qfrc_fluid[5]  # free joint: the torque about the body's z (here the world's)
    assert tz_mj == pytest.approx((mA[0] - mA[1]) * q[0] * q[1], rel=1e-6)  # (m_A v) x v, as documented
    ours = _model(f'{ELL}/>')
    w = Water(ours, 0.0, drag_normal=0.0, drag_tangent=0.0, linear_speed=0.0, reactive=True, slices=8)
    d = mujoco.MjData(ours)
    d.qvel[:] = q
    mujoco.mj_forward(ours, d)
    tz = w.forces(*(np.asarray(getattr(d, k))[None] for k in VIEWS))[0, 1, 5]
    assert tz < 0 and tz_mj < 0  # nose turned away from the flow: broadside
    # measured ratio 1.064: strip theory's lateral added mass rho V against Tuckerman's m_A,y - m_A,x = 0.94 rho V
    assert tz == pytest.approx(tz_mj, rel=0.08)


def test_a_neutral_body_released_at_rest_gets_no_reactive_push():
    """At a start the other forces are taken to be the water's own and the weight: a neutrally
    buoyant cylinder at rest feels its buoyancy alone (the relaxation adds nothing)."""
    m = mujoco.MjModel.from_xml_string(
        f'<mujoco><option timestep="{DT}" gravity="0 0 -9.81" density="0"/><worldbody>'
        f'<body pos="0 0 -1"><freejoint/>{CYL}</body></worldbody></mujoco>')
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    views = [np.asarray(getattr(d, k))[None] for k in VIEWS]
    got = Water(m, 0.0, reactive=True).forces(*views)[0, 1]
    ref = Water(m, 0.0).forces(*views)[0, 1]
    assert got[2] == pytest.approx(m.body_mass[1] * 9.81, rel=1e-6)
    np.testing.assert_allclose(got, ref, atol=1e-5)


def test_a_body_lighter_than_its_added_mass_stays_stable_under_random_pushes():
    """Added mass 3x the body's (a cylinder of density 333 without gravity): an explicit -m_a a from
    the last period would ring and grow (gain -3 per period); the relaxation settles."""
    m = _model(CYL.replace('density="1000"', 'density="333"'))
    w = Water(m, 0.0, reactive=True)
    run = Run(m, w)
    rng = np.random.default_rng(0)
    peak = 0.0
    for k in range(20 * 60):
        if k % 15 == 0:
            push = rng.uniform(-1.0, 1.0, 3)
        run.period(push)
        peak = max(peak, float(np.abs(run.qvel).max()))
    assert not run.warned and np.isfinite(run.qvel).all()
    assert peak < 3.0  # measured under 1 m/s; a ringing added mass runs away


@pytest.mark.parametrize("physics", ["standard", "fast"])
def test_salamander_in_reactive_water_is_stable_under_random_square_wave_drive(physics):
    from animata import config
    from animata.world.fluids import fluids
    from animata.world.load import load_world
    cfg = config.build("quick", overrides={"run": {"scenario": "water", "workers": 1},
                                            "episode": {"physics": physics}})
    world = load_world(cfg)
    world.scenario.water_model = "reactive"
    water, _ = fluids(world)
    assert water.reactive is not None
    m = world.model
    b = mujoco.batch.Batch(m, 1, 1)
    v = {k: b.bind(k) for k in VIEWS + ("xipos",)}
    ctrl, xfrc, qvel, qpos = b.bind("ctrl"), b.bind("xfrc_applied"), b.bind("qvel"), b.bind("qpos")
    qpos[:] = world.initial_qpos(0)
    b.forward(stage=mujoco.mjtStage.mjSTAGE_VEL)
    water.reset()
    rng = np.random.default_rng(1)
    peak = 0.0
    for k in range(int(round(20.0 / world.dt))):
        if k % 15 == 0:
            ctrl[:] = rng.choice([-1.0, 1.0], size=(1, m.nu))
        xfrc[:] = water.forces(**v)
        b.step(nstep=world.substeps, stage=mujoco.mjtStage.mjSTAGE_VEL)
        peak = max(peak, float(np.abs(qvel).max()))
    assert not np.asarray(b.warning)[..., 1].any()
    assert np.isfinite(qvel).all() and peak < 100.0  # the ground's bound (test_physics_stability.py)


def test_the_salamanders_trailing_edge_is_its_tail_tip():
    from animata import config
    from animata.world.fluids import fluids
    from animata.world.load import load_world
    cfg = config.build("quick", overrides={"run": {"scenario": "water", "workers": 1}})
    world = load_world(cfg)
    world.scenario.water_model = "reactive"
    water, _ = fluids(world)
    (e,) = water.reactive.t_elem
    g = int(water.e_geom[e])
    assert mujoco.mj_id2name(world.model, mujoco.mjtObj.mjOBJ_GEOM, g) == "c0/g_tail4"
    d = mujoco.MjData(world.model)
    d.qpos[:] = world.initial_qpos(2)  # heading +x: the tip is the body's rearmost point
    mujoco.mj_kinematics(world.model, d)
    E0 = d.geom_xmat[g].reshape(3, 3)[:, water.e_axis[e]]
    tip = d.geom_xpos[g] + E0 * (water.e_off[e] + water.reactive.t_lever[e == water.reactive.t_elem][0])
    assert tip[0] == pytest.approx(d.geom_xpos[world.creature_geoms[0]][:, 0].min() - 0.048, abs=1e-9)


def test_a_heaving_tail_tip_pushes_the_body_towards_its_head():
    """Lighthill's trailing edge: a tip moving sideways sheds momentum, thrust 1/2 m w^2 towards
    the body, whatever the sign of w."""
    m = _model(CYL)
    w = Water(m, 0.0, drag_normal=0.0, drag_tangent=0.0, linear_speed=0.0, reactive=True,
              trailing_edges=[(0, -1)])  # the cylinder's -x end (its axis: geom z = world x)
    d = mujoco.MjData(m)
    for wy in (0.5, -0.5):
        d.qvel[:] = [0.0, wy, 0.0, 0.0, 0.0, 0.0]
        mujoco.mj_forward(m, d)
        w.reset()
        F = w.forces(*(np.asarray(getattr(d, k))[None] for k in VIEWS))[0, 1]
        m_tip = RHO * np.pi * R * R  # the section's added mass per unit length
        assert F[0] == pytest.approx(0.5 * m_tip * wy * wy, rel=1e-6)  # towards +x, the body (float32)
        assert F[1] == pytest.approx(0.0, abs=1e-7)  # u = 0: no lateral term


def test_reactive_water_swims_a_prescribed_wave_faster_than_resistive():
    from animata.world.swim_sweep import sweep
    rows = sweep(amplitudes=(0.4,), wavelengths=(1.0,), seconds=4.0)
    speed = {r["model"]: r["speed_bl_s"] for r in rows}
    assert all(r["warnings"] == 0 and r["finite"] for r in rows)
    assert speed["resistive"] > 0.1
    assert speed["reactive"] > 1.1 * speed["resistive"]


# -- the scenario chooses the model -----------------------------------------------------------
def _scenario(extra: dict):
    from animata.world.scenario import parse
    data = {"name": "t", "world": {"water_surface": 1.0},
            "patterns": [{"lights": [{"pos": [1.0, 0.0, 0.5]}]}]}
    data.update(extra)
    return parse(data, "t.toml")


def test_the_scenario_chooses_the_water_model():
    from animata.errors import UserError
    from animata.world.scenario import load
    assert _scenario({}).water_model == "resistive"  # absent: the model of the runs before it
    assert _scenario({"water": {"model": "reactive"}}).water_model == "reactive"
    assert load("water").water_model == load("shore").water_model == "reactive"
    with pytest.raises(UserError, match="'water.model' must be one of resistive, reactive"):
        _scenario({"water": {"model": "lighthill"}})
    with pytest.raises(UserError, match="unknown scenario key 'water.density'"):
        _scenario({"water": {"density": 1000.0}})
    with pytest.raises(UserError, match="a \\[water\\] table but no water"):
        _scenario({"world": {}, "water": {"model": "reactive"}})


# -- the resistive model, bit for bit ------------------------------------------------------------
def _fitness() -> dict:
    """Fitness of three random genomes in water (both physics settings) and on the shore, 120 control
    periods, as float.hex: what tests/data/water_resistive_reference.json holds for the code before
    the reactive forces (made with `PYTHONPATH=<that tree> python tests/world/test_water_reactive.py`)."""
    from animata import config
    from animata.control.controller import layout_for
    from animata.evaluate.episode import Simulator
    from animata.world.load import load_world
    out = {}
    for scen, phys in (("water", "standard"), ("water", "fast"), ("shore", "standard")):
        cfg = config.build("quick", overrides={"run": {"scenario": scen, "workers": 1}, "episode": {"physics": phys}})
        w = load_world(cfg)
        w.scenario.water_model = "resistive"  # what every scenario had before (absent in the old code)
        g = np.random.default_rng(3).uniform(-1, 1, (3, layout_for(w, cfg).n_genes))
        pats = list(range(len(w.scenario.patterns)))
        r = Simulator(w, cfg, len(g) * len(pats), nthread=1).run(g, pats, 120)
        out[f"{scen}/{phys}"] = [float(x).hex() for x in r.fitness]
    return out


def test_resistive_water_is_the_model_before_the_reactive_forces_bit_for_bit():
    """Bit for bit on the machine that made the reference; another CPU's vector paths in MuJoCo and
    numpy round differently in the last bits (seen: 2e-10 relative on AMD against the reference made on
    another machine), so the reference is held to 1e-9 relative, far below any model change (the
    reactive forces move these figures by 7-45 %)."""
    got, want = _fitness(), json.loads(REFERENCE.read_text())
    assert got.keys() == want.keys()
    for k in want:
        assert [float.fromhex(x) for x in got[k]] == pytest.approx([float.fromhex(x) for x in want[k]], rel=1e-9), k


if __name__ == "__main__":
    json.dump(_fitness(), sys.stdout, indent=1)
