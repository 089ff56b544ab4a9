"""`animata blender DIR`: open a run's best.glb in a headless Blender, save best.blend, render a still."""
from __future__ import annotations

import json
from pathlib import Path


DESCRIPTION = ("Import DIR/best.glb into a headless Blender (blender on PATH or $BLENDER), set the frame rate "
               "and the frame range to the whole episode, add a camera that follows the creature and a sun, save "
               "DIR/best.blend, and render a still or a PNG sequence if asked.")


def add_parser(sub) -> None:
    p = sub.add_parser("blender", help="a run's animation as a Blender scene (best.blend), a still or PNG frames",
                       description=DESCRIPTION)
    p.add_argument("dir", metavar="DIR", type=Path, help="run directory holding best.glb (`animata render DIR`)")
    p.add_argument("--glb", type=Path, metavar="PATH", help="the glTF to import (default DIR/best.glb)")
    p.add_argument("--blend", type=Path, metavar="PATH", help="where to save the scene (default DIR/best.blend)")
    p.add_argument("--still", nargs="?", type=Path, const=True, metavar="PNG",
                   help="render one frame to PNG (default DIR/blender.png)")
    p.add_argument("--frame", type=int, metavar="N", help="the still's frame (default: the middle of the episode)")
    p.add_argument("--frames", type=Path, metavar="DIR2", help="render the whole episode as PNGs into DIR2")
    p.add_argument("--frame-step", type=int, default=2, metavar="K",
                   help="every K-th frame for --frames (default 2: 30 images per second of a 60 fps run)")
    p.add_argument("--size", default="640x480", metavar="WxH", help="image size (default 640x480)")
    p.add_argument("--engine", choices=["workbench", "eevee", "cycles"], default="workbench",
                   help="render engine (default workbench: fast; cycles: path-traced on the CPU, slow)")
    p.add_argument("--force", action="store_true", help="overwrite an existing .blend or still")
    p.add_argument("--json", action="store_true", help="print what was done as JSON")
    p.set_defaults(func=run)


def run(args) -> int:
    from animata.errors import UserError
    from animata.render.blender import find_blender, run_blender

    run_dir = Path(args.dir)
    glb = args.glb or run_dir / "best.glb"
    if not glb.is_file():
        raise UserError(f"no {glb}: write it first with `animata render {run_dir} --no-video`")
    from animata.cli.render import _check_writable
    from animata.render.blender import glb_summary, last_frame
    from animata.render.integrity import glb_complete
    if not glb_complete(glb):  # before any JSON parser sees it
        raise UserError(f"{glb} is not a whole glTF binary (.glb): write it with `animata render {run_dir} --no-video`")
    try:
        summary = glb_summary(glb)
    except UserError:
        raise
    except Exception as e:  # noqa: BLE001 - a glb that is whole yet not ours: one line
        raise UserError(f"{glb}: not an animata glTF ({type(e).__name__}: {' '.join(str(e).split())[:200]})") from None
    find_blender()  # one line on how to get it, before anything else
    try:
        w, h = (int(v) for v in args.size.lower().split("x"))
    except ValueError:
        raise UserError(f"--size must look like 640x480, got {args.size!r}") from None
    if not (16 <= w <= 7680 and 16 <= h <= 4320):
        raise UserError(f"--size must be between 16x16 and 7680x4320, got {w}x{h}")
    last = last_frame(summary)
    if args.frame is not None and not 0 <= args.frame <= last:
        raise UserError(f"--frame must be in 0-{last} (the episode's frames), got {args.frame}")
    blend = args.blend or run_dir / "best.blend"
    still = (run_dir / "blender.png" if args.still is True else args.still) if args.still else None
    existing = [str(p) for p in (blend, still) if p is not None and Path(p).exists()]
    if existing and not args.force:
        raise UserError(f"refusing to overwrite {', '.join(existing)} (use --force)")
    if args.frame_step < 1:
        raise UserError(f"--frame-step must be >= 1, got {args.frame_step}")
    for target in (blend, still):  # a read-only run: one line, before Blender starts
        if target is not None:
            _check_writable(Path(target).resolve().parent, Path(target).resolve())
    if args.frames is not None:
        _check_writable(Path(args.frames).resolve(), Path(args.frames).resolve())
    rep = run_blender(glb, blend=blend, still=still, still_frame=args.frame, frames_dir=args.frames,
                      frame_step=args.frame_step, size=(w, h), engine=args.engine)
    if args.json:
        print(json.dumps(rep, indent=2))
    else:
        print(f"Blender {rep['blender']}: {rep['objects']} objects, {rep['actions']} actions, "
              f"{rep['fps']:g} fps, frames {rep['frame_start']}-{rep['frame_end']}")
        for k in ("blend", "still", "frames_dir"):
            if k in rep:
                print(f"{k:>10}: {rep[k]}")
    return 0
