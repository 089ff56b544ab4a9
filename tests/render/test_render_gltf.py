"""The glTF product: Khronos validator (npm gltf-validator via node), and a round trip through pygltflib."""
from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pygltflib
import pytest

from animata.render import quat_mul, quat_rotate
from animata.render.gltf import ROOT_ROTATION_XYZW, write_glb
from render_fixture import LIGHTS, make_world

VIEWER = Path(__file__).resolve().parents[2] / "animata" / "render" / "viewer"
VALIDATOR = VIEWER / "node_modules" / "gltf-validator"

_VALIDATE_JS = """
const validator = require(process.argv[1]);
const bytes = new Uint8Array(require('fs').readFileSync(process.argv[2]));
validator.validateBytes(bytes, {maxIssues: 200})
  .then((r) => console.log(JSON.stringify(r)))
  .catch((e) => { console.error(e); process.exit(1); });
"""


@pytest.fixture(scope="module")
def world():
    return make_world(3.0, water=True)


@pytest.fixture(scope="module")
def glb(world, tmp_path_factory):
    model, traj = world
    path = tmp_path_factory.mktemp("gltf") / "best.glb"
    write_glb(model, traj, path)
    return path


def _accessor(g: pygltflib.GLTF2, blob: bytes, i: int) -> np.ndarray:
    acc = g.accessors[i]
    view = g.bufferViews[acc.bufferView]
    width = {"SCALAR": 1, "VEC3": 3, "VEC4": 4}[acc.type]
    dtype = {5126: np.float32, 5125: np.uint32}[acc.componentType]
    start = (view.byteOffset or 0) + (acc.byteOffset or 0)
    a = np.frombuffer(blob, dtype=dtype, count=acc.count * width, offset=start)
    return a.reshape(acc.count, width) if width > 1 else a


def _xyzw_to_wxyz(q):
    q = np.asarray(q, float)
    return np.concatenate([q[..., 3:], q[..., :3]], axis=-1)


def _sample(times, values, t, rotation):
    """glTF LINEAR sampling (slerp for rotations) at time t."""
    i = int(np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2))
    u = float(np.clip((t - times[i]) / (times[i + 1] - times[i]), 0.0, 1.0))
    a, b = values[i].astype(float), values[i + 1].astype(float)
    if not rotation:
        return a + u * (b - a)
    d = np.clip(np.dot(a, b), -1.0, 1.0)
    th = np.arccos(d)
    if th < 1e-9:
        return a
    return (np.sin((1 - u) * th) * a + np.sin(u * th) * b) / np.sin(th)


def _world_poses(g, blob, t: float) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Node name -> (position in MuJoCo coords, wxyz quaternion) at time t, composing the root."""
    anim = {}
    for ch in g.animations[0].channels:
        s = g.animations[0].samplers[ch.sampler]
        anim[(ch.target.node, ch.target.path)] = (_accessor(g, blob, s.input), _accessor(g, blob, s.output))
    root = g.nodes[g.scenes[g.scene].nodes[0]]
    rq = _xyzw_to_wxyz(root.rotation)
    out = {}
    for i in root.children:
        n = g.nodes[i]
        tr = np.array(n.translation or [0, 0, 0], float)
        rot = np.array(n.rotation or [0, 0, 0, 1], float)
        if (i, "translation") in anim:
            tr = _sample(*anim[(i, "translation")], t, False)
        if (i, "rotation") in anim:
            rot = _sample(*anim[(i, "rotation")], t, True)
        world = quat_rotate(rq, tr)  # glTF Y-up world
        mj = np.array([world[0], -world[2], world[1]])  # back to MuJoCo Z-up
        # the same map as a rotation: undo the root, i.e. MuJoCo orientation = body rotation itself
        q_world = quat_mul(rq, _xyzw_to_wxyz(rot))
        q_mj = quat_mul(_xyzw_to_wxyz([np.sqrt(0.5), 0, 0, np.sqrt(0.5)]), q_world)  # +90 deg about X
        out[n.name] = (mj, q_mj)
    return out


def test_khronos_validator_reports_no_errors_or_warnings(glb):
    node = shutil.which("node")
    if node is None or not VALIDATOR.is_dir():
        pytest.skip("node or npm gltf-validator missing: run `npm ci` in animata/render/viewer")
    p = subprocess.run([node, "-e", _VALIDATE_JS, str(VALIDATOR), str(glb)], capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr
    report = json.loads(p.stdout)
    issues = report["issues"]
    assert issues["numErrors"] == 0, issues["messages"]
    assert issues["numWarnings"] == 0, issues["messages"]
    info = report["info"]
    assert info["animationCount"] == 1
    assert info["version"] == "2.0"


def test_round_trip_node_positions_match_the_simulation(world, glb):
    model, traj = world
    g = pygltflib.GLTF2().load(str(glb))
    blob = g.binary_blob()
    assert g.nodes[0].name == "mujoco_world"
    assert g.nodes[0].rotation == pytest.approx(ROOT_ROTATION_XYZW)
    names = [model.body(b).name for b in range(1, model.nbody)]
    moving = [b for b in range(1, model.nbody) if np.ptp(traj.xpos[:, b], axis=0).max() > 1e-3]
    assert len(moving) >= 10  # the creature, the second creature and the pushed cylinder move
    for i in range(0, len(traj.time), 7):
        poses = _world_poses(g, blob, float(traj.time[i] - traj.time[0]))
        for b, name in enumerate(names, start=1):
            pos, quat = poses[name]
            assert np.abs(pos - traj.xpos[i, b]).max() < 1e-5, (name, i)
            assert min(np.abs(quat - traj.xquat[i, b]).max(), np.abs(quat + traj.xquat[i, b]).max()) < 1e-5
    # between keyframes the animation interpolates (not a step)
    mid = _world_poses(g, blob, float(traj.time[10] + traj.time[11]) / 2 - float(traj.time[0]))["c0/head"][0]
    assert np.abs(mid - (traj.xpos[10, 3] + traj.xpos[11, 3]) / 2).max() < 1e-5


def test_document_layout_names_time_and_extras(world, glb):
    model, traj = world
    g = pygltflib.GLTF2().load(str(glb))
    blob = g.binary_blob()
    names = {n.name for n in g.nodes}
    assert {model.body(b).name for b in range(1, model.nbody)} <= names
    assert {"light/0", "light/1", "water_surface", "world"} <= names
    ex = g.asset.extras
    assert ex["fps"] == 60.0 and ex["frames"] == len(traj.time)
    assert ex["meta"]["scenario"] == "fixture"
    s = g.animations[0].samplers[0]
    times = _accessor(g, blob, s.input)
    assert len(times) == len(traj.time)
    assert np.allclose(np.diff(times), 1 / 60, atol=1e-6)
    assert g.accessors[s.input].min == [0.0] and g.accessors[s.input].max[0] == pytest.approx(traj.time[-1])
    for ch in g.animations[0].channels:  # quaternion signs stay continuous
        if ch.target.path == "rotation":
            q = _accessor(g, blob, g.animations[0].samplers[ch.sampler].output).astype(float)
            assert (np.einsum("ij,ij->i", q[1:], q[:-1]) >= 0).all()
            assert np.allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-6)
    # lights at their real (far) positions, emissive, coloured by sign
    root = g.nodes[0]
    for j, L in enumerate(LIGHTS):
        n = next(g.nodes[i] for i in root.children if g.nodes[i].name == f"light/{j}")
        assert n.translation == pytest.approx(L["pos"])
        mat = g.materials[g.meshes[n.mesh].primitives[0].material]
        green, red = mat.emissiveFactor[1], mat.emissiveFactor[0]
        assert (green > red) if L["brightness"] > 0 else (red > green)
    water = next(n for n in g.nodes if n.name == "water_surface")
    assert water.translation[2] == pytest.approx(0.05)
    assert g.materials[g.meshes[water.mesh].primitives[0].material].alphaMode == "BLEND"
    # every geom kind of the fixture became a mesh: box, cylinder, ellipsoid, capsule, sphere, mesh, plane
    geoms = {n.name for n in g.nodes if n.name.startswith("geom_")}
    for gname in ("floor", "obstacle/0", "obstacle/1", "c0/head", "c0/crest", "c0/trunk_0", "c0/foot_fl"):
        assert f"geom_{gname}" in geoms


def test_geom_meshes_have_the_geoms_size(world, glb):
    model, _ = world
    g = pygltflib.GLTF2().load(str(glb))
    by = {n.name: n for n in g.nodes}
    for gname, half in (("obstacle/0", [0.15, 0.3, 0.15]), ("c0/head", [0.07, 0.045, 0.035]),
                        ("obstacle/1", [0.1, 0.1, 0.12]), ("floor", [6, 6, 0])):
        acc = g.accessors[g.meshes[by[f"geom_{gname}"].mesh].primitives[0].attributes.POSITION]
        assert np.allclose(acc.max, half, atol=1e-4), gname
        assert np.allclose(acc.min, -np.array(half), atol=1e-4), gname
    cap = g.accessors[g.meshes[by["geom_c0/trunk_0"].mesh].primitives[0].attributes.POSITION]
    r, h = model.geom_size[model.geom("c0/trunk_0").id][:2]
    assert np.allclose(cap.max, [r, r, h + r], atol=1e-4)


def test_quaternion_signs_are_made_continuous(world, tmp_path):
    """q and -q are the same rotation; flipped signs between frames would make slerp spin the long way."""
    model, traj = world
    flipped = type(traj)(**{**traj.__dict__, "xquat": traj.xquat.copy()})
    flipped.xquat[1::2] *= -1.0
    path = tmp_path / "flipped.glb"
    write_glb(model, flipped, path)
    g = pygltflib.GLTF2().load(str(path))
    blob = g.binary_blob()
    rotations = [ch for ch in g.animations[0].channels if ch.target.path == "rotation"]
    assert rotations
    for ch in rotations:
        q = _accessor(g, blob, g.animations[0].samplers[ch.sampler].output).astype(float)
        assert (np.einsum("ij,ij->i", q[1:], q[:-1]) > 0.5).all()
    # between two keyframes the interpolated orientation stays between them (no detour)
    i = 20
    t_mid = float(traj.time[i] + traj.time[i + 1]) / 2 - float(traj.time[0])
    q_mid = _world_poses(g, blob, t_mid)["c0/head"][1]
    qa = traj.xquat[i, 3]
    assert abs(np.dot(q_mid, qa)) > 0.99
