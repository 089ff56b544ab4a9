"""Drive a headless Blender on a run's ``best.glb``: a ``.blend`` scene, a still, a PNG sequence.

``animata blender DIR`` (``animata/cli/blender.py``) calls :func:`run_blender`, which writes a
job file and runs ``blender --background --factory-startup --python blender_scene.py -- JOB``;
:mod:`animata.render.blender_scene` (run by Blender's own Python) imports the glTF, sets the
frame rate and the frame range to the whole episode, adds a camera that follows creature 0 and
a sun, saves the scene and renders what was asked. See docs/render.md ("Blender").
"""
from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from animata.errors import UserError

SCENE_SCRIPT = Path(__file__).resolve().parent / "blender_scene.py"
INSTALL_HINT = ("Blender is not installed: on Debian/Ubuntu `apt-get install blender python3-numpy` (or `make "
                "system`), elsewhere get it from https://www.blender.org/download/ and put `blender` on PATH "
                "or set BLENDER=/path/to/blender")
ENGINES = {"workbench": "BLENDER_WORKBENCH", "eevee": "BLENDER_EEVEE", "cycles": "CYCLES"}


class BlenderMissing(UserError):
    """No Blender executable was found."""


def find_blender() -> str:
    """The Blender executable: $BLENDER, else ``blender`` on PATH; BlenderMissing otherwise."""
    exe = os.environ.get("BLENDER")
    if exe:
        if Path(exe).is_file() and os.access(exe, os.X_OK):
            return exe
        raise BlenderMissing(f"BLENDER={exe} is not an executable file; {INSTALL_HINT}")
    exe = shutil.which("blender")
    if exe is None:
        raise BlenderMissing(INSTALL_HINT)
    return exe


def _accessor(g, blob: bytes, i: int) -> np.ndarray:
    acc = g.accessors[i]
    view = g.bufferViews[acc.bufferView]
    width = {"SCALAR": 1, "VEC3": 3, "VEC4": 4}[acc.type]
    start = (view.byteOffset or 0) + (acc.byteOffset or 0)
    a = np.frombuffer(blob, dtype=np.float32, count=acc.count * width, offset=start)
    return a.reshape(acc.count, width) if width > 1 else a


def glb_summary(glb: Path) -> dict:
    """What the Blender job needs from an animata ``.glb``: fps, keyframe times, creature 0's
    body paths (MuJoCo world coordinates), its root's name, its body length."""
    import pygltflib
    g = pygltflib.GLTF2().load(str(glb))
    blob = g.binary_blob()
    ex = g.asset.extras or {}
    fps = float(ex.get("fps", 60.0))
    facts = ex.get("facts", {}) or {}
    paths, times = {}, None
    if g.animations:
        anim = g.animations[0]
        for ch in anim.channels:
            n = g.nodes[ch.target.node]
            ex_n = n.extras or {}
            if ch.target.path != "translation" or ex_n.get("kind") != "creature" or ex_n.get("creature") != 0:
                continue
            s = anim.samplers[ch.sampler]
            times = _accessor(g, blob, s.input).astype(float)
            paths[n.extras["mujoco_body"]] = _accessor(g, blob, s.output).astype(float)
    creature0 = [n for n in g.nodes if (n.extras or {}).get("kind") == "creature" and n.extras.get("creature") == 0]
    if not creature0:
        raise UserError(f"{glb}: no creature 0 in this glTF (not an animata file?)")
    root = creature0[0].extras["mujoco_body"]  # bodies are written in model order: the root first
    if times is None:  # nothing moves: one still frame
        times = np.zeros(1)
        paths = {n.extras["mujoco_body"]: np.array([n.translation or [0, 0, 0]], float) for n in creature0}
    return {"fps": fps, "times": times, "paths": paths, "root": root,
            "body_length_m": float(facts.get("body_length_m", 1.0)), "frames": int(ex.get("frames", len(times)))}


def last_frame(summary: dict) -> int:
    """The scene's last frame (the first is 0): the episode's end at the glb's frame rate."""
    return int(round(float(summary["times"][-1]) * summary["fps"]))


def _smooth(path: np.ndarray, fps: float, tau: float = 0.5) -> np.ndarray:
    from animata.render.video import _smooth as smooth
    return smooth(path, fps, tau)


def follow_points(summary: dict) -> list[list[float]]:
    """[[frame, x, y, z], ...]: the smoothed middle (bounding-box centre) of creature 0's bodies."""
    xb = np.stack(list(summary["paths"].values()), axis=1)  # (T, n, 3)
    centre = (xb.min(axis=1) + xb.max(axis=1)) / 2
    centre = _smooth(centre, summary["fps"]) if len(centre) > 1 else centre
    frames = np.round(summary["times"] * summary["fps"]).astype(int)
    return [[int(f), *map(float, p)] for f, p in zip(frames, centre)]


def camera_offset(summary: dict, fov_deg: float = 45.0) -> list[float]:
    """Camera position relative to the follow point: as the video's camera (elevation -28 deg,
    azimuth 120 deg from the overall heading, all of the creature in view)."""
    xb = np.stack(list(summary["paths"].values()), axis=1)
    centre = (xb.min(axis=1) + xb.max(axis=1)) / 2
    reach = float(np.linalg.norm(xb - centre[:, None], axis=-1).max())
    L = summary["body_length_m"]
    dist = max(0.8, 1.7 * L, (reach + 0.15 * L) / math.tan(0.8 * math.radians(fov_deg) / 2))
    head = summary["paths"][summary["root"]]
    h = head[-1, :2] - head[0, :2]
    az = math.radians(math.degrees(math.atan2(h[1], h[0])) + 120.0) if np.linalg.norm(h) > 1e-3 else math.radians(135)
    el = math.radians(-28.0)
    fwd = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    return [float(v) for v in -dist * fwd]


def run_blender(glb: Path, *, blend: Path | None = None, still: Path | None = None, still_frame: int | None = None,
                frames_dir: Path | None = None, frame_step: int = 1, size=(640, 480), engine: str = "workbench",
                probe_frames: list[int] | None = None, skin_probe: list[dict] | None = None,
                timeout: float | None = None) -> dict:
    """Run Blender headless on ``glb``; returns the scene script's report (fps, frame range, keyframe
    range, object and action counts, the root's world position at ``probe_frames``, the armatures
    and skinned meshes, written paths). ``skin_probe``: [{creature, frame, point}, ...] points
    (MuJoCo = Blender world coordinates); the report gives, for each, the distance to the nearest
    vertex of that creature's skinned mesh as Blender deforms it at that frame."""
    exe = find_blender()
    glb = Path(glb).resolve()
    s = glb_summary(glb)
    last = last_frame(s)
    with tempfile.TemporaryDirectory(prefix="animata-blender-") as tmp:
        job = {"glb": str(glb), "fps": s["fps"], "follow": follow_points(s), "camera_offset": camera_offset(s),
               "fov_deg": 45.0, "body_length_m": s["body_length_m"], "engine": ENGINES[engine],
               "size": [int(size[0]), int(size[1])], "probe_body": s["root"],
               "probe_frames": probe_frames if probe_frames is not None else [0, last // 2, last],
               "report": str(Path(tmp) / "report.json")}
        if skin_probe:
            job["skin_probe"] = [{"creature": int(p["creature"]), "frame": int(p["frame"]),
                                  "point": [float(x) for x in p["point"]]} for p in skin_probe]
        if blend is not None:
            job["blend"] = str(Path(blend).resolve())
        if still is not None:
            job["still"] = str(Path(still).resolve())
            job["still_frame"] = int(still_frame if still_frame is not None else last // 2)
        if frames_dir is not None:
            Path(frames_dir).mkdir(parents=True, exist_ok=True)
            job["frames_dir"] = str(Path(frames_dir).resolve())
            job["frame_step"] = int(frame_step)
        job_path = Path(tmp) / "job.json"
        job_path.write_text(json.dumps(job))
        cmd = [exe, "--background", "--factory-startup", "--python-exit-code", "3", "--python", str(SCENE_SCRIPT),
               "--", str(job_path)]
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
        report_path = Path(job["report"])
        if p.returncode != 0 or not report_path.is_file():
            tail = " | ".join(line for line in (p.stderr + p.stdout).strip().splitlines()[-4:])
            raise RuntimeError(f"Blender ({exe}) failed with exit code {p.returncode}: {tail}")
        report = json.loads(report_path.read_text())
    report.update({"glb": str(glb), "body": s["root"], "keyframe_fps": s["fps"], "keyframes": len(s["times"])})
    return report
