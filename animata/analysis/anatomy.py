"""Spine, legs and feet of any creature, found from the creature convention (docs/creature.md).

Works on a compiled world model where creature k's names carry the prefix ``c{k}/`` (or on a
creature model alone, ``prefix=""``). The rule, in the model's kinematic tree:

* **Feet** are the geoms whose name starts with ``foot``.
* **Legs**: a child subtree of a spine body that holds exactly one foot geom is a leg ending
  in that foot.
* **Spine**: the chain of bodies that starts at the root and, at each body, goes on into the
  child subtree that is not a leg and holds the most bodies (ties: the first in file order).
  It ends at a body with no such child.
* **Lateral spine hinges**: on each spine body after the root, the driven (motor) hinge whose axis is
  the most vertical in the default pose (|axis . z| >= 0.9): the side-to-side bending that
  makes a body wave. Head to tail.

Body-wave metrics (body frequency, phase lags, waves per body length, wave type) need at least
two lateral spine hinges; a creature with fewer gets ``wave_reason``, one line saying why
(e.g. a box walker whose root's children are all legs). Limb metrics need feet only.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

VERTICAL_AXIS = 0.9  # |axis . z| at or above which a hinge counts as lateral (yaw) bending
MIN_WAVE_JOINTS = 2


@dataclass
class Anatomy:
    root: int  # body id
    spine: list[int]  # body ids, root first, head to tail
    lateral: list[int]  # joint ids of the lateral spine hinges, head to tail
    lateral_names: list[str]  # their names without the prefix
    legs: dict[str, list[int]] = field(default_factory=dict)  # foot geom name (no prefix) -> body ids of the leg
    feet: list[str] = field(default_factory=list)  # foot geom names, no prefix, model order
    wave_reason: str | None = None  # why there are no body-wave metrics (None: there are)

    @property
    def has_wave(self) -> bool:
        return self.wave_reason is None


def _names(model, obj) -> list[str]:
    import mujoco
    n = {"body": (model.nbody, mujoco.mjtObj.mjOBJ_BODY), "geom": (model.ngeom, mujoco.mjtObj.mjOBJ_GEOM),
         "joint": (model.njnt, mujoco.mjtObj.mjOBJ_JOINT)}[obj]
    return [mujoco.mj_id2name(model, n[1], i) or "" for i in range(n[0])]


def find_anatomy(model, prefix: str = "c0/", data=None) -> Anatomy:
    """The spine, legs and feet of the creature whose names start with ``prefix``."""
    import mujoco
    bnames, gnames, jnames = _names(model, "body"), _names(model, "geom"), _names(model, "joint")
    bodies = [b for b in range(1, model.nbody) if bnames[b].startswith(prefix)]
    if not bodies:
        raise ValueError(f"no bodies named {prefix}... in the model")
    inside = set(bodies)
    roots = [b for b in bodies if model.body_parentid[b] not in inside]
    root = roots[0]
    children: dict[int, list[int]] = {b: [] for b in bodies}
    for b in bodies:
        p = int(model.body_parentid[b])
        if p in inside:
            children[p].append(b)

    def subtree(b: int) -> list[int]:
        out, stack = [], [b]
        while stack:
            x = stack.pop()
            out.append(x)
            stack.extend(reversed(children[x]))
        return sorted(out)

    feet_of: dict[int, list[int]] = {}
    for g in range(model.ngeom):
        if gnames[g].startswith(prefix + "foot"):
            feet_of.setdefault(int(model.geom_bodyid[g]), []).append(g)

    def feet_in(sub: list[int]) -> list[int]:
        return [g for b in sub for g in feet_of.get(b, [])]

    spine, legs, b = [root], {}, root
    while True:
        nxt, best = None, -1
        for c in children[b]:
            sub = subtree(c)
            f = feet_in(sub)
            if len(f) == 1:
                legs[gnames[f[0]][len(prefix):]] = sub
                continue
            if len(sub) > best:
                nxt, best = c, len(sub)
        if nxt is None:
            break
        spine.append(nxt)
        b = nxt
    if data is None:
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
    driven = {int(model.actuator_trnid[a, 0]) for a in range(model.nu)
              if int(model.actuator_trntype[a]) == int(mujoco.mjtTrn.mjTRN_JOINT)}
    lateral = []
    for b in spine[1:]:
        hinges = [j for j in range(model.body_jntadr[b], model.body_jntadr[b] + model.body_jntnum[b])
                  if int(model.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_HINGE) and j in driven]
        if not hinges:
            continue
        vert = [abs(float(data.xaxis[j][2])) for j in hinges]
        i = int(np.argmax(vert))
        if vert[i] >= VERTICAL_AXIS:
            lateral.append(hinges[i])
    feet = [gnames[g][len(prefix):] for g in range(model.ngeom) if gnames[g].startswith(prefix + "foot")]
    reason = None
    if len(lateral) < MIN_WAVE_JOINTS:
        if len(spine) == 1:
            why = ("no spine: every child body of the root is a leg (a subtree holding one foot* geom)"
                   if children[root] else "no spine: the root has no child bodies")
        else:
            why = (f"the spine ({len(spine)} bodies from the root) has {len(lateral)} lateral hinge(s) with a "
                   f"vertical axis")
        reason = f"{why}; body-wave metrics need at least {MIN_WAVE_JOINTS} lateral spine hinges"
    return Anatomy(root=root, spine=spine, lateral=lateral, lateral_names=[jnames[j][len(prefix):] for j in lateral],
                   legs=legs, feet=feet, wave_reason=reason)
