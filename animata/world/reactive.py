"""The reactive (added-mass) forces of water, beside the resistive ones of animata.world.water.

Lighthill's large-amplitude elongated-body theory (Lighthill 1971, Proc. R. Soc. B 179:125), cut
into the water's elements. Per element, with ``M_a`` its lateral added mass (rho pi w^2 per unit
length of its section, docs/water.md) times its submerged fraction ``f``, and ``P = M_a v`` the
momentum of the water it carries:

* distributed: ``F_r = -dP/dt`` (the section's added mass and its rate of change, the frame's
  rotation and the change of ``f`` at the surface included) and the couple ``P x v`` (Munk's; with
  the trailing edge's force it is what the convective term of the theory, ``d/ds (m u w n - 1/2 m
  w^2 t)``, integrates to element by element);
* at a trailing edge (a tail tip) the momentum the body sheds into its wake,
  ``F_tail = f (-u+ m q + 1/2 (q . m q) t)``, ``m`` the added mass per unit length of the tip's
  section, ``q`` the tip's lateral velocity, ``t`` the axis towards the body, ``u+ = max(v . t, 0)``.

Over a steady stroke the distributed term averages to zero (it is a time derivative of a periodic
momentum): the mean thrust of the theory is the trailing edge's.

Stability. The added mass of a neutrally buoyant slender section equals its own mass, so ``-M_a a``
from the last period's acceleration fed back explicitly would flip sign every period and grow.
Instead each call solves the element's own equation implicitly, ``m a = F_o + F_r``,
``F_r = -(M_a a + dM_a/dt v)``: ``F_r = -C F_o - (1 - C) X``, ``C = M_a (m + M_a)^-1`` (per axis),
``X = dP/dt - M_a a``, the other forces estimated from the last period as ``F_o = m a - F_r,prev``
brought up to date by the change of the water's own resistive force (known now).
It is a relaxation towards ``F_r = -dP/dt``, with gain ``<= max C < 1`` on every mode of a jointed
body whose element masses lump its inertia from below (docs/water.md): it settles, never rings.
"""
from __future__ import annotations

import mujoco
import numpy as np

from animata.world.water import _cross, _dot


def trailing_edges(model: mujoco.MjModel, qpos: np.ndarray, creatures: list[tuple[list[int], np.ndarray]],
                   water) -> list[tuple[int, int]]:
    """(geom, sign) of each creature's tail tip: of its water geoms' long-axis ends, the one farthest
    from its head (the mean of its sensor sites), in the pose qpos. creatures: (geom ids, site ids)."""
    d = mujoco.MjData(model)
    d.qpos[:] = qpos
    mujoco.mj_kinematics(model, d)
    out = []
    ok = set(int(g) for g in water.e_geom[~water.e_sphere])
    for geoms, sites in creatures:
        head = d.site_xpos[np.asarray(sites, dtype=int)].mean(axis=0)
        best = None
        for g in geoms:
            if int(g) not in ok:
                continue
            el = np.flatnonzero(water.e_geom == g)
            axis = int(water.e_axis[el[0]])
            R = d.geom_xmat[g].reshape(3, 3)
            for sign in (1, -1):
                end = np.max(sign * water.e_off[el] + 0.5 * water.e_len[el])
                tip = d.geom_xpos[g] + sign * end * R[:, axis]
                dist = float(np.linalg.norm(tip - head))
                if best is None or dist > best[0]:
                    best = (dist, int(g), sign)
        if best is not None:
            out.append(best[1:])
    return out


class Reactive:
    """The reactive forces of one Water, with the history they need: per simulation and element, its
    last velocity v, momentum P and G = (m v - P) / T + F (F its last force but the trailing edge's)."""

    def __init__(self, water, period: float, edges: list[tuple[int, int]]):
        self.water, self.period = water, float(period)
        # the whole reactive pass computes in float32 (half the bytes of float64, as on the device;
        # measured 2.7x faster per (nsim, 3, ne) operation); the resistive model alone keeps float64
        self.w32 = water.in_float32()
        self.ma = water.e_ma.T.astype(np.float32)  # (3, ne) added mass along (long axis, normal 1, normal 2)
        self.m = water.e_mass.astype(np.float32)
        self.m_T = self.m / np.float32(period)
        self.m_g = self.m * np.float32(water.gravity)
        tips = []
        for g, sign in edges:
            el = np.flatnonzero(water.e_geom == g)
            if el.size == 0 or water.e_sphere[el[0]]:
                raise ValueError(f"trailing edge on geom {g}: not a slender geom of this water")
            e = int(el[np.argmax(sign * water.e_off[el])])
            tips.append((e, float(sign * 0.5 * water.e_len[e]), float(sign)))
        self.t_elem = np.array([t[0] for t in tips], dtype=int)
        self.t_lever = np.array([t[1] for t in tips], dtype=np.float32)  # tip - element centre, along the axis
        self.t_sign = np.array([t[2] for t in tips], dtype=np.float32)
        # added mass per unit length of the tip's section (the last slice's mean section)
        self.t_m = (water.e_ma[self.t_elem, 1:] / water.e_len[self.t_elem, None]).T.astype(np.float32)
        self._n = 0
        self._alloc(0)

    def _alloc(self, n: int) -> None:
        """Room for n simulations' history; the rows already there keep theirs, new rows are fresh."""
        hist = np.zeros((n, 3, 3, self.water.nelem), dtype=np.float32)  # (sim, [v, G, P], component, element)
        fresh = np.ones(n, dtype=bool)
        if self._n:
            hist[:self._n], fresh[:self._n] = self.hist, self.fresh
        self._n, self.hist, self.fresh = n, hist, fresh

    @property
    def F_prev(self) -> np.ndarray:
        """(nsim, 3, ne) the last distributed force less what the water's resistive model gave."""
        return self.hist[:, 1] - (self.m * self.hist[:, 0] - self.hist[:, 2]) / self.period

    def reset(self) -> None:
        self.fresh[:] = True

    def _rows(self, rows: slice | None, nsim: int) -> slice:
        start = 0 if rows is None or rows.start is None else rows.start
        if start + nsim > self._n:  # more simulations than before: room for them, fresh
            self._alloc(start + nsim)
        return slice(start, start + nsim)

    def tail_forces(self, E, v, w, f):
        """(nsim, 3, nt) force at each trailing edge and (nsim, 3, nt) the tip's offset from its
        element's centre."""
        e = self.t_elem
        E0, E1, E2 = E[:, 0][..., e], E[:, 1][..., e], E[:, 2][..., e]
        lever = E0 * self.t_lever
        vt = v[..., e] + _cross(w[..., e], lever)
        t = -E0 * self.t_sign  # towards the body
        u = np.maximum(_dot(t, vt), 0.0)
        q1, q2 = _dot(E1, vt), _dot(E2, vt)
        mq1, mq2 = self.t_m[0] * q1, self.t_m[1] * q2
        fe = f[..., e]
        F = (-(u * fe))[:, None] * (E1 * mq1[:, None] + E2 * mq2[:, None]) \
            + t * (0.5 * fe * (mq1 * q1 + mq2 * q2))[:, None]
        return F, lever

    def forces(self, out, geom_xpos, geom_xmat, xpos, cvel, subtree_com, xipos, rows):
        """xfrc_applied (into out) of the resistive and reactive forces: one pass in the element
        frames, (nsim, 3 axes, ne) arrays, the history projected on the frames in one product."""
        W, T = self.w32, np.float32(self.period)
        f32 = np.float32
        p, E, v, w = W._state(geom_xpos.astype(f32), geom_xmat.astype(f32), cvel.astype(f32),
                              subtree_com.astype(f32))
        f, vt, v1, v2, ft, f1, f2, krot = W._resistive(p, E, v, w)
        n = p.shape[0]
        rows = self._rows(rows, n)
        vl = np.stack((vt, v1, v2), axis=1)  # (n, 3 axes, ne)
        ma = f[:, None] * self.ma
        Pl = ma * vl  # momentum of the water carried, element frame
        Fw = np.stack((ft, f1, f2), axis=1)
        Fw += (W._buoy * f)[:, None] * E[:, :, 2]  # buoyancy on the element's axes
        P = E[:, 0] * Pl[:, 0:1] + E[:, 1] * Pl[:, 1:2] + E[:, 2] * Pl[:, 2:3]  # world
        H = self.hist[rows]
        fresh = self.fresh[rows]
        if fresh.any():  # no history yet: no acceleration, no change of momentum; known: F_w and gravity
            H[fresh, 0] = v[fresh]
            H[fresh, 1] = (self.m * v[fresh] - P[fresh]) / T
            H[fresh, 1, 2] += self.m_g  # the other forces at a start: the element's weight
            H[fresh, 2] = P[fresh]
            self.fresh[rows] = False
        # D[:, j, k] = E_j . H_k: the history on the element's axes
        # (elementwise, not einsum: a reduction's order may depend on the batch, and a replay of
        # one simulation must give the forces it had in the batch, bit for bit)
        D = (E[:, :, None, 0] * H[:, None, :, 0] + E[:, :, None, 1] * H[:, None, :, 1]
             + E[:, :, None, 2] * H[:, None, :, 2])
        mau = ma * D[:, :, 0]
        # F = F_w + F_r, F_r = -C Y - X (module docstring), on each axis j:
        #   Y_j = m (v_j - u_j) / T + F_w,j - (F_prev,j + F_w,prev,j) - X_j,  X_j = (m_j u_j - P_prev,j) / T
        Y = self.m_T * vl + Fw - D[:, :, 1] - mau / T
        Fl = Fw - (ma / (self.m + ma)) * Y - (mau - D[:, :, 2]) / T
        F = E[:, 0] * Fl[:, 0:1] + E[:, 1] * Fl[:, 1:2] + E[:, 2] * Fl[:, 2:3]
        Hn = self.hist[rows]
        Hn[:, 0] = v
        Hn[:, 1] = (self.m * v - P) / T + F
        Hn[:, 2] = P
        tau = _cross(P, v) - krot[:, None] * w  # Munk's couple and the rotational damping
        if self.t_elem.size:
            Ft, lever = self.tail_forces(E, v, w, f)
            F[..., self.t_elem] += Ft
            tau[..., self.t_elem] += _cross(lever, Ft)
        if xipos is None:
            com = W.xipos_from(geom_xmat.astype(f32), np.asarray(xpos, dtype=f32))
        else:
            com = np.asarray(xipos, dtype=f32)[:, W.b_list]
        com_e = com[:, W.e_brow].transpose(0, 2, 1)
        FT = np.concatenate([F, _cross(p - com_e, F) + tau], axis=1)
        out[:, W.b_list] = W._per_body(FT).transpose(0, 2, 1)
        return out
