"""Every product of one real run tells the same speed and duty factors, and its meshes are clean."""
from __future__ import annotations

import json
import re

import numpy as np
import pygltflib
import pytest

from run_fixture import tiny_run

pytestmark = [pytest.mark.xdist_group("render"), pytest.mark.rendering]


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    return tiny_run(tmp_path_factory.mktemp("agree") / "run")


def _viewer_facts(path) -> dict:
    text = path.read_text()
    m = re.search(r'<script id="animata-data" type="application/json">(.*?)</script>', text, re.S)
    return json.loads(m.group(1).replace("<\\/", "</"))["facts"]


def test_every_product_reports_the_same_speed_and_duty_factors(run):
    from animata.analysis.report import analyze_run
    from animata.render.plots import read_numbers
    from animata.render.video import read_metadata
    r = analyze_run(run)
    a = r["creatures"][0]
    speed, duty = a["speed_bl_s"], a["duty_factor"]
    assert 0 < r["gait_from_s"] <= 1.0
    assert speed > 0 and len(duty) == 4 and any(v > 0 for v in duty.values())
    glb = pygltflib.GLTF2().load(str(run / "best.glb")).asset.extras["facts"]
    viewer = _viewer_facts(run / "viewer.html")
    video = read_metadata(run / "best.mp4")
    footfall = read_numbers(run / "plots" / "footfall.png")
    trajectory = read_numbers(run / "plots" / "trajectory.png")
    for name, got in (("glb", glb), ("viewer", viewer), ("video", video), ("trajectory.png", trajectory)):
        assert got["speed_bl_s"] == pytest.approx(speed, abs=5e-5), name  # rounded to 4 decimals
    for name, got in (("glb", glb), ("viewer", viewer), ("video", video), ("footfall.png", footfall)):
        assert set(got["duty_factor"]) == set(duty), name
        for foot, v in duty.items():
            assert got["duty_factor"][foot] == pytest.approx(v, abs=5e-5), (name, foot)  # 4 decimals
        assert got["duty_from_s"] == pytest.approx(r["gait_from_s"], abs=1e-3), name


def test_the_video_caption_shows_those_numbers(run):
    from animata.analysis.report import analyze_run
    from animata.render import gl
    from animata.render.video import render_video
    from animata.run.replay import replay_run
    gl.setup()
    model, traj = replay_run(run, 0)
    res = render_video(model, traj, run / "caption.mp4", progress=False)
    a = analyze_run(run)["creatures"][0]
    text = " ".join(res["caption"])
    # the caption rounds the facts (4 decimals) to 3 (speed) and 2 (duty) decimals
    shown = float(re.search(r"speed (\d+\.\d{3}) BL/s", text).group(1))
    assert shown == pytest.approx(a["speed_bl_s"], abs=5e-4 + 5e-5)
    for foot, v in a["duty_factor"].items():
        shown = float(re.search(rf"\b{foot.removeprefix('foot_')} (\d\.\d\d)\b", text).group(1))
        assert shown == pytest.approx(v, abs=5e-3 + 5e-5), foot


def test_glb_meshes_have_no_zero_area_triangles(run):
    from animata.render.meshes import triangle_areas
    g = pygltflib.GLTF2().load(str(run / "best.glb"))
    blob = g.binary_blob()
    n_tri = 0
    for mesh in g.meshes:
        for prim in mesh.primitives:
            pa, ia = g.accessors[prim.attributes.POSITION], g.accessors[prim.indices]
            pv, iv = g.bufferViews[pa.bufferView], g.bufferViews[ia.bufferView]
            pos = np.frombuffer(blob, np.float32, pa.count * 3, (pv.byteOffset or 0) + (pa.byteOffset or 0))
            idx = np.frombuffer(blob, np.uint32, ia.count, (iv.byteOffset or 0) + (ia.byteOffset or 0))
            area = triangle_areas(pos.reshape(-1, 3), idx)
            size = float(np.ptp(pos.reshape(-1, 3), axis=0).max())
            assert (area > 1e-7 * size * size).all(), (mesh.name, int((area <= 1e-7 * size * size).sum()))
            n_tri += len(area)
    assert n_tri > 1000


def _project(p, look, dist, az, el, fovy_deg, aspect):
    """MuJoCo free camera: normalised image coordinates (|x|, |y| <= 1 inside the frame) of points p."""
    az, el = np.radians(az), np.radians(el)
    fwd = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    cam = look - dist * fwd
    right = np.cross(fwd, [0, 0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    d = np.asarray(p) - cam
    z = d @ fwd
    t = np.tan(np.radians(fovy_deg) / 2)
    return np.stack([(d @ right) / (z * t * aspect), (d @ up) / (z * t)], axis=-1)


def test_first_video_frame_holds_the_whole_creature_and_the_light_marker(run):
    import imageio.v3 as iio

    from animata.render import creature_bodies, facts
    from animata.render.video import follow_camera
    from animata.run.replay import replay_run
    model, traj = replay_run(run, 0)
    L = facts(model, traj)["body_length_m"]
    look, dist, az, el = follow_camera(model, traj, L)
    bodies = creature_bodies(model, 0)
    # every geom of the creature, out to its bounding radius, inside the frame at t = 0 (with a margin)
    geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] in bodies]
    from animata.render import geom_world_pose
    pts = []
    for g in geoms:
        c = geom_world_pose(model, traj, 0, g)[0]
        for off in np.vstack([np.zeros(3), np.eye(3), -np.eye(3)]) * model.geom_rbound[g]:
            xy = _project(c + off, look[0], dist, az, el, model.vis.global_.fovy, 640 / 480)
            assert np.abs(xy).max() < 0.95, (model.geom(g).name, xy)
            pts.append(xy)
    # ... and centred: a camera aimed at the root (the head) put the creature's middle 0.29 off centre
    pts = np.array(pts)
    assert np.abs((pts.min(axis=0) + pts.max(axis=0)) / 2).max() < 0.1
    # the light marker: the light's colour (destination green) is in the first frame
    frame = next(iter(iio.imiter(run / "best.mp4")))
    r, g, b = (frame[..., i].astype(int) for i in range(3))
    green = (g > 170) & (r < 130) & (b < 110)
    assert green.sum() > 300, int(green.sum())
