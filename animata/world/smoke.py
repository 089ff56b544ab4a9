"""Can a world run at all? One cheap look before the first generation, so that a world no
individual can live in is refused in one line instead of evolving a population of -inf.

For every start pattern: forward kinematics at the start pose (no creature inside another or
inside an obstacle), then a short stretch of physics at zero control, which must stay finite and
draw no MuJoCo warning (a NaN gear, an absurd mass or timestep show here). A few milliseconds a
pattern (docs/robustness.md); the evaluator still flags an individual that diverges later.
"""
from __future__ import annotations

import mujoco
import numpy as np

from animata.errors import UserError
from animata.world.builder import World

SMOKE_S = 0.25  # seconds of physics at zero control per pattern
OVERLAP_M = 0.005  # a start this deep in another body is a contact, not an overlap
_WARNINGS = {mujoco.mjtWarning.mjWARN_BADQACC: "its accelerations became NaN or huge",
             mujoco.mjtWarning.mjWARN_BADQVEL: "its velocities became NaN or huge",
             mujoco.mjtWarning.mjWARN_BADQPOS: "its positions became NaN or huge"}


def check_world(world: World, what: str = "") -> None:
    """UserError (one line) naming the pattern and the cause, when `world` cannot run."""
    m, sc = world.model, world.scenario
    where = what or sc.source or sc.name
    owner = np.full(m.ngeom, -1)
    for k, geoms in enumerate(world.creature_geoms):
        owner[geoms] = k
    obstacle = set(int(g) for g in world.obstacle_geoms)
    d = mujoco.MjData(m)
    steps = max(1, int(round(SMOKE_S / m.opt.timestep)))
    for p, pat in enumerate(sc.patterns):
        mujoco.mj_resetData(m, d)
        d.qpos[:] = world.initial_qpos(p)
        mujoco.mj_forward(m, d)
        for (g1, g2), dist in zip(np.asarray(d.contact.geom[:d.ncon]), np.asarray(d.contact.dist[:d.ncon])):
            if dist >= -OVERLAP_M:
                continue
            k1, k2 = owner[g1], owner[g2]
            if k1 >= 0 and k2 >= 0 and k1 != k2:
                raise UserError(f"{where}: pattern {p} ({pat.name}) starts creatures {min(k1, k2)} and {max(k1, k2)} "
                                f"inside each other ({-dist:.3g} m deep; creatures.spacing = {sc.spacing:g} body "
                                "lengths): space them further apart")
            hit = int(g2) if k1 >= 0 else int(g1) if k2 >= 0 else -1
            if hit in obstacle:
                j = int(np.flatnonzero(world.obstacle_geoms == hit)[0])
                o = sc.obstacles[j]
                raise UserError(f"{where}: pattern {p} ({pat.name}) starts the creature inside obstacles[{j}] "
                                f"(pos {list(o.pos)}, size {list(o.size)}; {-dist:.3g} m deep): move the obstacle "
                                "or the pattern's start")
        d.ctrl[:] = 0.0
        for _ in range(steps):
            mujoco.mj_step(m, d)
            if any(d.warning[w].number for w in _WARNINGS):
                break
        bad = [why for w, why in _WARNINGS.items() if d.warning[w].number]
        if bad or not (np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()):
            raise UserError(f"{where}: pattern {p} ({pat.name}) cannot run: at zero control the simulation "
                            f"diverges within {SMOKE_S:g} s ({bad[0] if bad else 'its state is not finite'}); "
                            f"check the scenario's values (gravity {sc.gravity:g}, start {list(pat.start)}) and the "
                            "creature's (gear, masses, sizes)")
