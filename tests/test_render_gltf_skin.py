"""The skinned creature in the glTF (issue 15): Khronos validator, one joint per body, weights sum
to 1, and vertices that follow their body's trajectory (round trip through pygltflib)."""
from __future__ import annotations

import json
import shutil
import subprocess

import numpy as np
import pygltflib
import pytest

from animata.render import creature_bodies
from animata.render.gltf import _body_matrix, skin_weights, write_glb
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


def test_skin_has_one_joint_per_body_and_weights_sum_to_one(skinned):
    model, traj, d = skinned
    g = pygltflib.GLTF2().load(str(d / "skinned.glb"))
    blob = g.binary_blob()
    assert len(g.skins) == 1
    bodies = creature_bodies(model, 0)
    joints = g.skins[0].joints
    assert len(joints) == len(bodies) == len(set(joints))
    assert [g.nodes[j].extras["mujoco_body"] for j in joints] == [model.body(b).name for b in bodies]
    mesh = next(n for n in g.nodes if n.name == "skinned_creature")
    prim = g.meshes[mesh.mesh].primitives[0]
    w = _acc(g, blob, prim.attributes.WEIGHTS_0).astype(float)
    j = _acc(g, blob, prim.attributes.JOINTS_0)
    assert np.abs(w.sum(1) - 1.0).max() < 1e-6
    assert j.max() < len(bodies)
    blended = ((w > 0.01).sum(1) > 1).mean()
    assert 0.02 < blended < 0.9, blended  # blended across the joints, rigid elsewhere
    # rigid output stays: the rigid glb has no skin, the skinned one keeps every geom node too
    r = pygltflib.GLTF2().load(str(d / "rigid.glb"))
    assert not r.skins
    assert {n.name for n in r.nodes} <= {n.name for n in g.nodes}


def test_vertex_near_a_body_centre_follows_that_body(skinned):
    """Skin the mesh from the glb's own animation (joint matrix = root x joint node x inverse bind)
    at three times; a vertex bound to one body only, closest to its centre, must land on
    MuJoCo's trajectory of that point within 1 mm."""
    model, traj, d = skinned
    g = pygltflib.GLTF2().load(str(d / "skinned.glb"))
    blob = g.binary_blob()
    mesh = next(n for n in g.nodes if n.name == "skinned_creature")
    prim = g.meshes[mesh.mesh].primitives[0]
    pos = _acc(g, blob, prim.attributes.POSITION).astype(float)
    w = _acc(g, blob, prim.attributes.WEIGHTS_0).astype(float)
    jn = _acc(g, blob, prim.attributes.JOINTS_0).astype(int)
    ibm = _acc(g, blob, g.skins[0].inverseBindMatrices).astype(float).reshape(-1, 4, 4).transpose(0, 2, 1)
    anim = {}
    for ch in g.animations[0].channels:
        s = g.animations[0].samplers[ch.sampler]
        anim[(ch.target.node, ch.target.path)] = (_acc(g, blob, s.input), _acc(g, blob, s.output))
    root = g.nodes[g.scenes[0].nodes[0]]
    R = np.eye(4)
    R[:3, :3] = _body_matrix([0, 0, 0], [root.rotation[3], *root.rotation[:3]])[:3, :3]
    bodies = creature_bodies(model, 0)
    checked = 0
    for t_s in (0.4, 1.0, 1.7):
        fi = int(round(t_s * traj.fps))
        t = float(traj.time[fi] - traj.time[0])
        mats = []
        for jnode in g.skins[0].joints:
            tr = _sample(*anim[(jnode, "translation")], t, False)
            q = _sample(*anim[(jnode, "rotation")], t, True)
            mats.append(R @ _body_matrix(tr, [q[3], *q[:3]]))
        for bi, b in enumerate(bodies):
            only = np.where((jn[:, 0] == bi) & (w[:, 0] > 0.999999))[0]
            if not len(only):  # a body short enough to lie wholly within the blend of its joints
                continue
            centre = traj.xpos[0, b]
            v = only[np.argmin(np.linalg.norm(pos[only] - centre, axis=1))]
            vh = np.append(pos[v], 1.0)
            skinned_pt = sum(w[v, k] * (mats[jn[v, k]] @ ibm[jn[v, k]] @ vh) for k in range(4))[:3]
            skinned_mj = np.array([skinned_pt[0], -skinned_pt[2], skinned_pt[1]])  # glTF Y-up -> MuJoCo Z-up
            M0, Mt = (_body_matrix(traj.xpos[f, b], traj.xquat[f, b]) for f in (0, fi))
            expect = (Mt @ np.linalg.inv(M0) @ vh)[:3]
            assert np.linalg.norm(skinned_mj - expect) < 1e-3, (t, model.body(b).name)
            assert np.linalg.norm(expect - traj.xpos[fi, b]) < 0.2  # near the body, really
            checked += 1
    assert checked >= 3 * (len(bodies) - 2), checked


def test_skin_weights_blend_to_half_at_a_joint():
    model, traj = make_world(0.5)
    pos, nrm, idx, j, w, bodies = skin_weights(model, traj)
    assert len(pos) == len(nrm) == len(j) == len(w) and idx.max() < len(pos)
    assert np.abs(w.sum(1) - 1).max() < 1e-9
    assert w[:, 0].min() >= 0.5 - 1e-9  # each vertex's own body keeps at least half
    # at the joints both sides meet at about 0.5 / 0.5: vertices there are shared nearly evenly
    even = (w[:, 0] < 0.6) & (w[:, 1] > 0.4)
    assert even.sum() >= 1
    assert (w[:, 0] > 0.999).mean() > 0.3  # away from the joints the surface is rigid
