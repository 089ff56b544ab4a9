"""`animata render DIR`: replay a run's best genome and turn it into video, viewer, glTF and plots."""
from __future__ import annotations

from pathlib import Path

DEFAULTS = {"video": "best.mp4", "html": "viewer.html", "gltf": "best.glb", "plots": "plots"}


def add_parser(sub) -> None:
    p = sub.add_parser("render", help="render a run: MP4 video, HTML viewer, glTF (.glb), plots",
                       description="Replay the best genome of the run in DIR and write its animations. "
                                   "Defaults go into DIR: best.mp4, viewer.html, best.glb, plots/*.png.")
    p.add_argument("dir", metavar="DIR", type=Path, help="run directory (from `animata evolve`)")
    p.add_argument("--pattern", type=int, default=0, metavar="K", help="light pattern to replay (default 0)")
    p.add_argument("--video", type=Path, metavar="PATH", help=f"MP4 path (default DIR/{DEFAULTS['video']})")
    p.add_argument("--html", type=Path, metavar="PATH", help=f"viewer path (default DIR/{DEFAULTS['html']})")
    p.add_argument("--gltf", type=Path, metavar="PATH", help=f"glTF binary path (default DIR/{DEFAULTS['gltf']})")
    p.add_argument("--plots", type=Path, metavar="DIR", help=f"plots folder (default DIR/{DEFAULTS['plots']})")
    p.add_argument("--no-video", action="store_true", help="skip the video (the slowest product)")
    p.add_argument("--force", action="store_true", help="overwrite existing output files")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.set_defaults(func=run)


def run(args) -> int:
    from animata.render import gl

    gl.setup()  # before anything below imports mujoco
    from animata.errors import UserError

    run_dir = Path(args.dir)
    if not run_dir.is_dir():
        raise UserError(f"{run_dir} is not a run directory")
    from animata.replay import load_run
    cfg, _ = load_run(run_dir)  # not a run: refused before anything else
    # absolute paths: render_products reads relative ones as relative to the run directory
    paths = {k: (Path(getattr(args, k)).resolve() if getattr(args, k) is not None else run_dir.resolve() / v)
             for k, v in DEFAULTS.items()}
    if args.no_video:
        paths["video"] = None
    wanted = {k: p for k, p in paths.items() if p is not None}
    for k, p in wanted.items():
        _check_writable(p if k == "plots" else p.parent, p)
    from animata.render import integrity
    from animata.render.video import expected_frames
    history = run_dir / "history.csv"
    plot_names = ["joint_angles", "cpg", "trajectory", "footfall"] + (["fitness"] if history.is_file() else [])
    frames = expected_frames(cfg.episode.steps + 1, cfg.episode.control_hz)
    done = {k for k, p in wanted.items()
            if integrity.complete(k, p, video_frames=frames, plot_names=plot_names)}
    if not args.force and done:
        if done == set(wanted):
            raise UserError(f"refusing to overwrite {', '.join(str(wanted[k]) for k in wanted)} (use --force)")
        # an interrupted render: what is complete is kept, the rest (missing or incomplete) is made
        for k in done:
            print(f"{k:>6}: kept {wanted[k]} (complete; --force to redo it)")
            paths[k] = None
    from animata import rundir_lock
    from animata.render.products import render_products
    from animata.replay import replay_run

    lock = rundir_lock.acquire(run_dir)
    try:
        model, traj = replay_run(run_dir, args.pattern)
        if traj.meta.get("unstable"):
            import sys
            print(f"animata: warning: the replay of {run_dir} is unstable (MuJoCo warned, or the genome is not "
                  "finite): the products show a diverged, reset simulation", file=sys.stderr, flush=True)
        res = render_products(model, traj, run_dir, video=paths["video"], html=paths["html"], gltf=paths["gltf"],
                              plots=paths["plots"], history_csv=history if history.is_file() else None,
                              progress=not args.quiet)
    finally:
        rundir_lock.release(lock)
    failed = [k for k, v in res.items() if isinstance(v, str) and v.startswith("error:")]
    for k, v in res.items():
        if isinstance(v, str) and not k.startswith("plots/"):
            print(f"{k:>6}: {v}")
    return 1 if failed else 0


def _check_writable(folder: Path, target: Path) -> None:
    """A product's folder must exist or be creatable, and take a new file (UserError, one line)."""
    from animata.errors import UserError
    from animata.run import _nearest_existing, _probe_writable
    if target.exists() and target.is_dir() != (target == folder):
        raise UserError(f"cannot write {target}: it exists and is {'a directory' if target.is_dir() else 'a file'}")
    near = _nearest_existing(folder)
    if not near.is_dir():
        raise UserError(f"cannot write {target}: {near} is not a directory")
    try:
        _probe_writable(near)
    except OSError as e:
        raise UserError(f"cannot write {target}: {near} is not writable ({e.strerror})") from None


def render_run(run_dir: Path, pattern: int = 0, force: bool = False, progress: bool = True) -> int:
    """What `animata evolve` calls at the end: the default products of `animata render DIR`."""
    import argparse
    args = argparse.Namespace(dir=Path(run_dir), pattern=pattern, video=None, html=None, gltf=None, plots=None,
                              no_video=False, force=force, quiet=not progress)
    return run(args)
