"""`animata status DIR` on a finished, an interrupted and a running run (real processes), and on
a folder that is not a run."""
import importlib.util
import json
import os
import signal
import subprocess
import sys
import time

import pytest

pytestmark = pytest.mark.slow

ANIMATA = [sys.executable, "-m", "animata"]
HAS_LOCK_MODULE = importlib.util.find_spec("animata.run.lock") is not None


def animata(*argv, timeout=300):
    return subprocess.run([*ANIMATA, *map(str, argv)], capture_output=True, text=True, timeout=timeout)


def status(d) -> tuple[dict, str]:
    j, t = animata("status", d, "--json"), animata("status", d)
    assert j.returncode == 0 and t.returncode == 0, j.stderr + t.stderr
    return json.loads(j.stdout), t.stdout


def _start(out, generations=60, steps=600):
    return subprocess.Popen([*ANIMATA, "evolve", "ground", "--preset", "quick", "--population", "6",
                             "--generations", str(generations), "--steps", str(steps), "--seed", "1",
                             "--no-render", "--no-progress", "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for_generation(p, out, timeout=300):
    t0 = time.monotonic()
    while not (out / "history.csv").is_file():
        assert p.poll() is None, p.communicate()[1][-2000:]
        assert time.monotonic() - t0 < timeout
        time.sleep(0.1)


def test_finished_run(tmp_path):
    out = tmp_path / "done"
    r = animata("evolve", "ground", "--preset", "quick", "--population", "4", "--generations", "2", "--steps", "30",
                "--no-render", "--no-progress", "--out", out)
    assert r.returncode == 0, r.stderr[-2000:]
    s, text = status(out)
    best = json.loads((out / "best.json").read_text())
    assert s["state"] == "finished" and s["generations_done"] == s["generations"] == 2
    assert s["best"] == best["fitness"] and s["best_generation"] == best["generation"]
    assert s["seconds_per_generation"] > 0 and s["seconds_left"] == 0 and s["resume"] is None
    assert s["writer"] is None
    assert text.startswith(f"{out}: ground, ga: 2 of 2 generations done, best {best['fitness']:.6g}")
    assert "finished; no process is writing it" in text and "Resume" not in text


def test_interrupted_then_held_run(tmp_path):
    out = tmp_path / "cut"
    p = _start(out)
    _wait_for_generation(p, out)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=300)
    assert p.returncode == 130, err[-2000:]
    s, text = status(out)
    done = sum(1 for _ in (out / "history.csv").open()) - 1
    assert 1 <= s["generations_done"] == done < 60 and s["generations"] == 60
    resume = f"animata evolve ground --out {out} --resume"
    assert s["resume"] == resume and f"esume with: {resume}" in text
    assert s["seconds_left"] == pytest.approx((60 - done) * s["seconds_per_generation"])
    # without a run lock (runs of an animata before the lock) a run just written may still be live
    assert s["state"] == ("stopped" if HAS_LOCK_MODULE or (out / "run.lock").exists() else "unknown"), text
    if s["state"] == "stopped":
        assert f"stopped early after {done} of 60 generations" in text

    # a process holding the run lock by its contract: flock(LOCK_EX) on run.lock with its JSON
    holder = subprocess.Popen([sys.executable, "-c", f"""
import fcntl, json, os, socket, sys, time
fd = os.open({str(out / 'run.lock')!r}, os.O_RDWR | os.O_CREAT, 0o644)
fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
os.ftruncate(fd, 0)
os.write(fd, json.dumps({{"pid": os.getpid(), "host": socket.gethostname(), "started": "2026-01-01T00:00:00Z",
                         "command": "animata evolve ground --out {out} --resume"}}).encode())
print("held", flush=True)
time.sleep(120)
"""], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        s, text = status(out)
        assert s["state"] == "running" and s["writer"]["pid"] == holder.pid and s["resume"] is None
        assert f"running: pid {holder.pid} on " in text and "Resume" not in text
    finally:
        holder.kill()
        holder.wait()
    s, _ = status(out)  # the lock file stays, nobody holds it: stopped
    assert s["state"] == "stopped" and s["writer"] is None


@pytest.mark.skipif(not HAS_LOCK_MODULE, reason="needs the run lock (animata.run.lock)")
def test_running_evolve(tmp_path):
    out = tmp_path / "live"
    p = _start(out)
    try:
        _wait_for_generation(p, out)
        s, text = status(out)
        assert s["state"] == "running" and s["writer"]["pid"] == p.pid, text
        assert 1 <= s["generations_done"] < 60 and s["seconds_left"] > 0
    finally:
        p.send_signal(signal.SIGINT)
        p.communicate(timeout=300)


@pytest.mark.parametrize("what", ["missing", "empty", "file"])
def test_not_a_run_is_one_line(tmp_path, what):
    d = tmp_path / "x"
    if what == "empty":
        d.mkdir()
    elif what == "file":
        d.write_text("not a run")
    r = animata("status", d)
    assert r.returncode == 2 and r.stdout == ""
    assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
    assert r.stderr.startswith(f"animata: error: {d} is not a")
