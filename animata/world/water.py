"""Water with a free surface: buoyancy and drag computed by us, vectorised over a batch.

MuJoCo's own fluid model (``opt.density``) acts everywhere and has no surface and no
buoyancy, so a pond or a shore needs forces of our own. :class:`Water` turns the bound views
of a ``mujoco.batch.Batch`` (or of one ``MjData`` with a leading axis of 1) into
``xfrc_applied`` for every simulation at once, with no Python loop over simulations,
bodies or geoms. The formulas and their sources are in ``docs/water.md``.

Each geom is cut into ``slices`` elements along its longest axis (a sphere is one element).
Per element, per call:

* buoyancy ``rho g V f`` upward at the element centre, ``f`` the submerged fraction
  (exact spherical cap for spheres, the same cap profile per slice of round geoms, linear
  for box slices: continuous in depth, so a body floats at a definite waterline);
* resistive drag in the geom frame (Taylor 1952; Morison-type quadratic):
  tangential ``-1/2 rho Ct A_t (|v_t| + v_lin) v_t`` along the long axis and normal
  ``-1/2 rho Cn A_j (|v_n| + v_lin) v_j`` across it, scaled by ``f``. ``Cn > Ct`` is what
  turns a travelling body wave into thrust;
* rotational damping ``-1/2 rho Ct A_t r^3 (|w| + v_lin / r) w`` (skin drag of the surface
  moving at ``r w``), scaled by ``f``.

Element forces are summed per body into a force and a torque about the body's centre of
mass ``xipos``, which is where MuJoCo applies ``xfrc_applied``.

With ``reactive=True`` the reactive (added-mass) forces of elongated-body theory come on top
(animata.world.reactive); without, this is the resistive model, kept bit for bit.

The result is meant to be held for ``hold`` seconds (one control period): the waterline is
then taken at mid-hold (``z + v_z hold / 2``) and drag is capped so that it cannot reverse a
part within the hold. Both leave steady states untouched; see docs/water.md.
"""

from __future__ import annotations

import copy
import warnings

import mujoco
import numpy as np

_SPHERE = int(mujoco.mjtGeom.mjGEOM_SPHERE)
_CAPSULE = int(mujoco.mjtGeom.mjGEOM_CAPSULE)
_ELLIPSOID = int(mujoco.mjtGeom.mjGEOM_ELLIPSOID)
_CYLINDER = int(mujoco.mjtGeom.mjGEOM_CYLINDER)
_BOX = int(mujoco.mjtGeom.mjGEOM_BOX)
_SUPPORTED = {_SPHERE: "sphere", _CAPSULE: "capsule", _ELLIPSOID: "ellipsoid",
              _CYLINDER: "cylinder", _BOX: "box"}

_QUAD = 400  # quadrature points per slice for areas and volumes of the slices


def _geom_profile(gtype: int, size: np.ndarray):
    """Long axis, half-length along it, and the half-widths w1(s), w2(s) across it.

    Returns (axis, half_length, other_axes, widths) where widths(s) -> (w1, w2) arrays.
    """
    if gtype in (_CAPSULE, _CYLINDER):
        r, h = float(size[0]), float(size[1])
        if gtype == _CYLINDER:
            def widths(s):
                w = np.full_like(s, r)
                return w, w
            return 2, h, (0, 1), widths

        def widths(s):
            a = np.abs(s)
            w = np.where(a <= h, r, np.sqrt(np.clip(r * r - (a - h) ** 2, 0.0, None)))
            return w, w
        return 2, h + r, (0, 1), widths
    ext = np.asarray(size[:3], dtype=float)
    axis = int(np.argmax(ext))
    others = tuple(i for i in range(3) if i != axis)
    a = ext[axis]
    e1, e2 = ext[others[0]], ext[others[1]]
    if gtype == _BOX:
        def widths(s):
            return np.full_like(s, e1), np.full_like(s, e2)
    else:  # ellipsoid
        def widths(s):
            k = np.sqrt(np.clip(1.0 - (s / a) ** 2, 0.0, None))
            return e1 * k, e2 * k
    return axis, a, others, widths


def _exact_volume(gtype: int, size: np.ndarray) -> float:
    if gtype == _SPHERE:
        return 4.0 / 3.0 * np.pi * size[0] ** 3
    if gtype == _CAPSULE:
        return np.pi * size[0] ** 2 * 2.0 * size[1] + 4.0 / 3.0 * np.pi * size[0] ** 3
    if gtype == _CYLINDER:
        return np.pi * size[0] ** 2 * 2.0 * size[1]
    if gtype == _ELLIPSOID:
        return 4.0 / 3.0 * np.pi * size[0] * size[1] * size[2]
    return 8.0 * size[0] * size[1] * size[2]  # box


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product of component-first arrays (nsim, 3, ne)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape), dtype=np.result_type(a, b))
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Dot product of component-first arrays (nsim, 3, ne) -> (nsim, ne)."""
    return a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1] + a[:, 2] * b[:, 2]


class Water:
    """Water filling ``z < surface_z`` (air above), for every simulation of a batch.

    Args:
      model: the compiled model (the same one the batch steps).
      surface_z: height of the free surface in m; ``None`` means no water anywhere
        (``forces`` then returns zeros).
      density: water density in kg/m^3.
      drag_normal: ``Cn``, drag coefficient across a geom's long axis, per projected area
        (circular cylinder in cross flow at Re 1e3-1e5: about 1.0-1.2). Spheres use it on
        all axes.
      drag_tangent: ``Ct``, drag coefficient along the long axis, referred to the same
        projected area (diameter times length), as in Taylor (1952); skin friction
        ``Cf ~ 0.01-0.03`` on the wetted perimeter ``pi d`` gives ``Ct = pi Cf ~ 0.03-0.1``.
      bodies: body ids that feel the water; default every body that has a geom,
        except the world body.
      linear_speed: ``v_lin`` in m/s: drag is ``1/2 rho C A (|v| + v_lin) v``, so below
        ``v_lin`` the drag is linear (viscous-like) and does not vanish at rest.
      slices: elements per non-spherical geom along its long axis.
      geoms: geom ids that feel the water (overrides the default: all geoms of ``bodies``).
      hold: seconds each result of ``forces`` is held constant (the control period, or
        ``stride * timestep``). Drag on an element is capped at ``m_e |v| / hold`` (and the
        damping torque at ``I_e |w| / hold``), the most that stops the element within the
        hold without reversing it, so held quadratic drag cannot overshoot and diverge on
        light, fast parts; and the submerged fraction is taken at mid-hold,
        ``z + v_z hold / 2``, so held buoyancy does not lag and pump energy into heave.
        ``None`` disables both (plain forces of the current state).
      reactive: add the reactive (added-mass) forces of Lighthill's elongated-body theory
        (animata.world.reactive, docs/water.md): the lateral added mass of every element and the
        momentum the trailing edges shed. Needs state between calls: call ``reset()`` when the
        simulations start over, and pass ``rows`` to ``forces`` when a call holds only some of them.
      period: seconds between two calls of ``forces`` (the control period); default ``hold``, else 1/60.
      trailing_edges: (geom, sign) pairs: the end ``sign`` (+1 or -1) of the geom's long axis where
        a body sheds its wake (a tail tip); only with ``reactive``.
    """

    def __init__(self, model: mujoco.MjModel, surface_z: float | None, density: float = 1000.0,
                 drag_normal: float = 1.0, drag_tangent: float = 0.1,
                 bodies: list[int] | None = None, linear_speed: float = 0.01,
                 slices: int = 4, geoms: list[int] | None = None,
                 hold: float | None = 1.0 / 60.0, reactive: bool = False,
                 period: float | None = None, trailing_edges: list[tuple[int, int]] | None = None):
        self.model = model
        self.surface_z = None if surface_z is None else float(surface_z)
        self.density = float(density)
        self.drag_normal = float(drag_normal)
        self.drag_tangent = float(drag_tangent)
        self.linear_speed = float(linear_speed)
        self.slices = int(slices)
        self.hold = None if hold is None else float(hold)
        if self.slices < 1:
            raise ValueError("slices must be >= 1")
        # buoyancy opposes the model's gravity, taken to point along -z (0 without gravity)
        self.gravity = float(np.linalg.norm(np.asarray(model.opt.gravity, dtype=float)))
        self.nbody = model.nbody
        self.ngeom = model.ngeom
        if self.surface_z is not None and model.opt.density > 0:
            warnings.warn("model.opt.density > 0: MuJoCo's fluid model also acts in the water "
                          "(see docs/water.md); set opt.density = 0 for water scenarios",
                          stacklevel=2)

        if bodies is None:
            bodies = sorted({int(b) for b in model.geom_bodyid if b != 0})
        body_set = set(int(b) for b in bodies)
        if geoms is None:
            geoms = [i for i in range(model.ngeom) if int(model.geom_bodyid[i]) in body_set]
        self.bodies = np.array(sorted(body_set), dtype=int)
        self.geoms = np.array(geoms, dtype=int)
        self._build_elements()
        self.reactive = None
        if reactive:
            from animata.world.reactive import Reactive
            T = period if period is not None else (self.hold if self.hold is not None else 1.0 / 60.0)
            self.reactive = Reactive(self, float(T), trailing_edges or [])

    # ---------------------------------------------------------------- precompute
    def _build_elements(self) -> None:
        m = self.model
        rows = []  # one dict per element
        for gi in self.geoms:
            gtype = int(m.geom_type[gi])
            if gtype not in _SUPPORTED:
                raise ValueError(f"geom {gi}: type {gtype} is not supported by Water "
                                 f"(supported: {sorted(_SUPPORTED.values())})")
            size = np.asarray(m.geom_size[gi], dtype=float)
            body = int(m.geom_bodyid[gi])
            if gtype == _SPHERE:
                r = size[0]
                area = np.pi * r * r
                vol = _exact_volume(gtype, size)
                rows.append(dict(geom=gi, body=body, axis=2, oth=(0, 1), off=0.0,
                                 vol=vol, ext=(r, r, r),
                                 an=(area, area), at=area, rrot=r, kind=0, sphere=True,
                                 ma=(0.5 * self.density * vol,) * 3, length=2.0 * r))
                continue
            axis, half, oth, widths = _geom_profile(gtype, size)
            k = self.slices
            edges = np.linspace(-half, half, k + 1)
            vols, parts = [], []
            for j in range(k):
                ds = (edges[j + 1] - edges[j]) / _QUAD
                s = edges[j] + ds * (np.arange(_QUAD) + 0.5)
                w1, w2 = widths(s)
                cross = (4.0 * w1 * w2) if gtype == _BOX else (np.pi * w1 * w2)
                vols.append(np.sum(cross) * ds)
                # a flow along other-axis 1 sees the width along other-axis 2, and vice versa
                an = (np.sum(2.0 * w2) * ds, np.sum(2.0 * w1) * ds)
                at = np.sum(w1 + w2) * ds  # mean diameter times length
                # lateral added mass of the section (docs/water.md): an elliptic section of
                # half-widths w1, w2 moving along normal 1 carries rho pi w2^2 per unit length
                # (exact in potential flow; the same formula for box slices, a plate's value)
                ma = (0.0, self.density * np.pi * np.sum(w2 * w2) * ds,
                      self.density * np.pi * np.sum(w1 * w1) * ds)
                parts.append(dict(off=0.5 * (edges[j] + edges[j + 1]),
                                  ext=(0.5 * (edges[j + 1] - edges[j]), w1.max(), w2.max()),
                                  an=an, at=at, rrot=0.5 * (w1.mean() + w2.mean()), ma=ma,
                                  length=edges[j + 1] - edges[j]))
            vols = np.array(vols)
            vols *= _exact_volume(gtype, size) / vols.sum()  # exact total (MuJoCo's mass)
            for p, v in zip(parts, vols):
                ext = [0.0, 0.0, 0.0]
                ext[axis], ext[oth[0]], ext[oth[1]] = p["ext"]
                rows.append(dict(geom=gi, body=body, axis=axis, oth=oth, off=p["off"], vol=v,
                                 ext=tuple(ext), an=p["an"], at=p["at"], rrot=p["rrot"],
                                 kind=1 if gtype == _BOX else 0, sphere=False, ma=p["ma"],
                                 length=p["length"]))
        ne = len(rows)
        self.nelem = ne
        self.e_geom = np.array([r["geom"] for r in rows], dtype=int)
        self.e_body = np.array([r["body"] for r in rows], dtype=int)
        self.e_root = np.asarray(m.body_rootid, dtype=int)[self.e_body]
        self.e_axis = np.array([r["axis"] for r in rows], dtype=int)
        self.e_oth = np.array([r["oth"] for r in rows], dtype=int).reshape(ne, 2)
        self.e_off = np.array([r["off"] for r in rows], dtype=float)
        self.e_vol = np.array([r["vol"] for r in rows], dtype=float)
        self.e_ext = np.array([r["ext"] for r in rows], dtype=float).reshape(ne, 3)
        self.e_box = np.array([r["kind"] == 1 for r in rows], dtype=bool)
        self.e_sphere = np.array([r["sphere"] for r in rows], dtype=bool)
        # added mass (kg) along (long axis, normal 1, normal 2) and length along the long axis
        self.e_ma = np.array([r["ma"] for r in rows], dtype=float).reshape(ne, 3)
        self.e_len = np.array([r["length"] for r in rows], dtype=float)
        half_rho = 0.5 * self.density
        an = np.array([r["an"] for r in rows], dtype=float).reshape(ne, 2)
        at = np.array([r["at"] for r in rows], dtype=float)
        rrot = np.array([r["rrot"] for r in rows], dtype=float)
        # flat indices into geom_xmat (9 per geom, row-major: R[i, j] = xmat[3 i + j]) of the
        # world components i of local axes j = (long axis, normal 1, normal 2)
        cols = np.stack([self.e_axis, self.e_oth[:, 0], self.e_oth[:, 1]], axis=1)  # (ne, 3)
        comp = np.arange(3)
        self._axis_idx = (9 * self.e_geom[None, None, :] + 3 * comp[None, :, None]
                          + cols.T[:, None, :])  # (3 axes, 3 comps, ne)
        self._gpos_idx = 3 * self.e_geom[None, :] + comp[:, None]  # (3, ne)
        self._cvel_idx = 6 * self.e_body[None, :] + np.arange(6)[:, None]  # (6, ne)
        self._root_idx = 3 * self.e_root[None, :] + comp[:, None]  # (3, ne)
        # extents along (long axis, normal 1, normal 2), (3, ne)
        self._ext_tn = np.take_along_axis(self.e_ext, cols, axis=1).T.copy()
        self._buoy = self.density * self.gravity * self.e_vol
        # drag factors 1/2 rho C A per element: normal (2 axes), tangential
        self.e_kn = half_rho * self.drag_normal * an
        ct = np.where(self.e_sphere, self.drag_normal, self.drag_tangent)
        self.e_kt = half_rho * ct * at
        self.e_rrot = rrot
        self.e_krot = half_rho * self.drag_tangent * at * rrot ** 3
        # element mass: the body's mass shared by volume among its water elements
        bvol = np.zeros(m.nbody)
        np.add.at(bvol, self.e_body, self.e_vol)
        self.e_mass = np.asarray(m.body_mass, dtype=float)[self.e_body] * self.e_vol / np.maximum(
            bvol[self.e_body], 1e-300)
        self.e_inertia = 0.5 * self.e_mass * rrot ** 2
        # body frame from the first geom of each body: R_body = R_geom @ R(geom_quat)^T
        first = {}
        for gi in self.geoms:
            first.setdefault(int(m.geom_bodyid[gi]), int(gi))
        self.b_list = np.array(sorted(first), dtype=int)
        self.b_refgeom = np.array([first[b] for b in self.b_list], dtype=int)
        qT = np.zeros((len(self.b_list), 3, 3))
        for i, gi in enumerate(self.b_refgeom):
            mat = np.zeros(9)
            mujoco.mju_quat2Mat(mat, m.geom_quat[gi])
            qT[i] = mat.reshape(3, 3).T
        self.b_geomquatT = qT
        self.b_ipos = np.asarray(m.body_ipos, dtype=float)[self.b_list]
        # element -> row of b_list
        pos = {b: i for i, b in enumerate(self.b_list)}
        self.e_brow = np.array([pos[b] for b in self.e_body], dtype=int)
        # Per-body sums in a fixed order: slot k of body row i is its k-th element (index ne, a
        # zero column, pads short bodies). A BLAS product may block its sums by the number of
        # rows, which would make a simulation's forces depend on its batch size by an ulp.
        counts = np.bincount(self.e_brow, minlength=len(self.b_list))
        self._slots = np.full((len(self.b_list), max(int(counts.max(initial=0)), 1)), ne, dtype=int)
        for i in range(len(self.b_list)):
            members = np.flatnonzero(self.e_brow == i)
            self._slots[i, :len(members)] = members

    # ---------------------------------------------------------------- queries
    def submerged(self, points: np.ndarray) -> np.ndarray:
        """(..., 3) points -> bool (...,): True where z < surface_z."""
        points = np.asarray(points, dtype=float)
        if self.surface_z is None:
            return np.zeros(points.shape[:-1], dtype=bool)
        return points[..., 2] < self.surface_z

    def pressure(self, points: np.ndarray) -> np.ndarray:
        """Gauge hydrostatic pressure rho g depth at (..., 3) points, in Pa (0 in air)."""
        points = np.asarray(points, dtype=float)
        if self.surface_z is None:
            return np.zeros(points.shape[:-1])
        depth = np.clip(self.surface_z - points[..., 2], 0.0, None)
        return self.density * self.gravity * depth

    def in_float32(self) -> "Water":
        """A shallow copy whose element tables are float32: fed float32 views, its hot path computes
        in float32 (as the Warp engine does), moving half the bytes. The reactive model runs on it."""
        twin = copy.copy(self)
        for k, v in vars(self).items():
            if isinstance(v, np.ndarray) and v.dtype == np.float64:
                setattr(twin, k, v.astype(np.float32))
        return twin

    def xipos_from(self, geom_xmat: np.ndarray, xpos: np.ndarray) -> np.ndarray:
        """Centres of mass (nsim, nb, 3) of the water bodies, rebuilt from xpos and geom_xmat.

        Exact: MuJoCo computes geom_xmat = xmat @ R(geom_quat), xipos = xpos + xmat @ ipos.
        """
        gm = geom_xmat[:, self.b_refgeom].reshape(-1, len(self.b_list), 3, 3)
        xmat = gm @ self.b_geomquatT
        return xpos[:, self.b_list] + np.einsum("sbij,bj->sbi", xmat, self.b_ipos)

    # ---------------------------------------------------------------- forces
    # Hot path. Arrays are component-first, (nsim, 3, ne): every operation is then a
    # contiguous (nsim, ne) vector operation rather than a reduction over a trailing axis of 3.
    def _state(self, geom_xpos, geom_xmat, cvel, subtree_com):
        nsim = geom_xpos.shape[0]
        E = geom_xmat.reshape(nsim, -1)[:, self._axis_idx]  # (nsim, 3 axes, 3 comps, ne)
        p = geom_xpos.reshape(nsim, -1)[:, self._gpos_idx] + E[:, 0] * self.e_off
        cv = cvel.reshape(nsim, -1)[:, self._cvel_idx]  # (nsim, 6, ne)
        w = cv[:, :3]
        # cvel is [angular; linear] about subtree_com of the body's root
        r = p - subtree_com.reshape(nsim, -1)[:, self._root_idx]
        v = cv[:, 3:] + _cross(w, r)
        return p, E, v, w

    def _fraction(self, p, E, vz=None):
        # vertical half-extent: ellipsoid-norm for round slices, box-norm for box slices
        rz0 = E[:, 0, 2] * self._ext_tn[0]
        rz1 = E[:, 1, 2] * self._ext_tn[1]
        rz2 = E[:, 2, 2] * self._ext_tn[2]
        hz = np.where(self.e_box, np.abs(rz0) + np.abs(rz1) + np.abs(rz2),
                      np.sqrt(rz0 * rz0 + rz1 * rz1 + rz2 * rz2))
        hz = np.maximum(hz, 1e-9)  # all-zero frames (views not yet computed) stay finite
        z = p[:, 2]
        if vz is not None and self.hold is not None:
            # midpoint of the hold: the held buoyancy is then the hold's average to second
            # order; the value at its start lags by hold / 2 and pumps energy into heave
            z = z + 0.5 * self.hold * vz
        u = np.clip((self.surface_z - (z - hz)) / (2.0 * hz), 0.0, 1.0)
        return np.where(self.e_box, u, u * u * (3.0 - 2.0 * u))

    def _resistive(self, p, E, v, w):
        """Submerged fraction f, the velocity (vt, v1, v2) and the drag (ft, f1, f2) along the element's
        axes (long axis, normal 1, normal 2), and krot (|tau| / |w|), each (nsim, ne)."""
        f = self._fraction(p, E, v[:, 2])  # (nsim, ne)
        # velocity in the element frame: components along (long axis, normal 1, normal 2)
        vt = _dot(E[:, 0], v)
        v1 = _dot(E[:, 1], v)
        v2 = _dot(E[:, 2], v)
        vn = np.sqrt(v1 * v1 + v2 * v2)
        vabs = np.sqrt(vt * vt + vn * vn)
        lin = self.linear_speed
        # spheres are isotropic: the speed is |v| on every axis
        gain_t = np.where(self.e_sphere, vabs, np.abs(vt)) + lin
        gain_n = np.where(self.e_sphere, vabs, vn) + lin
        ft = -(self.e_kt * gain_t * vt * f)
        f1 = -(self.e_kn[:, 0] * gain_n * v1 * f)
        f2 = -(self.e_kn[:, 1] * gain_n * v2 * f)
        wabs = np.sqrt(_dot(w, w))
        krot = self.e_krot * (wabs + lin / self.e_rrot) * f  # |tau| / |w|
        if self.hold is not None:
            # cap |F| <= m |v| / hold and |tau| <= I |w| / hold: no reversal within a hold
            fabs = np.sqrt(ft * ft + f1 * f1 + f2 * f2)
            cap = self.e_mass * vabs / self.hold
            tiny = 1e-300 if fabs.dtype == np.float64 else 1e-30  # float32: the reactive path
            scale = cap / np.maximum(np.maximum(fabs, cap), tiny)  # 1 where fabs <= cap
            ft *= scale
            f1 *= scale
            f2 *= scale
            krot = np.minimum(krot, self.e_inertia / self.hold)
        return f, vt, v1, v2, ft, f1, f2, krot

    def _forces(self, geom_xpos, geom_xmat, cvel, subtree_com):
        p, E, v, w = self._state(geom_xpos, geom_xmat, cvel, subtree_com)
        f, vt, v1, v2, ft, f1, f2, krot = self._resistive(p, E, v, w)
        F = E[:, 0] * ft[:, None] + E[:, 1] * f1[:, None] + E[:, 2] * f2[:, None]
        F[:, 2] += self._buoy * f
        tau = -krot[:, None] * w
        return p, F, tau

    def element_forces(self, geom_xpos, geom_xmat, cvel, subtree_com):
        """Per-element application points p, forces F and torques tau, each (nsim, ne, 3)."""
        p, F, tau = self._forces(np.asarray(geom_xpos), np.asarray(geom_xmat),
                                 np.asarray(cvel), np.asarray(subtree_com))
        return p.transpose(0, 2, 1), F.transpose(0, 2, 1), tau.transpose(0, 2, 1)

    def element_velocities(self, geom_xpos, geom_xmat, cvel, subtree_com):
        """Element centres p and their world velocities v, each (nsim, ne, 3)."""
        p, _, v, _ = self._state(np.asarray(geom_xpos), np.asarray(geom_xmat),
                                 np.asarray(cvel), np.asarray(subtree_com))
        return p.transpose(0, 2, 1), v.transpose(0, 2, 1)

    def submerged_fraction(self, geom_xpos, geom_xmat) -> np.ndarray:
        """Submerged volume fraction (nsim, ne) of each element, continuous in depth."""
        geom_xpos, geom_xmat = np.asarray(geom_xpos), np.asarray(geom_xmat)
        nsim = geom_xpos.shape[0]
        E = geom_xmat.reshape(nsim, -1)[:, self._axis_idx]
        p = geom_xpos.reshape(nsim, -1)[:, self._gpos_idx] + E[:, 0] * self.e_off
        return self._fraction(p, E)

    def submerged_volume(self, geom_xpos, geom_xmat) -> np.ndarray:
        """Submerged volume (nsim, nbody) of each body, m^3."""
        fv = self.submerged_fraction(geom_xpos, geom_xmat) * self.e_vol
        out = np.zeros((fv.shape[0], self.nbody))
        out[:, self.b_list] = self._per_body(fv)
        return out

    def _per_body(self, x: np.ndarray) -> np.ndarray:
        """(..., ne) element values -> (..., nb) per-body sums, each added in a fixed order."""
        padded = np.concatenate([x, np.zeros(x.shape[:-1] + (1,), dtype=x.dtype)], axis=-1)
        acc = padded[..., self._slots[:, 0]]
        for k in range(1, self._slots.shape[1]):
            acc += padded[..., self._slots[:, k]]
        return acc

    def reset(self) -> None:
        """The simulations start over: the reactive forces forget their history (no-op without)."""
        if self.reactive is not None:
            self.reactive.reset()

    def forces(self, geom_xpos, geom_xmat, xpos, cvel, subtree_com, xipos=None,
               rows: slice | None = None) -> np.ndarray:
        """xfrc_applied (nsim, nbody, 6) from the batch views.

        Args (leading axis nsim, as ``Batch.bind`` gives them):
          geom_xpos (nsim, ngeom, 3), geom_xmat (nsim, ngeom, 9), xpos (nsim, nbody, 3),
          cvel (nsim, nbody, 6), subtree_com (nsim, nbody, 3); optionally
          xipos (nsim, nbody, 3), else rebuilt exactly from xpos and geom_xmat.
          rows: which of the simulations whose history the reactive forces keep these are
          (default the first nsim); unused without ``reactive``.

        Returns: force (world frame) and torque about each body's centre of mass xipos
        (where MuJoCo applies xfrc_applied): buoyancy + drag + rotational damping.
        Bodies that do not feel water get zeros.
        """
        geom_xpos = np.asarray(geom_xpos)
        geom_xmat = np.asarray(geom_xmat)
        nsim = geom_xpos.shape[0]
        out = np.zeros((nsim, self.nbody, 6))
        if self.surface_z is None or self.nelem == 0:
            return out
        if self.reactive is not None:
            return self.reactive.forces(out, geom_xpos, geom_xmat, xpos, np.asarray(cvel),
                                        np.asarray(subtree_com), xipos, rows)
        p, F, tau = self._forces(geom_xpos, geom_xmat, np.asarray(cvel),
                                 np.asarray(subtree_com))
        if xipos is None:
            com = self.xipos_from(geom_xmat, np.asarray(xpos))
        else:
            com = np.asarray(xipos)[:, self.b_list]
        com_e = com[:, self.e_brow].transpose(0, 2, 1)  # (nsim, 3, ne)
        T = _cross(p - com_e, F) + tau
        FT = np.concatenate([F, T], axis=1)  # (nsim, 6, ne)
        out[:, self.b_list] = self._per_body(FT).transpose(0, 2, 1)  # (nsim, nb, 6)
        return out
