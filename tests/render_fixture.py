"""A small but real world for the render tests, independent of the rest of animata.

It follows the world naming contract: creature k's bodies "c{k}/<name>" (feet geoms
"c0/foot_*"), lights as sites "light/{j}", obstacles as bodies "obstacle/{j}", a ground plane
geom "floor". The creature is driven by a travelling sine wave plus random torques and really
simulated for ``seconds``; the Trajectory holds one frame per control period (60 fps).
"""
from __future__ import annotations

import functools

import mujoco
import numpy as np

from animata.trajectory import Trajectory

FPS = 60
SUBSTEPS = 10

# One light far away (a destination ~100 m off, as in the real scenarios), one near (obstacle).
LIGHTS = [{"pos": [100.0, 20.0, 0.5], "brightness": 0.8},
          {"pos": [2.0, -1.5, 0.3], "brightness": -0.6}]

_LEG = """
        <body name="c0/leg_{s}" pos="{x} {y} 0">
          <joint name="c0/leg_{s}_swing" type="hinge" axis="0 0 1" range="-60 60"/>
          <joint name="c0/leg_{s}_lift" type="hinge" axis="1 0 0" range="-45 45"/>
          <geom name="c0/leg_{s}" type="capsule" fromto="0 0 0 0 {y2} -0.06" size="0.018" rgba="0.2 0.5 0.3 1"/>
          <geom name="c0/foot_{s}" type="sphere" pos="0 {y2} -0.06" size="0.022" rgba="0.1 0.3 0.2 1"/>
        </body>"""


def _leg(side: str, x: float = 0.0) -> str:
    sign = 1.0 if side.endswith("l") else -1.0
    return _LEG.format(s=side, x=x, y=0.045 * sign, y2=0.09 * sign)


MOTORS = ["c0/spine_0", "c0/spine_1", "c0/spine_2", "c0/spine_3", "c0/leg_fl_swing", "c0/leg_fl_lift",
          "c0/leg_fr_swing", "c0/leg_fr_lift", "c0/leg_hl_swing", "c0/leg_hl_lift", "c0/leg_hr_swing",
          "c0/leg_hr_lift", "c1/spine_0"]


def world_xml(water: bool = False) -> str:
    lights = "\n".join(f'    <site name="light/{j}" pos="{" ".join(map(str, L["pos"]))}" size="0.05" '
                       f'rgba="1 1 0 1"/>' for j, L in enumerate(LIGHTS))
    motors = "".join(f'<motor name="m/{j}" joint="{j}" gear="0.6" ctrlrange="-1 1"/>' for j in MOTORS)
    return f"""
<mujoco model="render_fixture">
  <option timestep="{1.0 / (FPS * SUBSTEPS)}" integrator="implicitfast"/>
  <asset>
    <mesh name="crest" vertex="0 0 0  0.06 0 0  0.03 0.02 0  0.03 0.01 0.04"/>
    <texture name="grid" type="2d" builtin="checker" width="256" height="256" rgb1=".35 .4 .45" rgb2=".25 .3 .35"/>
    <material name="grid" texture="grid" texrepeat="8 8"/>
  </asset>
  <worldbody>
    <light pos="0 0 4" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="6 6 0.1" material="grid"/>
{lights}
    <body name="obstacle/0" pos="1.2 0.8 0.15">
      <geom name="obstacle/0" type="box" size="0.15 0.3 0.15" rgba="0.6 0.4 0.3 1"/>
    </body>
    <body name="obstacle/1" pos="-0.8 -0.9 0.12">
      <freejoint/>
      <geom name="obstacle/1" type="cylinder" size="0.1 0.12" rgba="0.5 0.5 0.6 1"/>
    </body>
    <body name="c0/head" pos="0 0 0.09">
      <freejoint name="c0/root"/>
      <geom name="c0/head" type="ellipsoid" size="0.07 0.045 0.035" rgba="0.85 0.45 0.15 1"/>
      <geom name="c0/crest" type="mesh" mesh="crest" pos="-0.03 0 0.02" rgba="0.9 0.2 0.2 1"/>
      <body name="c0/trunk_0" pos="-0.08 0 0">
        <joint name="c0/spine_0" type="hinge" axis="0 0 1" range="-50 50"/>
        <geom name="c0/trunk_0" type="capsule" fromto="0 0 0 -0.12 0 0" size="0.04" rgba="0.8 0.5 0.2 1"/>
{_leg("fl")}
{_leg("fr")}
        <body name="c0/trunk_1" pos="-0.14 0 0">
          <joint name="c0/spine_1" type="hinge" axis="0 0 1" range="-50 50"/>
          <geom name="c0/trunk_1" type="capsule" fromto="0 0 0 -0.12 0 0" size="0.038" rgba="0.8 0.5 0.2 1"/>
{_leg("hl", -0.1)}
{_leg("hr", -0.1)}
          <body name="c0/tail_0" pos="-0.14 0 0">
            <joint name="c0/spine_2" type="hinge" axis="0 0 1" range="-50 50"/>
            <geom name="c0/tail_0" type="capsule" fromto="0 0 0 -0.12 0 0" size="0.03" rgba="0.75 0.45 0.2 1"/>
            <body name="c0/tail_1" pos="-0.14 0 0">
              <joint name="c0/spine_3" type="hinge" axis="0 0 1" range="-50 50"/>
              <geom name="c0/tail_1" type="capsule" fromto="0 0 0 -0.12 0 0" size="0.02" rgba="0.7 0.4 0.2 1"/>
            </body>
          </body>
        </body>
      </body>
    </body>
    <body name="c1/head" pos="0.5 -0.6 0.06">
      <freejoint name="c1/root"/>
      <geom name="c1/head" type="sphere" size="0.05" rgba="0.2 0.4 0.9 1"/>
      <body name="c1/tail_0" pos="-0.06 0 0">
        <joint name="c1/spine_0" type="hinge" axis="0 0 1" range="-60 60"/>
        <geom name="c1/tail_0" type="capsule" fromto="0 0 0 -0.15 0 0" size="0.03" rgba="0.2 0.4 0.9 1"/>
      </body>
    </body>
  </worldbody>
  <actuator>
{motors}
  </actuator>
</mujoco>"""


@functools.lru_cache(maxsize=4)
def _simulate(seconds: float, water: bool, seed: int):
    model = mujoco.MjModel.from_xml_string(world_xml(water))
    data = mujoco.MjData(model)
    rng = np.random.default_rng(seed)
    mujoco.mj_forward(model, data)
    T = int(round(seconds * FPS))
    n_dof = model.nu - 1  # c0's actuated joints
    phase = np.linspace(0.0, 2 * np.pi, n_dof, endpoint=False)
    feet = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"c0/foot_{s}") for s in ("fl", "fr", "hl", "hr")]
    floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    c0_joints = [model.actuator_trnid[i, 0] for i in range(n_dof)]
    noise = np.zeros(model.nu)
    rec = {k: [] for k in ("time", "qpos", "xpos", "xquat", "ctrl", "cpg", "joint_angle", "sensors", "contacts")}
    for i in range(T):
        t = i / FPS
        noise = 0.9 * noise + 0.1 * rng.normal(0.0, 1.0, model.nu)
        cpg = np.maximum(0.0, np.sin(2 * np.pi * 1.5 * t - phase))
        ctrl = np.clip(np.concatenate([np.sin(2 * np.pi * 1.5 * t - phase), [np.sin(2 * np.pi * t)]]) + noise, -1, 1)
        data.ctrl[:] = ctrl
        touching = np.zeros((2, 4))
        for c in data.contact[: data.ncon]:
            for k, g in enumerate(feet):
                if {c.geom1, c.geom2} == {g, floor}:
                    touching[0, k] = 1.0
        rec["time"].append(t)
        rec["qpos"].append(data.qpos.copy())
        rec["xpos"].append(data.xpos.copy())
        rec["xquat"].append(data.xquat.copy())
        rec["ctrl"].append(ctrl.copy())
        rec["cpg"].append(np.stack([cpg, np.zeros(n_dof)]))
        rec["joint_angle"].append(np.stack([data.qpos[model.jnt_qposadr[c0_joints]], np.zeros(n_dof)]))
        rec["sensors"].append(np.zeros((2, 2, 3)))
        rec["contacts"].append(touching)
        for _ in range(SUBSTEPS):
            mujoco.mj_step(model, data)
    arrays = {k: np.asarray(v, dtype=float) for k, v in rec.items()}
    meta = {"scenario": "fixture", "pattern": 1, "generation": 7, "fitness": 1.234,
            "creature": "fixture-salamander", "fps": FPS, "n_creatures": 2,
            "body_names": [model.body(b).name for b in range(model.nbody)]}
    if water:
        meta["water_surface_z"] = 0.05
    return model, arrays, meta


def make_world(seconds: float = 3.0, water: bool = False, seed: int = 0) -> tuple[mujoco.MjModel, Trajectory]:
    """(model, trajectory) of a really simulated fixture world."""
    model, arrays, meta = _simulate(seconds, water, seed)
    traj = Trajectory(**{k: v.copy() for k, v in arrays.items()}, lights=[dict(L) for L in LIGHTS], meta=dict(meta))
    return model, traj
