"""Air resistance: quadratic drag on every creature body, vectorised over the batch.

MuJoCo's own fluid model (opt.density) doubled the cost of a physics step for the salamander
(measured: 6.2k vs 13k mj_step/s), for a force that is tiny at walking speed. Instead each body
feels F = -1/2 rho Cd A |v| v at its centre of mass, with A the cross-section of the sphere of the
body's volume (mass / density) and Cd = 1; applied through xfrc_applied once per control period.
"""
from __future__ import annotations

import numpy as np


class Air:
    def __init__(self, model, bodies: list[int], density: float = 1.2, cd: float = 1.0,
                 body_density: float = 1000.0):
        self.bodies = np.asarray(bodies, dtype=np.int64)
        self.root = model.body_rootid[self.bodies]
        vol = model.body_mass[self.bodies] / body_density
        area = np.pi * (3.0 * vol / (4.0 * np.pi)) ** (2.0 / 3.0)
        self.k = 0.5 * density * cd * area  # (nb,)
        self.nbody = model.nbody

    def forces(self, xipos: np.ndarray, cvel: np.ndarray, subtree_com: np.ndarray, out: np.ndarray) -> None:
        """Write drag into out (nsim, nbody, 6) for the creature bodies (force only, at the CoM)."""
        b = self.bodies
        w = cvel[:, b, :3]
        v = cvel[:, b, 3:] + np.cross(w, xipos[:, b] - subtree_com[:, self.root])
        speed = np.sqrt((v * v).sum(axis=-1, keepdims=True))
        out[:, b, :3] = -self.k[None, :, None] * speed * v
        out[:, b, 3:] = 0.0
