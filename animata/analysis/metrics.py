"""The one definition of each headline metric, used by every product.

The video caption, the viewer's facts panel, the glTF's ``asset.extras.facts``, the plots and
``animata analyze`` all take speed and duty factors from here (docs/scenarios.md, "Gait
analysis", gives the definitions). numpy only: importable before ``mujoco``.

* **Body length** L: the creature's extent along its root's x axis in its default pose
  (``CreatureInfo.length_m``, stored in a trajectory's ``meta["creature_length_m"]``).
* **Speed** (body lengths/s): the net horizontal displacement of the creature's centre of mass
  (the mass-weighted mean of its bodies' frame origins, :func:`centre_of_mass`) from the first
  to the last frame, divided by the episode's duration and by L. A detour or a wiggle in place
  does not count; the whole episode counts.
* **Duty factor** of a foot: the fraction of the frames of the gait window in which the foot
  touches the ground. The gait window leaves out the start-up transient: the first
  ``GAIT_SKIP_S`` = 1 s (at most a quarter of the episode), see :func:`gait_start`.
"""
from __future__ import annotations

import math

import numpy as np

GAIT_SKIP_S = 1.0  # seconds of start-up transient left out of the gait metrics


def gait_start(n_frames: int, fps: float, skip_s: float | None = GAIT_SKIP_S) -> int:
    """First frame of the gait window: ``skip_s`` seconds in (None: ``GAIT_SKIP_S``), at most a
    quarter of the episode."""
    skip_s = GAIT_SKIP_S if skip_s is None else skip_s
    return int(min(int(round(skip_s * fps)), n_frames // 4))


def centre_of_mass(xpos: np.ndarray, masses: np.ndarray) -> np.ndarray:
    """(T, 3) mass-weighted mean of the bodies' frame origins. xpos (T, n, 3), masses (n,)."""
    m = np.asarray(masses, float)
    return (np.asarray(xpos, float) * m[None, :, None]).sum(axis=1) / m.sum()


def net_displacement_m(path: np.ndarray) -> float:
    """Horizontal distance from the first to the last point of a (T, 2 or 3) path."""
    xy = np.asarray(path)[:, :2]
    return float(np.linalg.norm(xy[-1] - xy[0])) if len(xy) else 0.0


def duration_s(n_frames: int, fps: float) -> float:
    return (n_frames - 1) / fps if n_frames > 1 else 0.0


def speed_bl_s(path: np.ndarray, fps: float, length_m: float) -> float:
    """Net horizontal displacement of ``path`` over the duration, in body lengths per second."""
    d = duration_s(len(path), fps)
    return net_displacement_m(path) / d / length_m if d > 0 and length_m > 0 else math.nan


def duty_factors(contacts: np.ndarray, start: int = 0) -> np.ndarray:
    """Fraction of the frames from ``start`` on in which each foot touches the ground.
    contacts (T, n_feet) of 0/1 -> (n_feet,)."""
    c = np.asarray(contacts, dtype=float)[start:] > 0.5
    return c.mean(axis=0) if len(c) else np.zeros(c.shape[1:])


def _creature_bodies(model, k: int) -> list[int]:
    pre = f"c{k}/"
    out = [b for b in range(model.nbody) if model.body(b).name.startswith(pre)]
    if not out and k == 0:  # a creature model on its own: every body but the world
        out = list(range(1, model.nbody))
    return out


def foot_names(model, traj, k: int = 0) -> list[str]:
    """Names of creature k's feet in the order of ``traj.contacts[:, k]`` (no ``c{k}/`` prefix)."""
    feet = traj.meta.get("feet")
    if feet:
        return list(feet)
    pre = f"c{k}/"
    return [model.geom(g).name[len(pre):] for g in range(model.ngeom) if model.geom(g).name.startswith(pre + "foot")]


def headline(model, traj, k: int = 0, length_m: float | None = None, skip_s: float = GAIT_SKIP_S) -> dict:
    """Speed and duty factors of creature k in ``traj``, by the definitions above.

    ``length_m`` defaults to ``meta["creature_length_m"]``; pass the renderer's estimate for a
    trajectory without it. Returns ``speed_bl_s``, ``speed_m_s``, ``net_displacement_m``,
    ``duration_s``, ``body_length_m``, ``duty_factor`` ({foot: fraction}), ``mean_duty_factor``,
    ``gait_from_s`` (start of the gait window).
    """
    fps = traj.fps
    T = len(traj.time)
    L = float(length_m if length_m is not None else traj.meta["creature_length_m"])
    bodies = _creature_bodies(model, k)
    com = centre_of_mass(traj.xpos[:, bodies], model.body_mass[bodies])
    dur = duration_s(T, fps)
    net = net_displacement_m(com)
    out = {"duration_s": dur, "body_length_m": L, "net_displacement_m": net,
           "speed_m_s": net / dur if dur > 0 else math.nan, "speed_bl_s": speed_bl_s(com, fps, L)}
    start = gait_start(T, fps, skip_s)
    con = np.asarray(traj.contacts)
    con = con[:, k] if con.ndim == 3 and con.shape[1] > k else np.zeros((T, 0))
    duty = duty_factors(con, start)
    names = foot_names(model, traj, k)
    out["duty_factor"] = {(names[i] if i < len(names) else f"foot{i}"): float(v) for i, v in enumerate(duty)}
    out["mean_duty_factor"] = float(duty.mean()) if len(duty) else math.nan
    out["gait_from_s"] = start / fps
    return out


DEFINITIONS = {
    "speed_bl_s": "net horizontal displacement of the centre of mass, first to last frame, / duration / body length",
    "within_1bl_s": "time the centre of mass spends within one body length (horizontally) of the destination",
    "within_1bl_last_half": "share of the frames of the episode's second half with the centre of mass within one "
                            "body length of the destination: near 1 = it stays (or circles) there, 0 = it is "
                            "elsewhere at the end or walked on past",
    "duty_factor": "fraction of frames with the foot on the ground, from t = 1 s (at most a quarter of the "
                   "episode: the start-up is left out) to the end",
}
