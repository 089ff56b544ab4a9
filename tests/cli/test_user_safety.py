"""Nothing a user does loses a run: real `animata` processes, real signals.

- two processes on one run directory: the second is refused naming the first's pid; the first's
  run is untouched and resumes (the run lock, animata/run/lock.py);
- Ctrl-C or SIGTERM during a render leaves the previous products byte for byte; an incomplete product (as an
  older version or a crash left it) is re-rendered without --force, complete ones are kept;
- SIGTERM inside a very long generation stops within 5 s and says truthfully that nothing was saved;
- instability is never missed: a NaN genome is unstable (a start at x = 1e12 m, where MuJoCo resets
  it at DOF 0, is refused before the first generation); analyze prints the replay's own fitness beside the stored one and flags a mismatch;
- a creature file's <option> gives one warning in our words, not MuJoCo's attach conflict.
- a reader that goes away (`animata scenarios | head -1`) ends it with exit 141, no traceback.
"""
from __future__ import annotations

import csv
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

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
SNAKE = ROOT / "examples" / "creatures" / "snake.xml"
TINY = ["--population", "4", "--steps", "30", "--seed", "5", "--workers", "1", "--no-render", "--no-progress"]


def animata(*args, timeout=900, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "animata", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, env=dict(os.environ, PYTHONUNBUFFERED="1"), **kw)


def _as_in_a_terminal() -> None:
    # A job a non-interactive shell starts in the background (`cmd &`, as CI scripts and nohup'd
    # suites do) inherits SIGINT ignored (POSIX), and Python then leaves it ignored: the render
    # would ignore the test's Ctrl-C and finish. A user's Ctrl-C reaches a foreground process.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def start(*args) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "animata", *map(str, args)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=dict(os.environ, PYTHONUNBUFFERED="1"),
                            preexec_fn=_as_in_a_terminal)


def sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def snapshot(d: Path) -> dict[str, str]:
    return {str(p.relative_to(d)): sha(p) for p in sorted(d.rglob("*")) if p.is_file()}


def wait_for(cond, p: subprocess.Popen | None = None, timeout: float = 600.0) -> None:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if p is not None and p.poll() is not None:
            raise AssertionError(f"the process ended early: {p.communicate()}")
        if cond():
            return
        time.sleep(0.02)
    raise AssertionError("timed out waiting")


def generations(d: Path) -> int:
    from animata.storage import load_checkpoint
    try:
        return int(load_checkpoint(d)[1]["generation"])
    except Exception:  # noqa: BLE001 - not there yet
        return 0


def one_line_refusal(r: subprocess.CompletedProcess, fragment: str) -> str:
    err = r.stderr.strip()
    assert r.returncode == 2, (r.returncode, r.stderr[-2000:])
    assert "Traceback" not in r.stderr, r.stderr
    assert len(err.splitlines()) == 1 and err.startswith("animata: error: "), err
    assert fragment in err, (fragment, err)
    return err


# -- 1. two runs, one folder ---------------------------------------------------------------
def test_second_run_on_a_live_folder_is_refused_and_the_first_resumes(tmp_path):
    d = tmp_path / "run"
    a = start("evolve", "ground", *TINY, "--generations", "1000", "--out", d)
    try:
        wait_for(lambda: generations(d) >= 1, a)
        cfg = sha(d / "config.toml")
        # a second evolve with --force (another seed: a config it wrote would differ)
        b = animata("evolve", "ground", *TINY, "--seed", "6", "--generations", "2", "--out", d, "--force")
        one_line_refusal(b, f"in use by pid {a.pid}")
        # a resume and a render of the live run are refused the same way
        one_line_refusal(animata("evolve", "ground", "--out", d, "--resume", "--no-render", "--no-progress"),
                         f"pid {a.pid}")
        one_line_refusal(animata("render", d, "--no-video", "--force", "--quiet"), f"pid {a.pid}")
        assert sha(d / "config.toml") == cfg and a.poll() is None  # the first run goes on, untouched
        from animata.run import lock as rundir_lock
        assert rundir_lock.holder(d)["pid"] == a.pid
    finally:
        a.send_signal(signal.SIGTERM)
        out, err = a.communicate(timeout=300)
    assert a.returncode == 143, err
    g = generations(d)
    assert g >= 1 and "Resume with:" in err
    toml = (d / "config.toml").read_text()
    assert "seed = 5" in toml and "population = 4" in toml  # the first run's config, not the second's
    with (d / "history.csv").open() as fh:
        assert [int(r["generation"]) for r in csv.DictReader(fh)] == list(range(g))
    r = animata("evolve", "ground", "--out", d, "--resume", "--generations", str(g + 1), "--no-render",
                "--no-progress")
    assert r.returncode == 0, r.stderr
    assert generations(d) == g + 1
    from animata.run import lock as rundir_lock
    assert rundir_lock.holder(d) is None  # released at exit


# -- 2. products written atomically --------------------------------------------------------
@pytest.fixture(scope="module")
def rendered_run(tmp_path_factory) -> Path:
    """A small finished run with every product (a 151-frame video: long enough to interrupt)."""
    from animata.render import gl
    d = tmp_path_factory.mktemp("rendered") / "run"
    r = animata("evolve", "ground", "--population", "4", "--steps", "300", "--generations", "1", "--seed", "2",
                "--workers", "1", "--no-progress", "--out", d)
    assert r.returncode == 0, r.stderr
    if not (d / "best.mp4").is_file():
        pytest.skip(f"no video here ({gl.reason()})")
    return d


@pytest.mark.rendering
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["ctrl_c", "sigterm"])
def test_ctrl_c_during_render_leaves_the_old_products_intact(rendered_run, tmp_path, sig):
    """Ctrl-C, or SIGTERM (kill, timeout, a scheduler), while the video is encoded: the temporary
    video goes, ffmpeg with it, and the old video stays; the exit says which signal."""
    d = tmp_path / "run"
    shutil.copytree(rendered_run, d)
    before = snapshot(d)
    mtime = (d / "best.mp4").stat().st_mtime_ns
    p = start("render", d, "--force")
    try:
        wait_for(lambda: any(d.glob(".best.mp4.*.tmp.mp4")) or (d / "best.mp4").stat().st_mtime_ns != mtime, p)
        time.sleep(0.5)  # the video is being encoded
        p.send_signal(sig)
        out, err = p.communicate(timeout=300)
    finally:
        if p.poll() is None:
            p.kill()
            p.communicate()
    # 130 / 143: the signal stopped it (a render here takes seconds after its temp video appears)
    assert p.returncode == 128 + sig and "Traceback" not in err, (p.returncode, err[-2000:])
    assert err.strip().splitlines()[-1] == ("animata: interrupted" if sig == signal.SIGINT
                                            else "animata: terminated (SIGTERM)"), err[-2000:]
    after = snapshot(d)
    assert sorted(after) == sorted(before)  # no temporary file left, nothing removed
    assert after["best.mp4"] == before["best.mp4"]  # the video being replaced: the old one, byte for byte
    # what was finished before the interrupt was replaced whole (this copy's run_dir differs)
    from animata.render import integrity
    assert integrity.glb_complete(d / "best.glb") and integrity.html_complete(d / "viewer.html")
    assert all(integrity.png_complete(f) for f in (d / "plots").glob("*.png"))
    assert {k: v for k, v in after.items() if not k.startswith(("best.", "viewer.", "plots/"))} == \
        {k: v for k, v in before.items() if not k.startswith(("best.", "viewer.", "plots/"))}


@pytest.mark.rendering
def test_render_that_cannot_write_keeps_the_old_products(rendered_run, tmp_path):
    """A disk that takes no more (a file-size limit: writes past 100 kB fail with EFBIG, as they
    would with ENOSPC): every product too large to write keeps its old bytes, no temp file stays."""
    import resource
    d = tmp_path / "run"
    shutil.copytree(rendered_run, d)
    before = snapshot(d)
    big = [k for k in ("best.mp4", "best.glb", "viewer.html") if (d / k).stat().st_size > 100_000]
    assert big == ["best.mp4", "best.glb", "viewer.html"]

    def limit():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # EFBIG instead of being killed
        resource.setrlimit(resource.RLIMIT_FSIZE, (100_000, 100_000))
    r = subprocess.run([sys.executable, "-m", "animata", "render", str(d), "--force", "--quiet"],
                       capture_output=True, text=True, timeout=900, preexec_fn=limit)
    assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr[-3000:]
    for k in big:
        assert f"error:" in next(l for l in r.stdout.splitlines() if l.strip().startswith(
            {"best.mp4": "video", "best.glb": "gltf", "viewer.html": "html"}[k])), r.stdout
    after = snapshot(d)
    assert sorted(after) == sorted(before)  # no temporary file left
    assert all(after[k] == before[k] for k in big)  # the old products, byte for byte
    from animata.render import integrity
    assert all(integrity.png_complete(f) for f in (d / "plots").glob("*.png"))


@pytest.mark.rendering
def test_incomplete_products_are_redone_without_force_complete_ones_kept(rendered_run, tmp_path):
    d = tmp_path / "run"
    shutil.copytree(rendered_run, d)
    video = (d / "best.mp4").read_bytes()
    (d / "best.mp4").write_bytes(video[: len(video) // 3])  # what an interrupted writer of old left
    (d / "best.glb").write_bytes(b"")  # a full disk of old: 0 bytes
    kept = sha(d / "plots" / "cpg.png"), sha(d / "viewer.html")
    r = animata("render", d, "--quiet")
    assert r.returncode == 0, r.stderr
    assert "html: kept" in r.stdout and "plots: kept" in r.stdout
    from animata.render import integrity
    assert (sha(d / "plots" / "cpg.png"), sha(d / "viewer.html")) == kept
    assert integrity.mp4_frames(d / "best.mp4") == 151 and integrity.glb_complete(d / "best.glb")
    # now that everything is complete, a plain re-render refuses again
    one_line_refusal(animata("render", d, "--quiet"), "refusing to overwrite")


@pytest.mark.rendering
def test_integrity_checks_tell_complete_from_truncated(rendered_run):
    from animata.render import integrity
    d = rendered_run
    assert integrity.mp4_frames(d / "best.mp4") == 151
    assert integrity.glb_complete(d / "best.glb") and integrity.html_complete(d / "viewer.html")
    assert integrity.png_complete(d / "plots" / "fitness.png")
    for name, check in (("best.mp4", lambda p: integrity.mp4_frames(p) is not None),
                        ("best.glb", integrity.glb_complete), ("viewer.html", integrity.html_complete),
                        ("plots/cpg.png", integrity.png_complete)):
        b = (d / name).read_bytes()
        cut = Path(str(d / name) + ".cut")
        for n in (0, 48, len(b) // 2, len(b) - 8):
            cut.write_bytes(b[:n])
            assert not check(cut), (name, n)
        cut.unlink()


# -- 3. interrupts -------------------------------------------------------------------------
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_signal_inside_a_long_generation_stops_within_5_s(sig, tmp_path):
    d = tmp_path / "run"
    p = start("evolve", "ground", "--population", "4", "--steps", "1000000000", "--generations", "2",
              "--workers", "1", "--no-render", "--no-progress", "--out", d)
    try:
        wait_for(lambda: (d / "config.toml").is_file(), p)  # written just before generation 0 starts
        time.sleep(1.5)  # inside generation 0's episode
        p.send_signal(sig)
        out, err = p.communicate(timeout=5)
    finally:
        if p.poll() is None:  # it did not stop: do not leave a billion-step episode running
            p.kill()
            p.communicate()
    assert p.returncode == 128 + sig, err
    assert "Traceback" not in err
    name = signal.Signals(sig).name
    assert f"interrupted by {name} before the first generation completed" in err
    assert "nothing was saved" in err and "checkpoint is valid" not in err
    assert not (d / "checkpoint.json").exists() and not (d / "history.csv").exists()
    assert "no generation completed" in out


# -- 4. instability ------------------------------------------------------------------------
def test_start_at_1e12_m_is_refused_before_the_first_generation(tmp_path):
    # it once ran, every individual reset by MuJoCo at DOF 0 (best -inf); now no generation is spent on it
    sc = tmp_path / "far.toml"
    sc.write_text('name = "far"\n[[patterns]]\nstart = [1e12, 0.0]\nlights = [{ pos = [1.0, 0.0, 0.1] }]\n')
    d = tmp_path / "run"
    r = animata("evolve", sc, *TINY, "--generations", "1", "--out", d)
    one_line_refusal(r, "'patterns[0].start' = [1000000000000.0, 0.0] is outside the world")
    assert not d.exists()


@pytest.fixture(scope="module")
def small_run(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("small") / "run"
    r = animata("evolve", "ground", *TINY, "--generations", "1", "--out", d)
    assert r.returncode == 0, r.stderr
    return d


def test_nan_genome_is_unstable_in_analyze_and_render(small_run, tmp_path):
    d = tmp_path / "run"
    shutil.copytree(small_run, d)
    best = json.loads((d / "best.json").read_text())
    best["genome"] = [float("nan")] * len(best["genome"])
    (d / "best.json").write_text(json.dumps(best))
    r = animata("analyze", d, "--json")
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout)
    assert res["unstable"] is True and res["fitness_check"] == "mismatch"
    r = animata("render", d, "--no-video", "--quiet")
    assert r.returncode == 0, r.stderr
    assert "replay of" in r.stderr and "is unstable" in r.stderr


def test_analyze_prints_the_replay_fitness_and_flags_a_mismatch(small_run, tmp_path):
    r = animata("analyze", small_run, "--json")
    res = json.loads(r.stdout)
    assert res["fitness_check"] == "match" and res["unstable"] is False
    assert res["replay_pattern_fitness"] == res["stored_pattern_fitness"]
    d = tmp_path / "run"
    shutil.copytree(small_run, d)
    best = json.loads((d / "best.json").read_text())
    best["pattern_fitness"][0] = 602.8  # the record no longer matches what the genome does
    (d / "best.json").write_text(json.dumps(best))
    r = animata("analyze", d)
    assert r.returncode == 0, r.stderr
    line = next(l for l in r.stdout.splitlines() if l.startswith("replay of pattern 0"))
    assert "the run stored 602.8" in line and "MISMATCH" in line
    assert f"fitness {res['replay_pattern_fitness']:.5g}" in line


# -- 8. a warning that is not an error, stated once -----------------------------------------
def test_creature_option_is_one_warning_in_our_words(tmp_path):
    xml = tmp_path / "snake_opt.xml"
    xml.write_text(SNAKE.read_text().replace('<mujoco model="snake">',
                                             '<mujoco model="snake">\n  <option timestep="0.001" gravity="0 0 -5"/>'))
    r = animata("evolve", "ground", *TINY, "--generations", "1", "--creature", xml, "--out", tmp_path / "run")
    assert r.returncode == 0, r.stderr
    lines = [l for l in r.stderr.splitlines() if l.strip()]
    assert lines == [f"animata: warning: creature {xml}: its <option> is ignored (the scenario and the config "
                     "set timestep, gravity, integrator and the other physics options)"], r.stderr


# -- 9. a reader that goes away ------------------------------------------------------------
def test_output_closed_early_exits_quietly():
    """`animata scenarios | head -1`: the pipe's reader is gone before the listing is written;
    exit 141 (SIGPIPE's code, as Unix tools give) with no traceback."""
    p = subprocess.Popen([sys.executable, "-m", "animata", "scenarios"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    p.stdout.close()  # long before the interpreter has started and written anything
    err = p.stderr.read()
    assert p.wait(timeout=120) == 141 and "Traceback" not in err and "Error" not in err, err
