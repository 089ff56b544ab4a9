"""`animata render DIR`: replay a run's best genome and turn it into video, viewer, glTF and plots."""
from __future__ import annotations

import math
from pathlib import Path

from animata.render.run_products import default_products, render_run
from animata.run.rundir import PRODUCTS as DEFAULTS

DEFAULT_RESOLUTION = "1280x720"
# the video options of the command line, as video_options() takes them
VIDEO_ARGS = ("resolution", "fps", "camera", "samples", "steps", "duration", "patterns", "shadows")


def add_parser(sub) -> None:
    p = sub.add_parser("render", help="render a run: MP4 video, HTML viewer, glTF (.glb), plots",
                       description="Replay the best genome of the run in DIR and write its animations. "
                                   "Defaults go into DIR: best.mp4, viewer.html, best.glb, plots/*.png.")
    p.add_argument("dir", metavar="DIR", type=Path, help="run directory (from `animata evolve`), or zoo:NAME")
    p.add_argument("--out", type=Path, metavar="DIR2", help="write every product into DIR2 instead of DIR (needed for "
                   "zoo:NAME: the entry is copied there as a run folder, and with Blender installed its best.blend "
                   "is made too)")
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
    from animata.run.rundir import RunDir

    run_dir = Path(args.dir)
    if not run_dir.is_dir():
        raise UserError(f"{run_dir} is not a run directory")
    cfg, _ = RunDir(run_dir).load()  # not a run: refused before anything else
    entry = getattr(args, "zoo_entry", None)
    if entry is not None:
        if args.out is None:
            raise UserError(f"zoo:{entry} ships inside animata: give --out DIR for its products")
        from animata import zoo
        _check_writable(Path(args.out).resolve(), Path(args.out).resolve())
        run_dir = zoo.materialize(entry, Path(args.out))
    elif args.out is not None:
        out = Path(args.out).resolve()
        _check_writable(out, out)
        out.mkdir(parents=True, exist_ok=True)
        for k, name in DEFAULTS.items():
            if getattr(args, k) is None:
                setattr(args, k, out / name)
    vopts, steps, patterns = video_options(cfg, run_dir, **{k: getattr(args, k) for k in VIDEO_ARGS})
    # absolute paths: render_products reads relative ones as relative to the run directory
    paths = {k: (Path(getattr(args, k)).resolve() if getattr(args, k) is not None else p)
             for k, p in default_products(run_dir).items()}
    if args.no_video:
        paths["video"] = None
    _check_products(paths)
    frames_dir = Path(args.frames).resolve() if getattr(args, "frames", None) is not None else None
    if frames_dir is not None:
        _check_writable(frames_dir, frames_dir)
        if frames_dir.is_dir() and any(frames_dir.iterdir()) and not args.force:
            raise UserError(f"refusing to overwrite {frames_dir} (use --force)")
        vopts["frames_dir"] = frames_dir
    rc = _render(run_dir, paths, args.pattern, steps, patterns, vopts, args.force, not args.quiet,
                 bool(getattr(args, "skin", True)), summary=True)
    if entry is not None and rc == 0 and paths.get("gltf") is not None:
        _blend(Path(paths["gltf"]), run_dir / "best.blend", args.force)
    return rc


def _blend(glb: Path, blend: Path, force: bool) -> None:
    """The Blender scene beside a zoo entry's products, where Blender is installed."""
    from animata.errors import UserError
    from animata.render.blender import find_blender, run_blender
    try:
        find_blender()
    except UserError as e:
        print(f" blender: skipped ({e})")
        return
    if blend.exists() and not force:
        print(f" blender: kept {blend} (use --force to redo it)")
        return
    rep = run_blender(glb, blend=blend)
    print(f" blender: {rep.get('blend', blend)}")


def render_defaults(run_dir: Path, force: bool = False, progress: bool = True) -> int:
    """What `animata evolve` does at its end: the default products of `animata render DIR`,
    its closing summary left to the caller."""
    from animata.render import gl
    from animata.run.rundir import RunDir

    gl.setup()
    cfg, _ = RunDir(run_dir).load()
    vopts, _, _ = video_options(cfg)
    paths = default_products(run_dir)
    _check_products(paths)
    return _render(Path(run_dir), paths, 0, None, None, vopts, force, progress, True,
                   summary=False)


def _render(run_dir: Path, paths: dict, pattern: int, steps, patterns, vopts: dict, force: bool, progress: bool,
            skin: bool, summary: bool) -> int:
    """Render, then print the summary (or the failures)."""
    from animata.progress import mode
    live = mode(progress) == "bar"  # a video bar and a line per product, on a terminal only
    res = render_run(run_dir, paths, pattern, steps=steps, patterns=patterns, video_options=vopts, force=force,
                     progress=live, skin=skin)
    failed = [k for k, v in res.items() if isinstance(v, str) and v.startswith("error:")]
    if summary:
        from animata.cli.summary import summarize
        print(summarize(run_dir, res, progress=progress), flush=True)
    else:  # the caller prints the summary; failures are said here
        for k in failed:
            print(f"{k:>6}: {res[k]}")
    return 1 if failed else 0


def _check_products(paths: dict) -> None:
    for k, p in paths.items():
        if p is not None:
            _check_writable(p if k == "plots" else p.parent, p)


def _parse_number(name: str, text, kind=float):
    from animata.errors import UserError
    try:
        v = kind(text)
    except (TypeError, ValueError):
        raise UserError(f"{name} must be {'an integer' if kind is int else 'a number'}, got {text!r}") from None
    if kind is float and not math.isfinite(v):
        raise UserError(f"{name} must be a finite number, got {text!r}")
    return v


def video_options(cfg, run_dir: Path | None = None, *, resolution=None, fps=None, camera="follow", samples="4",
                  steps=None, duration=None, patterns=None, shadows=None) -> tuple[dict, int | None, list[int] | None]:
    """(render_video options, replay steps or None, patterns of the stitched video or None) from the
    command line's values (text as typed; the defaults when not given); UserError (one line) for
    anything out of range, before anything is written."""
    import re

    from animata.config import MAX_COUNT
    from animata.errors import UserError
    from animata.render.video import CAMERAS
    import os
    res = resolution or os.environ.get("ANIMATA_RESOLUTION") or DEFAULT_RESOLUTION
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", str(res))
    if not m:
        raise UserError(f"--resolution must be WIDTHxHEIGHT in pixels (e.g. 1280x720), got {res!r}")
    w, h = int(m.group(1)), int(m.group(2))
    if not (16 <= w <= 7680 and 16 <= h <= 4320):
        raise UserError(f"--resolution must be between 16x16 and 7680x4320, got {w}x{h}")
    if w % 2 or h % 2:
        raise UserError(f"--resolution must be even in both directions (H.264 yuv420p), got {w}x{h}")
    if fps is not None:
        fps = _parse_number("--fps", fps)
        if not 0 < fps <= 240:
            raise UserError(f"--fps must be in (0, 240], got {fps:g}")
    camera = camera or "follow"
    if camera not in CAMERAS:
        raise UserError(f"--camera must be one of {', '.join(CAMERAS)}, got {camera!r}")
    samples = _parse_number("--samples", samples, int)
    if not 0 <= samples <= 16:
        raise UserError(f"--samples must be in [0, 16], got {samples}")
    if steps is not None and duration is not None:
        raise UserError("give --steps or --duration, not both")
    if steps is not None:
        steps = _parse_number("--steps", steps, int)
    elif duration is not None:
        dur = _parse_number("--duration", duration)
        if dur <= 0:
            raise UserError(f"--duration must be > 0 seconds, got {dur:g}")
        steps = int(round(dur * cfg.episode.control_hz))
        if steps < 10:
            raise UserError(f"--duration {dur:g} s is under 10 control steps at {cfg.episode.control_hz:g} Hz")
    if steps is not None and not 10 <= steps <= MAX_COUNT:
        raise UserError(f"--steps must be in [10, {MAX_COUNT}], got {steps}")
    spec, patterns = patterns, None
    if spec is not None:
        from animata.run.rundir import RunDir
        n = len(RunDir(run_dir).scenario(cfg).patterns)  # the run's own scenario (a copied file too)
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
             "shadows": shadows}, steps, patterns)


def _check_writable(folder: Path, target: Path) -> None:
    """A product's folder must exist or be creatable, and take a new file (UserError, one line)."""
    from animata.errors import UserError
    from animata.storage import nearest_existing, unwritable
    if target.exists() and target.is_dir() != (target == folder):
        raise UserError(f"cannot write {target}: it exists and is {'a directory' if target.is_dir() else 'a file'}")
    near = nearest_existing(folder)
    if not near.is_dir():
        raise UserError(f"cannot write {target}: {near} is not a directory")
    if (why := unwritable(near)) is not None:
        raise UserError(f"cannot write {target}: {near} is not writable ({why})")
