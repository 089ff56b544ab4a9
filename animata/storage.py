"""Safe files: atomic writes (temp file, fsync, rename), checksummed checkpoints, no pickle.

A checkpoint is two files: checkpoint.npz (arrays) and checkpoint.json (scalars, the sha256 of
the npz bytes, the format tag, and doc_sha256 over its own content). Saving is crash-safe at every instant:
  1. the new arrays go to checkpoint.next.npz (temp file, fsync, rename);
  2. checkpoint.json is replaced (temp file, fsync, rename): this is the commit point;
  3. checkpoint.next.npz is renamed over checkpoint.npz.
A crash before 2 leaves the old json + old npz; between 2 and 3 the new json + checkpoint.next.npz,
which load_checkpoint finds by its checksum. Nothing is ever half-loaded: a checkpoint whose
npz matches no checksum, or whose json is not ours, is refused with one line (UserError).
"""
from __future__ import annotations

import contextlib
import hashlib
import io
import json
import os
import re
import stat
import tempfile
from pathlib import Path

import numpy as np

from animata.errors import UserError

FORMAT = "animata-checkpoint-1"
CHECKPOINT_JSON = "checkpoint.json"  # the commit point
CHECKPOINT_NPZ = "checkpoint.npz"
NEXT_NPZ = "checkpoint.next.npz"


def _umask() -> int:
    old = os.umask(0)
    os.umask(old)
    return old


_MODE = 0o666 & ~_umask()  # what open() would give: mkstemp's 0600 would hide runs from other users


def _fsync_dir(d: Path) -> None:
    dfd = os.open(d, os.O_RDONLY)
    try:
        os.fsync(dfd)
    finally:
        os.close(dfd)


def _tmp_prefix(path: Path) -> str:
    # the writer's pid in the name: a temporary file whose writer is dead is stale (remove_stale_temps)
    return f".{path.name}.{os.getpid()}."


# .NAME.PID.XXXXXXXX.tmp[.suffix] (ours) and .NAME.XXXXXXXX.tmp[.suffix] (older versions'); .old: atomic_dir's
_TMP_RE = re.compile(r"^\.(?P<name>.+?)\.(?:(?P<pid>\d+)\.)?[a-z0-9_]{8}\.(?:tmp|old)(?:\..+)?$")


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # EPERM: alive, someone else's
        return True
    return True


def remove_stale_temps(folder: Path, names=None, owned: bool = False) -> list[Path]:
    """Remove the temporary files (and folders) that a killed writer left in `folder` for the targets
    `names` (all targets when None): those whose writer's pid is dead, and, with `owned` (the caller
    holds the folder's run lock, so no other writer can be at work there), those without a pid that
    older versions wrote. Returns what was removed; never raises."""
    import shutil
    removed = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    for e in entries:
        m = _TMP_RE.match(e.name)
        if not m or (names is not None and m.group("name") not in names):
            continue
        pid = m.group("pid")
        if pid is None and not owned:
            continue
        if pid is not None and (int(pid) == os.getpid() or _pid_alive(int(pid))):
            continue
        try:
            if e.is_dir(follow_symlinks=False):
                shutil.rmtree(e.path)
            else:
                os.unlink(e.path)
            removed.append(Path(e.path))
        except OSError:
            pass
    return removed


# a config, scenario or creature file is a few KB; anything far larger is not one (and /dev/zero never ends)
MAX_INPUT_BYTES = 16 * 2**20


def read_input(path: str | Path, what: str = "file", limit: int = MAX_INPUT_BYTES) -> str:
    """The UTF-8 text of a file the user names (a leading byte-order mark dropped), or UserError in
    one line: missing, not a regular file (a device, a FIFO, a folder), over `limit` bytes, not UTF-8.
    Opened without blocking (a FIFO with no writer) and read at most limit + 1 bytes."""
    p = Path(path)
    try:
        fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError as e:
        raise UserError(f"cannot read {what} {p}: {e.strerror}") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            kind = ("a folder" if stat.S_ISDIR(st.st_mode) else "a character device" if stat.S_ISCHR(st.st_mode)
                    else "a block device" if stat.S_ISBLK(st.st_mode) else "a FIFO" if stat.S_ISFIFO(st.st_mode)
                    else "a socket" if stat.S_ISSOCK(st.st_mode) else "not a file")
            raise UserError(f"{what} {p} is not a regular file ({kind})")
        if st.st_size > limit:
            raise UserError(f"{what} {p} is {st.st_size} bytes, over the {limit // 2**20} MiB an input file may hold")
        os.set_blocking(fd, True)
        chunks, size = [], 0
        while size <= limit and (chunk := os.read(fd, min(1 << 20, limit + 1 - size))):
            chunks.append(chunk)
            size += len(chunk)
    except OSError as e:
        raise UserError(f"cannot read {what} {p}: {e.strerror}") from None
    finally:
        os.close(fd)
    raw = b"".join(chunks)
    if len(raw) > limit:  # grew while being read
        raise UserError(f"{what} {p} is over the {limit // 2**20} MiB an input file may hold")
    try:
        return raw.decode("utf-8-sig")  # a BOM (some editors write one) is not part of the text
    except UnicodeDecodeError as e:
        raise UserError(f"{what} {p} is not UTF-8 text (byte {e.start})") from None


def atomic_write(path: Path, data: bytes) -> None:
    """Write `data` to `path` so that readers only ever see the old or the whole new content."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=_tmp_prefix(path), suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, _MODE)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    _fsync_dir(path.parent)


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write(path, text.encode())


@contextlib.contextmanager
def atomic_path(path: Path):
    """For writers that need a file name (ffmpeg, savefig): yield a temporary path in the target's
    folder, ending in the target's suffix (tools pick the format by it); when the block completes,
    fsync it and rename it over `path`; on any exception (Ctrl-C included) remove it, so the old
    `path` stays as it was."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=_tmp_prefix(path), suffix=".tmp" + path.suffix, dir=path.parent)
    tmp = Path(tmp)
    try:
        os.fchmod(fd, _MODE)
        os.close(fd)
        yield tmp
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    _fsync_dir(path.parent)


@contextlib.contextmanager
def atomic_dir(path: Path):
    """Like :func:`atomic_path` for a folder: yield an empty temporary folder beside `path`; when
    the block completes, the old `path` (if any) is replaced by it; on any exception it is removed
    and the old `path` stays as it was."""
    import shutil
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=_tmp_prefix(path), suffix=".tmp", dir=path.parent))
    try:
        yield tmp
        old = None
        if path.exists():
            old = Path(tempfile.mkdtemp(prefix=_tmp_prefix(path), suffix=".old", dir=path.parent))
            os.replace(path, old / path.name)
        os.replace(tmp, path)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    _fsync_dir(path.parent)


def nearest_existing(p: Path) -> Path:
    """p itself, or its nearest ancestor that exists (where a new file or folder would be created)."""
    p = Path(os.path.abspath(p))
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def unwritable(d: Path) -> str | None:
    """Why no new file can be created in folder d (the OS's reason), or None when one can: a
    temporary file is created and deleted there (access() says yes to root even on read-only mounts)."""
    try:
        with tempfile.TemporaryFile(dir=d):
            pass
    except OSError as e:
        return e.strerror
    return None


def _jsonable(v):
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, float) and not np.isfinite(v):
        return repr(v)  # "inf" / "-inf" / "nan": json has no infinities
    return v


def _doc_sha(doc: dict) -> str:
    """Checksum of the json's own content (the npz checksum, state scalars and meta)."""
    body = {k: doc[k] for k in ("format", "sha256", "state", "meta")}
    return hashlib.sha256(json.dumps(body, sort_keys=True).encode()).hexdigest()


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
    doc["doc_sha256"] = _doc_sha(doc)
    text = json.dumps(doc, indent=1)
    run_dir = Path(run_dir)
    nxt = run_dir / NEXT_NPZ
    if nxt.is_file():  # a crash between an earlier commit and its rename: finish that commit first,
        _finish_commit(run_dir)  # or the write below would destroy the only copy of its arrays
    atomic_write(nxt, blob)
    atomic_write_text(run_dir / CHECKPOINT_JSON, text)  # commit point
    os.replace(nxt, run_dir / CHECKPOINT_NPZ)
    _fsync_dir(run_dir)


def _finish_commit(run_dir: Path) -> None:
    """checkpoint.next.npz left by a crash: rename it over checkpoint.npz if it is the arrays the
    committed checkpoint.json names (otherwise it is a stale, uncommitted write: leave it)."""
    nxt = run_dir / NEXT_NPZ
    try:
        sha = json.loads((run_dir / CHECKPOINT_JSON).read_bytes()).get("sha256")
    except (OSError, ValueError, UnicodeDecodeError, AttributeError):
        return
    if sha and hashlib.sha256(nxt.read_bytes()).hexdigest() == sha:
        os.replace(nxt, run_dir / CHECKPOINT_NPZ)
        _fsync_dir(run_dir)


def load_checkpoint(run_dir: Path) -> tuple[dict, dict]:
    """(state, meta), or UserError if missing, foreign, tampered or truncated."""
    run_dir = Path(run_dir)
    jp, npz = run_dir / CHECKPOINT_JSON, run_dir / CHECKPOINT_NPZ
    if not jp.is_file():
        raise UserError(f"{run_dir}: no checkpoint to resume (checkpoint.json missing)")
    try:
        doc = json.loads(jp.read_bytes())
    except (ValueError, UnicodeDecodeError):
        raise UserError(f"{jp}: checkpoint is not valid JSON (truncated or corrupt); refusing to resume") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        fmt = doc.get("format") if isinstance(doc, dict) else None
        raise UserError(f"{jp}: not an animata checkpoint (format {fmt!r}, expected {FORMAT!r}); refusing to resume")
    sha = doc.get("sha256")
    if not isinstance(sha, str) or not isinstance(doc.get("state"), dict) or not isinstance(doc.get("meta"), dict):
        raise UserError(f"{jp}: checkpoint is incomplete (sha256, state or meta missing); refusing to resume")
    if doc.get("doc_sha256") != _doc_sha(doc):
        raise UserError(f"{jp}: checksum mismatch (the checkpoint's JSON was modified); refusing to resume")
    blob = None
    for cand in (npz, run_dir / NEXT_NPZ):  # the second only after a crash inside save_checkpoint
        if cand.is_file():
            b = cand.read_bytes()
            if hashlib.sha256(b).hexdigest() == sha:
                blob, npz = b, cand
                break
    if blob is None:
        if not npz.is_file():
            raise UserError(f"{run_dir}: no checkpoint to resume (checkpoint.npz missing)")
        raise UserError(f"{npz}: checksum mismatch (corrupt, truncated or modified checkpoint); refusing to resume")
    try:
        with np.load(io.BytesIO(blob), allow_pickle=False) as z:
            state = {k: z[k] for k in z.files}
    except Exception as e:  # a checksummed file that still fails to parse
        raise UserError(f"{npz}: unreadable checkpoint ({type(e).__name__}: {e})".replace("\n", " ")) from None
    state.update({k: _unjson(v) for k, v in doc["state"].items()})
    meta = {k: _unjson(v) for k, v in doc["meta"].items()}
    return state, meta
