"""Safe files: atomic writes (temp file, fsync, rename), checksummed checkpoints, no pickle.

A checkpoint is two files: checkpoint.npz (arrays) and checkpoint.json (scalars, the sha256 of
the npz bytes, and the format tag). The json is renamed into place last, so a crash leaves
either the previous complete checkpoint or the new one.
"""
from __future__ import annotations

import hashlib
import io
import json
import os
import tempfile
from pathlib import Path

import numpy as np

from animata.errors import UserError

FORMAT = "animata-checkpoint-1"


def atomic_write(path: Path, data: bytes) -> None:
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    dfd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dfd)
    finally:
        os.close(dfd)


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write(path, text.encode())


def _jsonable(v):
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, float) and not np.isfinite(v):
        return repr(v)  # "inf" / "-inf" / "nan": json has no infinities
    return v


def _unjson(v):
    if v in ("inf", "-inf", "nan"):
        return float(v)
    return v


def save_checkpoint(run_dir: Path, state: dict, meta: dict) -> None:
    arrays = {k: v for k, v in state.items() if isinstance(v, np.ndarray)}
    scalars = {k: _jsonable(v) for k, v in state.items() if not isinstance(v, np.ndarray)}
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    blob = buf.getvalue()
    doc = {"format": FORMAT, "sha256": hashlib.sha256(blob).hexdigest(), "state": scalars,
           "meta": {k: _jsonable(v) for k, v in meta.items()}}
    atomic_write(run_dir / "checkpoint.npz", blob)
    atomic_write_text(run_dir / "checkpoint.json", json.dumps(doc, indent=1))


def load_checkpoint(run_dir: Path) -> tuple[dict, dict]:
    """(state, meta), or UserError if missing, foreign, tampered or truncated."""
    jp, npz = run_dir / "checkpoint.json", run_dir / "checkpoint.npz"
    if not jp.is_file() or not npz.is_file():
        raise UserError(f"{run_dir}: no checkpoint to resume (checkpoint.json/.npz missing)")
    try:
        doc = json.loads(jp.read_text())
    except (ValueError, UnicodeDecodeError):
        raise UserError(f"{jp}: checkpoint is not valid JSON; refusing to resume") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise UserError(f"{jp}: not an animata checkpoint (format {doc.get('format') if isinstance(doc, dict) else None!r})")
    blob = npz.read_bytes()
    if hashlib.sha256(blob).hexdigest() != doc.get("sha256"):
        raise UserError(f"{npz}: checksum mismatch (corrupt or modified checkpoint); refusing to resume")
    try:
        with np.load(io.BytesIO(blob), allow_pickle=False) as z:
            state = {k: z[k] for k in z.files}
    except Exception as e:  # a checksummed file that still fails to parse
        raise UserError(f"{npz}: unreadable checkpoint ({e})") from None
    state.update({k: _unjson(v) for k, v in doc.get("state", {}).items()})
    meta = {k: _unjson(v) for k, v in doc.get("meta", {}).items()}
    return state, meta
