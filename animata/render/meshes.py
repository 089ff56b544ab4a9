"""Triangle meshes of MuJoCo geoms, as (positions, normals, indices) in the geom's frame: the shapes
the glTF writer and the skinned body are made from, and the clean-up both apply (no zero-area
triangles)."""
from __future__ import annotations

import math

import numpy as np


# ---------------------------------------------------------------- primitive meshes (pos, normal, idx)
def uv_sphere(n_lat: int = 12, n_lon: int = 24, split: float | None = None):
    """Unit sphere; with ``split`` the upper half moves up by +split, the lower half down (capsule)."""
    pos, nrm = [], []
    lats = list(np.linspace(0, math.pi, n_lat + 1))
    if split is not None:  # duplicate the equator so the cylinder part has a seam ring on each side
        lats = sorted(lats + [math.pi / 2] * (1 if n_lat % 2 == 0 else 2))
    rings = []
    for k, th in enumerate(lats):
        ring = []
        for j in range(n_lon + 1):
            ph = 2 * math.pi * j / n_lon
            n = np.array([math.sin(th) * math.cos(ph), math.sin(th) * math.sin(ph), math.cos(th)])
            p = n.copy()
            if split is not None:
                upper = th < math.pi / 2 or (th == math.pi / 2 and k == lats.index(math.pi / 2))
                p[2] += split if upper else -split
            ring.append(len(pos))
            pos.append(p)
            nrm.append(n)
        rings.append(ring)
    idx = []
    for a, b in zip(rings[:-1], rings[1:]):
        for j in range(n_lon):
            idx += [a[j], b[j], a[j + 1], a[j + 1], b[j], b[j + 1]]
    return np.array(pos), np.array(nrm), np.array(idx)


def _cylinder(r: float, h: float, n: int = 24):
    pos, nrm, idx = [], [], []
    for j in range(n + 1):
        ph = 2 * math.pi * j / n
        c, s = math.cos(ph), math.sin(ph)
        pos += [[r * c, r * s, -h], [r * c, r * s, h]]
        nrm += [[c, s, 0], [c, s, 0]]
    for j in range(n):
        a = 2 * j
        idx += [a, a + 2, a + 1, a + 1, a + 2, a + 3]
    for z, sgn in ((h, 1.0), (-h, -1.0)):
        centre = len(pos)
        pos.append([0, 0, z])
        nrm.append([0, 0, sgn])
        for j in range(n + 1):
            ph = 2 * math.pi * j / n
            pos.append([r * math.cos(ph), r * math.sin(ph), z])
            nrm.append([0, 0, sgn])
        for j in range(n):
            a, b = centre + 1 + j, centre + 2 + j
            idx += [centre, a, b] if sgn > 0 else [centre, b, a]
    return np.array(pos, float), np.array(nrm, float), np.array(idx)


def _box(sx: float, sy: float, sz: float):
    pos, nrm, idx = [], [], []
    for axis in range(3):
        for sgn in (1.0, -1.0):
            n = np.zeros(3)
            n[axis] = sgn
            u, v = np.zeros(3), np.zeros(3)
            u[(axis + 1) % 3] = 1.0
            v[(axis + 2) % 3] = 1.0
            if sgn < 0:
                u, v = v, u
            base = len(pos)
            for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                pos.append((n + a * u + b * v) * [sx, sy, sz])
                nrm.append(n)
            idx += [base, base + 1, base + 2, base, base + 2, base + 3]
    return np.array(pos), np.array(nrm), np.array(idx)


def quad(hx: float, hy: float, z: float = 0.0):
    pos = np.array([[-hx, -hy, z], [hx, -hy, z], [hx, hy, z], [-hx, hy, z]], float)
    return pos, np.tile([0.0, 0.0, 1.0], (4, 1)), np.array([0, 1, 2, 0, 2, 3])


def _mesh(model, mesh_id: int):
    va, vn = model.mesh_vertadr[mesh_id], model.mesh_vertnum[mesh_id]
    fa, fn = model.mesh_faceadr[mesh_id], model.mesh_facenum[mesh_id]
    v = np.asarray(model.mesh_vert[va:va + vn], float)
    f = np.asarray(model.mesh_face[fa:fa + fn], int)
    tri = v[f]  # (F, 3, 3): unshared vertices, flat normals
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    ln = np.linalg.norm(n, axis=1, keepdims=True)
    n = np.where(ln > 1e-12, n / np.maximum(ln, 1e-12), [0.0, 0.0, 1.0])
    return tri.reshape(-1, 3), np.repeat(n, 3, axis=0), np.arange(3 * len(f))


def geom_mesh(model, g: int, plane_half: float):
    """(positions, normals, indices) of geom g in its own frame, or None when not drawable."""
    t = int(model.geom_type[g])
    s = model.geom_size[g]
    if t == 0:  # plane
        return quad(s[0] if s[0] > 0 else plane_half, s[1] if s[1] > 0 else plane_half)
    if t == 2:
        p, n, i = uv_sphere()
        return p * s[0], n, i
    if t == 3:
        p, n, i = uv_sphere(split=s[1] / s[0])
        return p * s[0], n, i
    if t == 4:
        p, n, i = uv_sphere()
        n = n / s[:3]
        return p * s[:3], n / np.linalg.norm(n, axis=1, keepdims=True), i
    if t == 5:
        return _cylinder(s[0], s[1])
    if t == 6:
        return _box(*s[:3])
    if t == 7 and model.geom_dataid[g] >= 0:
        return _mesh(model, int(model.geom_dataid[g]))
    return None


def triangle_areas(pos, idx) -> np.ndarray:
    """Area of each triangle of an indexed mesh (pos (n, 3), idx (3m,))."""
    t = np.asarray(pos, float)[np.asarray(idx, int).reshape(-1, 3)]
    return 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)


def drop_degenerate(pos, nrm, idx, rel: float = 1e-9):
    """The mesh without zero-area triangles (a UV sphere's pole rows collapse to a point: 2 x n_lon
    slivers that renderers shade as a dark spot), and without the vertices only they used."""
    pos, nrm, idx = np.asarray(pos, float), np.asarray(nrm, float), np.asarray(idx, int)
    if not len(idx):
        return pos, nrm, idx
    size = float(np.ptp(pos, axis=0).max()) or 1.0
    keep = triangle_areas(pos, idx) > rel * size * size
    tri = idx.reshape(-1, 3)[keep]
    used, inverse = np.unique(tri.ravel(), return_inverse=True)
    return pos[used], nrm[used], inverse.astype(np.int64)
