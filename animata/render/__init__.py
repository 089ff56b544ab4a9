"""The render room: every result becomes animation (video, glTF, HTML viewer, plots).

Entry point: :func:`animata.render.products.render_products`. Call
:func:`animata.render.gl.setup` before anything imports ``mujoco`` (the CLI does), so the
video can use a headless OpenGL backend in-process.

This module holds the small world readouts that every product shares. It imports numpy only
(never mujoco), so that ``animata.render.gl`` can be imported before ``mujoco``.
"""
from __future__ import annotations

import re

import numpy as np

from animata.quaternion import quat_mul, quat_rotate  # re-exported: the products import them from here

__all__ = ["creature_bodies", "creature_ids", "root_body", "light_list", "light_rgb", "obstacle_bodies",
           "body_length", "facts", "CREATURE_TINTS", "tint_swarm", "quat_rotate", "quat_mul", "geom_world_pose", "FAR_LIGHT_M"]

# A light farther than this from the creature's start is drawn at its direction on the edge of
# the view (video: a clamped ghost marker + an arrow; plots: an arrow on the border).
FAR_LIGHT_M = 4.0


CREATURE_TINTS = [(0.85, 0.45, 0.15), (0.2, 0.45, 0.9), (0.3, 0.75, 0.3), (0.8, 0.3, 0.7), (0.9, 0.8, 0.2),
                  (0.2, 0.75, 0.8), (0.6, 0.35, 0.2), (0.55, 0.55, 0.6)]


def tint_swarm(m) -> None:
    """In a world of several creatures, each creature k gets its own colour (creature 0 keeps its own)."""
    ks = creature_ids(m)
    if len(ks) < 2:
        return
    for k in ks[1:]:
        rgb = np.array(CREATURE_TINTS[k % len(CREATURE_TINTS)])
        bodies = set(creature_bodies(m, k))
        for g in range(m.ngeom):
            if m.geom_bodyid[g] in bodies:
                shade = float(np.mean(m.geom_rgba[g, :3])) / 0.6  # keep the file's light/dark parts
                m.geom_rgba[g, :3] = np.clip(rgb * min(1.3, max(0.6, shade)), 0, 1)
                m.geom_matid[g] = -1


def _name(model, kind: str, i: int) -> str:
    return getattr(model, kind)(i).name


def creature_ids(model) -> list[int]:
    """Sorted creature indices k present as bodies named "c{k}/..."."""
    ks = set()
    for b in range(model.nbody):
        m = re.match(r"c(\d+)/", _name(model, "body", b))
        if m:
            ks.add(int(m.group(1)))
    return sorted(ks)


def creature_bodies(model, k: int = 0) -> list[int]:
    """Body ids of creature k, in model (tree) order."""
    return [b for b in range(model.nbody) if _name(model, "body", b).startswith(f"c{k}/")]


def root_body(model, k: int = 0) -> int:
    """The body of creature k attached to the world (its free-floating root)."""
    bodies = creature_bodies(model, k)
    if not bodies:
        raise ValueError(f"no bodies named c{k}/... in the model")
    roots = [b for b in bodies if model.body_parentid[b] == 0]
    return roots[0] if roots else bodies[0]


def obstacle_bodies(model) -> list[int]:
    return [b for b in range(model.nbody) if _name(model, "body", b).startswith("obstacle/")]


def light_rgb(brightness: float) -> tuple[float, float, float]:
    """Destination lights (B_r > 0) green to yellow (weaker), obstacle lights (B_r <= 0) red."""
    if brightness > 0:
        b = float(min(1.0, brightness))
        return (1.0 - 0.8 * b, 1.0, 0.15)
    return (1.0, 0.15, 0.1)


def light_list(model, traj) -> list[dict]:
    """Lights from the trajectory (pos, brightness) with a name, a display colour and the site id."""
    out = []
    for j, L in enumerate(traj.lights or []):
        name = f"light/{j}"
        site = -1
        for s in range(model.nsite):
            if _name(model, "site", s) == name:
                site = s
        br = float(L.get("brightness", 1.0))
        out.append({"name": name, "pos": np.asarray(L["pos"], dtype=float), "brightness": br,
                    "rgb": light_rgb(br), "site": site})
    if not out:  # no list in the trajectory: fall back to the sites of the model
        for s in range(model.nsite):
            nm = _name(model, "site", s)
            if nm.startswith("light/"):
                b = model.site_bodyid[s]
                pos = traj.xpos[0, b] + quat_rotate(traj.xquat[0, b], model.site_pos[s])
                out.append({"name": nm, "pos": pos, "brightness": 1.0, "rgb": light_rgb(1.0), "site": s})
    return out


def geom_world_pose(model, traj, frame: int, g: int) -> tuple[np.ndarray, np.ndarray]:
    b = model.geom_bodyid[g]
    pos = traj.xpos[frame, b] + quat_rotate(traj.xquat[frame, b], model.geom_pos[g])
    return pos, quat_mul(traj.xquat[frame, b], model.geom_quat[g])


def body_length(model, traj, k: int = 0) -> float:
    """Creature k's length at frame 0 (meta["body_length"] when given, else from its geoms)."""
    if k == 0 and traj.meta.get("body_length"):
        return float(traj.meta["body_length"])
    bodies = set(creature_bodies(model, k))
    geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] in bodies]
    if not geoms:
        return 1.0
    c = np.array([geom_world_pose(model, traj, 0, g)[0] for g in geoms])
    r = np.array([_geom_halfsize(model, g) for g in geoms])
    d = np.linalg.norm(c[:, None] - c[None], axis=-1) + r[:, None] + r[None]
    return float(d.max())


def _geom_halfsize(model, g: int) -> float:
    s = model.geom_size[g]
    t = int(model.geom_type[g])
    if t == 2:  # sphere
        return float(s[0])
    if t == 3:  # capsule along z: radius + half length (its ends)
        return float(s[0] + s[1])
    return float(model.geom_rbound[g])


def facts(model, traj) -> dict:
    """The few numbers every product shows: scenario, creature, generation, fitness (the run's, over
    every pattern, and this pattern's own term), duration,
    speed and duty factors of creature 0. Speed and duty factors come from
    :func:`animata.analysis.metrics.headline`, the definitions ``animata analyze`` uses too."""
    from animata.analysis import metrics

    m = traj.meta
    out = {k: m[k] for k in ("scenario", "pattern", "generation", "fitness", "creature") if k in m}
    if "pattern_fitness" in m:  # this pattern's own share V * L of the run's fitness (eq. 13)
        out["pattern_fitness"] = float(m["pattern_fitness"])
    duration = float(traj.time[-1] - traj.time[0]) if len(traj.time) > 1 else 0.0
    out["duration_s"] = round(duration, 3)
    out["fps"] = traj.fps
    if creature_ids(model):
        L = float(m["creature_length_m"]) if m.get("creature_length_m") else body_length(model, traj, 0)
        h = metrics.headline(model, traj, 0, length_m=L)
        out["body_length_m"] = round(L, 4)
        out["distance_m"] = round(h["net_displacement_m"], 4)
        if duration > 0 and np.isfinite(h["speed_bl_s"]):
            out["speed_bl_s"] = round(h["speed_bl_s"], 4)
        if h["duty_factor"]:
            out["duty_factor"] = {k: round(v, 4) for k, v in h["duty_factor"].items()}
            out["duty_from_s"] = round(h["gait_from_s"], 3)
        out["definitions"] = dict(metrics.DEFINITIONS)
    return out
