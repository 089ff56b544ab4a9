"""Video options of issue 15: resolution, fps, frame count, cameras, stitched patterns, PNG frames."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest

from animata.render import gl, integrity
from animata.render.video import CAMERAS, frame_indices, render_video, video_frames
from render_fixture import make_world

REPO = Path(__file__).resolve().parents[2]
HAVE_GL, WHY = gl.choose_backend()
needs_gl = pytest.mark.skipif(HAVE_GL is None, reason=f"no headless OpenGL here: {WHY}")
pytestmark = [pytest.mark.xdist_group("render"), pytest.mark.rendering]


def test_frame_indices_follow_the_requested_fps():
    assert video_frames(61, 60.0, 30.0) == 31 and video_frames(60, 60.0, 30.0) == 30
    assert video_frames(61, 60.0, 24.0) == 25  # 1 s at 24 fps: t = 0, 1/24, ..., 1
    assert video_frames(121, 60.0, None) == 61  # default: every 2nd frame (30 fps)
    idx = frame_indices(61, 60.0, 24.0)
    assert idx[0] == 0 and idx[-1] == 60 and (np.diff(idx) > 0).all()
    assert video_frames(31, 60.0, 60.0) == 31 and video_frames(31, 60.0, 120.0) == 61  # repeats frames


@needs_gl
def test_video_has_the_requested_resolution_fps_and_frame_count(tmp_path):
    model, traj = make_world(1.0)
    info = render_video(model, traj, tmp_path / "v.mp4", width=192, height=108, fps=12, progress=False)
    n = video_frames(len(traj.time), traj.fps, 12)
    assert n == 12 == info["frames"]
    meta = iio.immeta(tmp_path / "v.mp4", plugin="FFMPEG")
    assert meta["fps"] == pytest.approx(12.0)
    frames = iio.imread(tmp_path / "v.mp4", plugin="FFMPEG")
    assert frames.shape == (12, 108, 192, 3)
    assert integrity.mp4_frames(tmp_path / "v.mp4") == 12


@needs_gl
def test_patterns_stitched_one_segment_each_with_a_title(tmp_path):
    model, a = make_world(0.5)
    _, b = make_world(1.0, seed=1)
    b.meta["pattern"], b.meta["pattern_name"] = 2, "second"
    info = render_video(model, [a, b], tmp_path / "all.mp4", width=192, height=108, fps=10,
                        frames_dir=tmp_path / "frames", progress=False)
    seg = [video_frames(len(t.time), t.fps, 10) for t in (a, b)]
    assert seg == [5, 10] and info["segments"] == seg and info["frames"] == sum(seg) == 15
    assert integrity.mp4_frames(tmp_path / "all.mp4") == 15  # (bytes: no ffmpeg start-up on a loaded machine)
    pngs = sorted((tmp_path / "frames").glob("frame_*.png"))
    assert [p.name for p in pngs][:2] == ["frame_00000.png", "frame_00001.png"] and len(pngs) == 15
    f = [iio.imread(p).astype(float) for p in pngs]
    assert f[0].shape == (108, 192, 3)
    band = slice(72, 100)  # the title band's lower line (the caption box ends above it): dark, with white text, at each segment's start

    def white(x):
        return int((x[band].min(axis=-1) > 230).sum())
    assert white(f[0]) > 30 and white(f[5]) > 30  # segment 1 and segment 2 open with their titles
    assert white(f[14]) < white(f[5]) / 3  # gone after the first half of the 1 s segment
    assert not list(tmp_path.glob(".frames.*"))  # no temporary folder left


@needs_gl
def test_cameras_give_different_shots_and_png_only_output(tmp_path):
    model, traj = make_world(0.5)
    first = {}
    for cam in CAMERAS:
        info = render_video(model, traj, None, width=128, height=72, fps=4, camera=cam,
                            frames_dir=tmp_path / cam, progress=False)
        assert info["path"] is None and info["frames"] == video_frames(len(traj.time), traj.fps, 4) == 2
        first[cam] = [iio.imread(tmp_path / cam / f"frame_0000{i}.png").astype(float) for i in range(2)]
    for i, a in enumerate(CAMERAS):
        for b in CAMERAS[i + 1:]:
            if {a, b} == {"follow", "orbit"}:  # the same first frame, then orbit has turned
                assert np.abs(first[a][0] - first[b][0]).mean() < 1.0
                assert np.abs(first[a][1] - first[b][1]).mean() > 3.0
            else:
                assert np.abs(first[a][0] - first[b][0]).mean() > 3.0, (a, b)
    with pytest.raises(ValueError, match="camera must be one of"):
        render_video(model, traj, tmp_path / "x.mp4", width=64, height=64, camera="nonsense", progress=False)
    assert not (tmp_path / "x.mp4").exists()


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    from run_fixture import tiny_run
    return tiny_run(tmp_path_factory.mktemp("opts") / "run", steps=30, video=False)


def _animata(*argv, cwd=None):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO), env_pp]) if (env_pp := os.environ.get(
        "PYTHONPATH")) else str(REPO))
    return subprocess.run([sys.executable, "-m", "animata", *map(str, argv)], capture_output=True, text=True,
                          timeout=900, cwd=cwd, env=env)


@needs_gl
def test_cli_patterns_all_longer_than_training(small_run, tmp_path):
    from animata.run.rundir import RunDir
    from animata.world import scenario as scenario_mod
    d = tmp_path / "run"
    shutil.copytree(small_run, d)
    cfg, _ = RunDir(d).load()
    n = len(scenario_mod.load(cfg.run.scenario).patterns)
    r = _animata("render", d, "--patterns", "all", "--steps", "42", "--fps", "10", "--resolution", "160x96",
                 "--camera", "top", "--video", tmp_path / "all.mp4", "--frames", tmp_path / "png", "--force",
                 "--quiet")
    assert r.returncode == 0, r.stderr[-3000:]
    per = video_frames(42 + 1, cfg.episode.control_hz, 10)  # 42 steps > the 30 of training
    assert per == 8
    assert integrity.mp4_frames(tmp_path / "all.mp4") == n * per
    pngs = sorted((tmp_path / "png").glob("frame_*.png"))
    assert len(pngs) == n * per and iio.imread(pngs[-1]).shape == (96, 160, 3)
    # the PNG folder is there now: refused without --force, nothing touched
    before = sorted(p.name for p in (tmp_path / "png").iterdir())
    r = _animata("render", d, "--no-video", "--frames", tmp_path / "png", "--quiet")
    assert r.returncode == 2 and "refusing to overwrite" in r.stderr and "Traceback" not in r.stderr
    assert sorted(p.name for p in (tmp_path / "png").iterdir()) == before


@pytest.mark.parametrize("w,h", [(320, 240), (1280, 720)])
def test_caption_and_title_leave_most_of_a_small_frame_to_the_creature(w, h):
    """On a 320x240 frame the caption (top left) and a segment's title (lower third) together cover
    at most a third of the rows; the type stays at 9 px or more."""
    from animata.render.video import _caption, _title, caption_fonts, caption_lines
    font, title_font = caption_fonts(h)
    assert font.size >= 9 and title_font.size >= 10
    frame = np.full((h, w, 3), 128, np.uint8)
    lines = caption_lines("scenario ground | pattern 0 | generation 99", "fitness 5.5e+05", "speed 0.123 BL/s",
                          "duty factor fl 0.40 fr 0.41 hl 0.39 hr 0.42", 12.34, h)
    out = _title(_caption(frame, lines, font), ["pattern 0  A   (1 of 4)", "fitness 1.2e+05   speed 0.123 BL/s"],
                 title_font, 1.0)
    rows = (np.abs(out.astype(int) - frame).max(axis=(1, 2)) > 0).mean()
    assert rows <= (0.34 if h < 480 else 0.45), rows
    assert len(lines) == (2 if h < 480 else 4) and any("t = " in s for s in lines)
