"""The skinned creature in the glTF (issue 15): one continuous body mesh per creature (a tube along
the spine plus one per limb) skinned to a skeleton of one joint per body. Khronos validator, one
joint per body, weights sum to 1, no gaps along the body, and vertices that follow their body's
trajectory (round trip through pygltflib: the file's own inverse bind matrices and animated,
nested joint nodes)."""
from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import mujoco
import numpy as np
import pygltflib
import pytest

from animata.render import creature_bodies, creature_ids
from animata.render.gltf import _body_matrix, write_glb
from animata.render.skin import chains, creature_skin
from render_fixture import make_world
from test_render_gltf import _VALIDATE_JS, VALIDATOR, _sample


@pytest.fixture(scope="module")
def skinned(tmp_path_factory):
    model, traj = make_world(2.0)
    d = tmp_path_factory.mktemp("skin")
    write_glb(model, traj, d / "skinned.glb", skin=True)
    write_glb(model, traj, d / "rigid.glb")
    return model, traj, d


def _acc(g, blob, i):
    acc = g.accessors[i]
    view = g.bufferViews[acc.bufferView]
    width = {"SCALAR": 1, "VEC3": 3, "VEC4": 4, "MAT4": 16}[acc.type]
    dtype = {5126: np.float32, 5125: np.uint32, 5123: np.uint16}[acc.componentType]
    a = np.frombuffer(blob, dtype=dtype, count=acc.count * width, offset=(view.byteOffset or 0) + (acc.byteOffset or 0))
    return a.reshape(acc.count, width) if width > 1 else a


def _trs(node, anim, nid, t):
    """A node's local matrix at time t: its animated channels, else its static TRS."""
    tr = _sample(*anim[(nid, "translation")], t, False) if (nid, "translation") in anim else node.translation
    q = _sample(*anim[(nid, "rotation")], t, True) if (nid, "rotation") in anim else node.rotation
    tr = [0.0, 0.0, 0.0] if tr is None else tr
    q = [0.0, 0.0, 0.0, 1.0] if q is None else q
    return _body_matrix(tr, [q[3], *q[:3]])


def skinned_points(glb_path, k: int, times) -> tuple[np.ndarray, np.ndarray, np.ndarray, list]:
    """(bind positions (V, 3) glTF, weights, joints, [skinned positions (V, 3) MuJoCo world at each t]) of
    creature k's skinned mesh, computed from the file alone (glTF's skinning equation)."""
    g = pygltflib.GLTF2().load(str(glb_path))
    blob = g.binary_blob()
    mesh_node = next(n for n in g.nodes if n.name == f"skinned_c{k}")
    skin = g.skins[mesh_node.skin]
    prim = g.meshes[mesh_node.mesh].primitives[0]
    pos = _acc(g, blob, prim.attributes.POSITION).astype(float)
    w = _acc(g, blob, prim.attributes.WEIGHTS_0).astype(float)
    jn = _acc(g, blob, prim.attributes.JOINTS_0).astype(int)
    ibm = _acc(g, blob, skin.inverseBindMatrices).astype(float).reshape(-1, 4, 4).transpose(0, 2, 1)
    anim = {}
    for ch in g.animations[0].channels:
        s = g.animations[0].samplers[ch.sampler]
        anim[(ch.target.node, ch.target.path)] = (_acc(g, blob, s.input), _acc(g, blob, s.output))
    parent = {c: i for i, n in enumerate(g.nodes) for c in (n.children or [])}
    out = []
    for t in times:
        def world(nid):
            M = _trs(g.nodes[nid], anim, nid, t)
            return world(parent[nid]) @ M if nid in parent else M
        mats = np.stack([world(j) @ ibm[i] for i, j in enumerate(skin.joints)])
        vh = np.hstack([pos, np.ones((len(pos), 1))])
        sk = np.einsum("vk,vkij,vj->vi", w, mats[jn], vh)[:, :3]
        out.append(np.stack([sk[:, 0], -sk[:, 2], sk[:, 1]], axis=1))  # glTF Y-up -> MuJoCo Z-up
    return pos, w, jn, out


@pytest.mark.parametrize("name", ["skinned.glb", "rigid.glb"])
def test_khronos_validator_reports_no_errors(skinned, name):
    node = shutil.which("node")
    if node is None or not VALIDATOR.is_dir():
        pytest.skip("node or npm gltf-validator missing: run `npm ci` in animata/render/viewer")
    p = subprocess.run([node, "-e", _VALIDATE_JS, str(VALIDATOR), str(skinned[2] / name)], capture_output=True,
                       text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    issues = json.loads(p.stdout)["issues"]
    assert issues["numErrors"] == 0, issues["messages"]
    assert issues["numWarnings"] == 0, issues["messages"]


def test_each_creature_has_one_skin_with_one_joint_per_body_and_weights_summing_to_one(skinned):
    model, traj, d = skinned
    g = pygltflib.GLTF2().load(str(d / "skinned.glb"))
    blob = g.binary_blob()
    assert len(g.skins) == len(creature_ids(model)) == 2
    for k in creature_ids(model):
        node = next(n for n in g.nodes if n.name == f"skinned_c{k}")
        skin = g.skins[node.skin]
        bodies = creature_bodies(model, k)
        assert len(skin.joints) == len(bodies) == len(set(skin.joints))
        assert [g.nodes[j].extras["bone_of"] for j in skin.joints] == [model.body(b).name for b in bodies]
        # the skeleton is nested like MuJoCo's body tree (retargetable), its root under mujoco_world
        for j, b in zip(skin.joints, bodies):
            kids = {g.nodes[c].extras.get("bone_of") for c in (g.nodes[j].children or [])}
            assert kids == {model.body(c).name for c in bodies if model.body_parentid[c] == b}
        assert skin.joints[0] in g.nodes[g.scenes[0].nodes[0]].children
        prim = g.meshes[node.mesh].primitives[0]
        w = _acc(g, blob, prim.attributes.WEIGHTS_0).astype(float)
        j = _acc(g, blob, prim.attributes.JOINTS_0)
        assert np.abs(w.sum(1) - 1.0).max() < 1e-6
        assert j.max() < len(bodies)
        assert w.min() >= 0
        if k == 0:
            blended = ((w > 0.01).sum(1) > 1).mean()
            assert 0.05 < blended < 0.9, blended  # blended across the joints, rigid in the middle of each body
            # every body drives some of the surface
            assert set(j[w > 0.5].ravel()) == set(range(len(bodies)))
    # rigid output stays: the rigid glb has no skin, the skinned one keeps every rigid node too
    r = pygltflib.GLTF2().load(str(d / "rigid.glb"))
    assert not r.skins
    assert {n.name for n in r.nodes} <= {n.name for n in g.nodes}


def test_the_body_is_one_tube_without_gaps():
    """Along creature 0's spine (straight in the rest pose), from the snout to the tail's end, the
    tube has a cross-section everywhere at least 90 % as wide as the thinnest spine geom; the
    fixture's capsules leave 2 cm gaps between segments, which the old union of geoms showed."""
    model, traj = make_world(0.5)
    sk = creature_skin(model, 0)
    spine = chains(model, 0)[0][1]
    d = mujoco.MjData(model)
    mujoco.mj_kinematics(model, d)
    spine_geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] in spine and model.geom_type[g] in (2, 3, 4)]
    thinnest = min(float(model.geom_size[g][0]) if model.geom_type[g] != 4 else float(model.geom_size[g][1])
                   for g in spine_geoms)
    # the spine tube: the first component of the mesh (vertices connected through triangles)
    tri = sk.idx.reshape(-1, 3)
    lab = np.arange(len(sk.pos))
    for _ in range(len(sk.pos)):
        new = lab.copy()
        for a, b in ((0, 1), (1, 2), (0, 2)):
            m = np.minimum(new[tri[:, a]], new[tri[:, b]])
            np.minimum.at(new, tri[:, a], m)
            np.minimum.at(new, tri[:, b], m)
        if (new == lab).all():
            break
        lab = new
    parts = np.unique(lab[: sk.tube_vertices])
    assert len(parts) == len(chains(model, 0))  # one tube per chain (spine + 4 legs), each in one piece
    tube = sk.pos[lab == lab[0]]
    x = tube[:, 0]
    head = d.xpos[spine[0]]
    front = head[0] + model.geom_size[next(g for g in spine_geoms if model.geom_bodyid[g] == spine[0])][0]
    tail_geom = next(g for g in spine_geoms if model.geom_bodyid[g] == spine[-1])
    tail_end = d.geom_xpos[tail_geom][0] - model.geom_size[tail_geom][1] - model.geom_size[tail_geom][0]
    assert x.max() == pytest.approx(front, abs=1e-3) and x.min() == pytest.approx(tail_end, abs=1e-3)
    lo, hi = tail_end + 0.02, front - 0.07  # clear of the rounded tips
    bins = np.arange(lo, hi, 0.015)  # wider than the station spacing (1/72 body length)
    for b0 in bins:
        ring = tube[(x >= b0) & (x < b0 + 0.015)]
        assert len(ring), b0
        assert np.abs(ring[:, 1] - head[1]).max() >= 0.9 * thinnest, b0
    # the surface faces outwards: positive enclosed volume
    t = sk.pos[sk.idx.reshape(-1, 3)]
    assert np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2])).sum() / 6 > 0


def rigid_probe_vertices(model, glb_path, k: int = 0) -> dict[int, int]:
    """{body id: index of the vertex bound to that body alone (weight 1) nearest the middle of the
    body's rigid part}, from the glb."""
    g = pygltflib.GLTF2().load(str(glb_path))
    blob = g.binary_blob()
    node = next(n for n in g.nodes if n.name == f"skinned_c{k}")
    prim = g.meshes[node.mesh].primitives[0]
    pos = _acc(g, blob, prim.attributes.POSITION).astype(float)
    w = _acc(g, blob, prim.attributes.WEIGHTS_0).astype(float)
    jn = _acc(g, blob, prim.attributes.JOINTS_0).astype(int)
    out = {}
    for bi, b in enumerate(creature_bodies(model, k)):
        only = np.where((jn[:, 0] == bi) & (w[:, 0] > 0.999999))[0]
        if len(only):
            mid = pos[only].mean(0)
            out[b] = int(only[np.argmin(np.linalg.norm(pos[only] - mid, axis=1))])
    return out


def expected_position(model, traj, body: int, frame: int, bind_gltf: np.ndarray) -> np.ndarray:
    """Where MuJoCo puts a point rigidly attached to ``body`` that sat at ``bind_gltf`` (glTF world
    coordinates) in the rest pose (qpos0), at trajectory frame ``frame`` (MuJoCo world)."""
    d = mujoco.MjData(model)
    d.qpos[:] = model.qpos0
    mujoco.mj_kinematics(model, d)
    p_mj = np.array([bind_gltf[0], -bind_gltf[2], bind_gltf[1]])
    M0 = _body_matrix(d.xpos[body], d.xquat[body])
    Mt = _body_matrix(traj.xpos[frame, body], traj.xquat[frame, body])
    return (Mt @ np.linalg.inv(M0) @ np.append(p_mj, 1.0))[:3]


def test_vertex_near_a_body_centre_follows_that_body(skinned):
    """Skin the mesh from the glb's own animation at three times (joint matrix = the nested joint
    nodes' global transform x inverse bind matrix); a vertex bound to one body only, in the
    middle of it, must land where MuJoCo's trajectory puts that point within 1 mm."""
    model, traj, d = skinned
    for k in creature_ids(model):
        probes = rigid_probe_vertices(model, d / "skinned.glb", k)
        bodies = creature_bodies(model, k)
        assert len(probes) == len(bodies)  # every body has a rigid middle
        frames = [int(round(t_s * traj.fps)) for t_s in (0.4, 1.0, 1.7)]
        pos, _, _, moved = skinned_points(d / "skinned.glb", k, [float(traj.time[f] - traj.time[0]) for f in frames])
        for f, sk in zip(frames, moved):
            for b, v in probes.items():
                want = expected_position(model, traj, b, f, pos[v])
                assert np.linalg.norm(sk[v] - want) < 1e-3, (k, f, model.body(b).name)
                assert np.linalg.norm(want - traj.xpos[f, b]) < 0.2  # near the body, really
        # and the bodies really moved between the probes (the check is not met by a still creature)
        assert np.linalg.norm(traj.xpos[frames[-1], bodies[0]] - traj.xpos[frames[0], bodies[0]]) > 0.005


def test_weights_blend_to_half_at_each_joint_and_the_middles_are_rigid():
    model, traj = make_world(0.5)
    sk = creature_skin(model, 0)
    w, j = sk.weights, sk.joints
    assert len(sk.pos) == len(sk.nrm) == len(j) == len(w) and sk.idx.max() < len(sk.pos)
    assert np.abs(w.sum(1) - 1).max() < 1e-9
    assert ((w > 0).sum(1) <= 2).all()  # a station is near one joint at most
    bodies = sk.bodies
    spine = chains(model, 0)[0][1]
    for a, b in zip(spine[:-1], spine[1:]):  # at each spine joint both sides meet at about 0.5 / 0.5
        ia, ib = bodies.index(a), bodies.index(b)
        pair = ((j[:, 0] == ia) & (j[:, 1] == ib)) | ((j[:, 0] == ib) & (j[:, 1] == ia))
        assert pair.any() and np.abs(w[pair, 0] - 0.5).min() < 0.05, model.body(b).name
    assert (w[:, 0] > 0.999).mean() > 0.2  # away from the joints the surface is rigid


def test_the_docs_give_the_salamanders_vertex_and_triangle_counts():
    """docs/render.md's figures are what a render of the built-in salamander writes: its skin at
    the start pose, with the body length the glTF writer measures there."""
    import re
    import types

    import mujoco

    from animata import config
    from animata.render import body_length
    from animata.world.load import load_world
    doc = (Path(__file__).resolve().parents[2] / "docs" / "render.md").read_text()
    m = re.search(r"Salamander: (\d+) vertices, (\d+) triangles", doc)
    assert m, "docs/render.md lost its vertex and triangle counts"
    w = load_world(config.build("quick"))
    d = mujoco.MjData(w.model)
    d.qpos[:] = w.initial_qpos(0)
    mujoco.mj_forward(w.model, d)
    start = types.SimpleNamespace(xpos=d.xpos[None].copy(), xquat=d.xquat[None].copy(), meta={})
    sk = creature_skin(w.model, 0, length_m=body_length(w.model, start))
    assert (len(sk.pos), len(sk.idx) // 3) == (int(m.group(1)), int(m.group(2)))
