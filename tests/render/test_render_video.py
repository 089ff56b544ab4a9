"""The MP4 product: real headless OpenGL (EGL or OSMesa), real libx264, decoded back with imageio."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest

from animata.render import gl
from animata.render.video import expected_frames, output_stride, render_video
from render_fixture import make_world

pytestmark = pytest.mark.rendering

REPO = Path(__file__).resolve().parents[2]
HAVE_GL, WHY = gl.choose_backend()
needs_gl = pytest.mark.skipif(HAVE_GL is None, reason=f"no headless OpenGL here: {WHY}")


def _env():
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), str(REPO / "tests"), env.get("PYTHONPATH", "")])
    return env


def test_output_stride_subsamples_60_fps_to_30():
    assert output_stride(60.0) == 2 and output_stride(30.0) == 1 and output_stride(25.0) == 1
    assert output_stride(120.0) == 4
    assert expected_frames(121, 60.0) == 61 and expected_frames(120, 60.0) == 60


@pytest.fixture(scope="module")
def video(tmp_path_factory):
    if HAVE_GL is None:
        pytest.skip(f"no headless OpenGL here: {WHY}")
    model, traj = make_world(2.0)
    path = tmp_path_factory.mktemp("video") / "best.mp4"
    info = render_video(model, traj, path, width=321, height=240, progress=False)  # odd width -> 320
    return path, info, traj


@needs_gl
def test_mp4_is_h264_yuv420p_with_the_expected_frames(video):
    path, info, traj = video
    meta = iio.immeta(path, plugin="FFMPEG")
    assert meta["codec"] == "h264"
    assert meta["pix_fmt"].startswith("yuv420p")
    assert meta["fps"] == pytest.approx(30.0)
    frames = iio.imread(path, plugin="FFMPEG")
    assert len(frames) == expected_frames(len(traj.time), traj.fps) == 60 == info["frames"]
    assert frames.shape[1:] == (240, 320, 3)  # even sizes, as browsers need
    assert info["width"] == 320


@needs_gl
def test_frames_move_and_show_the_scene(video):
    path, _, _ = video
    frames = iio.imread(path, plugin="FFMPEG").astype(float)
    diffs = np.abs(np.diff(frames, axis=0)).mean(axis=(1, 2, 3))
    assert (diffs > 0.05).mean() > 0.8, diffs  # the creature moves in nearly every frame
    assert frames[0].std() > 15.0  # not a blank frame
    # caption: a dark box with white text in the top-left corner
    box = frames[:, 6:40, 8:120]
    assert box.mean() < frames[:, 100:200].mean()
    assert (box.max(axis=-1) > 200).sum(axis=(1, 2)).min() > 20


@needs_gl
def test_light_markers_are_coloured_by_sign(tmp_path):
    """A destination light (green) in front of the camera, an obstacle light (red) too."""
    model, traj = make_world(0.5)
    info = render_video(model, traj, tmp_path / "v.mp4", width=320, height=240, progress=False)
    f = iio.imread(info["path"], plugin="FFMPEG").astype(int)[0]
    r, g, b = f[..., 0], f[..., 1], f[..., 2]
    assert ((g > 170) & (r < 140) & (b < 110)).sum() > 15  # green destination arrow / marker
    assert ((r > 170) & (g < 90) & (b < 90)).sum() > 15  # red obstacle arrow / marker


@needs_gl
def test_video_renders_in_a_child_process_when_opengl_is_bound_elsewhere(tmp_path):
    """OpenGL imported with another platform first: the video falls back to a child interpreter."""
    out = tmp_path / "child.mp4"
    code = textwrap.dedent(f"""
        import json, os
        os.environ["PYOPENGL_PLATFORM"] = "glx"
        import OpenGL.GL, mujoco
        from animata.render import gl
        from animata.render.video import render_video
        from render_fixture import make_world
        assert gl.setup() is None, gl.reason()
        m, t = make_world(0.5)
        print(json.dumps(render_video(m, t, {str(out)!r}, width=160, height=120, progress=False)))
    """)
    env = _env()
    env.pop("DISPLAY", None)
    p = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    info = json.loads(p.stdout.strip().splitlines()[-1])
    assert info["frames"] == expected_frames(30, 60.0) == 15
    assert len(iio.imread(out, plugin="FFMPEG")) == 15


def test_without_gl_video_is_skipped_with_one_line_and_the_rest_is_written(tmp_path):
    code = textwrap.dedent(f"""
        import json
        from pathlib import Path
        from animata.render.products import render_products
        from render_fixture import make_world
        m, t = make_world(0.5)
        r = render_products(m, t, Path({str(tmp_path)!r}), video="v.mp4", html=None, gltf="w.glb", plots=None,
                            history_csv=None, progress=False)
        print(json.dumps(r))
    """)
    env = _env()
    env["MUJOCO_GL"] = "disable"
    p = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    res = json.loads(p.stdout.strip().splitlines()[-1])
    assert res["video"].startswith("skipped: no video")
    assert [ln for ln in p.stderr.splitlines() if ln.strip()] == [f"animata: {res['video']}"]
    assert not (tmp_path / "v.mp4").exists()
    assert (tmp_path / "w.glb").stat().st_size > 1000 and res["gltf"] == str(tmp_path / "w.glb")
