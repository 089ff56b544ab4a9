"""One continuous skinned body per creature: a tube along the spine plus a tube along each limb.

The surface is built in the creature's rest pose (the model's ``qpos0``: every hinge at 0, the
spine straight for the salamander), which is the skin's bind pose:

* **Chains.** The spine is :func:`animata.analysis.anatomy.find_anatomy`'s (root to tail, the
  creature convention of docs/creature.md). Every other body hanging off a chain starts a chain
  of its own (a limb) that goes on, at each body, into the child holding the most bodies.
* **Centre line.** Each chain's sphere, capsule, ellipsoid, cylinder and box geoms give points
  on its centre line (a capsule or cylinder its two axis ends, the others their centre), body
  by body from the joint outwards, closed by a tip at each end where the first/last geom ends.
* **Cross sections.** An ellipse at each station along the line, perpendicular to it (frames
  carried along without twist), half-width and half-height = the geom's extent in those two
  directions at each centre-line point, blended smoothly (smoothstep) between points and
  rounded (elliptically) into the tips. So the salamander's body is one tube from the snout to
  the tail's end, as wide as its ellipsoids where they are widest, with no gaps between segments;
  each leg is a tube from inside the trunk to a rounded foot.
* **Weights.** A station belongs to the chain body whose stretch of the line (from its joint's
  anchor, the body origin projected on the line, to the next one) holds it. Across each joint
  the weights blend linearly over ``r = min(0.06 body lengths, 0.35 x the shorter of the two
  stretches)`` on each side of the anchor, meeting at 0.5 / 0.5 on it; the middle of each stretch
  follows its body alone. A limb blends with the body it hangs from the same way at its root.
  Every ring vertex takes its station's weights (two influences at most).
* Geoms of other types (a mesh crest) and bodies in no chain keep their own rigid surface,
  bound to their body with weight 1, in the same mesh.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

TUBE_TYPES = {2, 3, 4, 5, 6}  # sphere, capsule, ellipsoid, cylinder, box
BLEND_BODY_LENGTHS = 0.06
BLEND_MAX_FRACTION = 0.35


@dataclass
class Skin:
    """A creature's skinned surface in the bind (rest) pose, MuJoCo world coordinates."""
    pos: np.ndarray  # (V, 3)
    nrm: np.ndarray  # (V, 3) unit
    idx: np.ndarray  # (3F,)
    joints: np.ndarray  # (V, 4) indices into ``bodies``
    weights: np.ndarray  # (V, 4), rows sum to 1
    bodies: list  # body ids of the creature, model order (one joint each)
    bind_xpos: np.ndarray  # (len(bodies), 3) rest-pose body positions
    bind_xquat: np.ndarray  # (len(bodies), 4) rest-pose body orientations (wxyz)
    tube_vertices: int  # how many of the vertices (the first ones) belong to the tubes


def rest_pose(model):
    """MjData of ``model`` at ``qpos0`` after forward kinematics (the bind pose)."""
    import mujoco
    d = mujoco.MjData(model)
    d.qpos[:] = model.qpos0
    mujoco.mj_kinematics(model, d)
    return d


def _support(gtype: int, size, R: np.ndarray, d: np.ndarray) -> float:
    """Half-extent of a geom from its centre along the unit world direction d."""
    lcl = R.T @ d
    s = size
    if gtype == 2:
        return float(s[0])
    if gtype == 3:
        return float(s[0] + s[1] * abs(lcl[2]))
    if gtype == 5:
        return float(s[0] * math.sqrt(max(0.0, 1.0 - lcl[2] ** 2)) + s[1] * abs(lcl[2]))
    if gtype == 4:
        return float(np.sqrt(np.sum((lcl * s[:3]) ** 2)))
    if gtype == 6:
        return float(np.sum(np.abs(lcl) * s[:3]))
    return 0.0


def _children(model, bodies) -> dict:
    inside = set(bodies)
    ch = {b: [] for b in bodies}
    for b in bodies:
        p = int(model.body_parentid[b])
        if p in inside:
            ch[p].append(b)
    return ch


def chains(model, k: int = 0) -> list[tuple[int | None, list[int]]]:
    """[(parent body or None, [body, ...])]: the spine first, then each limb (see the module doc)."""
    from animata.analysis.anatomy import find_anatomy
    from animata.render import creature_bodies
    bodies = creature_bodies(model, k)
    ch = _children(model, bodies)

    def size(b):
        return 1 + sum(size(c) for c in ch[b])

    spine = find_anatomy(model, f"c{k}/").spine
    out = [(None, list(spine))]
    done = set(spine)
    changed = True
    while changed:
        changed = False
        for b in bodies:
            p = int(model.body_parentid[b])
            if b in done or p not in done:
                continue
            chain, x = [b], b
            while True:
                nxt = [c for c in ch[x] if c not in done]
                if not nxt:
                    break
                x = max(nxt, key=size)  # ties: the first in file order (max keeps the first)
                chain.append(x)
            done.update(chain)
            out.append((p, chain))
            changed = True
    return out


def _smoothstep(u):
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3 - 2 * u)


def _tube(model, d, chain: list[int], parent: int | None, L: float, ring: int, ds: float):
    """(pos, nrm, idx, stations' (owner weights)) of one chain, or None without tube geoms.

    Returns pos (V,3), nrm (V,3), idx, and per vertex a list of (body, weight) pairs."""
    # centre-line points with their geom, body by body from the joint outwards
    pts = []  # (point, gtype, size, R, is_axis_end)
    for i, b in enumerate(chain):
        origin = d.xpos[b]
        here = []
        for g in range(model.ngeom):
            if int(model.geom_bodyid[g]) != b or model.geom_group[g] >= 3 or int(model.geom_type[g]) not in TUBE_TYPES:
                continue
            if model.geom_rgba[g, 3] <= 0.0 and model.geom_matid[g] < 0:
                continue
            t = int(model.geom_type[g])
            R = d.geom_xmat[g].reshape(3, 3)
            c = d.geom_xpos[g]
            if t in (3, 5):
                ax = R[:, 2] * model.geom_size[g][1]
                here += [(c - ax, 2, model.geom_size[g], R, True), (c + ax, 2, model.geom_size[g], R, True)]
            else:
                here.append((c, t, model.geom_size[g], R, False))
        if i == 0 and parent is None and len(chain) > 1:  # the root: from the far end towards the next body
            nxt = d.xpos[chain[1]]
            here.sort(key=lambda p: -np.linalg.norm(p[0] - nxt))
        elif i == 0 and parent is None:  # a root alone: front (+x of the body) first
            x = d.xmat[b].reshape(3, 3)[:, 0]
            here.sort(key=lambda p: -float(np.dot(p[0] - origin, x)))
        else:
            here.sort(key=lambda p: np.linalg.norm(p[0] - origin))
        pts += here
    if not pts:
        return None
    # merge points that coincide (a knee: the upper capsule's end and the lower one's start)
    merged = [list(pts[0][:1]) + [[pts[0]]]]
    tol = 1e-3 * max(L, 1e-3)
    for p in pts[1:]:
        if np.linalg.norm(p[0] - merged[-1][0]) < tol:
            merged[-1][1].append(p)
        else:
            merged.append([p[0], [p]])
    P = np.array([m[0] for m in merged], float)
    geoms = [m[1] for m in merged]
    # direction at each point
    if len(P) > 1:
        seg = np.diff(P, axis=0)
        seg /= np.linalg.norm(seg, axis=1, keepdims=True)
        T = np.vstack([seg[:1], seg[:-1] + seg[1:], seg[-1:]])
        T /= np.maximum(np.linalg.norm(T, axis=1, keepdims=True), 1e-12)
    else:
        b = chain[0]
        if parent is not None:
            t0 = P[0] - d.xpos[parent]
        else:
            t0 = -d.xmat[b].reshape(3, 3)[:, 0]
        t0 = t0 / max(np.linalg.norm(t0), 1e-12)
        T = t0[None]

    def reach(gs, direction):
        return max(_support(gt, sz, R, direction) if not end else float(sz[0]) for _, gt, sz, R, end in gs)

    e0 = reach(geoms[0], -T[0])
    e1 = reach(geoms[-1], T[-1])
    line = np.vstack([P[0] - e0 * T[0], P, P[-1] + e1 * T[-1]])
    tang = np.vstack([T[0], T, T[-1]])
    seglen = np.linalg.norm(np.diff(line, axis=0), axis=1)
    s_line = np.concatenate([[0.0], np.cumsum(seglen)])
    S = float(s_line[-1])
    s_key = s_line[1:-1]

    # stations: rounded caps at both ends, a regular spacing between, every key point and anchor
    ncap = 6
    th = np.linspace(0, math.pi / 2, ncap + 1)[1:-1]
    cap0 = s_key[0] - e0 * np.sin(th)
    cap1 = s_key[-1] + e1 * np.sin(th)
    n_mid = max(1, int(math.ceil((s_key[-1] - s_key[0]) / ds)))
    mid = np.linspace(s_key[0], s_key[-1], n_mid + 1)

    def project(x):  # arc length of the point of the line nearest x
        best, bs = None, 0.0
        for i in range(len(line) - 1):
            a, b2 = line[i], line[i + 1]
            v = b2 - a
            u = float(np.clip(np.dot(x - a, v) / max(np.dot(v, v), 1e-18), 0, 1))
            dist = np.linalg.norm(a + u * v - x)
            if best is None or dist < best:
                best, bs = dist, s_line[i] + u * seglen[i]
        return bs

    anchors = [project(d.xpos[b]) for b in chain]  # anchor of each body's joint (body 0: with its parent)
    stations = np.unique(np.round(np.concatenate([cap0, mid, cap1, s_key, [a for a in anchors if s_key[0] < a < s_key[-1]]]), 12))
    stations.sort()

    def at(s):
        i = int(np.clip(np.searchsorted(s_line, s, side="right") - 1, 0, len(line) - 2))
        u = (s - s_line[i]) / max(seglen[i], 1e-18)
        c = line[i] + u * (line[i + 1] - line[i])
        t = (1 - u) * tang[i] + u * tang[i + 1]
        return c, t / max(np.linalg.norm(t), 1e-12)

    C, Tn = zip(*(at(s) for s in stations))
    C, Tn = np.array(C), np.array(Tn)
    # frames carried along the line without twist, starting from the root's (or parent's) up
    up0 = d.xmat[parent if parent is not None else chain[0]].reshape(3, 3)[:, 2]
    ups = []
    up = up0 - np.dot(up0, Tn[0]) * Tn[0]
    if np.linalg.norm(up) < 1e-6:
        alt = d.xmat[parent if parent is not None else chain[0]].reshape(3, 3)[:, 0]
        up = alt - np.dot(alt, Tn[0]) * Tn[0]
    up /= np.linalg.norm(up)
    for t in Tn:
        up = up - np.dot(up, t) * t
        up /= max(np.linalg.norm(up), 1e-12)
        ups.append(up)
    ups = np.array(ups)
    lats = np.cross(ups, Tn)
    # half width / height at the key points (in their station's frame), then along the line
    ki = [int(np.argmin(np.abs(stations - s))) for s in s_key]
    wk = np.array([reach(geoms[j], lats[i]) for j, i in enumerate(ki)])
    hk = np.array([reach(geoms[j], ups[i]) for j, i in enumerate(ki)])
    W, H = np.zeros(len(stations)), np.zeros(len(stations))
    for n, s in enumerate(stations):
        if s <= s_key[0]:
            f = math.sqrt(max(0.0, 1 - ((s_key[0] - s) / e0) ** 2)) if e0 > 0 else 1.0
            W[n], H[n] = wk[0] * f, hk[0] * f
        elif s >= s_key[-1]:
            f = math.sqrt(max(0.0, 1 - ((s - s_key[-1]) / e1) ** 2)) if e1 > 0 else 1.0
            W[n], H[n] = wk[-1] * f, hk[-1] * f
        else:
            j = int(np.clip(np.searchsorted(s_key, s, side="right") - 1, 0, len(s_key) - 2))
            u = _smoothstep((s - s_key[j]) / max(s_key[j + 1] - s_key[j], 1e-18))
            W[n] = wk[j] * (1 - u) + wk[j + 1] * u
            H[n] = hk[j] * (1 - u) + hk[j + 1] * u

    # weights per station: owner body, blended across each anchor
    blend_r = []
    for i, a in enumerate(anchors):
        after = (anchors[i + 1] if i + 1 < len(anchors) else S) - a
        before = (a - anchors[i - 1]) if i > 0 else (after if parent is not None else a)
        blend_r.append(min(BLEND_BODY_LENGTHS * L, BLEND_MAX_FRACTION * max(0.0, min(before, after))))

    def weights(s):
        for i, a in enumerate(anchors):
            if i == 0 and parent is None:
                continue  # the root has no joint to blend across at its own origin
            r = blend_r[i]
            if r > 0 and abs(s - a) < r:
                f = 0.5 + 0.5 * (s - a) / r
                before = chain[i - 1] if i > 0 else parent
                return [(chain[i], f), (before, 1 - f)]
        owner = chain[0]
        for i, a in enumerate(anchors):
            if s >= a:
                owner = chain[i]
        if parent is not None and s < anchors[0]:
            owner = parent
        return [(owner, 1.0)]

    pos, wts = [], []
    phi = 2 * math.pi * np.arange(ring) / ring
    apex0 = len(pos)
    pos.append(line[0])
    wts.append(weights(0.0))
    for n in range(len(stations)):
        ringpts = C[n] + W[n] * np.cos(phi)[:, None] * lats[n] + H[n] * np.sin(phi)[:, None] * ups[n]
        pos += list(ringpts)
        w = weights(stations[n])
        wts += [w] * ring
    apex1 = len(pos)
    pos.append(line[-1])
    wts.append(weights(S))
    idx = []
    for j in range(ring):
        j2 = (j + 1) % ring
        idx += [apex0, 1 + j2, 1 + j]
    for n in range(len(stations) - 1):
        a0, b0 = 1 + n * ring, 1 + (n + 1) * ring
        for j in range(ring):
            j2 = (j + 1) % ring
            idx += [a0 + j, a0 + j2, b0 + j, a0 + j2, b0 + j2, b0 + j]
    last = 1 + (len(stations) - 1) * ring
    for j in range(ring):
        j2 = (j + 1) % ring
        idx += [last + j, last + j2, apex1]
    pos = np.array(pos)
    idx = np.array(idx, np.int64)
    return pos, _smooth_normals(pos, idx), idx, wts


def _smooth_normals(pos, idx):
    tri = idx.reshape(-1, 3)
    fn = np.cross(pos[tri[:, 1]] - pos[tri[:, 0]], pos[tri[:, 2]] - pos[tri[:, 0]])
    n = np.zeros_like(pos)
    for c in range(3):
        np.add.at(n, tri[:, c], fn)
    ln = np.linalg.norm(n, axis=1, keepdims=True)
    return n / np.maximum(ln, 1e-18)


def creature_skin(model, k: int = 0, ring: int = 16, limb_ring: int = 10, stations: int = 72,
                  length_m: float | None = None) -> Skin:
    """The continuous skinned surface of creature ``k`` (see the module doc)."""
    from animata.render import creature_bodies
    from animata.render.meshes import drop_degenerate, geom_mesh
    d = rest_pose(model)
    bodies = creature_bodies(model, k)
    index = {b: i for i, b in enumerate(bodies)}
    if length_m is None:
        c = d.geom_xpos[[g for g in range(model.ngeom) if int(model.geom_bodyid[g]) in index]]
        length_m = float(np.ptp(c, axis=0).max()) if len(c) else 1.0
    L = max(float(length_m), 1e-3)
    ds = L / stations
    P, N, I, WL = [], [], [], []
    base = 0
    tubed = set()
    for parent, chain in chains(model, k):
        made = _tube(model, d, chain, parent, L, ring if parent is None else limb_ring, ds)
        if made is None:
            continue
        p, n, i, w = made
        tubed.update(chain)
        P.append(p), N.append(n), I.append(i + base)
        WL += w
        base += len(p)
    n_tube = base
    for g in range(model.ngeom):  # whatever the tubes do not cover keeps its own rigid surface
        b = int(model.geom_bodyid[g])
        if b not in index or model.geom_group[g] >= 3:
            continue
        if b in tubed and int(model.geom_type[g]) in TUBE_TYPES:
            continue
        if model.geom_rgba[g, 3] <= 0.0 and model.geom_matid[g] < 0:
            continue
        made = geom_mesh(model, g, 1.0)
        if made is None:
            continue
        p, n, i = drop_degenerate(*made)
        R = d.geom_xmat[g].reshape(3, 3)
        P.append(p @ R.T + d.geom_xpos[g]), N.append(n @ R.T), I.append(np.asarray(i) + base)
        WL += [[(b, 1.0)]] * len(p)
        base += len(p)
    pos = np.vstack(P)
    J = np.zeros((len(pos), 4), np.int64)
    W = np.zeros((len(pos), 4))
    for v, lst in enumerate(WL):
        lst = sorted([(index[b], w) for b, w in lst if w > 0], key=lambda x: -x[1])[:4]
        tot = sum(w for _, w in lst)
        for c, (j, w) in enumerate(lst):
            J[v, c], W[v, c] = j, w / tot
    return Skin(pos=pos, nrm=np.vstack(N), idx=np.concatenate(I), joints=J, weights=W, bodies=bodies,
                bind_xpos=d.xpos[bodies].copy(), bind_xquat=d.xquat[bodies].copy(), tube_vertices=n_tube)
