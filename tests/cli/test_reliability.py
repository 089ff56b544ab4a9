"""Reliability round three: the cases of a hostile review, each a real `animata` process.

Data loss and security: a full disk (a tiny tmpfs) keeps the old video and says so in one line;
an evolve that ends on a full disk leaves no corrupt product and no traceback; a symlinked
run.lock is never written through; /dev/zero and oversized files are refused; a video of other
options is kept or redone with the rest of the set; an edited scenario copy stops a resume; a
killed render's temporary file is removed by the next. Then the one-line refusals (cases 8-13).

The file-system faults are made for real (mount, a read-only bind mount); where the machine does
not allow them the test is skipped and says why.
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

TINY = ["--population", "4", "--generations", "1", "--steps", "30", "--seed", "5", "--workers", "1",
        "--no-progress"]
ENV = dict(os.environ, PYTHONUNBUFFERED="1", ANIMATA_RESOLUTION="320x240")


def animata(*args, timeout=300, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "animata", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, env=ENV, **kw)


def sha(p: Path) -> str:
    return hashlib.sha256(Path(p).read_bytes()).hexdigest()


def snapshot(d: Path) -> dict[str, str]:
    return {str(p.relative_to(d)): sha(p) for p in sorted(Path(d).rglob("*")) if p.is_file() and not p.is_symlink()}


def refused(r: subprocess.CompletedProcess, *fragments: str) -> str:
    """Exit 2, one line on stderr holding every fragment, no traceback."""
    err = r.stderr.strip()
    assert r.returncode == 2, (r.returncode, r.stdout[-1500:], r.stderr[-3000:])
    assert "Traceback" not in r.stderr and len(err.splitlines()) == 1, err
    for f in fragments:
        assert f in err, (f, err)
    return err


def no_traceback(r: subprocess.CompletedProcess) -> None:
    assert "Traceback" not in r.stderr + r.stdout, r.stderr[-3000:]


def temps(d: Path) -> list[str]:
    return sorted(p.name for p in Path(d).iterdir() if ".tmp" in p.name or p.name.endswith(".old"))


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    """One generation of 4 in 30 control steps (0.5 s), nothing rendered."""
    d = tmp_path_factory.mktemp("tiny") / "run"
    r = animata("evolve", "ground", *TINY, "--no-render", "--out", d)
    assert r.returncode == 0, r.stderr
    return d


def copy_run(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns("summary.json"))
    return dst


@pytest.fixture
def mounts():
    """mount(kind, dir, ...) for a test; every mount is undone in teardown (lazily, even if busy)."""
    made: list[Path] = []

    def tmpfs(d: Path, kib: int) -> Path:
        d.mkdir(parents=True, exist_ok=True)
        r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={kib}k", "tmpfs", str(d)], capture_output=True,
                           text=True)
        if r.returncode:
            pytest.skip(f"cannot mount a tmpfs here ({r.stderr.strip() or r.returncode}): a full disk is not testable")
        made.append(d)
        return d

    def readonly(src: Path, d: Path) -> Path:
        d.mkdir(parents=True, exist_ok=True)
        r = subprocess.run(["mount", "--bind", str(src), str(d)], capture_output=True, text=True)
        if r.returncode:
            pytest.skip(f"cannot bind-mount here ({r.stderr.strip() or r.returncode}): no read-only folder")
        made.append(d)
        r = subprocess.run(["mount", "-o", "remount,bind,ro", str(d)], capture_output=True, text=True)
        if r.returncode:
            pytest.skip(f"cannot remount read-only here ({r.stderr.strip()})")
        probe = d / ".probe"
        try:
            probe.write_text("x")
            probe.unlink()
            pytest.skip("a read-only bind mount is writable here (root without the mount's ro honoured)")
        except OSError:
            pass
        return d

    yield {"tmpfs": tmpfs, "readonly": readonly}
    for d in reversed(made):
        subprocess.run(["umount", "-l", str(d)], capture_output=True)


def fill(d: Path, leave_kib: int) -> None:
    """Fill the file system of d until about leave_kib KiB are free."""
    (d / "filler").unlink(missing_ok=True)
    st = os.statvfs(d)
    free = st.f_bavail * st.f_frsize
    n = max(0, free - leave_kib * 1024)
    with open(d / "filler", "wb") as f:
        f.write(b"\0" * n)


# -- 1, 2: a full disk ----------------------------------------------------------------------------
def test_render_force_on_a_full_disk_keeps_the_old_video_and_says_why(tiny, tmp_path, mounts):
    disk = mounts["tmpfs"](tmp_path / "disk", 1024)
    run = copy_run(tiny, disk / "run")
    elsewhere = ["--html", tmp_path / "v.html", "--gltf", tmp_path / "b.glb", "--plots", tmp_path / "plots"]
    r = animata("render", run, *elsewhere, "--quiet")
    assert r.returncode == 0, r.stderr[-2000:]
    video = run / "best.mp4"
    old = sha(video)
    fill(disk, 4)
    r = animata("render", run, *elsewhere, "--force", "--quiet")
    no_traceback(r)
    assert r.returncode == 1, (r.returncode, r.stdout, r.stderr)
    assert "video    error: no space left on device" in r.stdout, r.stdout
    assert "  video    " + str(video) not in r.stdout  # not listed as a product to open
    assert sha(video) == old  # the old product stays, byte for byte
    assert temps(run) == [], temps(run)
    # with no old video nothing is left behind: no corrupt file, no temporary one
    video.unlink()
    fill(disk, 4)
    r = animata("render", run, *elsewhere, "--force", "--quiet")
    no_traceback(r)
    assert r.returncode == 1 and "video    error: no space left on device" in r.stdout, r.stdout
    assert not video.exists() and temps(run) == [], temps(run)


def test_evolve_that_ends_on_a_full_disk_leaves_no_corrupt_product(tiny, tmp_path, mounts):
    # the run's own files (config, checkpoint, best) fit; its products do not
    need = sum(p.stat().st_size for p in tiny.iterdir() if p.is_file())
    disk = mounts["tmpfs"](tmp_path / "disk", need // 1024 + 200)
    out = disk / "run"
    r = animata("evolve", "ground", *TINY, "--out", out)
    no_traceback(r)
    assert r.returncode == 1, (r.returncode, r.stdout[-2000:], r.stderr[-2000:])
    assert "no space left on device" in r.stdout, r.stdout
    from animata.render import integrity
    for name, kind in (("best.mp4", "video"), ("best.glb", "gltf"), ("viewer.html", "html")):
        assert not (out / name).exists() or integrity.complete(kind, out / name), name
    assert temps(out) == [], temps(out)
    from animata.storage import load_checkpoint
    assert load_checkpoint(out)[1]["generation"] == 1  # the run itself is whole


# -- 3: a symlinked lock --------------------------------------------------------------------------
def test_symlinked_run_lock_is_never_written_through(tiny, tmp_path):
    run = copy_run(tiny, tmp_path / "run")
    victim = tmp_path / "victim.txt"
    victim.write_text("precious\n")
    (run / "run.lock").unlink()
    (run / "run.lock").symlink_to(victim)
    before = snapshot(run)
    refused(animata("render", run, "--no-video", "--force", "--quiet"), "run.lock", "symbolic link")
    refused(animata("evolve", "ground", "--out", run, "--resume", "--generations", "2", "--no-render",
                    "--no-progress"), "run.lock", "symbolic link")
    assert victim.read_text() == "precious\n" and snapshot(run) == before


# -- 4: /dev/zero and huge files ------------------------------------------------------------------
@pytest.mark.parametrize("option,path,fragment", [
    ("--config", "/dev/zero", "not a regular file (a character device)"),
    ("--creature", "/dev/zero", "not a regular file (a character device)"),
    ("scenario", "/dev/urandom", "not a regular file (a character device)"),  # 13: was "not found"
    ("--config", "HUGE", "over the 16 MiB"),
    ("--config", "FOLDER", "not a regular file (a folder)"),
])
def test_devices_folders_and_huge_files_are_refused_at_once(tmp_path, option, path, fragment):
    if path == "HUGE":
        path = tmp_path / "huge.toml"
        with open(path, "wb") as f:
            f.truncate(17 * 2**20)  # sparse: costs no disk
    elif path == "FOLDER":
        path = tmp_path
    args = [path] if option == "scenario" else ["ground", option, path]
    t0 = time.monotonic()
    r = animata("evolve", *args, *TINY, "--out", tmp_path / "out", timeout=60)
    refused(r, fragment)
    assert time.monotonic() - t0 < 30 and not (tmp_path / "out").exists()


# -- 5: a product set is kept or redone together --------------------------------------------------
def test_video_of_other_options_is_not_replaced_alone(tiny, tmp_path):
    run = copy_run(tiny, tmp_path / "run")
    r = animata("render", run, "--duration", "0.3", "--quiet")
    assert r.returncode == 0, r.stderr[-2000:]
    before = snapshot(run)
    err = refused(animata("render", run, "--quiet"), "best.mp4", "other options", "--force")
    assert "set" in err
    assert snapshot(run) == before


# -- 6: an edited scenario copy -------------------------------------------------------------------
def test_resume_refuses_an_edited_scenario_copy(tiny, tmp_path):
    run = copy_run(tiny, tmp_path / "run")
    sc = run / "scenario.toml"
    sc.write_text(sc.read_text().replace("[world]", "[world]\ngravity = 3.7", 1) if "[world]" in sc.read_text()
                  else sc.read_text() + "\n[world]\ngravity = 3.7\n")
    before = snapshot(run)
    refused(animata("evolve", "ground", "--out", run, "--resume", "--generations", "2", "--no-render",
                    "--no-progress"), "scenario.toml", "edited since the checkpoint")
    assert snapshot(run) == before


# -- 7: what a SIGKILL leaves ---------------------------------------------------------------------
def test_a_killed_renders_temporary_file_is_removed_by_the_next(tiny, tmp_path):
    run = copy_run(tiny, tmp_path / "run")
    p = subprocess.Popen([sys.executable, "-m", "animata", "render", str(run), "--quiet", "--duration", "3"],
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=ENV, start_new_session=True)
    try:
        t0 = time.monotonic()
        while not list(run.glob(".best.mp4.*.tmp.mp4")):
            assert p.poll() is None and time.monotonic() - t0 < 240, "the render ended before its video began"
            time.sleep(0.05)
        os.killpg(p.pid, signal.SIGKILL)  # the render and its ffmpeg, as an OOM killer or a power cut would
        p.wait(30)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    assert list(run.glob(".best.mp4.*.tmp.mp4"))
    r = animata("render", run, "--quiet", "--duration", "0.3", "--force")
    assert r.returncode == 0, r.stderr[-2000:]
    assert temps(run) == [], temps(run)


# -- 8: a read-only run, products elsewhere -------------------------------------------------------
def test_read_only_run_renders_elsewhere_without_a_traceback(tiny, tmp_path, mounts):
    ro = mounts["readonly"](tiny, tmp_path / "ro")
    out = tmp_path / "out"
    r = animata("render", ro, "--no-video", "--html", out / "v.html", "--gltf", out / "b.glb", "--plots",
                out / "plots", "--quiet")
    no_traceback(r)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "summary.json not written (read-only file system)" in r.stdout, r.stdout
    assert (out / "b.glb").is_file() and (out / "v.html").is_file()


# -- 9: blender ---------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def with_glb(tiny, tmp_path_factory) -> Path:
    d = copy_run(tiny, tmp_path_factory.mktemp("glb") / "run")
    r = animata("render", d, "--no-video", "--quiet")
    assert r.returncode == 0, r.stderr[-2000:]
    return d


def test_blender_refusals_are_one_line(with_glb, tmp_path, mounts):
    bad = tmp_path / "bad.glb"
    bad.write_bytes(b"{ not a glb")
    refused(animata("blender", with_glb, "--glb", bad), "not a whole glTF binary")
    if shutil.which("blender") is None and not os.environ.get("BLENDER"):
        pytest.skip("no blender on PATH: the options after find_blender are not reached")
    refused(animata("blender", with_glb, "--size", "0x0", "--force"), "--size", "0x0")
    refused(animata("blender", with_glb, "--still", "--frame", "99999", "--force"), "--frame", "99999")
    ro = mounts["readonly"](with_glb, tmp_path / "ro")
    refused(animata("blender", ro), "not writable")


# -- 10-12: config values -------------------------------------------------------------------------
@pytest.mark.parametrize("extra,fragments", [
    (["--set", "ga.init_range=1e308"], ["ga.init_range"]),
    (["--set", "run.generations=true"], ["run.generations", "must be int"]),
    (["--set", 'run.scenario="water"'], ["run.scenario", "contradicts", "ground"]),
    (["--device", "cuda:0"], ["--device", "--engine warp"]),
    (["--address", "10.0.0.1:6379"], ["--address", "--engine ray"]),
    (["--set", "episode.control_hz=0.001"], ["episode.control_hz"]),
])
def test_config_values_that_cannot_run_are_refused(tmp_path, extra, fragments):
    out = tmp_path / "out"
    refused(animata("evolve", "ground", *TINY, *extra, "--out", out, timeout=60), *fragments)
    assert not out.exists()  # not even a folder with run.lock


# -- 11: worlds that cannot run -------------------------------------------------------------------
WORLDS = {
    "obstacle-on-start": ('[[obstacles]]\nshape = "box"\npos = [0.0, 0.0, 0.05]\nsize = [0.3, 0.3, 0.2]\n',
                          "", ["inside obstacles[0]"]),
    "start-1e30": ("", "start = [1e30, 0.0]\n", ["patterns[0].start", "outside the world"]),
    "gravity-1e300": ("[world]\ngravity = 1e300\n", "", ["world.gravity"]),
    "stacked": ('[creatures]\ncount = 3\nspacing = 0.0\n', "", ["creatures 0 and 1", "creatures.spacing = 0"]),
}


@pytest.mark.parametrize("case", sorted(WORLDS))
def test_worlds_that_cannot_run_are_refused_before_the_first_generation(tmp_path, case):
    head, pattern, fragments = WORLDS[case]
    sc = tmp_path / f"{case}.toml"
    sc.write_text(f'name = "{case}"\n{head}[[patterns]]\n{pattern}lights = [{{ pos = [1.0, 0.0, 0.1] }}]\n')
    out = tmp_path / "out"
    refused(animata("evolve", sc, *TINY, "--out", out, timeout=120), *fragments)
    assert not out.exists()


def test_creature_with_a_nan_gear_is_refused(tmp_path):
    from animata.creature.loader import builtin_xml
    xml = builtin_xml()
    import re
    xml2 = re.sub(r'gear="[^"]*"', 'gear="nan"', xml, count=1)
    assert xml2 != xml
    f = tmp_path / "nan.xml"
    f.write_text(xml2)
    out = tmp_path / "out"
    refused(animata("evolve", "ground", *TINY, "--creature", f, "--out", out, timeout=120), "gear", "not a finite")
    assert not out.exists()


# -- 13: messages ---------------------------------------------------------------------------------
def test_config_with_a_byte_order_mark_reads(tmp_path):
    cfg = tmp_path / "bom.toml"
    cfg.write_bytes(b"\xef\xbb\xbf[ga]\npopulation = 4\n")
    r = animata("evolve", "ground", *TINY, "--no-render", "--config", cfg, "--out", tmp_path / "out")
    assert r.returncode == 0, r.stderr[-2000:]
    assert "best fitness" in r.stdout and "after 1 generation ->" in r.stdout, r.stdout  # not "1 generations"


def test_interrupted_after_one_generation_names_it_singular():
    from animata.run.loop import _interrupted_message
    m = _interrupted_message("SIGTERM", 1, False, "animata evolve ground --resume")
    assert "generation 0 is saved" in m and "0-0" not in m


def test_dangling_symlink_out_is_named(tmp_path):
    link = tmp_path / "out"
    link.symlink_to(tmp_path / "nowhere" / "run")
    refused(animata("evolve", "ground", *TINY, "--out", link), "dangling symbolic link")


def test_status_names_a_truncated_best_json(tiny, tmp_path):
    run = copy_run(tiny, tmp_path / "run")
    b = run / "best.json"
    b.write_bytes(b.read_bytes()[:100])
    r = animata("status", run)
    assert r.returncode == 0, r.stderr
    assert "best.json is unreadable (not valid JSON" in r.stdout and "no best yet" not in r.stdout, r.stdout


def test_truncated_generation0_loses_only_the_baseline_rows(tiny, tmp_path):
    from animata.cli.summary import summarize
    run = copy_run(tiny, tmp_path / "run")
    g = run / "generation0.json"
    g.write_bytes(g.read_bytes()[:100])
    text = summarize(run, {}, write=False, progress=False)
    assert "generation0.json: not valid JSON" in text, text
    assert "not analysed (" not in text.splitlines()[0], text  # the best is still analysed
    assert sum("pattern " in ln for ln in text.splitlines()) == 4 and "gen 0" not in text, text
