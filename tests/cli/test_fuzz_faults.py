"""Property-based tests (hypothesis, derandomized, no example database, bounded: a few seconds each)
of what the process-level fuzzing (tests/cli/test_fuzz_input.py) reaches only slowly:

- scenario files and creature MJCF, in-process: every one is refused with one UserError line, or
  builds a world that passes the check before the first generation (animata/world/smoke.py) and
  then holds a finite state for its first steps;
- the render command's option values: accepted or one UserError line;
- file-system faults made for real: a full disk (a tmpfs of 256 KiB, filled to a drawn point), a
  symbolic link in a file's place, a read-only folder (a bind mount), devices, FIFOs and folders
  as input files. A write either lands whole or raises OSError with the old content intact and
  no temporary file left; a link is replaced, never written through; input is text or one line.
Where the machine cannot mount, the tests that need it are skipped and say why.
"""
from __future__ import annotations

import os
import re
import subprocess
from pathlib import Path

import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from animata.errors import UserError
from test_fuzz_input import mutated, scenario

# every example a few milliseconds; the deadline is generous for a loaded CI machine, the example
# counts keep each test within seconds (the modules an example needs are imported here, once)
import animata.cli.render  # noqa: E402,F401
import animata.world.smoke  # noqa: E402,F401

FAST = settings(max_examples=40, derandomize=True, database=None, deadline=10_000,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
ROOT = Path(__file__).resolve().parents[2]
SNAKE = (ROOT / "examples" / "creatures" / "snake.xml").read_text()


def one_line(e: UserError) -> str:
    s = str(e)
    assert s and "\n" not in s and "Traceback" not in s, s
    return s


# -- worlds --------------------------------------------------------------------------------------
def _world_runs_or_is_refused(sc_text: str, creature_path: str | None = None) -> str:
    """'refused' or 'runs'; anything but UserError escaping is a bug."""
    import mujoco
    import numpy as np

    from animata.config import read_toml
    from animata.creature.loader import load_creature
    from animata.world.builder import build_world
    from animata.world.scenario import parse
    from animata.world.smoke import check_world
    import tempfile
    with tempfile.NamedTemporaryFile("w", suffix=".toml", delete=False) as f:
        f.write(sc_text)
    try:
        sc = parse(read_toml(f.name), "fuzz")
        w = build_world(sc, load_creature(creature_path))
        check_world(w)
    except UserError as e:
        one_line(e)
        return "refused"
    finally:
        os.unlink(f.name)
    d = mujoco.MjData(w.model)  # what passed the check runs: 20 steps at zero control stay finite
    for p in range(len(sc.patterns)):
        mujoco.mj_resetData(w.model, d)
        d.qpos[:] = w.initial_qpos(p)
        for _ in range(20):
            mujoco.mj_step(w.model, d)
        assert np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all(), (sc_text, p)
    return "runs"


@FAST
@given(text=st.one_of(mutated, scenario).map(tomli_w.dumps))
def test_any_scenario_builds_a_world_that_runs_or_is_refused_in_one_line(text):
    _world_runs_or_is_refused(text)


def test_the_scenario_fuzz_reaches_both_outcomes():
    seen = set()

    @settings(max_examples=40, derandomize=True, database=None, deadline=None)
    @given(text=mutated.map(tomli_w.dumps))
    def collect(text):
        seen.add(_world_runs_or_is_refused(text))
    collect()
    assert seen == {"runs", "refused"}, seen


# a value of the snake's MJCF replaced by a hostile one: numbers of every size, non-numbers, nothing
HOSTILE = st.one_of(st.sampled_from(["nan", "inf", "-inf", "1e308", "-1e308", "0", "-1", "1e-300", "", "x",
                                     "NaN 0 0", "1 2 3 4 5 6 7", "1e400"]),
                    st.floats(-1e6, 1e6, allow_nan=False).map(lambda v: f"{v:g}"))
_ATTR = re.compile(r'(\s(?:gear|mass|size|pos|range|damping|density|fromto|armature|stiffness)=")([^"]*)(")')
SNAKE_SLOTS = len(_ATTR.findall(SNAKE))


@FAST
@given(slot=st.integers(0, SNAKE_SLOTS - 1), value=HOSTILE)
def test_any_creature_value_is_refused_in_one_line_or_runs(tmp_path_factory, slot, value):
    hits = iter(range(SNAKE_SLOTS))
    xml = _ATTR.sub(lambda m: m.group(1) + (value if next(hits) == slot else m.group(2)) + m.group(3), SNAKE)
    f = tmp_path_factory.mktemp("mjcf") / "c.xml"
    f.write_text(xml)
    out = _world_runs_or_is_refused('name = "f"\n[[patterns]]\nlights = [{ pos = [1.0, 0.0, 0.1] }]\n', str(f))
    if value.lower().lstrip("+-") in ("nan", "inf") or value.lower().startswith("nan"):
        assert out == "refused", (slot, value)


# -- option values -------------------------------------------------------------------------------
TEXT = st.one_of(st.text(max_size=12), st.sampled_from(["0", "-1", "nan", "inf", "1e308", "2", "0x0", "16x16",
                                                       "7680x4320", "7682x4320", "33x20", "all", "0,99", ""]))


@FAST
@given(res=TEXT, fps=st.one_of(st.none(), TEXT), samples=TEXT, steps=st.one_of(st.none(), TEXT),
       duration=st.one_of(st.none(), TEXT), patterns=st.one_of(st.none(), TEXT))
def test_any_render_option_is_taken_or_refused_in_one_line(tmp_path_factory, res, fps, samples, steps, duration,
                                                           patterns):
    from animata.cli.render import video_options
    from animata.config import build
    cfg = build("quick")
    run = ROOT / "no-such-run"  # a pattern list is checked against the built-in scenario's patterns
    try:
        vopts, n, pats = video_options(cfg, run, resolution=res, fps=fps, samples=samples, steps=steps,
                                       duration=duration, patterns=patterns)
    except UserError as e:
        one_line(e)
        return
    assert 16 <= vopts["width"] <= 7680 and vopts["width"] % 2 == 0 and 16 <= vopts["height"] <= 4320
    assert vopts["fps"] is None or 0 < vopts["fps"] <= 240
    assert n is None or 10 <= n
    assert pats is None or all(0 <= k < 4 for k in pats)


# -- file-system faults --------------------------------------------------------------------------
@pytest.fixture(scope="module")
def small_disk(tmp_path_factory):
    d = tmp_path_factory.mktemp("disk")
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(d)], capture_output=True, text=True)
    if r.returncode:
        pytest.skip(f"cannot mount a tmpfs here ({r.stderr.strip() or r.returncode})")
    yield d
    subprocess.run(["umount", "-l", str(d)], capture_output=True)


@pytest.fixture(scope="module")
def read_only(tmp_path_factory):
    src = tmp_path_factory.mktemp("ro-src")
    (src / "kept.json").write_text('{"old": true}')
    d = tmp_path_factory.mktemp("ro")
    for cmd in (["mount", "--bind", str(src), str(d)], ["mount", "-o", "remount,bind,ro", str(d)]):
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode:
            subprocess.run(["umount", "-l", str(d)], capture_output=True)
            pytest.skip(f"cannot make a read-only bind mount here ({r.stderr.strip() or r.returncode})")
    yield d
    subprocess.run(["umount", "-l", str(d)], capture_output=True)


def _leftovers(d: Path) -> list[str]:
    return [p.name for p in d.iterdir() if ".tmp" in p.name]


@FAST
@given(free_kib=st.integers(0, 200), size=st.integers(0, 300 * 1024), how=st.sampled_from(["bytes", "path"]))
def test_a_write_on_a_full_disk_lands_whole_or_leaves_the_old_file(small_disk, free_kib, size, how):
    from animata.storage import atomic_path, atomic_write
    d = small_disk
    for p in d.iterdir():
        p.unlink()
    target = d / "product.bin"
    target.write_bytes(b"old" * 100)
    st_ = os.statvfs(d)
    with open(d / "filler", "wb") as f:
        f.write(b"\0" * max(0, st_.f_bavail * st_.f_frsize - free_kib * 1024))
    data = bytes([size % 251]) * size
    try:
        if how == "bytes":
            atomic_write(target, data)
        else:
            with atomic_path(target) as tmp:
                with open(tmp, "wb") as f:
                    f.write(data)
    except OSError:
        assert target.read_bytes() == b"old" * 100
    else:
        assert target.read_bytes() == data
    assert _leftovers(d) == []


@FAST
@given(kind=st.sampled_from(["file", "dir", "dangling", "self"]), data=st.binary(max_size=64))
def test_a_symlink_in_a_files_place_is_replaced_never_written_through(tmp_path_factory, kind, data):
    from animata.run import lock
    from animata.storage import atomic_write
    d = tmp_path_factory.mktemp("links")
    victim = d / "victim"
    if kind == "dir":
        victim.mkdir()
    elif kind == "file":
        victim.write_bytes(b"precious")
    link = d / "best.json"
    link.symlink_to(link if kind == "self" else victim)
    atomic_write(link, data)
    assert not link.is_symlink() and link.read_bytes() == data
    assert kind != "file" or victim.read_bytes() == b"precious"
    run = d / "run"
    run.mkdir()
    (run / "run.lock").symlink_to(victim)
    with pytest.raises(UserError, match="symbolic link"):
        lock.acquire(run)
    assert kind != "file" or victim.read_bytes() == b"precious"


@FAST
@given(data=st.binary(max_size=64))
def test_a_read_only_folder_refuses_the_write_and_keeps_the_file(read_only, data):
    from animata.storage import atomic_write, unwritable
    assert unwritable(read_only) is not None
    with pytest.raises(OSError):
        atomic_write(read_only / "kept.json", data)
    assert (read_only / "kept.json").read_text() == '{"old": true}' and _leftovers(read_only) == []


@settings(max_examples=20, derandomize=True, database=None, deadline=10_000,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(kind=st.sampled_from(["fifo", "zero", "urandom", "dir", "sparse", "bom", "latin1", "link-to-zero",
                             "missing"]))
def test_any_input_file_is_read_as_text_or_refused_in_one_line(tmp_path_factory, kind):
    from animata.storage import MAX_INPUT_BYTES, read_input
    d = tmp_path_factory.mktemp("inputs")
    p = d / "in.toml"
    if kind == "fifo":
        os.mkfifo(p)  # no writer: a blocking open would wait for ever
    elif kind in ("zero", "urandom"):
        p = Path(f"/dev/{kind}")
    elif kind == "link-to-zero":
        p.symlink_to("/dev/zero")
    elif kind == "dir":
        p.mkdir()
    elif kind == "sparse":
        with open(p, "wb") as f:
            f.truncate(MAX_INPUT_BYTES + 1)
    elif kind == "bom":
        p.write_bytes(b"\xef\xbb\xbfa = 1\n")
    elif kind == "latin1":
        p.write_bytes("é = 1\n".encode("latin-1"))
    try:
        text = read_input(p, "config")
    except UserError as e:
        msg = one_line(e)
        assert kind != "bom", msg
        assert {"fifo": "a FIFO", "zero": "a character device", "urandom": "a character device",
                "link-to-zero": "a character device", "dir": "a folder", "sparse": "over the",
                "latin1": "not UTF-8", "missing": "No such file"}[kind] in msg, msg
        return
    assert kind == "bom" and text == "a = 1\n"


def test_nan_is_what_the_creature_fuzz_must_refuse():
    # the property above is not vacuous: a nan gear alone is refused by name
    from animata.creature.loader import load_creature
    import tempfile
    with tempfile.NamedTemporaryFile("w", suffix=".xml", delete=False) as f:
        f.write(re.sub(r'gear="[^"]*"', 'gear="nan"', SNAKE, count=1))
    try:
        with pytest.raises(UserError, match="gear"):
            load_creature(f.name)
    finally:
        os.unlink(f.name)
