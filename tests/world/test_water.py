"""Water: buoyancy, drag and thrust checked against closed-form results.

Every test builds a small model with MjModel.from_xml_string and, where it simulates, steps it
the way the evaluator does: a mujoco.batch.Batch, forces from Water.forces on the bound views
written to xfrc_applied once per control period (1/60 s), then step(nstep=4, stage=VEL).
"""

import mujoco
import mujoco.batch
import numpy as np
import pytest

from animata.world.water import Water

G = 9.81
RHO = 1000.0
DT = 1.0 / 240.0
SUBSTEPS = 4  # physics steps per control period of 1/60 s
VIEWS = ("geom_xpos", "geom_xmat", "xpos", "cvel", "subtree_com")


def _model(body: str, gravity: bool = True) -> mujoco.MjModel:
    g = "0 0 -9.81" if gravity else "0 0 0"
    return mujoco.MjModel.from_xml_string(
        f'<mujoco><option timestep="{DT}" gravity="{g}" integrator="implicitfast" density="0"/>'
        f"<worldbody>{body}</worldbody></mujoco>")


def _free(geoms: str, pos="0 0 -1", euler="0 0 0") -> str:
    return f'<body pos="{pos}" euler="{euler}"><freejoint/>{geoms}</body>'


class Sim:
    """A batch driven like the evaluator drives it: water forces held for a control period."""

    def __init__(self, model, waters, nsim=None, nthread=1, qvel=None, stride=SUBSTEPS):
        self.model = model
        self.waters = waters if isinstance(waters, list) else [waters]
        self.nsim = nsim or len(self.waters)
        self.batch = mujoco.batch.Batch(model, self.nsim, nthread)
        self.views = {k: self.batch.bind(k) for k in VIEWS + ("xipos", "qvel", "qpos")}
        self.ctrl = self.batch.bind("ctrl")
        self.xfrc = self.batch.bind("xfrc_applied")
        if qvel is not None:
            self.batch.bind("qvel")[:] = qvel
        self.stride = stride
        self.batch.forward(stage=mujoco.mjtStage.mjSTAGE_VEL)

    def water_forces(self):
        v = {k: self.views[k] for k in VIEWS}
        if len(self.waters) == 1:
            return self.waters[0].forces(**v)
        return np.concatenate([w.forces(**{k: a[i:i + 1] for k, a in v.items()})
                               for i, w in enumerate(self.waters)])

    def control_period(self):
        for _ in range(SUBSTEPS // self.stride):
            self.xfrc[:] = self.water_forces()
            self.batch.step(nstep=self.stride, stage=mujoco.mjtStage.mjSTAGE_VEL)

    def run(self, seconds, ctrl=None):
        for k in range(int(round(seconds * 60))):
            if ctrl is not None:
                self.ctrl[:] = ctrl(k / 60.0)
            self.control_period()
        assert not np.asarray(self.batch.warning).any()


def _views(model, data):
    return {k: np.asarray(getattr(data, k))[None] for k in VIEWS}


# ---------------------------------------------------------------- hydrostatics

def test_pressure_and_submerged_are_exact_at_known_depths():
    w = Water(_model(_free('<geom type="sphere" size="0.1"/>')), surface_z=0.25)
    z = np.array([-2.0, -0.75, 0.0, 0.2499, 0.25, 0.26, 3.0])
    pts = np.stack([np.full_like(z, 0.3), np.full_like(z, -1.0), z], axis=-1)
    expect = RHO * G * np.clip(0.25 - z, 0.0, None)
    np.testing.assert_allclose(w.pressure(pts), expect, rtol=0, atol=1e-9)
    sub = w.submerged(pts)
    np.testing.assert_array_equal(sub, z < 0.25)
    # the paper's pressure sensor S_P = 1 below the surface, 0 above (threshold 0 Pa)
    np.testing.assert_array_equal((w.pressure(pts) > 0).astype(int), [1, 1, 1, 1, 0, 0, 0])
    dry = Water(w.model, surface_z=None)
    assert not dry.submerged(pts).any() and (dry.pressure(pts) == 0).all()


COMPOSITE = _free(
    '<geom type="capsule" size="0.03 0.08" pos="0.05 0 0" euler="0 90 0"/>'
    '<geom type="sphere" size="0.04" pos="-0.1 0.02 0"/>'
    '<geom type="ellipsoid" size="0.1 0.03 0.02" pos="0.1 0.05 0.01" euler="0 0 30"/>'
    '<geom type="box" size="0.05 0.02 0.03" pos="0 -0.06 0" euler="5 10 0"/>'
    '<geom type="cylinder" size="0.02 0.05" pos="0 0 0.05"/>',
    pos="0.1 0.2 -0.5", euler="10 20 30")


def test_element_volumes_equal_mujoco_mass_over_density():
    m = _model(COMPOSITE)
    w = Water(m, surface_z=0.0)
    assert w.e_vol.sum() * RHO == pytest.approx(m.body_mass[1], rel=1e-12)


def test_neutrally_buoyant_body_hovers_for_10s():
    # density 1000 in water 1000: buoyancy = weight and, the density being uniform, the centre
    # of buoyancy is the centre of mass: no net force, no torque, whatever the geom types
    m = _model(COMPOSITE)
    sim = Sim(m, Water(m, surface_z=0.0))
    z0 = sim.views["xipos"][0, 1, 2]
    quat0 = sim.views["qpos"][0, 3:7].copy()
    sim.run(10.0)
    assert abs(sim.views["xipos"][0, 1, 2] - z0) < 1e-4
    assert abs(abs(np.dot(sim.views["qpos"][0, 3:7], quat0)) - 1.0) < 1e-6


def test_floating_bodies_settle_at_the_analytic_waterline():
    r = 0.05
    # sphere of density rho_b: exact cap volume fraction u^2 (3 - 2u) = rho_b / rho, u = h / 2r
    bodies = {500: _free(f'<geom type="sphere" size="{r}" density="500"/>', pos="0 0 0.02"),
              250: _free(f'<geom type="sphere" size="{r}" density="250"/>', pos="0 0 0.02"),
              "capsule": _free('<geom type="capsule" size="0.03 0.1" density="500" euler="0 90 0"/>',
                               pos="0 0 0.05")}
    for key, xml in bodies.items():
        m = _model(xml)
        w = Water(m, surface_z=0.0)
        sim = Sim(m, w)
        sim.run(8.0)
        z = sim.views["xipos"][0, 1, 2]
        frac = w.submerged_volume(sim.views["geom_xpos"], sim.views["geom_xmat"])[0, 1] / w.e_vol.sum()
        if key == "capsule":  # symmetric about its axis: half submerged with the axis at z = 0
            assert abs(z) < 2e-3 and frac == pytest.approx(0.5, abs=0.01)
            continue
        roots = np.roots([-2.0, 3.0, 0.0, -key / RHO])
        u = float(next(x.real for x in roots if 0 <= x.real <= 1 and abs(x.imag) < 1e-12))
        assert z == pytest.approx(r - 2 * r * u, abs=2e-3)  # submerged height 2 r u
        assert frac == pytest.approx(key / RHO, abs=0.01)


# ---------------------------------------------------------------- drag

def _terminal_velocity(m_body, vol, cd, area, lin):
    # (m - rho V) g = 1/2 rho Cd A (v + v_lin) v  ->  positive root
    c = 2 * (m_body - RHO * vol) * G / (RHO * cd * area)
    return 0.5 * (-lin + np.sqrt(lin * lin + 4 * c))


@pytest.mark.parametrize("shape", ["sphere", "capsule_broadside"])
def test_sinking_body_reaches_analytic_terminal_velocity(shape):
    r, h = 0.05, 0.1
    if shape == "sphere":
        xml, area = f'<geom type="sphere" size="{r}" density="2000"/>', np.pi * r * r
    else:  # horizontal capsule falling across its axis: projected area 2r * 2h + pi r^2
        xml, area = (f'<geom type="capsule" size="{r} {h}" density="2000" euler="0 90 0"/>',
                     4 * r * h + np.pi * r * r)
    m = _model(_free(xml, pos="0 0 -0.5"))
    w = Water(m, surface_z=0.0, drag_normal=1.0, drag_tangent=0.1, linear_speed=0.05)
    sim = Sim(m, w)
    sim.run(4.0)
    vz = -sim.views["qvel"][0, 2]
    vt = _terminal_velocity(m.body_mass[1], w.e_vol.sum(), 1.0, area, 0.05)
    assert vz == pytest.approx(vt, rel=0.02)


def test_drag_is_quadratic_in_speed():
    m = _model(_free('<geom type="capsule" size="0.03 0.1" euler="20 50 0"/>', pos="0 0 -1"),
               gravity=False)
    d = mujoco.MjData(m)
    direction = np.array([0.3, -0.5, 0.8, 0.4, -0.2, 0.6])  # linear and angular velocity

    def force(speed, water):
        d.qvel[:] = speed * direction
        mujoco.mj_forward(m, d)
        return water.forces(**_views(m, d))[0, 1]

    quad = Water(m, surface_z=0.0, linear_speed=0.0)
    f1, f2 = force(1.0, quad), force(2.0, quad)
    np.testing.assert_allclose(f2, 4.0 * f1, rtol=1e-10)
    # with the linear term k (|v| + v_lin) v, the ratio is 2 (2|v| + v_lin) / (|v| + v_lin)
    lin = 0.05
    mixed = Water(m, surface_z=0.0, linear_speed=lin)
    g1, g2 = force(1.0, mixed), force(2.0, mixed)
    k1 = np.linalg.norm(f1[:3])  # |F_quad| at speed 1; element speeds differ, so use bounds
    ratio = np.linalg.norm(g2[:3]) / np.linalg.norm(g1[:3])
    assert 4.0 * (1 - 2 * lin) < ratio < 4.0 and k1 > 0


def test_no_force_in_air_or_without_water():
    m = _model(_free('<geom type="sphere" size="0.05"/>', pos="0 0 0.051"))
    d = mujoco.MjData(m)
    d.qvel[:3] = [1.0, 0.0, -0.5]
    mujoco.mj_forward(m, d)
    assert not Water(m, surface_z=0.0, hold=None).forces(**_views(m, d)).any()
    assert not Water(m, surface_z=None).forces(**_views(m, d)).any()
    # with a hold, the waterline is taken at mid-hold: 0.5 m/s down for 1/120 s reaches
    # 4.2 mm deep, so the sphere whose bottom is 1 mm up already feels the water
    assert Water(m, surface_z=0.0, hold=1 / 60).forces(**_views(m, d))[0, 1, 2] > 0


# ---------------------------------------------------------------- kinematics and batching

CHAIN = ('<body pos="0.1 0.2 -0.5" euler="10 20 30"><freejoint/>'
         '<geom type="capsule" size="0.03 0.08" pos="0.05 0 0" euler="0 90 0"/>'
         '<geom type="sphere" size="0.04" pos="-0.1 0.02 0"/>'
         '<body pos="0.2 0 0"><joint type="hinge" axis="0 0 1"/>'
         '<geom type="ellipsoid" size="0.1 0.03 0.02" pos="0.1 0 0.01"/>'
         '<body pos="0.2 0 0"><joint type="ball"/>'
         '<geom type="box" size="0.05 0.02 0.03" pos="0.05 0 0.02" euler="5 0 0"/>'
         '</body></body></body>')


def test_element_velocity_from_cvel_matches_finite_difference():
    m = _model(CHAIN)
    d = mujoco.MjData(m)
    d.qvel[:] = np.random.default_rng(0).normal(size=m.nv)
    mujoco.mj_forward(m, d)
    w = Water(m, surface_z=0.0)
    p, v = w.element_velocities(**{k: x for k, x in _views(m, d).items() if k != "xpos"})
    eps = 1e-7
    d2 = mujoco.MjData(m)
    d2.qpos[:] = d.qpos
    mujoco.mj_integratePos(m, d2.qpos, d.qvel, eps)
    mujoco.mj_forward(m, d2)
    p2, _ = w.element_velocities(**{k: x for k, x in _views(m, d2).items() if k != "xpos"})
    np.testing.assert_allclose((p2 - p) / eps, v, atol=1e-6)
    # the body centres of mass rebuilt from xpos and geom_xmat are MuJoCo's xipos
    np.testing.assert_allclose(w.xipos_from(d.geom_xmat[None], d.xpos[None])[0],
                               d.xipos[w.b_list], atol=1e-14)


def test_body_wrench_at_xipos_equals_element_forces():
    # the generalized force of xfrc_applied (applied by MuJoCo at xipos) must equal the sum of
    # the element forces applied at the element centres
    m = _model(CHAIN)
    d = mujoco.MjData(m)
    d.qvel[:] = np.random.default_rng(1).normal(size=m.nv)
    mujoco.mj_forward(m, d)
    w = Water(m, surface_z=-0.45)  # partly submerged
    views = _views(m, d)
    xfrc = w.forces(**views)[0]
    p, F, tau = (a[0] for a in w.element_forces(**{k: x for k, x in views.items() if k != "xpos"}))
    q_elem = np.zeros(m.nv)
    for e in range(w.nelem):
        mujoco.mj_applyFT(m, d, F[e].copy(), tau[e].copy(), p[e].copy(), int(w.e_body[e]), q_elem)
    d.xfrc_applied[:] = xfrc
    mujoco.mj_forward(m, d)
    q_body = np.zeros(m.nv)
    for b in range(1, m.nbody):
        mujoco.mj_applyFT(m, d, xfrc[b, :3].copy(), xfrc[b, 3:].copy(), d.xipos[b].copy(), b,
                          q_body)
    np.testing.assert_allclose(q_body, q_elem, atol=1e-10)
    assert np.abs(q_elem).max() > 0.1


def test_forces_vectorised_over_simulations_equal_one_at_a_time():
    m = _model(CHAIN)
    w = Water(m, surface_z=-0.5)
    rng = np.random.default_rng(2)
    batch = mujoco.batch.Batch(m, 5, 2)
    views = {k: batch.bind(k) for k in VIEWS}
    batch.bind("qpos")[:, :3] += rng.normal(scale=0.1, size=(5, 3))
    batch.bind("qvel")[:] = rng.normal(size=(5, m.nv))
    batch.forward(stage=mujoco.mjtStage.mjSTAGE_VEL)
    together = w.forces(**views)
    apart = np.concatenate([w.forces(**{k: a[i:i + 1] for k, a in views.items()})
                            for i in range(5)])
    np.testing.assert_allclose(together, apart, rtol=1e-12, atol=1e-14)
    assert np.abs(together[:, :, :3]).max() > 0.1
    assert np.ptp(together[:, 1, 2]) > 0.01  # the states really differ


# ---------------------------------------------------------------- held forces

def test_held_drag_on_a_light_fast_part_never_reverses_it():
    # a lower-leg-sized capsule (16 g) shot at 4 m/s: explicit quadratic drag held for 1/60 s
    # overshoots (v -> v (1 - a|v|), a = k hold / m: |v| grows once a|v| > 2) and diverges;
    # the cap m|v|/hold stops it without reversing, and per-step updates follow the analytic
    # decay v0 / (1 + k v0 t / m)
    m = _model(_free('<geom type="capsule" size="0.009 0.025" euler="90 0 0"/>'), gravity=False)
    qvel = np.array([4.0, 0, 0, 0, 0, 0])
    explicit = Sim(m, Water(m, 0.0, hold=None, linear_speed=0.0), qvel=qvel)
    explicit.control_period()
    explicit.control_period()
    assert abs(explicit.views["qvel"][0, 0]) > 4.0
    capped = Sim(m, Water(m, 0.0, hold=SUBSTEPS * DT, linear_speed=0.0), qvel=qvel)
    vs = []
    for _ in range(30):
        capped.control_period()
        vs.append(capped.views["qvel"][0, 0])
    assert min(vs) >= -1e-9 and np.all(np.diff(vs) <= 1e-12)
    w1 = Water(m, 0.0, hold=DT, linear_speed=0.0)
    fine = Sim(m, w1, qvel=qvel, stride=1)
    for _ in range(30):
        fine.control_period()
    k, mass, t = w1.e_kn[:, 0].sum(), m.body_mass[1], 0.5
    exact = 4.0 / (1 + k * 4.0 * t / mass)
    assert fine.views["qvel"][0, 0] == pytest.approx(exact, rel=0.15)


# ---------------------------------------------------------------- thrust

def _swimmer(n=5, seg=0.1, r=0.02):
    def link(i):
        if i == n:
            return ""
        j = "" if i == 0 else f'<joint name="j{i}" type="hinge" axis="0 0 1" damping="0.01"/>'
        return (f'<body pos="{-seg if i else 0} 0 0">{j}'
                f'<geom type="capsule" fromto="0 0 0 {-seg} 0 0" size="{r}"/>{link(i + 1)}</body>')
    body = link(0).replace('<body pos="0 0 0">', '<body pos="0 0 -1"><freejoint/>', 1)
    acts = "".join(f'<position joint="j{i}" kp="1"/>' for i in range(1, n))
    return mujoco.MjModel.from_xml_string(
        f'<mujoco><option timestep="{DT}" integrator="implicitfast" density="0"/>'
        f"<worldbody>{body}</worldbody><actuator>{acts}</actuator></mujoco>"), n * seg


def test_anisotropic_drag_gives_thrust_opposite_to_the_body_wave():
    m, length = _swimmer()
    aniso = Water(m, surface_z=0.0, drag_normal=1.0, drag_tangent=0.1)
    iso = Water(m, surface_z=0.0, drag_normal=1.0, drag_tangent=1.0)
    sim = Sim(m, [aniso, iso])
    x0 = sim.views["subtree_com"][:, 1].copy()
    phase = np.arange(1, m.nu + 1) * 2 * np.pi / m.nu  # one wavelength over the body
    # the wave travels from the head (+x end) to the tail (-x): thrust pushes towards +x
    sim.run(10.0, ctrl=lambda t: 0.6 * np.sin(2 * np.pi * 1.5 * t - phase))
    dx = sim.views["subtree_com"][:, 1, 0] - x0[:, 0]
    assert dx[0] > 0.5 * length
    assert abs(dx[1]) < 0.3 * dx[0]
    depth = sim.views["subtree_com"][:, 1, 2]
    assert np.all(depth < -0.5)  # stayed deep: neutral buoyancy, no spurious lift


if __name__ == "__main__":  # cost of forces() and of the water on steps/s: see docs/water.md
    import time

    def salamander(n_axial=9, seg=0.1):
        rs = np.linspace(0.03, 0.012, n_axial)

        def axial(i):
            if i == n_axial:
                return ""
            legs = ""
            if i in (1, 5):
                for side in (1, -1):
                    legs += (f'<body pos="0 {side * rs[i]} 0" euler="0 0 {side * 90}">'
                             '<joint type="hinge" axis="0 0 1" damping="0.01"/>'
                             '<joint type="hinge" axis="1 0 0" damping="0.01"/>'
                             '<geom type="capsule" size="0.012" fromto="0 0 0 0.06 0 0"/>'
                             '<body pos="0.06 0 0"><joint type="hinge" axis="0 1 0" damping="0.01"/>'
                             '<geom type="capsule" size="0.009" fromto="0 0 0 0 0 -0.05"/></body></body>')
            j = "" if i == 0 else f'<joint name="j{i}" type="hinge" axis="0 0 1" damping="0.02"/>'
            return (f'<body pos="{-seg if i else 0} 0 0">{j}<geom type="capsule" '
                    f'fromto="0 0 0 {-seg} 0 0" size="{rs[i]}"/>{legs}{axial(i + 1)}</body>')
        body = axial(0).replace('<body pos="0 0 0">', '<body pos="0 0 -0.5"><freejoint/>', 1)
        acts = "".join(f'<position joint="j{i}" kp="2"/>' for i in range(1, n_axial))
        return mujoco.MjModel.from_xml_string(
            f'<mujoco><option timestep="{DT}" integrator="implicitfast" density="0"/>'
            f"<worldbody>{body}</worldbody><actuator>{acts}</actuator></mujoco>")

    import os
    model = salamander()
    nsim, nthread = 800, int(os.environ.get("NTHREAD", os.cpu_count()))
    water = Water(model, surface_z=0.0)
    print(f"bodies {model.nbody - 1}, geoms {model.ngeom}, elements {water.nelem}")
    batch = mujoco.batch.Batch(model, nsim, nthread)
    views = {k: batch.bind(k) for k in VIEWS}
    ctrl, xfrc = batch.bind("ctrl"), batch.bind("xfrc_applied")
    batch.forward(stage=mujoco.mjtStage.mjSTAGE_VEL)
    for _ in range(3):
        water.forces(**views)
    t0 = time.perf_counter()
    for _ in range(50):
        water.forces(**views)
    print(f"forces(): {(time.perf_counter() - t0) / 50 * 1e3:.1f} ms per call, nsim={nsim}")
    phase = np.arange(model.nu) * 0.8
    for with_water in (False, True, False, True):
        t0 = time.perf_counter()
        for k in range(60):
            ctrl[:] = 0.5 * np.sin(2 * np.pi * 2 * k / 60 - phase)
            if with_water:
                xfrc[:] = water.forces(**views)
            batch.step(nstep=SUBSTEPS, stage=mujoco.mjtStage.mjSTAGE_VEL)
        el = time.perf_counter() - t0
        print(f"water={with_water}: {nsim * 60 * SUBSTEPS / el:.0f} steps/s on {nthread} threads, "
              f"{el / 60 * 1e3:.1f} ms per control period")
