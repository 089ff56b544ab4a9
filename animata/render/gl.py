"""Choose a headless OpenGL backend for MuJoCo: EGL first, OSMesa as the fallback.

MuJoCo's Python bindings read ``MUJOCO_GL`` once, when ``mujoco`` is first imported, and
PyOpenGL reads ``PYOPENGL_PLATFORM`` once, when ``OpenGL`` is first imported. So:

1. The CLI calls :func:`setup` first thing, before anything imports ``mujoco``. ``setup``
   probes each candidate backend in a short child interpreter (a backend that is missing
   can leave PyOpenGL half-initialised, so probing in-process would spoil the fallback),
   then sets ``MUJOCO_GL`` and ``PYOPENGL_PLATFORM`` for this process and its children.
2. When ``mujoco`` was already imported without a usable headless backend (the default on
   Linux is GLFW, which needs a display) but ``OpenGL`` was not imported yet, ``setup``
   swaps MuJoCo's ``GLContext`` class for the chosen backend's: the renderer looks it up at
   construction time, so this works.
3. Otherwise (``OpenGL`` already bound to another platform) this process cannot render;
   :func:`in_process_backend` returns None and :mod:`animata.render.video` renders in a
   fresh child interpreter instead (see ``video.render_video``).

A user-set ``MUJOCO_GL`` (``egl`` or ``osmesa``) is respected and only that one is tried.
``MUJOCO_GL=disable`` turns video off.
"""
from __future__ import annotations

import os
import subprocess
import sys

CANDIDATES = ("egl", "osmesa")
_OFF = ("disable", "disabled", "off", "false", "0")

_PROBE = r"""
import os, sys
os.environ["MUJOCO_GL"] = sys.argv[1]
os.environ["PYOPENGL_PLATFORM"] = sys.argv[1]
import mujoco
m = mujoco.MjModel.from_xml_string(
    '<mujoco><worldbody><light pos="0 0 2"/><geom type="sphere" size=".3"/></worldbody></mujoco>')
d = mujoco.MjData(m)
mujoco.mj_forward(m, d)
r = mujoco.Renderer(m, 16, 16)
r.update_scene(d)
px = r.render()
r.close()
sys.exit(0 if px.max() > 0 else 3)
"""

_probe_cache: dict[str, tuple[bool, str]] = {}
_chosen: str | None = None
_reason: str = ""


def probe(backend: str, timeout: float = 60.0) -> tuple[bool, str]:
    """Render one tiny frame with ``backend`` in a child interpreter. Returns (ok, message)."""
    if backend not in _probe_cache:
        env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
        try:
            p = subprocess.run([sys.executable, "-c", _PROBE, backend], env=env, timeout=timeout,
                               capture_output=True, text=True)
            ok = p.returncode == 0
            err = (p.stderr.strip().splitlines() or [f"exit code {p.returncode}"])[-1]
            _probe_cache[backend] = (ok, "ok" if ok else err)
        except (OSError, subprocess.TimeoutExpired) as e:
            _probe_cache[backend] = (False, str(e))
    return _probe_cache[backend]


def choose_backend() -> tuple[str | None, str]:
    """The first working headless backend (respecting a user-set MUJOCO_GL), and why."""
    user = os.environ.get("MUJOCO_GL", "").strip().lower()
    if user in _OFF:
        return None, f"MUJOCO_GL={user} (rendering disabled by the user)"
    candidates = (user,) if user in CANDIDATES else CANDIDATES
    failures = []
    for b in candidates:
        ok, msg = probe(b)
        if ok:
            return b, f"MUJOCO_GL={b}"
        failures.append(f"{b}: {msg}")
    return None, ("no headless OpenGL (" + "; ".join(failures) + "); install Mesa: apt-get install "
                  "libegl1 libegl-mesa0 libgl1-mesa-dri libosmesa6")


def setup() -> str | None:
    """Pick and activate a headless backend for this process. Returns its name or None.

    Call it before ``import mujoco`` (the CLI does). Safe to call more than once.
    """
    global _chosen, _reason
    if _chosen is not None:
        return _chosen
    backend, _reason = choose_backend()
    if backend is None:
        return None
    if "mujoco" not in sys.modules:
        os.environ["MUJOCO_GL"] = backend
        os.environ["PYOPENGL_PLATFORM"] = backend
        _chosen = backend
        return backend
    # mujoco is imported already: use it in-process only if the GL context can still be bound.
    from mujoco.rendering.classic import gl_context  # noqa: PLC0415

    current = getattr(gl_context, "GLContext", None)
    if getattr(current, "__module__", "").startswith(f"mujoco.{backend}"):
        _chosen = backend  # imported with this backend already (and it loaded)
        return backend
    platform = os.environ.get("PYOPENGL_PLATFORM", "").lower()
    if "OpenGL" in sys.modules and platform != backend:
        _reason = (f"mujoco/OpenGL were imported before animata.render.gl.setup() with another GL "
                   f"platform ({platform or 'default'}); video renders in a child process")
        return None
    os.environ["MUJOCO_GL"] = backend
    os.environ["PYOPENGL_PLATFORM"] = backend
    if backend == "egl":
        from mujoco.egl import GLContext  # noqa: PLC0415
    else:
        from mujoco.osmesa import GLContext  # noqa: PLC0415
    gl_context.GLContext = GLContext
    _chosen = backend
    return backend


def in_process_backend() -> str | None:
    """The backend this process can render with now (after :func:`setup`), else None."""
    return setup()


def reason() -> str:
    """A one-line explanation of the last backend choice."""
    setup()
    return _reason


def child_env() -> dict[str, str] | None:
    """Environment for a child interpreter that should render, or None when no GL works."""
    backend, _ = choose_backend()
    if backend is None:
        return None
    env = dict(os.environ)
    env["MUJOCO_GL"] = backend
    env["PYOPENGL_PLATFORM"] = backend
    return env
