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
import copy
import json
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from animata.render import FAR_LIGHT_M, creature_bodies, creature_ids, facts, light_list, root_body
from animata.render import gl


class NoGLError(RuntimeError):
    """No headless OpenGL backend works here."""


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


def _add_sun(sc, mujoco, here) -> None:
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
    lt.castshadow = 0  # shadows triple the software-GL render time (measured); the headlight shades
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


def _render_in_process(model, traj, path: Path, width: int, height: int, max_fps: float, progress: bool) -> dict:
    import imageio_ffmpeg
    import mujoco
    from tqdm import tqdm

    if gl.in_process_backend() is None:
        raise NoGLError(gl.reason())
    m = copy.copy(model)  # a real copy (mj_copyModel): the caller's model stays untouched
    m.vis.global_.offwidth = max(int(m.vis.global_.offwidth), width)
    m.vis.global_.offheight = max(int(m.vis.global_.offheight), height)
    lights = light_list(m, traj)
    ks = creature_ids(m)
    root = root_body(m, ks[0]) if ks else 0
    start = traj.xpos[0, root]
    far = max([float(np.linalg.norm(L["pos"] - start)) for L in lights] + [10.0])
    info = facts(m, traj)
    L = info.get("body_length_m", 0.5)
    # A light site 100 m away inflates the model's extent, which sets the shadow-map frustum and
    # the clip planes: scale them to the creature instead (sharp shadows), keep far lights in view.
    m.stat.extent = max(2.0, 6.0 * L)
    m.vis.map.zfar = 2.5 * far / m.stat.extent
    grid = _floor_grid(m)
    if m.nlight == 0:  # the world defines no light: a brighter headlight plus a sun (below)
        m.vis.headlight.diffuse[:] = 0.45
        m.vis.headlight.ambient[:] = 0.25
    d = mujoco.MjData(m)
    stride = output_stride(traj.fps, max_fps)
    idx = np.arange(0, len(traj.time), stride)
    look, cam_dist, cam_az, cam_el = follow_camera(m, traj, L)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.distance, cam.azimuth, cam.elevation = cam_dist, cam_az, cam_el
    opt = mujoco.MjvOption()
    for site in (L_["site"] for L_ in lights if L_["site"] >= 0):
        m.site_rgba[site, 3] = 0.0  # the markers below replace the plain site spheres
    water_z = traj.meta.get("water_surface_z")
    font = _font(max(11, height // 36))
    head = " | ".join(f"{k} {info[k]}" for k in ("scenario", "pattern", "generation") if k in info)
    fit = f"fitness {info['fitness']:.4g}" if isinstance(info.get("fitness"), (int, float)) else ""
    spd = f"speed {info['speed_bl_s']:.3f} BL/s" if "speed_bl_s" in info else ""
    duty = ("duty factor " + " ".join(f"{k.removeprefix('foot_')} {v:.2f}" for k, v in info["duty_factor"].items())
            if info.get("duty_factor") else "")
    fps_out = traj.fps / stride
    t0 = time.perf_counter()
    path.parent.mkdir(parents=True, exist_ok=True)
    from animata.storage import atomic_path
    # ffmpeg writes a temporary file beside the target, renamed over it once complete: an
    # interrupted or failed render leaves the previous video as it was
    with atomic_path(path) as tmp:
        # Frames stream into ffmpeg (no whole video in memory). quality 6 -> libx264 -crf 20; sizes are
        # even, so macro_block_size=2 never rescales.
        n = 0
        writer = renderer = None
        try:  # ffmpeg (its own process group: a Ctrl-C reaches only us) is stopped before the temp file goes
            writer = imageio_ffmpeg.write_frames(str(tmp), (width, height), fps=fps_out, codec="libx264", quality=6,
                                                 pix_fmt_out="yuv420p", macro_block_size=2, ffmpeg_log_level="error",
                                                 output_params=["-movflags", "+faststart", "-metadata",
                                                                 f"comment={caption_metadata(info)}"])
            writer.send(None)
            renderer = mujoco.Renderer(m, height, width, max_geom=max(10000, m.ngeom * 2 + 100))
            for i in tqdm(idx, desc="video", unit="frame", disable=not progress, file=sys.stderr, leave=False):
                d.qpos[:] = traj.qpos[i]
                mujoco.mj_forward(m, d)
                cam.lookat[:] = look[i]
                renderer.update_scene(d, camera=cam, scene_option=opt)
                _decorate(renderer.scene, mujoco, traj.xpos[i, root], lights, L, water_z, far)
                if grid is not None:
                    _add_grid(renderer.scene, mujoco, traj.xpos[i, root], grid[0], grid[1], L)
                if m.nlight == 0:
                    _add_sun(renderer.scene, mujoco, traj.xpos[i, root])
                px = renderer.render()
                lines = [s for s in (head, "   ".join(s for s in (fit, spd) if s), duty,
                                     f"t = {traj.time[i] - traj.time[0]:6.2f} s") if s]
                writer.send(np.ascontiguousarray(_caption(px, lines, font)))
                n += 1
        finally:
            if renderer is not None:
                renderer.close()
            if writer is not None:
                writer.close()
    return {"path": str(path), "frames": n, "fps": fps_out, "width": width, "height": height,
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


def render_video(model, traj, path: str | Path, *, width: int = 640, height: int = 480, max_fps: float = 30.0,
                 progress: bool = True) -> dict:
    """Write an H.264 MP4 of ``traj`` to ``path``. Returns facts about it; raises NoGLError."""
    path = Path(path)
    width, height = int(width) // 2 * 2, int(height) // 2 * 2
    if gl.in_process_backend() is not None:
        return _render_in_process(model, traj, path, width, height, max_fps, progress)
    env = gl.child_env()
    if env is None:
        raise NoGLError(gl.reason())
    import mujoco

    with tempfile.TemporaryDirectory(prefix="animata-video-") as tmp:
        mjb, npz = Path(tmp) / "world.mjb", Path(tmp) / "traj.npz"
        mujoco.mj_saveModel(model, str(mjb), None)
        traj.save(npz)
        from animata.storage import atomic_path
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(path) as tmp_out:
            res = _child(mjb, npz, tmp_out, env, width, height, max_fps, progress)
        res["path"] = str(path)
        return res


def _child(mjb: Path, npz: Path, out: Path, env: dict, width: int, height: int, max_fps: float,
           progress: bool) -> dict:
    """Render in a child interpreter (one that can bind headless GL) into `out`."""
    cmd = [sys.executable, "-m", "animata.render.video", str(mjb), str(npz), str(out),
           "--width", str(width), "--height", str(height), "--max-fps", str(max_fps)]
    if not progress:
        cmd.append("--quiet")
    p = subprocess.run(cmd, env=env, stdout=subprocess.PIPE, text=True)
    if p.returncode != 0:
        raise RuntimeError(f"video child process failed with exit code {p.returncode}")
    return json.loads(p.stdout.strip().splitlines()[-1])


def _main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m animata.render.video",
                                 description="Render a saved world (.mjb) + trajectory (.npz) to MP4.")
    ap.add_argument("mjb")
    ap.add_argument("npz")
    ap.add_argument("out")
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=480)
    ap.add_argument("--max-fps", type=float, default=30.0)
    ap.add_argument("--quiet", action="store_true")
    a = ap.parse_args(argv)
    gl.setup()
    import mujoco

    from animata.trajectory import Trajectory

    model = mujoco.MjModel.from_binary_path(a.mjb)
    res = _render_in_process(model, Trajectory.load(a.npz), Path(a.out), a.width // 2 * 2, a.height // 2 * 2,
                             a.max_fps, not a.quiet)
    print(json.dumps(res))
    return 0


if __name__ == "__main__":
    sys.exit(_main())
