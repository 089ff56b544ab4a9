"""`animata render DIR`: replay a run's best genome and turn it into video, viewer, glTF and plots."""
from __future__ import annotations

import math
from pathlib import Path

DEFAULT_RESOLUTION = "1280x720"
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
    sk = p.add_mutually_exclusive_group()
    sk.add_argument("--skin", dest="skin", action="store_const", const=True, default=True,
                    help="the glTF and the viewer also hold each creature's continuous skinned body (a joint per "
                         "body, weights blended across each joint) beside the rigid geom nodes (the default)")
    sk.add_argument("--no-skin", dest="skin", action="store_const", const=False,
                    help="rigid geom nodes only (a smaller glTF)")
    v = p.add_argument_group("video (and PNG sequence) options")
    v.add_argument("--resolution", metavar="WxH", default=None,
                   help="frame size in pixels, even numbers (default 1280x720, or $ANIMATA_RESOLUTION; "
                        "1920x1080 for full HD)")
    v.add_argument("--fps", metavar="F", help="frames per second (default 30, or the control rate if lower)")
    v.add_argument("--camera", metavar="KIND", default="follow",
                   help="follow (default: beside the creature, turning with nothing), fixed (one shot of the "
                        "whole path), top (straight down, following), orbit (following, circling 30 deg/s)")
    v.add_argument("--steps", metavar="N", help="replay N control steps (default: the training episode's); "
                                                "longer than training shows what the behaviour does next")
    v.add_argument("--duration", metavar="S", help="replay S seconds (instead of --steps)")
    v.add_argument("--patterns", metavar="all|K,K,...",
                   help="the video shows these start patterns one after the other, each opening with its "
                        "title (default: --pattern only), and the viewer offers them (default: every pattern); "
                        "glTF and plots show --pattern")
    v.add_argument("--samples", metavar="N", default="4",
                   help="multisample anti-aliasing samples per pixel (default 4, 0 off)")
    sh = v.add_mutually_exclusive_group()
    sh.add_argument("--shadows", dest="shadows", action="store_const", const=True, default=None,
                    help="every light casts shadows (slower: about 3x on a software renderer)")
    sh.add_argument("--no-shadows", dest="shadows", action="store_const", const=False,
                    help="no light casts shadows (default: the world's lights as written)")
    v.add_argument("--frames", type=Path, metavar="DIR",
                   help="also write every video frame as DIR/frame_00000.png ... (with --no-video: only them)")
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
    from animata.replay import load_run
    cfg, _ = load_run(run_dir)  # not a run: refused before anything else
    vopts, steps, patterns = video_options(args, cfg)
    # absolute paths: render_products reads relative ones as relative to the run directory
    paths = {k: (Path(getattr(args, k)).resolve() if getattr(args, k) is not None else run_dir.resolve() / v)
             for k, v in DEFAULTS.items()}
    if args.no_video:
        paths["video"] = None
    wanted = {k: p for k, p in paths.items() if p is not None}
    for k, p in wanted.items():
        _check_writable(p if k == "plots" else p.parent, p)
    frames_dir = Path(args.frames).resolve() if getattr(args, "frames", None) is not None else None
    if frames_dir is not None:
        _check_writable(frames_dir, frames_dir)
        if frames_dir.is_dir() and any(frames_dir.iterdir()) and not args.force:
            raise UserError(f"refusing to overwrite {frames_dir} (use --force)")
        vopts["frames_dir"] = frames_dir
    from animata.render import integrity
    from animata.render.video import video_frames
    history = run_dir / "history.csv"
    plot_names = ["joint_angles", "cpg", "trajectory", "footfall"] + (["fitness"] if history.is_file() else [])
    n_pat = len(patterns) if patterns else 1
    frames = n_pat * video_frames((steps or cfg.episode.steps) + 1, cfg.episode.control_hz, vopts.get("fps"))
    if patterns or steps is not None or vopts.get("fps") is not None:
        # a video made with other options has another frame count: any complete MP4 counts as
        # complete (kept, or replaced only with --force), never silently overwritten
        frames = None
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

    from animata.progress import mode
    live = mode(not args.quiet) == "bar"  # a video bar and a line per product, on a terminal only
    lock = rundir_lock.acquire(run_dir)
    try:
        model, traj = replay_run(run_dir, args.pattern, steps)
        replays = {args.pattern: (model, traj)}

        def replay(k):
            if k not in replays:
                replays[k] = replay_run(run_dir, k, steps)
            return replays[k]
        trajs = viewer = None
        if patterns and paths["video"] is not None or patterns and frames_dir is not None:
            trajs = [replay(k)[1] for k in patterns]
        if paths["html"] is not None:  # the viewer switches between patterns: each one replayed
            from animata.run import scenario_for
            offered = patterns or list(range(len(scenario_for(cfg, run_dir).patterns)))
            viewer = [replay(k) for k in sorted(set(offered) | {args.pattern})]
        if traj.meta.get("unstable"):
            import sys
            print(f"animata: warning: the replay of {run_dir} is unstable (MuJoCo warned, or the genome is not "
                  "finite): the products show a diverged, reset simulation", file=sys.stderr, flush=True)
        res = render_products(model, traj, run_dir, video=paths["video"], html=paths["html"], gltf=paths["gltf"],
                              plots=paths["plots"], history_csv=history if history.is_file() else None,
                              progress=live, video_options=vopts, video_trajs=trajs,
                              skin=bool(getattr(args, "skin", True)), viewer_patterns=viewer)
    finally:
        rundir_lock.release(lock)
    failed = [k for k, v in res.items() if isinstance(v, str) and v.startswith("error:")]
    if getattr(args, "summary", True):
        from animata.summary import summarize
        print(summarize(run_dir, res, progress=not args.quiet), flush=True)
    else:  # the caller prints the summary; failures are said here
        for k in failed:
            print(f"{k:>6}: {res[k]}")
    return 1 if failed else 0


def _parse_number(name: str, text, kind=float):
    from animata.errors import UserError
    try:
        v = kind(text)
    except (TypeError, ValueError):
        raise UserError(f"{name} must be {'an integer' if kind is int else 'a number'}, got {text!r}") from None
    if kind is float and not math.isfinite(v):
        raise UserError(f"{name} must be a finite number, got {text!r}")
    return v


def video_options(args, cfg) -> tuple[dict, int | None, list[int] | None]:
    """(render_video options, replay steps or None, patterns of the stitched video or None) from the
    command line; UserError (one line) for anything out of range, before anything is written."""
    import re

    from animata.config import MAX_COUNT
    from animata.errors import UserError
    from animata.render.video import CAMERAS
    import os
    res = getattr(args, "resolution", None) or os.environ.get("ANIMATA_RESOLUTION") or DEFAULT_RESOLUTION
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", str(res))
    if not m:
        raise UserError(f"--resolution must be WIDTHxHEIGHT in pixels (e.g. 1280x720), got {res!r}")
    w, h = int(m.group(1)), int(m.group(2))
    if not (16 <= w <= 7680 and 16 <= h <= 4320):
        raise UserError(f"--resolution must be between 16x16 and 7680x4320, got {w}x{h}")
    if w % 2 or h % 2:
        raise UserError(f"--resolution must be even in both directions (H.264 yuv420p), got {w}x{h}")
    fps = getattr(args, "fps", None)
    if fps is not None:
        fps = _parse_number("--fps", fps)
        if not 0 < fps <= 240:
            raise UserError(f"--fps must be in (0, 240], got {fps:g}")
    camera = getattr(args, "camera", "follow") or "follow"
    if camera not in CAMERAS:
        raise UserError(f"--camera must be one of {', '.join(CAMERAS)}, got {camera!r}")
    samples = _parse_number("--samples", getattr(args, "samples", "4"), int)
    if not 0 <= samples <= 16:
        raise UserError(f"--samples must be in [0, 16], got {samples}")
    steps = None
    if getattr(args, "steps", None) is not None and getattr(args, "duration", None) is not None:
        raise UserError("give --steps or --duration, not both")
    if getattr(args, "steps", None) is not None:
        steps = _parse_number("--steps", args.steps, int)
    elif getattr(args, "duration", None) is not None:
        dur = _parse_number("--duration", args.duration)
        if dur <= 0:
            raise UserError(f"--duration must be > 0 seconds, got {dur:g}")
        steps = int(round(dur * cfg.episode.control_hz))
        if steps < 10:
            raise UserError(f"--duration {dur:g} s is under 10 control steps at {cfg.episode.control_hz:g} Hz")
    if steps is not None and not 10 <= steps <= MAX_COUNT:
        raise UserError(f"--steps must be in [10, {MAX_COUNT}], got {steps}")
    patterns = None
    spec = getattr(args, "patterns", None)
    if spec is not None:
        from animata.run import scenario_for
        n = len(scenario_for(cfg, Path(args.dir)).patterns)  # the run's own scenario (a copied file too)
        if str(spec).strip().lower() == "all":
            patterns = list(range(n))
        else:
            try:
                patterns = [int(x) for x in str(spec).split(",")]
            except ValueError:
                raise UserError(f"--patterns must be 'all' or pattern numbers like 0,2, got {spec!r}") from None
            bad = [k for k in patterns if not 0 <= k < n]
            if bad or not patterns:
                raise UserError(f"--patterns: scenario {cfg.run.scenario} has patterns 0..{n - 1}, got {spec!r}")
    return ({"width": w, "height": h, "fps": fps, "camera": camera, "samples": samples,
             "shadows": getattr(args, "shadows", None)}, steps, patterns)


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


def render_run(run_dir: Path, pattern: int = 0, force: bool = False, progress: bool = True,
               summary: bool = True) -> int:
    """What `animata evolve` calls at the end: the default products of `animata render DIR`."""
    import argparse
    args = argparse.Namespace(dir=Path(run_dir), pattern=pattern, video=None, html=None, gltf=None, plots=None,
                              no_video=False, force=force, quiet=not progress, resolution=None, fps=None,
                              camera="follow", steps=None, duration=None, patterns=None, samples="4",
                              shadows=None, frames=None, skin=True,
                              summary=summary)
    return run(args)
