"""The scenario's fluid on the device: animata.world.water.Water and animata.world.air.Air as Warp
kernels writing xfrc_applied, one thread per (world, body), the body's elements summed in the
C engine's fixed order. The element tables are the C engine's own (Water precomputes them), so
both engines apply the same model (docs/water.md); only the precision (float32) differs."""
from __future__ import annotations

import numpy as np
import warp as wp


@wp.kernel
def water_forces(geom_xpos: wp.array2d(dtype=wp.vec3), geom_xmat: wp.array2d(dtype=wp.mat33),
                 cvel: wp.array2d(dtype=wp.spatial_vector), subtree_com: wp.array2d(dtype=wp.vec3),
                 xipos: wp.array2d(dtype=wp.vec3),
                 b_list: wp.array(dtype=wp.int32), slots: wp.array2d(dtype=wp.int32), n_slots: int,
                 e_geom: wp.array(dtype=wp.int32), e_cols: wp.array2d(dtype=wp.int32),
                 e_body: wp.array(dtype=wp.int32), e_root: wp.array(dtype=wp.int32),
                 e_off: wp.array(dtype=wp.float32), e_ext: wp.array2d(dtype=wp.float32),
                 e_box: wp.array(dtype=wp.int32), e_sphere: wp.array(dtype=wp.int32),
                 e_kt: wp.array(dtype=wp.float32), e_kn: wp.array2d(dtype=wp.float32),
                 e_krot: wp.array(dtype=wp.float32), e_rrot: wp.array(dtype=wp.float32),
                 e_mass: wp.array(dtype=wp.float32), e_inertia: wp.array(dtype=wp.float32),
                 e_buoy: wp.array(dtype=wp.float32),
                 surface_z: wp.float32, lin: wp.float32, hold: wp.float32,
                 reactive: int, period: wp.float32, grav: wp.float32, e_ma: wp.array(dtype=wp.vec3), e_tip: wp.array(dtype=wp.int32),
                 t_lever: wp.array(dtype=wp.float32), t_sign: wp.array(dtype=wp.float32),
                 t_m: wp.array(dtype=wp.vec2), fresh: wp.array2d(dtype=wp.int32),
                 v_prev: wp.array2d(dtype=wp.vec3), P_prev: wp.array2d(dtype=wp.vec3),
                 F_prev: wp.array2d(dtype=wp.vec3), W_prev: wp.array2d(dtype=wp.vec3),
                 xfrc: wp.array2d(dtype=wp.spatial_vector)):
    """Buoyancy, drag and rotational damping of one body (Water._forces, then the per-body sums), and
    with reactive != 0 the reactive forces of animata.world.reactive (its history per element in
    v_prev, P_prev, F_prev, W_prev, written by the element's own body's thread)."""
    w, i = wp.tid()
    new_start = False
    if reactive != 0:  # the history exists for every world only then (DeviceFluid._state)
        new_start = fresh[w, i] != 0
    body = b_list[i]
    com = xipos[w, body]
    F = wp.vec3(0.0, 0.0, 0.0)
    T = wp.vec3(0.0, 0.0, 0.0)
    for slot in range(n_slots):
        e = slots[i, slot]
        if e >= 0:
            g = e_geom[e]
            R = geom_xmat[w, g]
            c0 = e_cols[e, 0]
            c1 = e_cols[e, 1]
            c2 = e_cols[e, 2]
            E0 = wp.vec3(R[0, c0], R[1, c0], R[2, c0])  # long axis
            E1 = wp.vec3(R[0, c1], R[1, c1], R[2, c1])
            E2 = wp.vec3(R[0, c2], R[1, c2], R[2, c2])
            p = geom_xpos[w, g] + E0 * e_off[e]
            cv = cvel[w, e_body[e]]
            om = wp.spatial_top(cv)  # cvel = [angular; linear] about the root's subtree_com
            v = wp.spatial_bottom(cv) + wp.cross(om, p - subtree_com[w, e_root[e]])
            # submerged fraction at mid-hold
            rz0 = E0[2] * e_ext[e, 0]
            rz1 = E1[2] * e_ext[e, 1]
            rz2 = E2[2] * e_ext[e, 2]
            hz = wp.sqrt(rz0 * rz0 + rz1 * rz1 + rz2 * rz2)
            if e_box[e] != 0:
                hz = wp.abs(rz0) + wp.abs(rz1) + wp.abs(rz2)
            hz = wp.max(hz, wp.float32(1.0e-9))
            zc = p[2]
            if hold > wp.float32(0.0):
                zc = zc + wp.float32(0.5) * hold * v[2]
            u = wp.clamp((surface_z - (zc - hz)) / (wp.float32(2.0) * hz), wp.float32(0.0), wp.float32(1.0))
            f = u * u * (wp.float32(3.0) - wp.float32(2.0) * u)
            if e_box[e] != 0:
                f = u
            vt = wp.dot(E0, v)
            v1 = wp.dot(E1, v)
            v2 = wp.dot(E2, v)
            vn = wp.sqrt(v1 * v1 + v2 * v2)
            vabs = wp.sqrt(vt * vt + vn * vn)
            gain_t = wp.abs(vt) + lin
            gain_n = vn + lin
            if e_sphere[e] != 0:  # spheres are isotropic
                gain_t = vabs + lin
                gain_n = vabs + lin
            ft = -(e_kt[e] * gain_t * vt * f)
            f1 = -(e_kn[e, 0] * gain_n * v1 * f)
            f2 = -(e_kn[e, 1] * gain_n * v2 * f)
            krot = e_krot[e] * (wp.length(om) + lin / e_rrot[e]) * f
            if hold > wp.float32(0.0):
                # cap |F| <= m |v| / hold and |tau| <= I |w| / hold: no reversal within a hold
                fabs = wp.sqrt(ft * ft + f1 * f1 + f2 * f2)
                cap = e_mass[e] * vabs / hold
                sc = cap / wp.max(wp.max(fabs, cap), wp.float32(1.0e-30))
                ft = ft * sc
                f1 = f1 * sc
                f2 = f2 * sc
                krot = wp.min(krot, e_inertia[e] / hold)
            Fe = E0 * ft + E1 * f1 + E2 * f2 + wp.vec3(0.0, 0.0, e_buoy[e] * f)
            if reactive == 0:
                F = F + Fe
                T = T + wp.cross(p - com, Fe) - krot * om
            else:
                ma = e_ma[e]
                mt = f * ma[0]
                m1 = f * ma[1]
                m2 = f * ma[2]
                P = E0 * (mt * vt) + E1 * (m1 * v1) + E2 * (m2 * v2)
                vp = v
                Pp = P
                Fp = wp.vec3(0.0, 0.0, 0.0)
                Wp = wp.vec3(0.0, 0.0, e_mass[e] * grav)  # at a start the other forces are the weight
                if not new_start:
                    vp = v_prev[w, e]
                    Pp = P_prev[w, e]
                    Fp = F_prev[w, e]
                    Wp = W_prev[w, e]
                a = (v - vp) / period
                X = (P - Pp) / period - (E0 * (mt * wp.dot(E0, a)) + E1 * (m1 * wp.dot(E1, a))
                                         + E2 * (m2 * wp.dot(E2, a)))
                me = e_mass[e]
                Y = me * a - Fp + (Fe - Wp) - X
                Fr = -(E0 * (mt / (me + mt) * wp.dot(E0, Y)) + E1 * (m1 / (me + m1) * wp.dot(E1, Y))
                       + E2 * (m2 / (me + m2) * wp.dot(E2, Y))) - X
                v_prev[w, e] = v
                P_prev[w, e] = P
                F_prev[w, e] = Fr
                W_prev[w, e] = Fe
                tq = wp.cross(P, v) - krot * om  # Munk's couple and the rotational damping
                Fe = Fe + Fr
                k = e_tip[e]
                if k >= 0:  # a trailing edge: the momentum shed into the wake
                    lever = E0 * t_lever[k]
                    vtip = v + wp.cross(om, lever)
                    tt = E0 * (-t_sign[k])
                    u = wp.max(wp.dot(tt, vtip), wp.float32(0.0))
                    mq1 = t_m[k][0] * wp.dot(E1, vtip)
                    mq2 = t_m[k][1] * wp.dot(E2, vtip)
                    Ft = (E1 * mq1 + E2 * mq2) * (-(u * f)) + tt * (wp.float32(0.5) * f * (mq1 * wp.dot(E1, vtip)
                                                                                       + mq2 * wp.dot(E2, vtip)))
                    Fe = Fe + Ft
                    tq = tq + wp.cross(lever, Ft)
                F = F + Fe
                T = T + wp.cross(p - com, Fe) + tq
    if new_start:
        fresh[w, i] = 0
    xfrc[w, body] = wp.spatial_vector(F, T)


@wp.kernel
def air_forces(xipos: wp.array2d(dtype=wp.vec3), cvel: wp.array2d(dtype=wp.spatial_vector),
               subtree_com: wp.array2d(dtype=wp.vec3), bodies: wp.array(dtype=wp.int32),
               roots: wp.array(dtype=wp.int32), k: wp.array(dtype=wp.float32),
               xfrc: wp.array2d(dtype=wp.spatial_vector)):
    """Quadratic air drag at one body's centre of mass (Air.forces)."""
    w, j = wp.tid()
    b = bodies[j]
    cv = cvel[w, b]
    v = wp.spatial_bottom(cv) + wp.cross(wp.spatial_top(cv), xipos[w, b] - subtree_com[w, roots[j]])
    xfrc[w, b] = wp.spatial_vector(-k[j] * wp.length(v) * v, wp.vec3(0.0, 0.0, 0.0))


def _i32(a) -> wp.array:
    return wp.array(np.ascontiguousarray(a, dtype=np.int32))


def _f32(a) -> wp.array:
    return wp.array(np.ascontiguousarray(a, dtype=np.float32))


class DeviceFluid:
    """The world's fluid (Water, Air or none) as device tables and one kernel launch per call."""

    def __init__(self, water, air, model):
        self.water, self.air = water, air
        if water is not None and (water.surface_z is None or water.nelem == 0):
            self.water = water = None
        if water is not None:
            ne = water.nelem
            slots = np.where(water._slots >= ne, -1, water._slots)
            cols = np.stack([water.e_axis, water.e_oth[:, 0], water.e_oth[:, 1]], axis=1)
            self.n_bodies = len(water.b_list)
            self.n_slots = slots.shape[1]
            self.tables = dict(
                b_list=_i32(water.b_list), slots=_i32(slots), e_geom=_i32(water.e_geom), e_cols=_i32(cols),
                e_body=_i32(water.e_body), e_root=_i32(water.e_root), e_off=_f32(water.e_off),
                e_ext=_f32(water._ext_tn.T), e_box=_i32(water.e_box), e_sphere=_i32(water.e_sphere),
                e_kt=_f32(water.e_kt), e_kn=_f32(water.e_kn), e_krot=_f32(water.e_krot),
                e_rrot=_f32(water.e_rrot), e_mass=_f32(water.e_mass), e_inertia=_f32(water.e_inertia),
                e_buoy=_f32(water._buoy))
            self.surface_z = float(water.surface_z)
            self.lin = float(water.linear_speed)
            self.hold = -1.0 if water.hold is None else float(water.hold)
            r = water.reactive
            self.reactive = int(r is not None)
            self.period = float(r.period) if r is not None else 1.0
            self.grav = float(water.gravity)
            tip = np.full(ne, -1)
            if r is not None and r.t_elem.size:
                tip[r.t_elem] = np.arange(r.t_elem.size)
            nt = max(r.t_elem.size if r is not None else 0, 1)
            pad = lambda a, n: np.zeros(n) if a is None or not a.size else a  # noqa: E731
            self.tables.update(
                e_ma=wp.array(np.ascontiguousarray(water.e_ma, dtype=np.float32), dtype=wp.vec3),
                e_tip=_i32(tip), t_lever=_f32(pad(None if r is None else r.t_lever, nt)),
                t_sign=_f32(pad(None if r is None else r.t_sign, nt)),
                t_m=wp.array(np.ascontiguousarray(r.t_m.T if r is not None and r.t_elem.size else np.zeros((nt, 2)),
                                                  dtype=np.float32), dtype=wp.vec2))
            self._state_n = 0
        elif air is not None:
            self.n_bodies = len(air.bodies)
            self.air_tables = (_i32(air.bodies), _i32(air.root), _f32(air.k))

    def _state(self, nworld: int) -> None:
        """The reactive forces' history for nworld worlds (all of it fresh when it is new)."""
        if self._state_n == nworld:
            return
        ne, n = self.water.nelem, (nworld if self.reactive else 1)
        self.fresh = wp.ones((n, self.n_bodies), dtype=wp.int32)
        self.hist = [wp.zeros((n, ne), dtype=wp.vec3) for _ in range(4)]
        self._state_n = nworld

    def reset(self) -> None:
        """The worlds start over: the reactive forces forget their history."""
        if self.water is not None and self._state_n:
            self.fresh.fill_(1)

    @property
    def active(self) -> bool:
        return self.water is not None or self.air is not None

    def apply(self, d, nworld: int) -> None:
        """Write the fluid's forces into d.xfrc_applied for every world."""
        if self.water is not None:
            self._state(nworld)
            t = self.tables
            wp.launch(water_forces, dim=(nworld, self.n_bodies),
                      inputs=[d.geom_xpos, d.geom_xmat, d.cvel, d.subtree_com, d.xipos, t["b_list"], t["slots"],
                              self.n_slots, t["e_geom"], t["e_cols"], t["e_body"], t["e_root"], t["e_off"],
                              t["e_ext"], t["e_box"], t["e_sphere"], t["e_kt"], t["e_kn"], t["e_krot"],
                              t["e_rrot"], t["e_mass"], t["e_inertia"], t["e_buoy"], self.surface_z, self.lin,
                              self.hold, self.reactive, self.period, self.grav, t["e_ma"], t["e_tip"], t["t_lever"],
                              t["t_sign"], t["t_m"], self.fresh, *self.hist],
                      outputs=[d.xfrc_applied])
        elif self.air is not None:
            bodies, roots, k = self.air_tables
            wp.launch(air_forces, dim=(nworld, self.n_bodies), inputs=[d.xipos, d.cvel, d.subtree_com, bodies, roots, k],
                      outputs=[d.xfrc_applied])
