"""The fluid a scenario's creatures move in, as force models applied through xfrc_applied: our own
water (with a surface, animata.world.water) or our own air drag (animata.world.air), or none."""
from __future__ import annotations

import numpy as np

from animata.world.builder import World


def fluids(world: World):
    """(water, air) of the world's scenario, at most one of them not None."""
    bodies = world.creature_bodies.ravel().tolist()
    if world.scenario.has_water:
        from animata.world.water import Water
        return Water(world.model, world.scenario.water_surface, world.scenario.water_density, bodies=bodies), None
    if world.scenario.air_density > 0:
        from animata.world.air import Air
        return None, Air(world.model, bodies, density=world.scenario.air_density)
    return None, None


def apply_forces(water, air, xfrc: np.ndarray, geom_xpos, geom_xmat, xpos, cvel, subtree_com, xipos) -> None:
    """Write the fluid's forces on every body into xfrc ((n, nbody, 6), a view into the
    simulations' xfrc_applied); nothing without a fluid."""
    if water is not None:
        xfrc[...] = water.forces(geom_xpos, geom_xmat, xpos, cvel, subtree_com, xipos=xipos)
    elif air is not None:
        air.forces(xipos, cvel, subtree_com, xfrc)
