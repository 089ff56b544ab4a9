"""Long work shows its progress: a live line on a terminal that moves within a generation, one
plain line per generation in logs, nothing with --no-progress. Real `animata evolve` processes."""
import fcntl
import os
import pty
import re
import struct
import subprocess
import sys
import termios
import time

import numpy as np
import pytest

from animata import progress

EVOLVE = [sys.executable, "-m", "animata", "evolve", "ground", "--preset", "quick", "--population", "8",
          "--no-render", "--seed", "0"]


def _in_terminal(argv, env, timeout=600, until: bytes | None = None) -> tuple[int, str]:
    """Run argv with stdout and stderr on a pseudo-terminal of 120 x 30; return (rc, output).
    With `until`, the process is killed once that text has appeared (rc is then 0)."""
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 30, 120, 0, 0))
    p = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=slave, stderr=slave, env=env, close_fds=True)
    os.close(slave)
    chunks, t0 = [], time.monotonic()
    while True:
        try:
            data = os.read(master, 65536)
        except OSError:  # EIO: the child closed the terminal
            break
        if not data:
            break
        chunks.append(data)
        if until is not None and until in b"".join(chunks):
            p.kill()
            p.wait()
            os.close(master)
            return 0, b"".join(chunks).decode("utf-8", "replace")
        if time.monotonic() - t0 > timeout:
            p.kill()
            break
    os.close(master)
    return p.wait(), b"".join(chunks).decode("utf-8", "replace")


def test_live_line_advances_within_one_generation(tmp_path):
    # one generation of 8 x 4 simulations x 300 control steps (5 s simulated): a few seconds on 2
    # free cores (longer on a busy machine, with more redraws), redrawn every 0.02 s
    env = dict(os.environ, ANIMATA_PROGRESS_INTERVAL="0.02")
    # stopped once the generation is over: the closing summary after it is tested in test_summary.py
    rc, out = _in_terminal(EVOLVE + ["--generations", "1", "--steps", "300", "--out", str(tmp_path / "r")], env,
                           timeout=1200, until=b"best fitness")
    assert rc == 0, out[-2000:]
    frames = re.findall(r"gen 0 \(1/1\) +\d+%\|[^|]*\| ([\d.]+)/5 s simulated, gen (\S+) left, run (\S+) left, "
                        r"(\S+) steps/s", out)
    done = [float(f[0]) for f in frames]
    inside = sorted(set(d for d in done if 0 < d < 5))
    assert len(inside) >= 3, f"the line moved {len(inside)} times inside the generation: {frames[:5]}"
    assert done == sorted(done), "simulated seconds went backwards within the generation"
    # the estimates are numbers once the generation has started
    later = [f for f in frames if float(f[0]) > 0]
    assert all(re.fullmatch(r"\d+:\d\d", f[1]) and re.fullmatch(r"\d+:\d\d", f[2]) for f in later), later[:3]
    assert all(float(f[3].replace(",", "")) > 0 for f in later)
    # and the generation's line, printed above the live line
    assert re.search(r"generation 0 \(1/1\): best \S+, mean \S+, best so far \S+; [\d.]+ s, [\d,]+ steps/s", out)


@pytest.mark.slow
def test_not_a_terminal_gives_one_line_per_generation(tmp_path):
    env = dict(os.environ, ANIMATA_PROGRESS_INTERVAL="0")
    r = subprocess.run(EVOLVE + ["--generations", "3", "--steps", "60", "--out", str(tmp_path / "r")],
                       capture_output=True, text=True, timeout=900, env=env)
    assert r.returncode == 0, r.stderr[-2000:]
    lines = [l for l in r.stdout.splitlines() if l.startswith("generation ")]
    assert [l.split(":")[0] for l in lines] == ["generation 0 (1/3)", "generation 1 (2/3)", "generation 2 (3/3)"], \
        r.stdout
    assert "\r" not in r.stdout + r.stderr and "simulated" not in r.stdout + r.stderr
    # the numbers are the run's own
    hist = np.genfromtxt(tmp_path / "r" / "history.csv", delimiter=",", names=True)
    for line, best in zip(lines, hist["best"]):
        assert float(re.search(r": best (\S+),", line).group(1)) == float(f"{best:.4g}")


@pytest.mark.slow
def test_no_progress_is_quiet(tmp_path):
    r = subprocess.run(EVOLVE + ["--generations", "2", "--steps", "30", "--no-progress", "--out", str(tmp_path / "r")],
                       capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "generation 0 (1/2)" not in r.stdout and "simulated" not in r.stderr and r.stderr.strip() == ""


@pytest.mark.slow
def test_progress_does_not_change_the_run(tmp_path):
    """The evaluator's progress callback only observes: same history and best with it as without."""
    from animata import config
    from animata.run import evolve
    from animata.evaluate.local import LocalEvaluator
    cfg = config.build("quick", None, {"run": {"generations": 2, "seed": 3, "workers": 2},
                                      "ga": {"population": 6}, "episode": {"steps": 50}})
    calls = []
    orig = LocalEvaluator.evaluate
    LocalEvaluator.evaluate = lambda self, g, progress=None: orig(self, g, progress=lambda d, t: calls.append((d, t)))
    try:
        evolve(cfg, tmp_path / "with", progress=False)
    finally:
        LocalEvaluator.evaluate = orig
    evolve(cfg, tmp_path / "without", progress=False)
    assert len(calls) == 2 * 50 and calls[-1][0] == calls[-1][1] == 6 * 4 * 50
    for name in ("best.json", "generation0.json"):
        assert (tmp_path / "with" / name).read_text() == (tmp_path / "without" / name).read_text()


def test_interval_and_durations(monkeypatch):
    monkeypatch.setenv(progress.ENV_INTERVAL, "0.25")
    assert progress.interval() == 0.25
    monkeypatch.setenv(progress.ENV_INTERVAL, "soon")
    assert progress.interval() == progress.DEFAULT_INTERVAL
    assert progress.duration(3725) == "1:02:05" and progress.duration(65) == "1:05"
    assert progress.duration(float("nan")) == "?"
