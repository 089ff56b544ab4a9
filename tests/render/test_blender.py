"""`animata blender DIR` with the real, headless Blender (Debian's package; `make system` installs it)
on a real run's glb, and the one line it prints when Blender is missing."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from run_fixture import tiny_run

pytestmark = [pytest.mark.xdist_group("blender"), pytest.mark.blender]


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tiny_run(tmp_path_factory.mktemp("blender") / "run", video=False)
    from animata.run.replay import replay_run
    model, traj = replay_run(out, 0)
    return out, model, traj


def test_blender_is_installed():
    # CI installs it (Makefile APT_PACKAGES); a missing Blender is a failure, not a skip
    assert shutil.which("blender") or os.environ.get("BLENDER"), \
        "Blender is not installed: apt-get install blender python3-numpy (make system)"


def test_blender_imports_the_glb_with_the_whole_episode_at_60_fps(run):
    out, model, traj = run
    p = subprocess.run([sys.executable, "-m", "animata", "blender", str(out), "--still", "--json"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    rep = json.loads(p.stdout)
    T = len(traj.time)
    assert rep["fps"] == pytest.approx(60.0)
    # every keyframe of every imported action lies in the scene's frame range, which is the whole episode
    assert rep["key_min"] == pytest.approx(0.0) and rep["key_max"] == pytest.approx(T - 1)
    assert rep["frame_start"] <= rep["key_min"] and rep["frame_end"] >= rep["key_max"]
    assert rep["frame_start"] == 0 and rep["frame_end"] == T - 1
    assert rep["keys_per_action"] == T
    # the head's world position in Blender at the first, middle and last frame = the simulation's, to 1 mm
    head = model.body("c0/head").id
    assert rep["body"] == "c0/head"
    assert sorted(int(f) for f in rep["probe"]) == [0, (T - 1) // 2, T - 1]
    moved = np.linalg.norm(traj.xpos[-1, head] - traj.xpos[0, head])
    assert moved > 0.01  # the check below is not trivially met by a creature standing still
    for f, pos in rep["probe"].items():
        err = np.abs(np.array(pos) - traj.xpos[int(f), head]).max()
        assert err < 1e-3, (f, pos, traj.xpos[int(f), head])
    # the scene was saved and the still shows something besides the background
    assert (out / "best.blend").stat().st_size > 100_000
    from PIL import Image
    img = np.asarray(Image.open(out / "blender.png").convert("RGB"), float)
    assert img.shape == (480, 640, 3)
    assert img.std(axis=(0, 1)).max() > 5.0
    # the floor carries a grid (Workbench draws one floor colour, so without it the creature floats): in
    # the frame's bottom strip, all floor, thin lines darker than the floor between them
    assert rep["grid"]["lines"] > 10
    strip = img[-60:].mean(axis=-1)
    dark = strip < np.median(strip) - 12
    assert 0.01 < dark.mean() < 0.3, dark.mean()


def test_blender_refuses_to_overwrite_without_force(run):
    out, _, _ = run
    (out / "mine.blend").write_bytes(b"x")
    p = subprocess.run([sys.executable, "-m", "animata", "blender", str(out), "--blend", str(out / "mine.blend")],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "refusing to overwrite" in p.stderr
    assert (out / "mine.blend").read_bytes() == b"x"


def test_without_blender_one_line_says_how_to_get_it(run, tmp_path):
    out, _, _ = run
    env = {k: v for k, v in os.environ.items() if k != "BLENDER"}
    env["PATH"] = str(tmp_path)  # no blender here
    p = subprocess.run([sys.executable, "-m", "animata", "blender", str(out)], capture_output=True, text=True,
                       timeout=60, env=env)
    assert p.returncode != 0
    assert "Traceback" not in p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1, p.stderr
    assert "apt-get install blender" in lines[0] and "blender.org" in lines[0]
    assert not (tmp_path / "best.blend").exists()


def test_the_skinned_glb_imports_with_an_armature_that_deforms_the_body(run):
    """The continuous skinned body in the real Blender: one armature with a bone per body, the mesh
    bound to it (vertex groups), and as Blender deforms it at three frames a vertex lies within
    1 mm of where MuJoCo's trajectory puts each body's rigid middle; the still is not blank."""
    from animata.render import creature_bodies
    from animata.render.blender import run_blender
    from animata.render.gltf import write_glb
    from test_render_gltf_skin import expected_position, rigid_probe_vertices, skinned_points
    out, model, traj = run
    glb = out / "skinned.glb"
    write_glb(model, traj, glb, skin=True)
    bodies = creature_bodies(model, 0)
    T = len(traj.time)
    frames = [T // 4, T // 2, T - 1]
    probes = rigid_probe_vertices(model, glb, 0)
    bind = skinned_points(glb, 0, [])[0]
    points = [{"creature": 0, "frame": f, "point": expected_position(model, traj, b, f, bind[v]), "body": b}
              for f in frames for b, v in probes.items()]
    rep = run_blender(glb, blend=out / "skinned.blend", still=out / "skinned.png", skin_probe=points, timeout=300)
    assert list(rep["armatures"].values()) == [len(bodies)]
    sk = rep["skinned"]["0"]
    assert sk["armature"] in rep["armatures"] and sk["vertex_groups"] == len(bodies)
    assert sk["vertices"] > 1000
    assert rep["rigid_hidden"] >= len(bodies)  # the rigid geoms are kept, hidden, under the skin
    assert len(rep["skin_probe"]) == len(points) and len(probes) == len(bodies)
    worst = max(p["nearest_m"] for p in rep["skin_probe"])
    assert worst < 1e-3, [(model.body(q["body"]).name, q["frame"], p["nearest_m"])
                          for q, p in zip(points, rep["skin_probe"]) if p["nearest_m"] >= 1e-3]
    # the creature moved between the probed frames (the check is not met by a body standing still)
    assert np.linalg.norm(traj.xpos[frames[-1], bodies[0]] - traj.xpos[frames[0], bodies[0]]) > 0.01
    from PIL import Image
    img = np.asarray(Image.open(out / "skinned.png").convert("RGB"), float)
    assert img.shape == (480, 640, 3)
    body = np.linalg.norm(img - img[5, 5], axis=-1) > 40  # pixels unlike the background corner
    assert img.std(axis=(0, 1)).max() > 5.0 and body.sum() > 500, body.sum()
