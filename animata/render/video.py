"""H.264 MP4 of a trajectory: MuJoCo offscreen renderer, follow camera, light markers, caption.

Output: ``yuv420p`` H.264 (libx264 from imageio-ffmpeg's bundled ffmpeg), even frame sizes,
``+faststart`` so browsers play it while loading. The trajectory's frames (one per control
period, 60 fps) are subsampled by ``k = round(fps / max_fps)`` (default ``max_fps = 30``):
a 60 fps trajectory gives a 30 fps video with ``ceil(T / 2)`` frames.

Lights: a glowing sphere at the light's real position, coloured by sign (green/yellow
destination, red obstacle); a light farther than ``FAR_LIGHT_M`` from the creature is also
drawn as a translucent ghost at that clamped distance in its true direction, and every light
gets an arrow from the creature pointing at it, so a target 100 m away is always visible.

GL: the video needs a headless OpenGL backend (``animata.render.gl``). If this process cannot
bind one (``mujoco``/``OpenGL`` were imported before ``gl.setup()``), :func:`render_video`
saves the model (``.mjb``) and trajectory (``.npz``) to a temporary folder and renders in a
child interpreter (``python -m animata.render.video``).
"""
from __future__ import annotations

import argparse
import contextlib
import copy
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from animata.render import FAR_LIGHT_M, creature_bodies, creature_ids, facts, light_list, root_body
from animata.render import tint_swarm as _tint_swarm
from animata.render import gl


class NoGLError(RuntimeError):
    """No headless OpenGL backend works here."""


class VideoWriteError(RuntimeError):
    """ffmpeg could not write the whole video (a full disk, an I/O error): the one-line reason.
    The temporary file is removed; a video already at the target stays as it was."""


@contextlib.contextmanager
def _stderr_to(f):
    """fd 2 pointed at `f` while ffmpeg starts, so that it inherits `f` as its stderr: its complaints
    become our one-line reason instead of lines of their own on the terminal."""
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        os.dup2(f.fileno(), 2)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


def _write_failure(tmp: Path, log, frames: int | None, sent: int) -> str:
    """Why ffmpeg's output is not the whole video: ENOSPC (its log, or a probe write in the same
    folder while the cut file still fills it) as "no space left on device", else ffmpeg's last line."""
    import errno
    try:
        log.seek(0)
        text = log.read().decode("utf-8", "replace")
    except OSError:
        text = ""
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    if any("No space left on device" in ln for ln in lines):
        return "no space left on device"
    try:
        with tempfile.TemporaryFile(dir=tmp.parent) as probe:
            probe.write(b"\0" * (1 << 16))
            probe.flush()
            os.fsync(probe.fileno())
    except OSError as e:
        if e.errno in (errno.ENOSPC, errno.EDQUOT):
            return "no space left on device"
        return e.strerror.lower() if e.strerror else str(e)
    what = (f"ffmpeg wrote {frames} of {sent} frames" if frames is not None
            else "ffmpeg's file is not a whole MP4")
    return f"{what}{f' ({lines[-1]})' if lines else ''}"


def output_stride(fps: float, max_fps: float = 30.0) -> int:
    return max(1, int(round(fps / max_fps))) if fps > max_fps else 1


def expected_frames(n_traj_frames: int, fps: float, max_fps: float = 30.0) -> int:
    return int(math.ceil(n_traj_frames / output_stride(fps, max_fps)))


def _smooth(path: np.ndarray, fps: float, tau: float = 0.5) -> np.ndarray:
    """Zero-phase exponential smoothing (forward then backward) of a (T, 3) path."""
    a = 1.0 - math.exp(-1.0 / (tau * fps))
    out = path.astype(float).copy()
    for rng in (range(1, len(out)), range(len(out) - 2, -1, -1)):
        prev = out[rng[0] - 1] if rng.step == 1 else out[rng[0] + 1]
        for i in rng:
            out[i] = prev = prev + a * (out[i] - prev)
    return out


def _font(size: int):
    from PIL import ImageFont  # pillow: a matplotlib dependency

    for f in ("DejaVuSans.ttf", "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf"):
        try:
            return ImageFont.truetype(f, size)
        except OSError:
            pass
    try:
        import matplotlib

        return ImageFont.truetype(str(Path(matplotlib.get_data_path()) / "fonts/ttf/DejaVuSans.ttf"), size)
    except (OSError, ImportError):
        return ImageFont.load_default()


SMALL_VIDEO_H = 480  # below this height the caption shrinks to two lines and the type with the frame


def caption_fonts(height: int):
    """(caption font, title font) for a frame `height` pixels high: on a small frame both scale with
    it, so that caption and title together stay within about a third of the frame."""
    if height < SMALL_VIDEO_H:
        return _font(max(9, height // 26)), _font(max(10, height // 20))
    return _font(max(11, height // 36)), _font(max(14, height // 14))


def caption_lines(head: str, fit: str, spd: str, duty: str, t: float, height: int) -> list[str]:
    """The caption's lines: four on a large frame; on a small one two (the duty factors, which the
    footfall plot and the MP4's comment tag hold too, are left out)."""
    clock = f"t = {t:6.2f} s"
    if height < SMALL_VIDEO_H:
        return [s for s in (f"{head}   {clock}".strip(), "   ".join(s for s in (fit, spd) if s)) if s]
    return [s for s in (head, "   ".join(s for s in (fit, spd) if s), duty, clock) if s]


def _caption(frame: np.ndarray, lines: list[str], font) -> np.ndarray:
    from PIL import Image, ImageDraw

    img = Image.fromarray(frame)
    draw = ImageDraw.Draw(img, "RGBA")
    h = font.size + 4 if hasattr(font, "size") else 14
    w = max(draw.textlength(s, font=font) for s in lines) + 12
    draw.rectangle([4, 4, 4 + w, 8 + h * len(lines)], fill=(0, 0, 0, 140))
    for i, s in enumerate(lines):
        draw.text((10, 6 + i * h), s, fill=(255, 255, 255, 255), font=font)
    return np.asarray(img)


def _add_geom(scene, mujoco, gtype, size, pos, rgba, emission=0.0, mat=None):
    if scene.ngeom >= scene.maxgeom:
        return None
    g = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(g, gtype, np.asarray(size, float), np.asarray(pos, float),
                        (np.eye(3) if mat is None else mat).flatten(), np.asarray(rgba, np.float32))
    g.emission = emission
    scene.ngeom += 1
    return g


def _add_arrow(scene, mujoco, a, b, width, rgba):
    if scene.ngeom >= scene.maxgeom:
        return
    g = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_ARROW, np.zeros(3), np.zeros(3), np.eye(3).flatten(),
                        np.asarray(rgba, np.float32))
    mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_ARROW, width, np.asarray(a, float), np.asarray(b, float))
    g.emission = 0.6
    scene.ngeom += 1


def _decorate(sc, mujoco, here, lights, L, water_z, far) -> None:
    """Light markers (real position, clamped ghost, direction arrow) and the water surface."""
    for Lt in lights:
        rgba = (*Lt["rgb"], 1.0)
        dist = float(np.linalg.norm(Lt["pos"] - here))
        _add_geom(sc, mujoco, mujoco.mjtGeom.mjGEOM_SPHERE, [max(0.06, 0.01 * dist)] * 3, Lt["pos"], rgba, 1.0)
        direction = (Lt["pos"] - here) / max(dist, 1e-9)
        if dist > FAR_LIGHT_M:
            _add_geom(sc, mujoco, mujoco.mjtGeom.mjGEOM_SPHERE, [0.08] * 3, here + direction * FAR_LIGHT_M,
                      (*Lt["rgb"], 0.45), 0.8)
        base = here + np.array([0, 0, 0.05 + 0.2 * L])
        flat = direction.copy()
        flat[2] = 0.0
        flat /= max(np.linalg.norm(flat), 1e-9)
        length = max(0.3, 0.6 * L)  # short enough to stay between the creature and the camera
        # a glowing ball of the light's colour above the creature (always in view), and from it the arrow
        r = 0.03 + 0.03 * L
        _add_geom(sc, mujoco, mujoco.mjtGeom.mjGEOM_SPHERE, [r] * 3, base, rgba, 1.0)
        _add_arrow(sc, mujoco, base + flat * r, base + flat * (r + length), 0.01 + 0.015 * L, rgba)
    if water_z is not None:
        _add_geom(sc, mujoco, mujoco.mjtGeom.mjGEOM_BOX, [far * 1.2, far * 1.2, 0.002],
                  [here[0], here[1], float(water_z)], (0.2, 0.45, 0.85, 0.35))


def _add_sun(sc, mujoco, here, shadows: bool = False) -> None:
    """A directional light with shadows above the creature, for worlds that define no light."""
    if sc.nlight >= len(sc.lights):
        return
    lt = sc.lights[sc.nlight]
    lt.type = mujoco.mjtLightType.mjLIGHT_DIRECTIONAL
    lt.dir[:] = np.array([-0.3, 0.2, -1.0]) / np.linalg.norm([-0.3, 0.2, -1.0])
    lt.pos[:] = here + np.array([0.9, -0.6, 3.0])
    lt.diffuse[:] = 0.65
    lt.ambient[:] = 0.12
    lt.specular[:] = 0.2
    lt.castshadow = int(shadows)  # off by default: shadows triple the software-GL render time (measured)
    lt.headlight = 0
    sc.nlight += 1


def _floor_grid(m) -> tuple[float, tuple] | None:
    """(height, rgba) of the grid to draw on an untextured floor plane, else None."""
    for g in range(m.ngeom):
        if int(m.geom_type[g]) == 0 and m.geom_bodyid[g] == 0:
            mat = m.geom_matid[g]
            if mat >= 0 and (m.mat_texid[mat] >= 0).any():
                return None
            rgba = (m.mat_rgba[mat] if mat >= 0 else m.geom_rgba[g]).astype(float)
            return float(m.geom_pos[g][2]), (*(0.6 * rgba[:3]), 1.0)
    return None


def _add_grid(sc, mujoco, here, z, rgba, L) -> None:
    """Grid lines on a plain floor (every 0.25 m, or 0.5 m for creatures over 0.5 m) around the creature."""
    step = 0.25 if L < 0.5 else 0.5
    half = max(3.0, 5.0 * L)
    w = 0.004 if L < 0.5 else 0.007
    for axis in (0, 1):
        c = here[axis]
        for v in np.arange(math.floor((c - half) / step) * step, c + half + step, step):
            pos = np.array([here[0], here[1], z + 0.001])
            pos[axis] = v
            size = [half, half, 0.0005]
            size[axis] = w
            _add_geom(sc, mujoco, mujoco.mjtGeom.mjGEOM_BOX, size, pos, rgba)


def follow_camera(m, traj, L: float) -> tuple[np.ndarray, float, float, float]:
    """(lookat (T, 3), distance, azimuth deg, elevation deg) of the video's follow camera.

    It looks at the middle of creature 0 (its bodies' bounding box, smoothed), not at its root:
    the salamander's root is its head, and centred on it the tail left the frame. The distance
    keeps the creature's farthest body origin plus 0.15 L within 80 % of the vertical half field
    of view (the creature fills about half the frame); the azimuth is fixed at 120 deg from
    the run's overall heading, the elevation -28 deg.
    """
    ks = creature_ids(m)
    root = root_body(m, ks[0]) if ks else 0
    xb = traj.xpos[:, creature_bodies(m, ks[0]) if ks else [root]]
    centre = (xb.min(axis=1) + xb.max(axis=1)) / 2
    reach = float(np.linalg.norm(xb - centre[:, None], axis=-1).max())
    half_fov = math.radians(float(m.vis.global_.fovy)) / 2
    distance = max(0.8, 1.7 * L, (reach + 0.15 * L) / math.tan(0.8 * half_fov))
    heading = traj.xpos[-1, root, :2] - traj.xpos[0, root, :2]
    azimuth = (math.degrees(math.atan2(heading[1], heading[0])) + 120.0) if np.linalg.norm(heading) > 1e-3 else 135.0
    return _smooth(centre, traj.fps), float(distance), float(azimuth), -28.0


CAMERAS = ("follow", "fixed", "top", "orbit")
ORBIT_DEG_S = 30.0  # the orbit camera's turn rate (a full turn in 12 s)
TITLE_S = 1.5  # --patterns all: each segment opens with its title over the first 1.5 s


def frame_indices(n_traj_frames: int, traj_fps: float, fps: float | None = None, max_fps: float = 30.0) -> np.ndarray:
    """Trajectory frames the video shows. ``fps`` None: every k-th frame (:func:`output_stride`);
    else one frame per 1/fps s of the trajectory's time (nearest recorded frame), first to last."""
    if fps is None:
        return np.arange(0, n_traj_frames, output_stride(traj_fps, max_fps))
    dur = (n_traj_frames - 1) / traj_fps
    n = int(math.floor(dur * fps + 1e-9)) + 1
    return np.minimum(np.round(np.arange(n) * traj_fps / fps).astype(int), n_traj_frames - 1)


def video_frames(n_traj_frames: int, traj_fps: float, fps: float | None = None, max_fps: float = 30.0) -> int:
    """How many frames a video of one trajectory (``n_traj_frames`` frames) holds."""
    return len(frame_indices(n_traj_frames, traj_fps, fps, max_fps))


def camera_path(m, traj, L: float, kind: str, idx: np.ndarray) -> tuple[np.ndarray, ...]:
    """Per shown frame: lookat (N, 3), distance, azimuth and elevation (N,) of camera ``kind``.

    follow: :func:`follow_camera`. fixed: one pose for the whole take, looking at the middle of
    the path's bounding box (in a swarm: every creature's) from the follow camera's direction,
    far enough that the whole path (plus the creature's reach) stays in view. top: straight down onto the follow point
    (elevation -89.9 deg), x to the right. orbit: the follow camera turning ``ORBIT_DEG_S``
    around the creature.
    """
    if kind not in CAMERAS:
        raise ValueError(f"camera must be one of {', '.join(CAMERAS)}, got {kind!r}")
    look, dist, az, el = follow_camera(m, traj, L)
    look = look[idx]
    n = len(idx)
    t = traj.time[idx] - traj.time[0]
    if kind == "fixed":
        # the whole path, of every creature in a swarm
        pts = np.vstack([look] + [traj.xpos[idx][:, creature_bodies(m, k)].reshape(-1, 3) for k in creature_ids(m)[1:]])
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        centre = (lo + hi) / 2
        half_fov = math.radians(float(m.vis.global_.fovy)) / 2
        span = float(np.linalg.norm(hi - lo)) / 2
        d = max(dist, dist + span / math.tan(0.8 * half_fov))
        return np.repeat(centre[None], n, 0), np.full(n, d), np.full(n, az), np.full(n, -35.0)
    if kind == "top":
        return look, np.full(n, dist * 1.2), np.full(n, 90.0), np.full(n, -89.9)
    if kind == "orbit":
        return look, np.full(n, dist), az + ORBIT_DEG_S * t, np.full(n, el)
    return look, np.full(n, dist), np.full(n, az), np.full(n, el)


def _title(frame: np.ndarray, lines: list[str], font, alpha: float) -> np.ndarray:
    """A title band across the lower third, text centred (fading with ``alpha``)."""
    from PIL import Image, ImageDraw

    img = Image.fromarray(frame)
    draw = ImageDraw.Draw(img, "RGBA")
    size = font.size if hasattr(font, "size") else 10
    h, pad = size + max(4, size // 2), max(4, size // 3)
    H, W = frame.shape[:2]
    top = max(pad, min(int(H * 0.68), H - h * len(lines) - pad))  # the lower third: the creature stays in view
    draw.rectangle([0, top - pad, W, top + h * len(lines) + pad], fill=(0, 0, 0, int(170 * alpha)))
    for i, s in enumerate(lines):
        w = draw.textlength(s, font=font)
        draw.text(((W - w) / 2, top + i * h), s, fill=(255, 255, 255, int(255 * alpha)), font=font)
    return np.asarray(img)


def _segment_title(info: dict, k: int, n: int) -> list[str]:
    name = info.get("pattern_name")
    head = f"pattern {info.get('pattern', k)}" + (f"  {name}" if name else "") + (f"   ({k + 1} of {n})" if n > 1 else "")
    fit = info.get("pattern_fitness") if info.get("pattern_fitness") is not None else info.get("fitness")
    sub = "   ".join(s for s in (f"fitness {fit:.4g}" if isinstance(fit, (int, float)) else "",
                                 f"speed {info['speed_bl_s']:.3f} BL/s" if "speed_bl_s" in info else "") if s)
    return [head] + ([sub] if sub else [])


DEFAULT_OPTIONS = {"width": 1280, "height": 720, "fps": None, "max_fps": 30.0, "camera": "follow", "samples": 4,
                   "shadows": None, "frames_dir": None, "titles": None}


def _render_in_process(model, trajs, path: Path | None, opts: dict, progress: bool) -> dict:
    import imageio_ffmpeg
    import mujoco
    from tqdm import tqdm

    if gl.in_process_backend() is None:
        raise NoGLError(gl.reason())
    o = {**DEFAULT_OPTIONS, **opts}
    width, height = int(o["width"]) // 2 * 2, int(o["height"]) // 2 * 2
    m = copy.copy(model)  # a real copy (mj_copyModel): the caller's model stays untouched
    m.vis.global_.offwidth = max(int(m.vis.global_.offwidth), width)
    m.vis.global_.offheight = max(int(m.vis.global_.offheight), height)
    m.vis.quality.offsamples = int(o["samples"])  # multisample anti-aliasing of the offscreen buffer
    if o["shadows"] is not None:  # None: the world's lights as written (the added sun casts none)
        m.light_castshadow[:] = int(bool(o["shadows"]))
        if o["shadows"]:
            m.vis.quality.shadowsize = max(int(m.vis.quality.shadowsize), 4096)
    _tint_swarm(m)
    traj0 = trajs[0]
    lights0 = light_list(m, traj0)
    for site in (L_["site"] for L_ in lights0 if L_["site"] >= 0):
        m.site_rgba[site, 3] = 0.0  # the markers below replace the plain site spheres
    ks = creature_ids(m)
    root = root_body(m, ks[0]) if ks else 0
    grid = _floor_grid(m)
    if m.nlight == 0:  # the world defines no light: a brighter headlight plus a sun (below)
        m.vis.headlight.diffuse[:] = 0.45
        m.vis.headlight.ambient[:] = 0.25
    if o.get("camera") == "top":  # looking straight down the headlight mirrors off the floor: no glare
        m.vis.headlight.specular[:] = 0.0
        m.vis.headlight.diffuse[:] = np.minimum(m.vis.headlight.diffuse, 0.3)
    font, title_font = caption_fonts(height)
    segs = []
    for k, traj in enumerate(trajs):
        lights = light_list(m, traj)
        start = traj.xpos[0, root]
        far = max([float(np.linalg.norm(L["pos"] - start)) for L in lights] + [10.0])
        info = facts(m, traj)
        info.setdefault("pattern_name", traj.meta.get("pattern_name"))
        info.setdefault("pattern_fitness", traj.meta.get("pattern_fitness"))
        idx = frame_indices(len(traj.time), traj.fps, o["fps"], o["max_fps"])
        segs.append((traj, lights, far, info, idx))
    fps_out = float(o["fps"]) if o["fps"] is not None else traj0.fps / output_stride(traj0.fps, o["max_fps"])
    L = segs[0][3].get("body_length_m", 0.5)
    # A light site 100 m away inflates the model's extent, which sets the shadow-map frustum and
    # the clip planes: scale them to the creature instead (sharp shadows), keep far lights in view.
    m.stat.extent = max(2.0, 6.0 * L)
    m.vis.map.zfar = 2.5 * max(s[2] for s in segs) / m.stat.extent
    d = mujoco.MjData(m)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    opt = mujoco.MjvOption()
    water_z = traj0.meta.get("water_surface_z")
    titles = o["titles"] if o["titles"] is not None else len(trajs) > 1
    frames_dir = Path(o["frames_dir"]) if o["frames_dir"] else None
    t0 = time.perf_counter()
    from animata.render.integrity import mp4_frames
    from animata.storage import atomic_dir, atomic_path
    n = 0
    lines: list[str] = []
    with contextlib.ExitStack() as stack:
        # ffmpeg writes a temporary file beside the target, renamed over it once complete: an
        # interrupted or failed render leaves the previous video as it was (the PNG folder too)
        tmp = None
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = stack.enter_context(atomic_path(path))
        ftmp = stack.enter_context(atomic_dir(frames_dir)) if frames_dir is not None else None
        log = stack.enter_context(tempfile.TemporaryFile()) if tmp is not None else None
        writer = renderer = None
        finished = False
        try:  # ffmpeg (its own process group: a Ctrl-C reaches only us) is stopped before the temp file goes
            if tmp is not None:
                # Frames stream into ffmpeg (no whole video in memory). quality 6 -> libx264 -crf 20; sizes
                # are even, so macro_block_size=2 never rescales.
                writer = imageio_ffmpeg.write_frames(str(tmp), (width, height), fps=fps_out, codec="libx264",
                                                     quality=6, pix_fmt_out="yuv420p", macro_block_size=2,
                                                     ffmpeg_log_level="error",
                                                     output_params=["-movflags", "+faststart", "-metadata",
                                                                    f"comment={caption_metadata(segs[0][3])}"])
                with _stderr_to(log):  # ffmpeg starts here
                    writer.send(None)
            renderer = mujoco.Renderer(m, height, width, max_geom=max(10000, m.ngeom * 2 + 100))
            total = sum(len(s[4]) for s in segs)
            bar = tqdm(total=total, desc="video", unit="frame", disable=not progress, file=sys.stderr, leave=False)
            for k, (traj, lights, far, info, idx) in enumerate(segs):
                look, dist, az, el = camera_path(m, traj, L, o["camera"], idx)
                head = " | ".join(f"{key} {info[key]}" for key in ("scenario", "pattern", "generation") if key in info)
                fit = f"fitness {info['fitness']:.4g}" if isinstance(info.get("fitness"), (int, float)) else ""
                spd = f"speed {info['speed_bl_s']:.3f} BL/s" if "speed_bl_s" in info else ""
                duty = ("duty factor " + " ".join(f"{a.removeprefix('foot_')} {v:.2f}"
                                                  for a, v in info["duty_factor"].items())
                        if info.get("duty_factor") else "")
                title = _segment_title(info, k, len(segs)) if titles else None
                # the title stays TITLE_S, or the first half of a shorter segment
                title_s = min(TITLE_S, 0.5 * float(traj.time[-1] - traj.time[0]))
                for j, i in enumerate(idx):
                    d.qpos[:] = traj.qpos[i]
                    mujoco.mj_forward(m, d)
                    cam.lookat[:] = look[j]
                    cam.distance, cam.azimuth, cam.elevation = float(dist[j]), float(az[j]), float(el[j])
                    renderer.update_scene(d, camera=cam, scene_option=opt)
                    _decorate(renderer.scene, mujoco, traj.xpos[i, root], lights, L, water_z, far)
                    if grid is not None:
                        _add_grid(renderer.scene, mujoco, traj.xpos[i, root], grid[0], grid[1], L)
                    if m.nlight == 0:
                        _add_sun(renderer.scene, mujoco, traj.xpos[i, root], bool(o["shadows"]))
                    px = renderer.render()
                    lines = caption_lines(head, fit, spd, duty, traj.time[i] - traj.time[0], height)
                    px = _caption(px, lines, font)
                    ts = traj.time[i] - traj.time[0]
                    if title is not None and ts < title_s:
                        px = _title(px, title, title_font, min(1.0, 3.0 * (title_s - ts) / title_s))
                    px = np.ascontiguousarray(px)
                    if writer is not None:
                        try:
                            writer.send(px)
                        except OSError:  # ffmpeg is gone (its pipe broke): say why in one line
                            raise VideoWriteError(_write_failure(tmp, log, None, n + 1)) from None
                    if ftmp is not None:
                        from PIL import Image
                        Image.fromarray(px).save(ftmp / f"frame_{n:05d}.png", compress_level=3)
                    n += 1
                    bar.update(1)
            bar.close()
            finished = True
        finally:
            if renderer is not None:
                renderer.close()
            if writer is not None:
                if finished:
                    writer.close()
                    # ffmpeg's exit status is not reported by imageio: the file itself must hold every
                    # frame (a full disk cuts it short) before it may replace anything
                    got = mp4_frames(tmp)
                    if got != n:
                        raise VideoWriteError(_write_failure(tmp, log, got, n))
                else:  # unwinding (an error, Ctrl-C, SIGTERM): ffmpeg's complaint about the cut file must not replace why
                    with contextlib.suppress(Exception):
                        writer.close()
    return {"path": str(path) if path is not None else None, "frames": n, "fps": fps_out, "width": width,
            "height": height, "camera": o["camera"], "samples": int(o["samples"]), "shadows": o["shadows"],
            "segments": [len(s[4]) for s in segs], "frames_dir": str(frames_dir) if frames_dir else None,
            "seconds": round(time.perf_counter() - t0, 2), "backend": gl.in_process_backend(),
            "caption": lines[:-1] if n else []}


def caption_metadata(info: dict) -> str:
    """The caption's numbers as JSON, stored in the MP4's ``comment`` tag (ffprobe shows it)."""
    keep = {k: info[k] for k in ("scenario", "pattern", "generation", "fitness", "speed_bl_s", "duty_factor",
                                 "duty_from_s") if k in info}
    return json.dumps(keep, separators=(",", ":"), default=float)


def read_metadata(path: str | Path) -> dict:
    """The JSON in an MP4's ``comment`` tag, read with imageio-ffmpeg's bundled ffmpeg."""
    import re

    import imageio_ffmpeg
    p = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-i", str(path), "-f", "ffmetadata", "-"],
                       capture_output=True, text=True)
    m = re.search(r"^comment=(.*)$", p.stdout, re.M)
    if not m:
        raise ValueError(f"{path}: no comment tag")
    return json.loads(m.group(1).replace("\\=", "=").replace("\\;", ";").replace("\\#", "#"))


def default_size() -> tuple[int, int]:
    """(width, height) of a video when none is given: $ANIMATA_RESOLUTION (WxH) or 1280 x 720."""
    import os
    import re
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", os.environ.get("ANIMATA_RESOLUTION", ""))
    return (int(m.group(1)), int(m.group(2))) if m else (1280, 720)


def render_video(model, traj, path: str | Path | None, *, width: int | None = None, height: int | None = None,
                 max_fps: float = 30.0, fps: float | None = None, camera: str = "follow", samples: int = 4,
                 shadows: bool | None = None, frames_dir: str | Path | None = None, titles: bool | None = None,
                 progress: bool = True) -> dict:
    """Write an H.264 MP4 of ``traj`` to ``path``. Returns facts about it; raises NoGLError.

    ``traj`` may be a list of trajectories of the same world (e.g. one per start pattern): they
    play one after the other in one video, each opening with its title (``titles``, default: when
    there are several), frame count = the sum of the segments'. ``fps`` None: every k-th recorded
    frame up to ``max_fps``; else exactly ``fps``. ``camera``: one of :data:`CAMERAS`. ``samples``:
    multisample anti-aliasing (0 off). Size: ``width`` x ``height`` (default :func:`default_size`). ``shadows``: True every light casts shadows (slower), False none, None the world's lights as written.
    ``frames_dir``: also (or, with ``path`` None, only) a PNG per frame, ``frame_00000.png`` ...
    """
    trajs = list(traj) if isinstance(traj, (list, tuple)) else [traj]
    path = Path(path) if path is not None else None
    if width is None or height is None:
        width, height = default_size()
    if camera not in CAMERAS:
        raise ValueError(f"camera must be one of {', '.join(CAMERAS)}, got {camera!r}")
    opts = {"width": int(width) // 2 * 2, "height": int(height) // 2 * 2, "max_fps": max_fps, "fps": fps,
            "camera": camera, "samples": int(samples), "shadows": shadows,
            "frames_dir": str(Path(frames_dir).resolve()) if frames_dir is not None else None, "titles": titles}
    if gl.in_process_backend() is not None:
        return _render_in_process(model, trajs, path, opts, progress)
    env = gl.child_env()
    if env is None:
        raise NoGLError(gl.reason())
    import mujoco

    with tempfile.TemporaryDirectory(prefix="animata-video-") as tmp:
        mjb = Path(tmp) / "world.mjb"
        mujoco.mj_saveModel(model, str(mjb), None)
        npzs = []
        for k, t in enumerate(trajs):
            npzs.append(Path(tmp) / f"traj{k}.npz")
            t.save(npzs[-1])
        res = _child(mjb, npzs, path, env, opts, progress)
        res["path"] = str(path) if path is not None else None
        return res


def _child(mjb: Path, npzs: list[Path], out: Path | None, env: dict, opts: dict, progress: bool) -> dict:
    """Render in a child interpreter (one that can bind headless GL); it writes `out` atomically."""
    cmd = [sys.executable, "-m", "animata.render.video", str(mjb), *map(str, npzs),
           "--out", str(out) if out is not None else "", "--options", json.dumps(opts)]
    if not progress:
        cmd.append("--quiet")
    p = subprocess.run(cmd, env=env, stdout=subprocess.PIPE, text=True)
    if p.returncode == 3 and p.stdout.strip():
        raise VideoWriteError(json.loads(p.stdout.strip().splitlines()[-1])["write_error"])
    if p.returncode != 0:
        raise RuntimeError(f"video child process failed with exit code {p.returncode}")
    return json.loads(p.stdout.strip().splitlines()[-1])


def _main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m animata.render.video",
                                 description="Render a saved world (.mjb) + trajectories (.npz) to MP4.")
    ap.add_argument("mjb")
    ap.add_argument("npz", nargs="+")
    ap.add_argument("--out", default="")
    ap.add_argument("--options", default="{}", help="JSON: width, height, fps, camera, samples, shadows, ...")
    ap.add_argument("--quiet", action="store_true")
    a = ap.parse_args(argv)
    gl.setup()
    import mujoco

    from animata.trajectory import Trajectory

    model = mujoco.MjModel.from_binary_path(a.mjb)
    try:
        res = _render_in_process(model, [Trajectory.load(p) for p in a.npz], Path(a.out) if a.out else None,
                                 json.loads(a.options), not a.quiet)
    except VideoWriteError as e:
        print(json.dumps({"write_error": str(e)}))
        return 3
    print(json.dumps(res))
    return 0


if __name__ == "__main__":
    sys.exit(_main())
