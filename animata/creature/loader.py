"""Load any MJCF creature that follows the animata convention (docs/creature.md).

- exactly one top-level body (the root) with a free joint; root +x = forward, +z = up;
- CPG-driven DOFs: every ``<motor>`` on a hinge joint, in file order, ctrlrange [-1, 1],
  gear = peak torque (N*m);
- sensors: every ``<site>`` whose name starts with ``sensor`` (+x = sensing axis, +z = up);
- feet (optional): geoms whose name starts with ``foot``.
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from importlib import resources

import mujoco
import numpy as np

from animata.errors import UserError

BUILTIN_NAME = "salamander (built-in)"


@dataclass
class CreatureInfo:
    path: str | None  # None for the built-in
    xml: str  # the MJCF text
    root: str  # root body name
    bodies: list[str]  # all creature body names (root first)
    dof_joints: list[str]  # hinge joint names driven by the CPG, actuator order
    actuators: list[str]  # motor names, same order
    gear: list[float]  # peak torques
    sensors: list[str]  # sensor site names
    feet: list[str]  # foot geom names
    mass_kg: float
    length_m: float  # extent along the root's x axis in the default pose
    n_actuated_joints: int  # physical joints (points) carrying motors; salamander: 12
    # Lowest point of the creature in its default pose, in the file's frame (m). The built-in
    # salamander is written standing with its feet 1 mm above z = 0, so this is about 0.001.
    bottom_z_m: float = 0.0
    # For every driven DOF, the index (0..n_actuated_joints-1) of its physical joint.
    dof_group: list[int] = field(default_factory=list)
    # For every sensor, which side of the body it sits on in the default pose: +1 left (+y of the
    # root's frame), -1 right, 0 on the midline (cpg.steering reads the eyes' difference by it).
    sensor_side: list[float] = field(default_factory=list)


_NOT_FINITE = {"nan", "inf", "infinity"}
# (model field, what it is in the file, its object, the count it has one row per): each must be finite
_FINITE = [("actuator_gear", "the gear", mujoco.mjtObj.mjOBJ_ACTUATOR, "nu"),
           ("body_mass", "the mass", mujoco.mjtObj.mjOBJ_BODY, "nbody"),
           ("body_inertia", "the inertia", mujoco.mjtObj.mjOBJ_BODY, "nbody"),
           ("body_pos", "the pos", mujoco.mjtObj.mjOBJ_BODY, "nbody"),
           ("geom_size", "the size", mujoco.mjtObj.mjOBJ_GEOM, "ngeom"),
           ("geom_pos", "the pos", mujoco.mjtObj.mjOBJ_GEOM, "ngeom"),
           ("geom_friction", "the friction", mujoco.mjtObj.mjOBJ_GEOM, "ngeom"),
           ("jnt_range", "the range", mujoco.mjtObj.mjOBJ_JOINT, "njnt"),
           ("jnt_stiffness", "the stiffness", mujoco.mjtObj.mjOBJ_JOINT, "njnt"),
           ("dof_damping", "the damping", mujoco.mjtObj.mjOBJ_DOF, "nv"),
           ("dof_armature", "the armature", mujoco.mjtObj.mjOBJ_DOF, "nv")]


def _where(path: str | None) -> str:
    return f"creature {path}" if path else f"creature {BUILTIN_NAME}"


def builtin_xml() -> str:
    """The stored built-in salamander MJCF text."""
    return resources.files("animata.creature").joinpath("salamander.xml").read_text()


def _spec_from(xml: str, path: str | None) -> mujoco.MjSpec:
    spec = mujoco.MjSpec.from_string(xml)
    if path:  # meshes/textures with relative paths resolve against the creature's folder
        spec.modelfiledir = os.path.dirname(os.path.abspath(path)) + os.sep
    return spec


def _geom_half_extent(model: mujoco.MjModel, data: mujoco.MjData, g: int, d: np.ndarray) -> float:
    """Support half-width of geom g along the world unit direction d."""
    R = data.geom_xmat[g].reshape(3, 3)
    dl = R.T @ d  # direction in the geom frame
    s = model.geom_size[g]
    t = model.geom_type[g]
    G = mujoco.mjtGeom
    if t == G.mjGEOM_SPHERE:
        return float(s[0])
    if t == G.mjGEOM_CAPSULE:
        return float(s[0] + s[1] * abs(dl[2]))
    if t == G.mjGEOM_CYLINDER:
        return float(s[0] * math.sqrt(max(0.0, 1.0 - dl[2] ** 2)) + s[1] * abs(dl[2]))
    if t == G.mjGEOM_ELLIPSOID:
        return float(np.linalg.norm(s * dl))
    if t == G.mjGEOM_BOX:
        return float(np.sum(s * np.abs(dl)))
    # meshes and others: their local bounding box
    return float(np.sum(model.geom_aabb[g, 3:] * np.abs(dl)))


def _extent(model, data, geoms, d: np.ndarray) -> tuple[float, float]:
    lo, hi = math.inf, -math.inf
    for g in geoms:
        if model.geom_type[g] in (mujoco.mjtGeom.mjGEOM_PLANE, mujoco.mjtGeom.mjGEOM_HFIELD):
            continue
        c = float(data.geom_xpos[g] @ d)
        if model.geom_type[g] not in (mujoco.mjtGeom.mjGEOM_SPHERE, mujoco.mjtGeom.mjGEOM_CAPSULE,
                                      mujoco.mjtGeom.mjGEOM_CYLINDER,
                                      mujoco.mjtGeom.mjGEOM_ELLIPSOID, mujoco.mjtGeom.mjGEOM_BOX):
            c = float((data.geom_xpos[g] + data.geom_xmat[g].reshape(3, 3)
                       @ model.geom_aabb[g, :3]) @ d)
        h = _geom_half_extent(model, data, g, d)
        lo, hi = min(lo, c - h), max(hi, c + h)
    return lo, hi


def load_creature(path: str | None = None) -> CreatureInfo:
    """Read, compile and check a creature file (None -> the built-in salamander)."""
    where = _where(path)
    if path is None:
        xml = builtin_xml()
    else:
        from animata.storage import read_input
        path = os.fspath(path)
        if not os.path.lexists(path):
            raise UserError(f"{where}: file not found")
        xml = read_input(path, "creature file")  # a regular file of bounded size, UTF-8
    try:
        root_el = ET.fromstring(xml)
    except ET.ParseError as e:
        raise UserError(f"{where}: malformed XML ({e})") from None
    if root_el.tag != "mujoco":
        raise UserError(f"{where}: not an MJCF file (top element <{root_el.tag}>, expected <mujoco>)")
    for el in root_el.iter():  # before MuJoCo, which compiles gear="nan" with a warning of its own
        for attr, value in el.attrib.items():
            if any(tok.lower().lstrip("+-") in _NOT_FINITE for tok in value.split()):
                label = f" name=\"{el.get('name')}\"" if el.get("name") else ""
                raise UserError(f"{where}: <{el.tag}{label}> {attr}=\"{value}\": the {attr} is not a finite number")
    try:
        spec = _spec_from(xml, path)
        model = spec.compile()
    except Exception as e:  # MuJoCo raises ValueError with its compiler message
        msg = " ".join(str(e).split())
        raise UserError(f"{where}: MuJoCo cannot compile it ({msg})") from None

    def name(obj, i):
        return mujoco.mj_id2name(model, obj, i) or ""

    # MuJoCo compiles gear="nan" and its kin; the first step would turn them into NaN physics
    for field_, what, obj, per in _FINITE:
        if not getattr(model, per):
            continue
        vals = np.asarray(getattr(model, field_), dtype=float).reshape(getattr(model, per), -1)
        bad = np.flatnonzero(~np.isfinite(vals).all(axis=1))
        if len(bad):
            label = name(obj, int(bad[0])) or f"#{int(bad[0])}"
            raise UserError(f"{where}: {what} of '{label}' is not a finite number ({vals[bad[0]].tolist()})")

    top = [b for b in range(1, model.nbody) if model.body_parentid[b] == 0]
    if len(top) != 1:
        raise UserError(f"{where}: the worldbody must hold exactly one top-level body (the root), "
                        f"found {len(top)}")
    root = top[0]
    j0 = model.body_jntadr[root]
    if model.body_jntnum[root] < 1 or model.jnt_type[j0] != mujoco.mjtJoint.mjJNT_FREE:
        raise UserError(f"{where}: the root body '{name(mujoco.mjtObj.mjOBJ_BODY, root)}' "
                        "has no <freejoint/>")

    dof_joints, actuators, gear, dof_group = [], [], [], []
    groups: dict[tuple, int] = {}
    for a in range(model.nu):
        is_motor = (model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT
                    and model.actuator_dyntype[a] == mujoco.mjtDyn.mjDYN_NONE
                    and model.actuator_gaintype[a] == mujoco.mjtGain.mjGAIN_FIXED
                    and model.actuator_biastype[a] == mujoco.mjtBias.mjBIAS_NONE)
        aname = name(mujoco.mjtObj.mjOBJ_ACTUATOR, a)
        label = aname or f"#{a}"
        # an actuator the CPG does not drive would hold ctrl 0 for the whole run: refused, not skipped
        if not is_motor:
            raise UserError(f"{where}: actuator '{label}' is not a <motor> on a joint (a position, velocity, "
                            "tendon or general actuator); animata drives only <motor> actuators on hinge joints")
        j = int(model.actuator_trnid[a, 0])
        if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE:
            kind = {int(mujoco.mjtJoint.mjJNT_SLIDE): "slide", int(mujoco.mjtJoint.mjJNT_BALL): "ball",
                    int(mujoco.mjtJoint.mjJNT_FREE): "free"}.get(int(model.jnt_type[j]), "non-hinge")
            raise UserError(f"{where}: motor '{label}' is on the {kind} joint "
                            f"'{name(mujoco.mjtObj.mjOBJ_JOINT, j)}'; animata drives motors on hinge joints only")
        rng = model.actuator_ctrlrange[a]
        if not model.actuator_ctrllimited[a] or not np.allclose(rng, [-1.0, 1.0]):
            shown = f"[{rng[0]:g}, {rng[1]:g}]" if model.actuator_ctrllimited[a] else "unlimited"
            raise UserError(f"{where}: motor '{label}' has ctrlrange {shown}; it must be [-1, 1] "
                            "(the gear is the peak torque)")
        dof_joints.append(name(mujoco.mjtObj.mjOBJ_JOINT, j))
        actuators.append(aname)
        gear.append(float(model.actuator_gear[a, 0]))
        key = (int(model.jnt_bodyid[j]), *np.round(model.jnt_pos[j], 6).tolist())
        dof_group.append(groups.setdefault(key, len(groups)))
    if not dof_joints:
        raise UserError(f"{where}: no <motor> actuator on a hinge joint (nothing for the CPG to drive)")

    sensors = [n for s in range(model.nsite)
               if (n := name(mujoco.mjtObj.mjOBJ_SITE, s)).startswith("sensor")]
    if not sensors:
        raise UserError(f"{where}: no <site> whose name starts with 'sensor'")
    feet = [n for g in range(model.ngeom) if (n := name(mujoco.mjtObj.mjOBJ_GEOM, g)).startswith("foot")]

    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] != 0]
    xaxis = data.xmat[root].reshape(3, 3)[:, 0].copy()
    lo, hi = _extent(model, data, geoms, xaxis)
    sensor_side = _sides(model, data, root, sensors, float(hi - lo))
    zlo, _ = _extent(model, data, geoms, np.array([0.0, 0.0, 1.0]))

    return CreatureInfo(
        path=path,
        xml=xml,
        root=name(mujoco.mjtObj.mjOBJ_BODY, root),
        bodies=[name(mujoco.mjtObj.mjOBJ_BODY, b) for b in range(1, model.nbody)],
        dof_joints=dof_joints,
        actuators=actuators,
        gear=gear,
        sensors=sensors,
        feet=feet,
        mass_kg=float(model.body_subtreemass[root]),
        length_m=float(hi - lo),
        n_actuated_joints=len(groups),
        bottom_z_m=float(zlo),
        dof_group=dof_group,
        sensor_side=sensor_side,
    )


def _sides(model, data, root: int, sensors: list[str], length_m: float) -> list[float]:
    """+1 / -1 / 0 per sensor site: left of, right of, or on the root's x-z plane (within 1 % of the
    body length) in the default pose."""
    yaxis = data.xmat[root].reshape(3, 3)[:, 1]
    out = []
    for n in sensors:
        y = float((data.site_xpos[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, n)] - data.xpos[root]) @ yaxis)
        out.append(0.0 if abs(y) <= 0.01 * length_m else float(np.sign(y)))
    return out


_WARNED: set = set()


def _without_option(xml: str) -> str:
    """The MJCF text without its <option> elements (the world sets the physics options)."""
    root = ET.fromstring(xml)
    for el in root.findall("option"):
        root.remove(el)
    return ET.tostring(root, encoding="unicode")


def creature_spec(info: CreatureInfo) -> mujoco.MjSpec:
    """A fresh MjSpec of the creature (parsed again from its text; safe to edit or attach).

    A creature file's own <option> (timestep, gravity, integrator...) cannot apply: the world
    sets them from the scenario and the config. It is left out, with one warning per file and
    process, instead of MuJoCo's "Attach conflict" warning and a Python UserWarning per world."""
    xml = info.xml
    if ET.fromstring(xml).find("option") is not None:
        key = hash(xml)  # the run directory's copy is the same creature: one warning
        if key not in _WARNED:
            _WARNED.add(key)
            import sys
            print(f"animata: warning: {_where(info.path)}: its <option> is ignored (the scenario and the "
                  "config set timestep, gravity, integrator and the other physics options)",
                  file=sys.stderr, flush=True)
        xml = _without_option(xml)
    return _spec_from(xml, info.path)


def attach_creature(world_spec: mujoco.MjSpec, info: CreatureInfo, prefix: str,
                    pos=(0.0, 0.0, 0.0), yaw: float = 0.0) -> mujoco.MjsBody:
    """Attach a copy of the creature to `world_spec` under a frame at `pos`, turned by `yaw`
    (radians, about +z). Every name of the copy (bodies, joints, geoms, sites, actuators,
    defaults) gets `prefix`, e.g. "c0/". The root keeps its pose from the file, expressed in
    that frame (the built-in salamander stands on z = 0 of the frame). Returns the attached root.
    """
    child = creature_spec(info)
    frame = world_spec.worldbody.add_frame(
        pos=[float(v) for v in pos], quat=[math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
    return frame.attach_body(child.body(info.root), prefix, "")


def summary(info: CreatureInfo) -> dict:
    """Counts and sizes for `animata model --json`."""
    return {
        "name": os.path.basename(info.path) if info.path else BUILTIN_NAME,
        "path": info.path,
        "root": info.root,
        "bodies": len(info.bodies),
        "actuators": info.n_actuated_joints,
        "actuated_dofs": len(info.dof_joints),
        "cpg_neurons": len(info.dof_joints),
        "sensors": len(info.sensors),
        "sensor_names": list(info.sensors),
        "feet": len(info.feet),
        "foot_names": list(info.feet),
        "mass_kg": round(info.mass_kg, 4),
        "length_m": round(info.length_m, 4),
        "peak_torque_min_Nm": min(info.gear),
        "peak_torque_max_Nm": max(info.gear),
    }
