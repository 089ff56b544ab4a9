"""Compose a world: floor, terrain, obstacles, light markers, water surface and N creatures.

The result is one MjModel for the scenario (all patterns share it: a pattern only changes the
creatures' start pose and the lights, which our sensors compute; the light sites are markers for
the renderers) plus the index arrays the evaluator reads by name, never by magic slices.
"""
from __future__ import annotations

import math
import sys
from dataclasses import dataclass

import mujoco
import numpy as np

from animata.creature import physics
from animata.creature.loader import CreatureInfo, attach_creature
from animata.errors import UserError
from animata.quaternion import quat_mul
from animata.world.scenario import Scenario, Solid

_SHAPES = {"box": mujoco.mjtGeom.mjGEOM_BOX, "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
           "sphere": mujoco.mjtGeom.mjGEOM_SPHERE}
_INTEGRATORS = {"implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
                "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
                "euler": mujoco.mjtIntegrator.mjINT_EULER, "rk4": mujoco.mjtIntegrator.mjINT_RK4}


def yaw_quat(yaw_deg: float) -> np.ndarray:
    h = math.radians(yaw_deg) / 2
    return np.array([math.cos(h), 0.0, 0.0, math.sin(h)])


@dataclass
class World:
    """A compiled scenario with the indices the simulation reads."""
    model: mujoco.MjModel
    scenario: Scenario
    creature: CreatureInfo
    substeps: int
    n_creatures: int
    root_qpos: np.ndarray  # (ncre,) qpos address of each creature's free joint
    root_body: np.ndarray  # (ncre,)
    dof_qpos: np.ndarray  # (ncre, ndof)
    dof_qvel: np.ndarray  # (ncre, ndof)
    actuators: np.ndarray  # (ncre, ndof) actuator ids
    sensor_sites: np.ndarray  # (ncre, nsens) site ids
    feet: np.ndarray  # (ncre, nfeet) geom ids
    creature_bodies: np.ndarray  # (ncre, nb) body ids
    creature_geoms: list[np.ndarray]  # per creature geom ids
    obstacle_geoms: np.ndarray  # geom ids of obstacles
    floor_geoms: np.ndarray  # geom ids of the floor and terrain

    @property
    def n_dof(self) -> int:
        return self.dof_qpos.shape[1]

    @property
    def n_sensors(self) -> int:
        return self.sensor_sites.shape[1]

    @property
    def dt(self) -> float:
        return self.model.opt.timestep * self.substeps

    def start_layout(self) -> tuple[np.ndarray, np.ndarray]:
        """(ncre, 2) start offsets from the pattern's start and (ncre,) extra yaw in degrees.

        layout "row": side by side across the heading, `spacing` body lengths apart, all facing
        the pattern's yaw. layout "ring": on a circle of radius `spacing` body lengths around the
        pattern's start, each facing the centre (so they converge on whatever lies there).
        """
        n, sc = self.n_creatures, self.scenario
        d = sc.spacing * self.creature.length_m
        if sc.layout == "ring" and n > 1:
            phi = 2 * np.pi * np.arange(n) / n
            return d * np.stack([np.cos(phi), np.sin(phi)], axis=1), np.degrees(phi) + 180.0
        y = (np.arange(n) - (n - 1) / 2) * d
        return np.stack([np.zeros(n), y], axis=1), np.zeros(n)

    def initial_qpos(self, pattern: int) -> np.ndarray:
        """qpos at the start of an episode of the given pattern (creatures placed and turned)."""
        qpos = self.model.qpos0.copy()
        pat = self.scenario.patterns[pattern]
        c, s = math.cos(math.radians(pat.yaw_deg)), math.sin(math.radians(pat.yaw_deg))
        offsets, yaws = self.start_layout()
        for k, adr in enumerate(self.root_qpos):
            off = offsets[k]
            qpos[adr] = pat.start[0] + c * off[0] - s * off[1]
            qpos[adr + 1] = pat.start[1] + s * off[0] + c * off[1]
            if pat.start_z is not None:
                qpos[adr + 2] = pat.start_z
            qpos[adr + 3:adr + 7] = quat_mul(yaw_quat(pat.yaw_deg + yaws[k]), self.model.qpos0[adr + 3:adr + 7])
        return qpos

    def lights(self, pattern: int) -> np.ndarray:
        """(n_lights, 5) static lights of a pattern: x, y, z, Br, falloff (0: eq. 1 exactly)."""
        ls = self.scenario.all_lights(pattern)
        return np.array([[*l.pos, l.brightness, l.falloff] for l in ls], dtype=np.float64).reshape(-1, 5)


def _add_solid(body, s: Solid, name: str, rgba, friction: float):
    g = body.add_geom()
    g.name = name
    g.type = _SHAPES[s.shape]
    size = list(s.size) + [0.0] * (3 - len(s.size))
    g.size = size
    g.pos = list(s.pos)
    if any(s.euler_deg):
        q = np.zeros(4)
        mujoco.mju_euler2Quat(q, np.radians(s.euler_deg), "xyz")
        g.quat = q
    g.rgba = rgba
    g.friction = [friction, 0.005, 0.0001]
    return g


_WARNED: set = set()
FLOOR_TOLERANCE_M = 0.005  # a start this far into the floor is a contact, not an error


def build_world(scenario: Scenario, creature: CreatureInfo, substeps: int = 0, integrator: str = "",
                control_hz: float = 60.0, setting: str = "standard") -> World:
    """The compiled world; `setting` names a physics setting (creature/physics.py SETTINGS), whose
    substeps and integrator apply where `substeps` / `integrator` are 0 / ""."""
    chosen = physics.SETTINGS[setting]
    substeps = substeps or chosen.substeps
    spec = mujoco.MjSpec()
    spec.modelname = f"animata-{scenario.name}"
    spec.option.timestep = 1.0 / (control_hz * substeps)
    spec.option.integrator = _INTEGRATORS[integrator or chosen.integrator]
    spec.option.gravity = [0.0, 0.0, -scenario.gravity]
    # No MuJoCo fluid model: air (animata.world.air) and water (animata.world.water) are ours.
    spec.option.density = 0.0
    spec.option.viscosity = 0.0
    spec.visual.global_.offwidth = 1920
    spec.visual.global_.offheight = 1080
    spec.stat.extent = 2.0
    wb = spec.worldbody
    if scenario.floor:
        f = wb.add_geom()
        f.name = "floor"
        f.type = mujoco.mjtGeom.mjGEOM_PLANE
        f.size = [scenario.floor_size / 2, scenario.floor_size / 2, 0.1]
        f.pos = [0, 0, 0]
        f.rgba = [0.62, 0.66, 0.68, 1]  # cool grey: the brown salamander stands out
        f.friction = [scenario.floor_friction, 0.005, 0.0001]
    for i, t in enumerate(scenario.terrain):
        _add_solid(wb, t, f"terrain/{i}", [0.5, 0.46, 0.38, 1], scenario.floor_friction)
    for j, o in enumerate(scenario.obstacles):
        b = wb.add_body()
        b.name = f"obstacle/{j}"
        _add_solid(b, o, f"obstacle/{j}", [0.75, 0.2, 0.2, 1], scenario.floor_friction)
    if scenario.has_water:
        # The free surface, drawn only: no contacts, no mass (the water forces are ours).
        wg = wb.add_geom()
        wg.name = "water"
        wg.type = mujoco.mjtGeom.mjGEOM_BOX
        wg.size = [scenario.floor_size / 2, scenario.floor_size / 2, 0.002]
        wg.pos = [0.0, 0.0, scenario.water_surface - 0.002]
        wg.rgba = [0.2, 0.45, 0.8, 0.35]
        wg.contype = 0
        wg.conaffinity = 0
    # Light markers of pattern 0 (the renderers place each pattern's lights themselves).
    for j, l in enumerate(scenario.all_lights(0)):
        s = wb.add_site()
        s.name = f"light/{j}"
        s.pos = list(l.pos)
        s.size = [0.15, 0.15, 0.15]
        s.rgba = [1.0, 0.9, 0.2, 0.9] if l.brightness > 0 else [1.0, 0.15, 0.1, 0.9]
    damped = 0
    for k in range(scenario.n_creatures):
        attach_creature(spec, creature, f"c{k}/", (0.0, 0.0, 0.0), 0.0)
        damped += physics.set_spine_damping(spec, chosen.spine_damping, f"c{k}/")
    if chosen.spine_damping is not None and not damped and (setting, creature.path) not in _WARNED:
        _WARNED.add((setting, creature.path))  # once per creature and process, not per world
        print(f"animata: warning: physics setting {setting!r} damps joints named {physics.SPINE_PREFIX}*, and "
              "this creature has none: only its substeps and integrator apply (its stability was measured on "
              "the built-in salamander)", file=sys.stderr, flush=True)
    model = spec.compile()

    def ids(kind, names):
        return np.array([mujoco.mj_name2id(model, kind, n) for n in names], dtype=np.int64)

    J, B, A, S, G = (mujoco.mjtObj.mjOBJ_JOINT, mujoco.mjtObj.mjOBJ_BODY, mujoco.mjtObj.mjOBJ_ACTUATOR,
                     mujoco.mjtObj.mjOBJ_SITE, mujoco.mjtObj.mjOBJ_GEOM)
    n = scenario.n_creatures
    pre = [f"c{k}/" for k in range(n)]
    root_body = ids(B, [p + creature.root for p in pre])
    root_qpos = np.array([model.jnt_qposadr[model.body_jntadr[b]] for b in root_body])
    dof_j = np.stack([ids(J, [p + j for j in creature.dof_joints]) for p in pre])
    bodies = np.stack([ids(B, [p + b for b in creature.bodies]) for p in pre])
    cgeoms = [np.flatnonzero(np.isin(model.geom_bodyid, bodies[k])) for k in range(n)]
    obstacle_geoms = ids(G, [f"obstacle/{j}" for j in range(len(scenario.obstacles))])
    floor_names = (["floor"] if scenario.floor else []) + [f"terrain/{i}" for i in range(len(scenario.terrain))]
    world = World(
        model=model, scenario=scenario, creature=creature, substeps=substeps, n_creatures=n,
        root_qpos=root_qpos, root_body=root_body,
        dof_qpos=model.jnt_qposadr[dof_j], dof_qvel=model.jnt_dofadr[dof_j],
        actuators=np.stack([ids(A, [p + a for a in creature.actuators]) for p in pre]),
        sensor_sites=np.stack([ids(S, [p + s for s in creature.sensors]) for p in pre]),
        feet=np.stack([ids(G, [p + f for f in creature.feet]) for p in pre]).reshape(n, len(creature.feet)),
        creature_bodies=bodies, creature_geoms=cgeoms, obstacle_geoms=obstacle_geoms,
        floor_geoms=ids(G, floor_names),
    )
    for arr in (world.actuators, world.sensor_sites, world.creature_bodies):
        assert (arr >= 0).all(), "creature element lost its name while attaching"
    if scenario.floor:  # a creature starting inside the floor is shot out of it or stuck: refused
        root_z = float(model.qpos0[root_qpos[0] + 2])
        for i, pat in enumerate(scenario.patterns):
            z = root_z if pat.start_z is None else pat.start_z
            bottom = z - root_z + creature.bottom_z_m
            if bottom < -FLOOR_TOLERANCE_M:
                how, fix = ((f"its start_z = {pat.start_z:g}", "raise start_z") if pat.start_z is not None else
                            (f"the creature file's root height ({root_z:g} m)",
                             "raise the root body in the creature file, or give the pattern a start_z"))
                raise UserError(f"{scenario.source or scenario.name}: pattern {i} ({pat.name}) starts the creature "
                                f"below the floor: {how} puts its lowest point at z = {bottom:.3g} m "
                                f"(the floor is z = 0); {fix}")
    return world
