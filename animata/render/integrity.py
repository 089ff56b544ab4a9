"""Is a product on disk complete? Used by `animata render` to tell a finished product (kept,
or overwritten only with --force) from what an interrupted or failed write left (replaced).

Products are written atomically (animata.storage), so this matters for files left by older
versions or by other tools: a truncated glTF, a PNG without its IEND chunk, a viewer without its
closing tag, an MP4 whose boxes do not cover the file or that holds fewer frames than the replay.
Pure byte checks, no decoding library.
"""
from __future__ import annotations

import struct
from pathlib import Path

PNG_SIG = b"\x89PNG\r\n\x1a\n"
PNG_END = b"IEND\xaeB`\x82"


def png_complete(path: Path) -> bool:
    try:
        b = Path(path).read_bytes()
    except OSError:
        return False
    return b.startswith(PNG_SIG) and b.endswith(PNG_END)


def glb_complete(path: Path) -> bool:
    try:
        b = Path(path).read_bytes()
    except OSError:
        return False
    return len(b) >= 12 and b[:4] == b"glTF" and struct.unpack_from("<I", b, 8)[0] == len(b)


def html_complete(path: Path) -> bool:
    try:
        b = Path(path).read_bytes()
    except OSError:
        return False
    return b.lstrip().lower().startswith(b"<!doctype html") and b.rstrip().endswith(b"</html>")


def _boxes(b: bytes, start: int, end: int):
    """(type, payload start, box end) of the ISO-BMFF boxes in b[start:end]; None if they do not tile it."""
    out, i = [], start
    while i < end:
        if end - i < 8:
            return None
        size, kind = struct.unpack_from(">I4s", b, i)
        head = 8
        if size == 1:
            if end - i < 16:
                return None
            size = struct.unpack_from(">Q", b, i + 8)[0]
            head = 16
        elif size == 0:
            size = end - i
        if size < head or i + size > end:
            return None
        out.append((kind, i + head, i + size))
        i += size
    return out


def mp4_frames(path: Path) -> int | None:
    """Number of video samples (frames) of an MP4 whose top-level boxes tile the whole file and
    include ftyp, moov and mdat; None for anything else (truncated, empty, not an MP4)."""
    try:
        b = Path(path).read_bytes()
    except OSError:
        return None
    top = _boxes(b, 0, len(b))
    if not top or {k for k, _, _ in top} < {b"ftyp", b"moov", b"mdat"}:
        return None
    frames = 0
    stack = [(s, e) for k, s, e in top if k == b"moov"]
    while stack:
        s, e = stack.pop()
        for kind, ps, pe in _boxes(b, s, e) or []:
            if kind in (b"trak", b"mdia", b"minf", b"stbl"):
                stack.append((ps, pe))
            elif kind == b"stsz" and pe - ps >= 12:
                frames = max(frames, struct.unpack_from(">I", b, ps + 8)[0])
    return frames


def complete(kind: str, path: Path, *, video_frames: int | None = None, plot_names=()) -> bool:
    """Whether the product `kind` (video, html, gltf, plots) at `path` is there and complete."""
    path = Path(path)
    if kind == "video":
        n = mp4_frames(path) if path.is_file() else None
        return n is not None and n > 0 and (video_frames is None or n == video_frames)
    if kind == "gltf":
        return path.is_file() and glb_complete(path)
    if kind == "html":
        return path.is_file() and html_complete(path)
    if kind == "plots":
        return path.is_dir() and all(png_complete(path / f"{n}.png") for n in plot_names)
    raise ValueError(kind)


def present(kind: str, path: Path) -> bool:
    """Whether anything of the product is there (complete or not)."""
    path = Path(path)
    if kind == "plots":
        return path.is_dir() and any(path.glob("*.png"))
    return path.exists()
