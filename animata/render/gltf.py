"""glTF 2.0 binary (.glb) of a trajectory: one animated node per MuJoCo body.

Layout (see docs/render.md):

* node 0 ``mujoco_world``: the root; rotation -90 deg about X turns MuJoCo's Z-up world into
  glTF's Y-up (a MuJoCo point (x, y, z) lands at glTF (x, z, -y)). Everything else is its child,
  so inside the root all coordinates are MuJoCo world coordinates in metres.
* one node per body (flat, children of the root), named by the MuJoCo body name; its
  translation/rotation are the body's world ``xpos``/``xquat`` (wxyz -> xyzw, sign kept
  continuous between frames), animated with LINEAR samplers on one shared time accessor, one
  keyframe per trajectory frame (times = ``traj.time - traj.time[0]``, i.e. the trajectory's
  fps, 60 by default; ``asset.extras.fps``). Bodies that never move get a static transform.
* each geom is a child node of its body (``geom_<name>``) at the geom's local pose, with a mesh:
  sphere, capsule, ellipsoid, cylinder, box, mesh (flat-shaded), plane (a finite quad: its
  MuJoCo size, or 10 m / the trajectory's extent + 2 m when infinite). Materials from rgba.
* lights ``light/{j}``: small emissive spheres at their real positions (extras: brightness,
  kind destination/obstacle); a water surface ``water_surface`` (semi-transparent quad) when
  ``meta["water_surface_z"]`` is set.
* node extras: ``mujoco_body`` (the exact body name: three.js strips "/" from node names),
  ``kind`` (creature/obstacle/world/light/water), ``creature`` index.
"""
from __future__ import annotations

import copy
import json
import math
import re
from pathlib import Path

import numpy as np
import pygltflib as G

from animata.render import creature_ids, facts, light_list, tint_swarm
from animata.render.meshes import drop_degenerate, geom_mesh, quad, uv_sphere

ROOT_ROTATION_XYZW = [-math.sqrt(0.5), 0.0, 0.0, math.sqrt(0.5)]  # -90 deg about X

ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER = 34962, 34963
FLOAT, UINT32, UINT16 = 5126, 5125, 5123


def _jsonable(x):
    return json.loads(json.dumps(x, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o)))


def srgb_to_linear(c: float) -> float:
    """One sRGB channel (0-1) as linear light, the way glTF's baseColorFactor is read."""
    return c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4


# ---------------------------------------------------------------- writer
class _Builder:
    def __init__(self):
        self.blob = bytearray()
        self.g = G.GLTF2()
        self.materials: dict[tuple, int] = {}

    def view(self, arr: np.ndarray, target: int | None) -> int:
        while len(self.blob) % 4:
            self.blob.append(0)
        data = np.ascontiguousarray(arr).tobytes()
        self.g.bufferViews.append(G.BufferView(buffer=0, byteOffset=len(self.blob), byteLength=len(data),
                                               target=target))
        self.blob += data
        return len(self.g.bufferViews) - 1

    def accessor(self, arr: np.ndarray, kind: str, target: int | None = None, minmax: bool = False) -> int:
        arr = np.asarray(arr)
        ctype = FLOAT if arr.dtype == np.float32 else UINT16 if arr.dtype == np.uint16 else UINT32
        acc = G.Accessor(bufferView=self.view(arr, target), componentType=ctype, count=len(arr), type=kind)
        if minmax:
            flat = arr.reshape(len(arr), -1)
            acc.min = [float(x) if ctype == FLOAT else int(x) for x in flat.min(0)]
            acc.max = [float(x) if ctype == FLOAT else int(x) for x in flat.max(0)]
        self.g.accessors.append(acc)
        return len(self.g.accessors) - 1

    def material(self, rgba, emissive=None, double=False) -> int:
        # MuJoCo's rgba are display (sRGB) colours; glTF's colour factors are linear
        rgba = [float(min(1.0, max(0.0, c))) for c in rgba]
        rgba = [*(srgb_to_linear(c) for c in rgba[:3]), rgba[3]]
        emissive = [srgb_to_linear(min(1.0, max(0.0, float(c)))) for c in emissive] if emissive else None
        key = (tuple(round(c, 4) for c in rgba), tuple(emissive or ()), double)
        if key not in self.materials:
            m = G.Material(name=f"rgba_{'_'.join(f'{c:.2f}' for c in rgba)}",
                           pbrMetallicRoughness=G.PbrMetallicRoughness(baseColorFactor=rgba, metallicFactor=0.0,
                                                                       roughnessFactor=0.8),
                           doubleSided=double, alphaMode="BLEND" if rgba[3] < 0.999 else "OPAQUE")
            if emissive:
                m.emissiveFactor = [float(c) for c in emissive]
            self.g.materials.append(m)
            self.materials[key] = len(self.g.materials) - 1
        return self.materials[key]

    def mesh(self, name: str, pos, nrm, idx, material: int) -> int:
        pos, nrm, idx = drop_degenerate(pos, nrm, idx)
        pa = self.accessor(np.asarray(pos, np.float32), "VEC3", ARRAY_BUFFER, minmax=True)
        na = self.accessor(np.asarray(nrm, np.float32), "VEC3", ARRAY_BUFFER)
        ia = self.accessor(np.asarray(idx, np.uint32), "SCALAR", ELEMENT_ARRAY_BUFFER)
        prim = G.Primitive(attributes=G.Attributes(POSITION=pa, NORMAL=na), indices=ia, material=material)
        self.g.meshes.append(G.Mesh(name=name, primitives=[prim]))
        return len(self.g.meshes) - 1

    def node(self, **kw) -> int:
        self.g.nodes.append(G.Node(**kw))
        return len(self.g.nodes) - 1


def _xyzw(q_wxyz) -> list[float]:
    q = np.asarray(q_wxyz, float)
    q = q / np.linalg.norm(q)
    return [float(q[1]), float(q[2]), float(q[3]), float(q[0])]


def continuous_xyzw(q_wxyz: np.ndarray) -> np.ndarray:
    """(T, 4) wxyz -> unit xyzw with the sign flipped where needed to stay continuous."""
    q = np.asarray(q_wxyz, float)[:, [1, 2, 3, 0]]
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    for i in range(1, len(q)):
        if np.dot(q[i], q[i - 1]) < 0:
            q[i] = -q[i]
    return q


def _body_kind(name: str) -> tuple[str, int | None]:
    m = re.match(r"c(\d+)/", name)
    if m:
        return "creature", int(m.group(1))
    if name.startswith("obstacle/"):
        return "obstacle", None
    return ("world", None) if name == "world" else ("body", None)


def _body_matrix(pos, quat_wxyz) -> np.ndarray:
    """4x4 pose of a body (MuJoCo world frame)."""
    w, x, y, z = np.asarray(quat_wxyz, float) / np.linalg.norm(quat_wxyz)
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    M = np.eye(4)
    M[:3, :3], M[:3, 3] = R, pos
    return M


def _local_tracks(traj, body: int, parent: int | None):
    """(translation (T, 3), rotation xyzw (T, 4)) of ``body`` in its parent body's frame (the world's
    when ``parent`` is None), from the trajectory's world poses."""
    from animata.render import quat_mul, quat_rotate
    p, q = traj.xpos[:, body], traj.xquat[:, body]
    if parent is None:
        return p.copy(), continuous_xyzw(q)
    pq = traj.xquat[:, parent]
    inv = pq * np.array([1.0, -1.0, -1.0, -1.0])
    return quat_rotate(inv, p - traj.xpos[:, parent]), continuous_xyzw(quat_mul(inv, q))


def skin_colour(model, bodies) -> tuple:
    """The skinned creature's colour: its first geom's (in a swarm the model is tinted as in the video)."""
    g0 = next(gg for gg in range(model.ngeom) if int(model.geom_bodyid[gg]) in set(bodies))
    matid = model.geom_matid[g0]
    return tuple(model.mat_rgba[matid]) if matid >= 0 else tuple(model.geom_rgba[g0])


def _add_skin(b: "_Builder", model, traj, k: int, root: int, times, t_acc, samplers, channels) -> None:
    """Creature k's continuous skinned body (:mod:`animata.render.skin`): a skeleton of one joint node
    per body, nested as MuJoCo's body tree under ``mujoco_world`` and animated with local
    transforms, and a mesh node ``skinned_c{k}`` at the scene root skinned to it (bind pose: the
    rest pose, vertices in glTF world coordinates)."""
    from animata.render.skin import creature_skin
    from animata.render import body_length
    g = b.g
    sk = creature_skin(model, k, length_m=body_length(model, traj, k))
    bodies = sk.bodies
    inside = set(bodies)
    bone = {}
    for body in bodies:  # model order: a parent comes before its children
        parent = int(model.body_parentid[body])
        parent = parent if parent in inside else None
        tr, rot = _local_tracks(traj, body, parent)
        name = model.body(body).name
        nid = b.node(name=f"bone_{name}", translation=[float(x) for x in tr[0]], rotation=[float(x) for x in rot[0]],
                     children=[], extras={"kind": "bone", "bone_of": name, "creature": k})
        (g.nodes[bone[parent]] if parent is not None else g.nodes[root]).children.append(nid)
        bone[body] = nid
        if t_acc is None:
            continue
        for path, data, kind, tol in (("translation", tr, "VEC3", 1e-6), ("rotation", rot, "VEC4", 1e-7)):
            if np.ptp(data, axis=0).max() < tol:
                setattr(g.nodes[nid], path, [float(x) for x in data.mean(0)] if path == "translation"
                        else _xyzw([data[0][3], *data[0][:3]]))
                continue
            out = b.accessor(np.asarray(data, np.float32), kind)
            samplers.append(G.AnimationSampler(input=t_acc, output=out, interpolation="LINEAR"))
            channels.append(G.AnimationChannel(sampler=len(samplers) - 1,
                                               target=G.AnimationChannelTarget(node=nid, path=path)))
    # bind pose: the rest pose, as glTF world points (the root turns MuJoCo Z-up into Y-up)
    Rr = _body_matrix([0, 0, 0], [ROOT_ROTATION_XYZW[3], *ROOT_ROTATION_XYZW[:3]])
    pos = sk.pos @ Rr[:3, :3].T
    nrm = sk.nrm @ Rr[:3, :3].T
    ibm = np.stack([np.linalg.inv(Rr @ _body_matrix(p, q)).T for p, q in zip(sk.bind_xpos, sk.bind_xquat)])
    mat = b.material(skin_colour(model, bodies))
    joints = np.where(sk.weights > 0, sk.joints, 0)  # an unused influence names joint 0 (the validator asks)
    prim = G.Primitive(attributes=G.Attributes(
        POSITION=b.accessor(np.asarray(pos, np.float32), "VEC3", ARRAY_BUFFER, minmax=True),
        NORMAL=b.accessor(np.asarray(nrm / np.linalg.norm(nrm, axis=1, keepdims=True), np.float32), "VEC3",
                          ARRAY_BUFFER),
        JOINTS_0=b.accessor(np.asarray(joints, np.uint16), "VEC4", ARRAY_BUFFER),
        WEIGHTS_0=b.accessor(np.asarray(sk.weights, np.float32), "VEC4", ARRAY_BUFFER)),
        indices=b.accessor(np.asarray(sk.idx, np.uint32), "SCALAR", ELEMENT_ARRAY_BUFFER), material=mat)
    g.meshes.append(G.Mesh(name=f"skinned_c{k}", primitives=[prim]))
    g.skins.append(G.Skin(name=f"skeleton_c{k}", joints=[bone[bb] for bb in bodies], skeleton=bone[bodies[0]],
                          inverseBindMatrices=b.accessor(np.asarray(ibm.reshape(len(bodies), 16), np.float32),
                                                         "MAT4")))
    node = b.node(name=f"skinned_c{k}", mesh=len(g.meshes) - 1, skin=len(g.skins) - 1,
                  extras={"kind": "skinned", "creature": k, "tube_vertices": int(sk.tube_vertices),
                          "note": "one continuous mesh skinned to the bone_* nodes (one per body); bind pose = "
                                  "the rest pose (qpos0); vertices in glTF world coordinates"})
    g.scenes[0].nodes.append(node)


def build_gltf(model, traj, skin: bool = False) -> G.GLTF2:
    """The glTF document (binary blob attached) for ``traj`` in ``model``'s world. With ``skin``
    also, for every creature k, one continuous skinned mesh ``skinned_c{k}`` and its skeleton
    ``skeleton_c{k}`` (:func:`_add_skin`; the rigid geom nodes stay)."""
    if len(creature_ids(model)) > 1:  # a swarm: each creature in its own colour, as in the video
        model = copy.copy(model)
        tint_swarm(model)
    b = _Builder()
    g = b.g
    T = len(traj.time)
    times = np.asarray(traj.time - traj.time[0], np.float32)
    span = np.ptp(traj.xpos[:, 1:, :2].reshape(-1, 2), axis=0).max() if model.nbody > 1 else 0.0
    plane_half = float(max(10.0, span + 2.0))
    info = facts(model, traj)
    lights = light_list(model, traj)

    root = b.node(name="mujoco_world", rotation=ROOT_ROTATION_XYZW, children=[],
                  extras={"note": "rotates MuJoCo Z-up to glTF Y-up; children are in MuJoCo world coordinates"})
    g.scenes = [G.Scene(name="animata", nodes=[root])]
    g.scene = 0
    mesh_cache: dict[tuple, int] = {}

    body_nodes = {}
    for body in range(model.nbody):
        name = model.body(body).name or f"body{body}"
        kind, k = _body_kind(name if body else "world")
        extras = {"mujoco_body": name if body else "world", "mujoco_id": body, "kind": kind}
        if k is not None:
            extras["creature"] = k
        nid = b.node(name=name if body else "world", children=[], extras=extras)
        if body:
            g.nodes[nid].translation = [float(x) for x in traj.xpos[0, body]]
            g.nodes[nid].rotation = _xyzw(traj.xquat[0, body])
        g.nodes[root].children.append(nid)
        body_nodes[body] = nid

    for geom in range(model.ngeom):
        if model.geom_group[geom] >= 3 or model.geom_rgba[geom, 3] <= 0.0 and model.geom_matid[geom] < 0:
            continue
        made = geom_mesh(model, geom, plane_half)
        if made is None:
            continue
        matid = model.geom_matid[geom]
        rgba = model.mat_rgba[matid].copy() if matid >= 0 else model.geom_rgba[geom]
        if matid >= 0 and (model.mat_texid[matid] >= 0).any():  # textures are not exported: a mid grey
            rgba[:3] *= np.array([0.55, 0.6, 0.65])
        plane = int(model.geom_type[geom]) == 0
        mat = b.material(rgba, double=plane)
        key = (int(model.geom_type[geom]), tuple(np.round(model.geom_size[geom], 9)), int(model.geom_dataid[geom]),
               mat)
        if key not in mesh_cache:
            mesh_cache[key] = b.mesh(f"mesh{len(mesh_cache)}", *made, material=mat)
        gname = model.geom(geom).name or f"geom{geom}"
        child = b.node(name=f"geom_{gname}", mesh=mesh_cache[key],
                       translation=[float(x) for x in model.geom_pos[geom]], rotation=_xyzw(model.geom_quat[geom]),
                       extras={"mujoco_geom": gname, **({"plane": True} if plane else {})})
        g.nodes[body_nodes[int(model.geom_bodyid[geom])]].children.append(child)

    # animation: one shared time input, translation + rotation per moving body
    samplers, channels = [], []
    t_acc = b.accessor(times, "SCALAR", minmax=True) if T > 1 else None
    for body in range(1, model.nbody):
        if t_acc is None:
            break
        xp, xq = traj.xpos[:, body], continuous_xyzw(traj.xquat[:, body])
        if np.ptp(xp, axis=0).max() < 1e-9 and np.ptp(xq, axis=0).max() < 1e-9:
            continue
        nid = body_nodes[body]
        for path, data, kind in (("translation", xp, "VEC3"), ("rotation", xq, "VEC4")):
            out = b.accessor(np.asarray(data, np.float32), kind)
            samplers.append(G.AnimationSampler(input=t_acc, output=out, interpolation="LINEAR"))
            channels.append(G.AnimationChannel(sampler=len(samplers) - 1,
                                               target=G.AnimationChannelTarget(node=nid, path=path)))
    if channels:
        g.animations = [G.Animation(name="trajectory", samplers=samplers, channels=channels)]

    # lights: emissive spheres at their real position (the viewer adds direction cues)
    light_mesh = {}
    for L in lights:
        rgb = L["rgb"]
        mat = b.material((*rgb, 1.0), emissive=rgb)
        if mat not in light_mesh:
            p, n, i = uv_sphere(8, 16)
            light_mesh[mat] = b.mesh(f"light_marker{len(light_mesh)}", p * 0.08, n, i, mat)
        nid = b.node(name=L["name"], mesh=light_mesh[mat], translation=[float(x) for x in L["pos"]],
                     extras={"kind": "light", "mujoco_site": L["name"], "brightness": L["brightness"],
                             "role": "destination" if L["brightness"] > 0 else "obstacle"})
        g.nodes[root].children.append(nid)

    if skin:
        for k in creature_ids(model):
            _add_skin(b, model, traj, k, root, times if T > 1 else None, t_acc, samplers, channels)
        if channels and not g.animations:
            g.animations = [G.Animation(name="trajectory", samplers=samplers, channels=channels)]

    water_z = traj.meta.get("water_surface_z")
    if water_z is not None:
        centre = traj.xpos[:, 1:].reshape(-1, 3).mean(0) if model.nbody > 1 else np.zeros(3)
        mat = b.material((0.2, 0.45, 0.85, 0.35), double=True)
        mid = b.mesh("water_surface", *quad(plane_half, plane_half), material=mat)
        nid = b.node(name="water_surface", mesh=mid, translation=[float(centre[0]), float(centre[1]), float(water_z)],
                     extras={"kind": "water"})
        g.nodes[root].children.append(nid)

    for n in g.nodes:
        if not n.children:
            n.children = None
    g.buffers = [G.Buffer(byteLength=len(b.blob))]
    g.asset = G.Asset(version="2.0", generator="animata (pygltflib)", extras=_jsonable({
        "fps": traj.fps, "frames": T, "time_offset_s": float(traj.time[0]),
        "keyframes": "one per trajectory frame (control period); LINEAR interpolation",
        "up": "node mujoco_world rotates MuJoCo Z-up to glTF Y-up; inside it MuJoCo world coordinates, metres",
        "facts": info, "meta": traj.meta, "lights": [{"name": L["name"], "pos": L["pos"], "brightness": L["brightness"]}
                                                     for L in lights],
        "creatures": creature_ids(model)}))
    g.set_binary_blob(bytes(b.blob))
    return g


def glb_bytes(model, traj, skin: bool = False) -> bytes:
    return b"".join(build_gltf(model, traj, skin=skin).save_to_bytes())


def write_glb(model, traj, path: str | Path, skin: bool = False) -> dict:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    data = glb_bytes(model, traj, skin=skin)
    from animata.storage import atomic_write
    atomic_write(path, data)
    return {"path": str(path), "bytes": len(data), "frames": len(traj.time), "fps": traj.fps}
