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
    p.add_argument("--quiet", "--no-progress", dest="quiet", action="store_true", help="no progress output")
    p.set_defaults(func=run)


def run(args) -> int:
    from animata.render import gl

    gl.setup()  # before anything below imports mujoco
    from animata.errors import UserError

    run_dir = Path(args.dir)
    if not run_dir.is_dir():
        raise UserError(f"{run_dir} is not a run directory")
    # absolute paths: render_products reads relative ones as relative to the run directory
    paths = {k: (Path(getattr(args, k)).resolve() if getattr(args, k) is not None else run_dir.resolve() / v)
             for k, v in DEFAULTS.items()}
    if args.no_video:
        paths["video"] = None
    existing = [str(p) for k, p in paths.items() if p is not None and
                (p.is_file() if k != "plots" else p.is_dir() and any(p.glob("*.png")))]
    if existing and not args.force:
        raise UserError(f"refusing to overwrite {', '.join(existing)} (use --force)")
    from animata.render.products import render_products
    from animata.replay import replay_run

    from animata.progress import mode
    live = mode(not args.quiet) == "bar"  # a video bar and a line per product, on a terminal only
    model, traj = replay_run(run_dir, args.pattern)
    history = run_dir / "history.csv"
    res = render_products(model, traj, run_dir, video=paths["video"], html=paths["html"], gltf=paths["gltf"],
                          plots=paths["plots"], history_csv=history if history.is_file() else None,
                          progress=live)
    failed = [k for k, v in res.items() if isinstance(v, str) and v.startswith("error:")]
    if getattr(args, "summary", True):
        from animata.summary import summarize
        print(summarize(run_dir, res, progress=not args.quiet), flush=True)
    else:  # the caller prints the summary; failures are said here
        for k in failed:
            print(f"{k:>6}: {res[k]}")
    return 1 if failed else 0


def render_run(run_dir: Path, pattern: int = 0, force: bool = False, progress: bool = True,
               summary: bool = True) -> int:
    """What `animata evolve` calls at the end: the default products of `animata render DIR`."""
    import argparse
    args = argparse.Namespace(dir=Path(run_dir), pattern=pattern, video=None, html=None, gltf=None, plots=None,
                              no_video=False, force=force, quiet=not progress, summary=summary)
    return run(args)
