"""A run directory rendered: its best genome replayed (the simulation the fitness saw) and turned
into the requested products, under the run's lock; complete products are kept unless forced."""
from __future__ import annotations

import sys
from pathlib import Path

from animata.errors import UserError
from animata.render import integrity
from animata.render.products import render_products
from animata.render.video import video_frames
from animata.run import lock as rundir_lock
from animata.run.replay import replay_run
from animata.run.rundir import HISTORY, PRODUCTS, RunDir

PLOT_NAMES = ["joint_angles", "cpg", "trajectory", "footfall"]


def default_products(run_dir: Path) -> dict[str, Path]:
    """The products `animata render DIR` writes by default, as absolute paths in the run directory."""
    return {k: Path(run_dir).resolve() / v for k, v in PRODUCTS.items()}


def _remove_stale_temps(run_dir: Path, wanted: dict, frames_dir) -> None:
    """What a killed render left (a .best.mp4.PID.XXXX.tmp.mp4): in the run directory, whose lock we
    hold, every stale one; beside products written elsewhere, those of their names whose writer is dead."""
    from animata.storage import remove_stale_temps
    run_dir = Path(run_dir).resolve()
    remove_stale_temps(run_dir, owned=True)
    for k, p in wanted.items():
        p = Path(p).resolve()
        if k == "plots":
            remove_stale_temps(p, {f"{n}.png" for n in PLOT_NAMES + ["fitness"]}, owned=p.parent == run_dir)
        if p.parent != run_dir:
            remove_stale_temps(p.parent, {p.name})
    if frames_dir is not None:
        remove_stale_temps(Path(frames_dir).parent, {Path(frames_dir).name})


def render_run(run_dir: Path, products: dict[str, Path | None], pattern: int = 0, *, steps: int | None = None,
               patterns: list[int] | None = None, video_options: dict | None = None, force: bool = False,
               progress: bool = True, skin: bool = True, log=print,
               warn=lambda s: print(s, file=sys.stderr, flush=True)) -> dict:
    """Write the products whose path is not None ({"video", "html", "gltf", "plots"} -> path).

    steps: replay length (default the run's episode); patterns: the video shows these start
    patterns one after the other; video_options: animata.render.video.render_video's (a
    "frames_dir" there writes the PNG sequence too); the viewer offers `patterns` (default: every
    start pattern of the run) and `pattern`, each replayed; skin: the glTF and the viewer carry each
    creature's continuous skinned body beside the rigid nodes. Without force a product already complete is
    kept (said with `log`) and, when all are, UserError. Returns render_products' result."""
    run = RunDir(run_dir)
    cfg, _ = run.load()
    paths = dict(products)
    vopts = dict(video_options or {})
    frames_dir = vopts.get("frames_dir")
    history = run / HISTORY
    plot_names = PLOT_NAMES + (["fitness"] if history.is_file() else [])
    n_pat = len(patterns) if patterns else 1
    frames = n_pat * video_frames((steps or cfg.episode.steps) + 1, cfg.episode.control_hz, vopts.get("fps"))
    if patterns or steps is not None or vopts.get("fps") is not None:
        # a video made with other options has another frame count: any complete MP4 counts as
        # complete (kept, or replaced only with --force), never silently overwritten
        frames = None
    wanted = {k: p for k, p in paths.items() if p is not None}
    done = {k for k, p in wanted.items()
            if integrity.complete(k, p, video_frames=frames, plot_names=plot_names)}
    video = wanted.get("video")
    if not force and frames is not None and video is not None and "video" not in done and integrity.complete("video", video):
        # a whole video of another length was made with other options (--duration, --fps): not what an
        # interrupted render leaves. Redoing it alone would leave products that disagree.
        raise UserError(f"refusing to overwrite {video}: it is a complete video of {integrity.mp4_frames(video)} frames "
                        f"made with other options (this render makes {frames}); the products are kept or redone as a "
                        "set: use --force to redo them all")
    if not force and done:
        if done == set(wanted):
            raise UserError(f"refusing to overwrite {', '.join(str(wanted[k]) for k in wanted)} (use --force)")
        # an interrupted render: what is complete is kept, the rest (missing or incomplete) is made
        for k in done:
            log(f"{k:>6}: kept {wanted[k]} (complete; --force to redo it)")
            paths[k] = None
    lock = rundir_lock.acquire(run.path)
    try:
        _remove_stale_temps(run.path, wanted, frames_dir)
        model, traj = replay_run(run.path, pattern, steps)
        replays = {pattern: (model, traj)}

        def replay(k):
            if k not in replays:
                replays[k] = replay_run(run.path, k, steps)
            return replays[k]
        trajs = viewer = None
        if patterns and (paths.get("video") is not None or frames_dir is not None):
            trajs = [replay(k)[1] for k in patterns]
        if paths.get("html") is not None:  # the viewer switches between patterns: each one replayed
            offered = patterns or list(range(len(run.scenario(cfg).patterns)))
            viewer = [replay(k) for k in sorted(set(offered) | {pattern})]
        if traj.meta.get("unstable"):
            warn(f"animata: warning: the replay of {run.path} is unstable (MuJoCo warned, or the genome is not "
                 "finite): the products show a diverged, reset simulation")
        return render_products(model, traj, run.path, video=paths.get("video"), html=paths.get("html"),
                               gltf=paths.get("gltf"), plots=paths.get("plots"),
                               history_csv=history if history.is_file() else None, progress=progress,
                               video_options=vopts, video_trajs=trajs, skin=skin, viewer_patterns=viewer)
    finally:
        rundir_lock.release(lock)
