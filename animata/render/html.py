"""One self-contained HTML viewer: the three.js bundle and the .glb (base64) inlined.

The bundle is built from ``animata/render/viewer`` (``npm ci && npm run build`` there, which the
project's Makefile runs) into ``animata/render/viewer/dist/viewer.js``. The page opens from
``file://`` with no network: play/pause, timeline, speed, orbit camera and follow camera, a facts
panel, a start-pattern selector (one glb per pattern, switched without reloading), a creature
selector in a swarm, skinned or rigid bodies. ``window.animata`` exposes ``ready``,
``duration``, ``setTime(t)``, ``play()``, ``pause()``, ``selectPattern(i)``,
``selectCreature(k)``, ``setBody(kind)``, ``bodyWorldPosition(name)`` and
``skinnedVertex(k, i)`` (MuJoCo Z-up world coordinates) for tests (docs/render.md).
"""
from __future__ import annotations

import base64
import html as _html
import json
from pathlib import Path

import numpy as np

from animata.render import FAR_LIGHT_M, creature_ids, facts, light_list, root_body

VIEWER_DIR = Path(__file__).resolve().parent / "viewer"
BUNDLE = VIEWER_DIR / "dist" / "viewer.js"


class ViewerNotBuilt(RuntimeError):
    """The three.js bundle has not been built."""


def bundle_js() -> str:
    if not BUNDLE.is_file():
        raise ViewerNotBuilt(f"the HTML viewer bundle {BUNDLE} is not built: run `npm ci && npm run build` in "
                             f"{VIEWER_DIR} (or `make viewer`)")
    js = BUNDLE.read_text(encoding="utf-8")
    if "</script" in js.lower():
        raise ViewerNotBuilt(f"{BUNDLE} contains '</script' and cannot be inlined")
    return js


_CSS = """
html, body { margin: 0; height: 100%; overflow: hidden; background: #bfd4e6;
  font: 13px/1.35 system-ui, -apple-system, "Segoe UI", sans-serif; }
canvas { display: block; }
#facts { position: absolute; top: 10px; left: 10px; background: rgba(20, 28, 36, .78); color: #eef;
  padding: 8px 12px; border-radius: 6px; min-width: 180px; }
#facts .row { display: flex; justify-content: space-between; gap: 14px; }
#facts .k { color: #9ab; }
#controls { position: absolute; left: 10px; right: 10px; bottom: 10px; display: flex; gap: 10px;
  align-items: center; background: rgba(20, 28, 36, .78); color: #eef; padding: 6px 10px; border-radius: 6px; }
#controls #scrub { flex: 1; }
#controls button, #controls select { font: inherit; }
#controls label { white-space: nowrap; }
#time { font-variant-numeric: tabular-nums; min-width: 110px; }
"""


def scene_entry(model, traj, glb: bytes) -> dict:
    """What the viewer needs of one pattern's replay: its glb, facts, lights and creatures."""
    from animata.analysis import metrics
    from animata.render import CREATURE_TINTS, body_length

    info = facts(model, traj)
    lights = [{"name": L["name"], "pos": [float(x) for x in L["pos"]], "brightness": L["brightness"],
               "rgb": list(L["rgb"])} for L in light_list(model, traj)]
    ks = creature_ids(model)
    creatures = []
    for k in ks:
        same = k == 0 or traj.meta.get("creature_length_m")  # a swarm: copies of one creature file
        L = info["body_length_m"] if same and info.get("body_length_m") else body_length(model, traj, k)
        h = metrics.headline(model, traj, k, length_m=float(L))
        speed = h["speed_bl_s"] if np.isfinite(h["speed_bl_s"]) else None
        creatures.append({"k": k, "root": model.body(root_body(model, k)).name,
                          "rgb": list(CREATURE_TINTS[k % len(CREATURE_TINTS)]),
                          "speed_bl_s": None if speed is None else round(float(speed), 4),
                          "distance_m": round(float(h["net_displacement_m"]), 4)})
    pat = traj.meta.get("pattern")
    name = traj.meta.get("pattern_name")
    label = "pattern" if pat is None else f"pattern {pat}" + (f" ({name})" if name not in (None, "", str(pat)) else "")
    return {"label": label, "pattern": pat, "glb": base64.b64encode(glb).decode("ascii"), "facts": info,
            "lights": lights, "creatures": creatures,
            "follow": model.body(root_body(model, ks[0])).name if ks else None,
            "water_surface_z": traj.meta.get("water_surface_z")}


def viewer_html(model, traj, glb: bytes, title: str | None = None, scenes: list[dict] | None = None,
                initial: int = 0) -> str:
    """The page as a string (raises ViewerNotBuilt when the bundle is missing). ``scenes``: every
    pattern's :func:`scene_entry` (default: the one of ``traj``), ``initial`` the one shown first."""
    js = bundle_js()
    if scenes is None:
        scenes, initial = [scene_entry(model, traj, glb)], 0
    info = scenes[initial]["facts"]
    data = {"scenes": scenes, "initial": initial, "facts": info, "far_light_m": FAR_LIGHT_M}
    payload = json.dumps(data, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o))
    payload = payload.replace("</", "<\\/")
    title = title or "animata: " + " / ".join(str(info[k]) for k in ("scenario", "generation") if k in info)
    return (f"<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            f"<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n"
            f"<title>{_html.escape(title)}</title>\n<style>{_CSS}</style>\n</head>\n<body>\n"
            f"<script id=\"animata-data\" type=\"application/json\">{payload}</script>\n"
            f"<script>{js}</script>\n</body>\n</html>\n")


def write_html(model, traj, path: str | Path, glb: bytes | None = None, patterns: list | None = None,
               skin: bool = False) -> dict:
    """Write the viewer to ``path``; ``glb`` defaults to a fresh :func:`animata.render.gltf.glb_bytes`.

    ``patterns``: [(model, traj), ...] of every start pattern the viewer offers (one of them may be
    ``traj`` itself, which is shown first and uses ``glb``); each gets its own glb (``skin``)."""
    from animata.render.gltf import glb_bytes
    if glb is None:
        glb = glb_bytes(model, traj, skin=skin)
    scenes, initial = None, 0
    if patterns:
        scenes = []
        for m, tr in patterns:
            if tr is traj:
                initial = len(scenes)
                scenes.append(scene_entry(model, traj, glb))
            else:
                scenes.append(scene_entry(m, tr, glb_bytes(m, tr, skin=skin)))
        if not any(tr is traj for _, tr in patterns):
            initial = len(scenes)
            scenes.append(scene_entry(model, traj, glb))
    text = viewer_html(model, traj, glb, scenes=scenes, initial=initial)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    from animata.storage import atomic_write
    atomic_write(path, text.encode("utf-8"))
    return {"path": str(path), "bytes": len(text.encode("utf-8")), "patterns": len(scenes or [1])}
