"""The fluid a scenario's creatures move in, as force models applied through xfrc_applied: our own
water (with a surface, animata.world.water) or our own air drag (animata.world.air), or none."""
from __future__ import annotations

import numpy as np

from animata.world.builder import World


def fluids(world: World):
    """(water, air) of the world's scenario, at most one of them not None."""
    bodies = world.creature_bodies.ravel().tolist()
    sc = world.scenario
    if sc.has_water:
        from animata.world.water import Water
        if sc.water_model == "resistive":
            return Water(world.model, sc.water_surface, sc.water_density, bodies=bodies), None
        from animata.world.reactive import trailing_edges
        water = Water(world.model, sc.water_surface, sc.water_density, bodies=bodies)
        creatures = [(world.creature_geoms[k].tolist(), world.sensor_sites[k]) for k in range(world.n_creatures)]
        edges = trailing_edges(world.model, world.initial_qpos(0), creatures, water)
        return Water(world.model, sc.water_surface, sc.water_density, bodies=bodies, reactive=True,
                     period=world.dt, trailing_edges=edges), None
    if world.scenario.air_density > 0:
        from animata.world.air import Air
        return None, Air(world.model, bodies, density=world.scenario.air_density)
    return None, None


def apply_forces(water, air, xfrc: np.ndarray, geom_xpos, geom_xmat, xpos, cvel, subtree_com, xipos,
                 rows: slice | None = None) -> None:
    """Write the fluid's forces on every body into xfrc ((n, nbody, 6), a view into the
    simulations' xfrc_applied); nothing without a fluid. rows: which simulations these are (the
    reactive water keeps a history per simulation; default the first n)."""
    if water is not None:
        xfrc[...] = water.forces(geom_xpos, geom_xmat, xpos, cvel, subtree_com, xipos=xipos, rows=rows)
    elif air is not None:
        air.forces(xipos, cvel, subtree_com, xfrc)
