"""The one entry point of the render room: a trajectory in, every requested product out."""
from __future__ import annotations

import sys
import time
from pathlib import Path

from animata.render import gl


def is_ok(value: str) -> bool:
    """True when a :func:`render_products` value is a written path (not 'error: ...'/'skipped: ...')."""
    return not (value.startswith("error:") or value.startswith("skipped:"))


def error_text(e: Exception) -> str:
    """A product's failure as one line: the OS's reason for a failed write ("no space left on
    device"), the reason itself for a video ffmpeg could not finish, else the exception."""
    from animata.render.video import VideoWriteError
    if isinstance(e, VideoWriteError):
        return f"error: {e}"
    if isinstance(e, OSError) and e.strerror:
        return f"error: {e.strerror[:1].lower()}{e.strerror[1:]}"
    return "error: " + f"{type(e).__name__}: {e}".replace("\n", " ")


def _resolve(p: Path | str | None, out_dir: Path) -> Path | None:
    if p is None:
        return None
    p = Path(p)
    return p if p.is_absolute() else out_dir / p


def render_products(model, traj, out_dir: Path, *, video: Path | None, html: Path | None, gltf: Path | None,
                    plots: Path | None, history_csv: Path | None, progress: bool = True,
                    video_options: dict | None = None, video_trajs: list | None = None,
                    skin: bool = False, viewer_patterns: list | None = None) -> dict:
    """Write each product whose path is not None; relative paths are taken inside ``out_dir``.

    Returns ``{product: path}`` for every requested product, where a product that could not be
    made holds a one-line ``"error: ..."`` or ``"skipped: ..."`` string instead (the others are
    still written). ``plots`` is a folder; its figures are listed as ``"plots/<name>"``. A video
    without a headless OpenGL backend is skipped with one line, also printed to stderr. With
    ``progress`` a tqdm bar (video) and one line per finished product go to stderr (the paths
    are in the returned dict, for the caller to list once). Timings (seconds)
    are under ``"seconds"``. ``video_options`` go to :func:`animata.render.video.render_video`
    (width, height, fps, camera, samples, shadows, frames_dir); ``video_trajs``: the video shows
    these trajectories one after the other (``--patterns all``) instead of ``traj``. ``skin``:
    the glTF (and the viewer's copy) also holds the skinned creatures. ``viewer_patterns``:
    [(model, traj), ...] of every start pattern the viewer offers (``traj`` among them, shown
    first); None: the viewer shows ``traj`` alone. With
    ``video`` None and a ``frames_dir`` option only the PNG sequence is written.
    """
    out_dir = Path(out_dir)
    out: dict = {}
    seconds: dict[str, float] = {}
    video, html, gltf, plots = (_resolve(p, out_dir) for p in (video, html, gltf, plots))
    say = (lambda s: print(s, file=sys.stderr, flush=True)) if progress else (lambda s: None)

    def attempt(name: str, fn) -> None:
        t0 = time.perf_counter()
        try:
            out[name] = str(fn())
        except Exception as e:  # noqa: BLE001 - one product failing must not stop the others
            out[name] = error_text(e)
        seconds[name] = round(time.perf_counter() - t0, 3)
        say(f"{name}: {'done' if is_ok(out[name]) else out[name]} ({seconds[name]:.1f} s)")  # paths: the caller's summary

    glb: dict = {}
    if gltf is not None or html is not None:
        from animata.render.gltf import glb_bytes

        def make_glb() -> str:
            glb["bytes"] = glb_bytes(model, traj, skin=skin)
            if gltf is not None:
                gltf.parent.mkdir(parents=True, exist_ok=True)
                from animata.storage import atomic_write
                atomic_write(gltf, glb["bytes"])
                return str(gltf)
            return "in memory"

        attempt("gltf", make_glb)
        if gltf is None:
            out.pop("gltf")
    if html is not None:
        from animata.render.html import write_html

        def make_html() -> str:
            if "bytes" not in glb:
                raise RuntimeError(f"no glTF to embed ({out.get('gltf', 'not built')})")
            return write_html(model, traj, html, glb=glb["bytes"], patterns=viewer_patterns, skin=skin)["path"]

        attempt("html", make_html)
    if plots is not None:
        from animata.render.plots import write_plots

        t0 = time.perf_counter()
        res = write_plots(model, traj, plots, history_csv)
        for k, v in res.items():
            if v.startswith("error: FileNotFoundError: no history.csv"):
                v = "skipped: no history.csv"
            out[f"plots/{k}"] = v
        good = [v for v in res.values() if is_ok(v)]
        out["plots"] = str(plots) if good else "error: no plot could be drawn"
        seconds["plots"] = round(time.perf_counter() - t0, 3)
        say(f"plots: {len(good)}/{len(res)} figures ({seconds['plots']:.1f} s)")
    vopts = dict(video_options or {})
    if video is not None or vopts.get("frames_dir"):
        from animata.render.video import NoGLError, render_video

        gl.setup()
        t0 = time.perf_counter()
        try:
            r = render_video(model, video_trajs or traj, video, progress=progress, **vopts)
            if video is not None:
                out["video"] = r["path"]
                say("video: done")
            if r.get("frames_dir"):
                out["frames"] = r["frames_dir"]
                say(f"frames: {r['frames']} PNGs in {r['frames_dir']}")
        except NoGLError as e:
            key = "video" if video is not None else "frames"
            out[key] = f"skipped: no video: {e}"
            print(f"animata: {out[key]}", file=sys.stderr, flush=True)
        except Exception as e:  # noqa: BLE001
            key = "video" if video is not None else "frames"
            out[key] = error_text(e)
            say(f"{key}: {out[key]}")
        seconds["video"] = round(time.perf_counter() - t0, 3)
    out["seconds"] = seconds
    return out
