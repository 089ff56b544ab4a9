"""The creature room: built-in salamander, the MJCF convention loader, attaching copies."""

import math
import os
from pathlib import Path

import mujoco
import numpy as np
import pytest

from animata.creature import (
    attach_creature,
    creature_spec,
    load_creature,
    salamander_xml,
    summary,
)
from animata.creature import physics
from animata.creature.salamander import DENSITY, default_dimensions
from animata.errors import UserError

ROOT = Path(__file__).resolve().parents[2]
SNAKE = ROOT / "examples" / "creatures" / "snake.xml"
STORED = ROOT / "animata" / "creature" / "salamander.xml"


@pytest.fixture(scope="module")
def sal():
    return load_creature()


@pytest.fixture(scope="module")
def sal_model(sal):
    return mujoco.MjModel.from_xml_string(sal.xml)


# --- the built-in salamander -------------------------------------------------------------

def test_salamander_counts_follow_table1(sal):
    assert sal.path is None
    assert sal.root == "head" and sal.bodies[0] == "head"
    assert len(sal.bodies) == 17
    assert len(sal.dof_joints) == 36 and len(sal.actuators) == 36 and len(sal.gear) == 36
    assert sal.n_actuated_joints == 12
    assert sorted(set(sal.dof_group)) == list(range(12))
    assert all(sal.dof_group.count(g) == 3 for g in range(12))
    assert sal.sensors == ["sensor_left", "sensor_right"]
    assert sal.feet == ["foot_fl", "foot_fr", "foot_hl", "foot_hr"]


def test_salamander_joints_are_three_hinges_at_one_point(sal, sal_model):
    m = sal_model
    for a, j in zip(sal.actuators, sal.dof_joints):
        jid = m.joint(j).id
        assert m.jnt_type[jid] == mujoco.mjtJoint.mjJNT_HINGE
        assert a == f"m_{j}"
        axis = {"x": [1, 0, 0], "y": [0, 1, 0], "z": [0, 0, 1]}[j[-1]]
        np.testing.assert_allclose(m.jnt_axis[jid], axis)
        assert m.actuator(a).ctrlrange.tolist() == [-1.0, 1.0]
    spine = [j for j in sal.dof_joints if j.startswith("spine")]
    legs = [j for j in sal.dof_joints if j.startswith(("shoulder", "hip"))]
    assert len(spine) == 24 and len(legs) == 12


def test_salamander_mass_is_density_times_geom_volume(sal, sal_model):
    m = sal_model
    vol = 0.0
    G = mujoco.mjtGeom
    for g in range(m.ngeom):
        s = m.geom_size[g]
        t = m.geom_type[g]
        if t == G.mjGEOM_SPHERE:
            vol += 4 / 3 * math.pi * s[0] ** 3
        elif t == G.mjGEOM_CAPSULE:
            vol += math.pi * s[0] ** 2 * 2 * s[1] + 4 / 3 * math.pi * s[0] ** 3
        elif t == G.mjGEOM_ELLIPSOID:
            vol += 4 / 3 * math.pi * s[0] * s[1] * s[2]
        else:
            pytest.fail(f"unexpected geom type {t}")
    assert DENSITY == 1000.0
    assert sal.mass_kg == pytest.approx(DENSITY * vol, rel=1e-9)
    # and from the generator's own parameters, without MuJoCo
    p = default_dimensions()
    v = 4 / 3 * math.pi * (p["head_length"] / 2) * p["head_half_width"] * p["head_half_height"]
    v += sum(4 / 3 * math.pi * p["overlap"] * L * p["trunk_half_width"] * p["trunk_half_height"]
             for L in p["trunk_lengths"])
    v += sum(4 / 3 * math.pi * p["overlap"] * L * w * h
             for L, w, h in zip(p["tail_lengths"], p["tail_half_widths"], p["tail_half_heights"]))
    ru, rl, rf = p["upper_limb_radius"], p["lower_limb_radius"], p["foot_radius"]
    leg = (math.pi * ru**2 * p["upper_limb_length"] + 4 / 3 * math.pi * ru**3
           + math.pi * rl**2 * p["lower_limb_length"] + 4 / 3 * math.pi * rl**3
           + 4 / 3 * math.pi * rf**3)
    v += 4 * leg
    # the file writes coordinates with 6 significant digits, hence 1e-6 here
    assert sal.mass_kg == pytest.approx(1000.0 * v, rel=1e-6)
    assert 5.0 < sal.mass_kg < 6.0  # documented: 5.40 kg


def test_salamander_length_is_about_one_metre(sal):
    p = default_dimensions()
    front = p["head_length"] / 2
    tl = p["tail_lengths"]
    back = (0.4 * p["head_length"] + sum(p["trunk_lengths"]) + sum(tl[:3])
            + tl[3] * (0.5 + p["overlap"]))
    assert sal.length_m == pytest.approx(front + back, abs=1e-9)
    assert sal.length_m == pytest.approx(0.994, abs=0.001)  # documented in docs/creature.md


def test_salamander_stands_on_its_feet_in_the_default_pose(sal, sal_model):
    m = sal_model
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    assert sal.bottom_z_m == pytest.approx(0.001, abs=1e-6)
    low = {}
    for g in range(m.ngeom):
        n = m.geom(g).name
        if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE:
            low[n] = d.geom_xpos[g][2] - m.geom_size[g][0]
    assert set(low) == set(sal.feet)
    for v in low.values():
        assert v == pytest.approx(0.001, abs=1e-6)
    # the trunk is clear of the ground by the documented ~5 cm
    belly = min(d.geom_xpos[m.geom(f"g_trunk{i}").id][2] - m.geom(f"g_trunk{i}").size[2]
                for i in range(1, 5))
    assert 0.04 < belly < 0.07


def test_salamander_sensors_look_forward_left_and_right(sal, sal_model):
    m = sal_model
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    for name, sign in (("sensor_left", 1), ("sensor_right", -1)):
        s = m.site(name).id
        assert m.site_bodyid[s] == m.body("head").id
        R = d.site_xmat[s].reshape(3, 3)
        yaw = math.degrees(math.atan2(R[1, 0], R[0, 0]))
        assert yaw == pytest.approx(sign * 30.0, abs=1e-3)
        np.testing.assert_allclose(R[:, 2], [0, 0, 1], atol=1e-9)  # +z = up


def test_salamander_contact_parameters_map_table1(sal_model):
    m = sal_model
    zeta = -math.log(0.2) / math.sqrt(math.pi**2 + math.log(0.2) ** 2)
    assert zeta == pytest.approx(0.4559, abs=1e-4)
    assert physics.contact_dampratio(0.2) == pytest.approx(zeta, abs=1e-4)
    for g in range(m.ngeom):
        n = m.geom(g).name
        assert n, "every salamander geom is named"
        assert m.geom_priority[g] == 1
        assert m.geom_solref[g].tolist() == pytest.approx([physics.CONTACT_TIMECONST, zeta], abs=1e-4)
        limb = n.startswith(("foot", "g_leg"))
        assert m.geom_friction[g][0] == pytest.approx(0.9 if limb else 0.2)


def test_stored_xml_equals_generator_output():
    assert STORED.read_text() == salamander_xml()


def test_generator_overrides_change_the_model():
    big = load_creature_from_text(salamander_xml(trunk_lengths=(0.2, 0.2, 0.2, 0.2)))
    assert big.length_m == pytest.approx(0.994 + 4 * 0.08, abs=1e-6)
    with pytest.raises(TypeError):
        salamander_xml(wings=2)


def load_creature_from_text(xml, tmp=None):
    import tempfile

    with tempfile.TemporaryDirectory() as td:
        p = os.path.join(td, "c.xml")
        Path(p).write_text(xml)
        return load_creature(p)


def test_self_contacts_are_excluded_but_two_creatures_collide(sal):
    # default pose: no contact between the creature's own overlapping segments
    spec = mujoco.MjSpec()
    attach_creature(spec, sal, "c0/", (0, 0, 1.0), 0.0)
    m = spec.compile()
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    assert d.ncon == 0
    assert m.nexclude == 45
    # a second copy pushed into the first's tail: contacts between the two appear
    spec = mujoco.MjSpec()
    attach_creature(spec, sal, "c0/", (0, 0, 1.0), 0.0)
    attach_creature(spec, sal, "c1/", (-0.85, 0, 1.0), 0.0)
    m = spec.compile()
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    pairs = {(m.geom(c.geom[0]).name.split("/")[0], m.geom(c.geom[1]).name.split("/")[0])
             for c in d.contact[: d.ncon]}
    assert pairs and all(a != b for a, b in pairs)


def test_legs_are_strong_enough_to_lift_the_trunk(sal):
    """A PD hold (ctrl saturating at +-1 = the peak torques) lifts the belly off the ground."""
    model, data = physics.ground_scene(sal)
    q = np.array([model.jnt_qposadr[model.joint("c0/" + j).id] for j in sal.dof_joints])
    v = np.array([model.jnt_dofadr[model.joint("c0/" + j).id] for j in sal.dof_joints])
    target = np.array([math.radians(-40 if "_l_" in j else 40)
                       if j.startswith(("shoulder", "hip")) and j.endswith("_x") else 0.0
                       for j in sal.dof_joints])
    for _ in range(180):  # 3 s
        data.ctrl[:] = np.clip(8 * (target - data.qpos[q]) - 0.5 * data.qvel[v], -1, 1)
        for _ in range(physics.DEFAULT_SUBSTEPS):
            mujoco.mj_step(model, data)
    belly = min(data.geom_xpos[model.geom(f"c0/g_trunk{i}").id][2]
                - model.geom(f"c0/g_trunk{i}").size[2] for i in range(1, 5))
    touching = {model.geom(c.geom[1]).name for c in data.contact[: data.ncon]}
    assert belly > 0.03, belly
    assert not any("trunk" in n for n in touching)


# --- the other creature ------------------------------------------------------------------

def test_snake_example_loads_with_its_counts():
    info = load_creature(str(SNAKE))
    assert info.path == str(SNAKE)
    assert info.root == "seg0"
    assert len(info.bodies) == 7  # 6 segments + a passive fin
    assert info.dof_joints == [f"j{k}_{a}" for k in range(1, 6) for a in "zy"]
    assert "fin_passive" not in info.dof_joints
    assert info.n_actuated_joints == 5
    assert info.sensors == ["sensor_left", "sensor_right"]
    assert info.feet == []
    assert info.gear == [1.5, 1.5, 1.2, 1.2, 0.9, 0.9, 0.6, 0.6, 0.3, 0.3]
    m = mujoco.MjModel.from_xml_path(str(SNAKE))
    assert info.mass_kg == pytest.approx(float(np.sum(m.body_mass)))
    assert info.length_m == pytest.approx(0.87, abs=1e-6)  # 0.05 + 0.11 + 4 * 0.12 + ... + fin
    s = summary(info)
    assert (s["bodies"], s["actuators"], s["actuated_dofs"], s["sensors"]) == (7, 5, 10, 2)


# --- attaching copies ----------------------------------------------------------------------

def test_four_prefixed_copies_compile_with_pose_and_names(sal):
    spec = mujoco.MjSpec()
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[5, 5, 0.1])
    poses = [((0.0, 0.0, 0.0), 0.0), ((2.0, 0.0, 0.0), math.pi / 2),
             ((0.0, 2.0, 0.5), math.pi), ((-2.0, -1.0, 0.0), -math.pi / 4)]
    for k, (pos, yaw) in enumerate(poses):
        attach_creature(spec, sal, f"c{k}/", pos, yaw)
    m = spec.compile()
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    assert m.nbody == 1 + 4 * 17
    assert m.nu == 4 * 36
    assert m.nsite == 4 * 2
    assert m.njnt == 4 * (36 + 1)
    names = [m.actuator(i).name for i in range(m.nu)]
    assert names == [f"c{k}/{a}" for k in range(4) for a in sal.actuators]
    for k, (pos, yaw) in enumerate(poses):
        for j in sal.dof_joints:
            assert m.joint(f"c{k}/{j}").type == mujoco.mjtJoint.mjJNT_HINGE
        for s in sal.sensors:
            assert m.site(f"c{k}/{s}").id >= 0
        for f in sal.feet:
            assert m.geom(f"c{k}/{f}").id >= 0
        b = m.body(f"c{k}/head").id
        np.testing.assert_allclose(d.xpos[b], np.add(pos, [0, 0, 0.001 + 0.0937055]), atol=1e-6)
        fwd = d.xmat[b].reshape(3, 3)[:, 0]
        np.testing.assert_allclose(fwd, [math.cos(yaw), math.sin(yaw), 0], atol=1e-9)
        a = m.actuator(f"c{k}/m_spine1_x")
        assert a.gear[0] == sal.gear[0] and a.ctrlrange.tolist() == [-1, 1]
    assert m.nexclude == 4 * 45


def test_attach_keeps_the_childs_compiler_settings():
    """snake.xml uses angle="degree"; attached into a default (radian) world it keeps 40 deg."""
    info = load_creature(str(SNAKE))
    spec = mujoco.MjSpec()
    attach_creature(spec, info, "s/", (0, 0, 0), 0.0)
    m = spec.compile()
    np.testing.assert_allclose(m.joint("s/j1_z").range, np.radians([-40, 40]), atol=1e-9)
    assert m.nu == 10


def test_creature_spec_is_fresh_each_time(sal):
    a = creature_spec(sal)
    b = creature_spec(sal)
    a.body("head").add_geom(size=[0.01, 0, 0])
    assert a.compile().ngeom == b.compile().ngeom + 1


def test_summary_for_model_json(sal):
    s = summary(sal)
    assert s["bodies"] == 17
    assert s["actuators"] == 12
    assert s["actuated_dofs"] == 36
    assert s["sensors"] == 2
    assert s["feet"] == 4
    assert s["mass_kg"] == pytest.approx(sal.mass_kg, abs=1e-4)
    assert s["length_m"] == pytest.approx(0.994, abs=1e-3)
    assert s["path"] is None


# --- loader errors -------------------------------------------------------------------------

GOOD_BODY = """
<mujoco>
  <worldbody>
    <body name="root" pos="0 0 0.1">
      {free}
      <geom type="sphere" size="0.05"/>
      <site name="{site}" pos="0.05 0 0"/>
      <body name="b1" pos="-0.1 0 0">
        <joint name="h1" type="{jtype}" axis="0 0 1"/>
        <geom type="capsule" size="0.02" fromto="0 0 0 -0.1 0 0"/>
      </body>
    </body>
    {extra}
  </worldbody>
  <actuator>
    {act}
  </actuator>
</mujoco>
"""


def _write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


def _mj(free="<freejoint/>", site="sensor_a", jtype="hinge", extra="",
        act='<motor name="m1" joint="h1" ctrlrange="-1 1" gear="2"/>'):
    return GOOD_BODY.format(free=free, site=site, jtype=jtype, extra=extra, act=act)


def test_minimal_valid_creature_loads(tmp_path):
    info = load_creature(_write(tmp_path, "ok.xml", _mj()))
    assert (info.root, info.dof_joints, info.actuators, info.gear, info.sensors) == (
        "root", ["h1"], ["m1"], [2.0], ["sensor_a"])
    assert info.n_actuated_joints == 1


@pytest.mark.parametrize("case, text, needle", [
    ("malformed", "<mujoco><worldbody><body></worldbody>", "malformed XML"),
    ("not_mjcf", "<robot/>", "not an MJCF file"),
    ("no_compile", _mj(act='<motor name="m1" joint="nope" ctrlrange="-1 1"/>'),
     "MuJoCo cannot compile"),
    ("no_free", _mj(free=""), "has no <freejoint/>"),
    ("two_roots", _mj(extra='<body name="other"><freejoint/><geom size="0.1"/></body>'),
     "exactly one top-level body"),
    ("no_motor", _mj(act=""), "no <motor> actuator on a hinge"),
    ("motor_on_slide", _mj(jtype="slide"), "motor 'm1' is on the slide joint 'h1'"),
    ("motor_on_ball", _mj(jtype="ball"), "motor 'm1' is on the ball joint 'h1'"),
    ("position_only", _mj(act='<position name="p1" joint="h1" ctrlrange="-1 1" kp="1"/>'),
     "actuator 'p1' is not a <motor>"),
    ("position_beside_motor", _mj(act='<motor name="m1" joint="h1" ctrlrange="-1 1" gear="2"/>'
                                      '<position name="p1" joint="h1" ctrlrange="-1 1" kp="1"/>'),
     "actuator 'p1' is not a <motor>"),
    ("bad_ctrlrange", _mj(act='<motor name="m1" joint="h1" ctrlrange="-2 2" gear="2"/>'),
     "motor 'm1' has ctrlrange [-2, 2]"),
    ("unlimited_ctrl", _mj(act='<motor name="m1" joint="h1" gear="2"/>'),
     "motor 'm1' has ctrlrange unlimited"),
    ("no_sensor", _mj(site="eye"), "no <site> whose name starts with 'sensor'"),
])
def test_bad_creature_files_raise_one_clear_user_error(tmp_path, case, text, needle):
    path = _write(tmp_path, f"{case}.xml", text)
    with pytest.raises(UserError) as e:
        load_creature(path)
    msg = str(e.value)
    assert "\n" not in msg
    assert path in msg
    assert needle in msg


def test_missing_file_raises_user_error(tmp_path):
    path = str(tmp_path / "nope.xml")
    with pytest.raises(UserError, match="file not found") as e:
        load_creature(path)
    assert path in str(e.value)
