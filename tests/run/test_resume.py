"""Runs survive crashes: a real `animata evolve` process is killed (SIGKILL) or interrupted
(SIGINT/SIGTERM) mid-run, resumed with --resume, and must end exactly where an uninterrupted run
with the same seed ends: the same history.csv (all columns but the timing ones) and best.json."""
from __future__ import annotations

import csv
import json
import os
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from animata.storage import load_checkpoint

pytestmark = pytest.mark.slow

TIMING = ("seconds", "evals_per_s")
RUN = ["evolve", "ground", "--population", "4", "--steps", "30", "--seed", "11", "--workers", "1",
       "--no-render", "--no-progress"]


def animata(*args, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "animata", *map(str, args)], capture_output=True, text=True,
                          timeout=kw.pop("timeout", 300), **kw)


def start(*args) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "animata", *map(str, args)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def history(d: Path) -> list[dict]:
    """history.csv without the timing columns."""
    with (d / "history.csv").open() as fh:
        return [{k: v for k, v in r.items() if k not in TIMING} for r in csv.DictReader(fh)]


def best(d: Path) -> dict:
    return json.loads((d / "best.json").read_text())


def wait_for_checkpoint(p: subprocess.Popen, d: Path, min_generation: int = 1, timeout: float = 120) -> int:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        assert p.poll() is None, f"the run ended before it could be interrupted: {p.communicate()}"
        try:
            g = load_checkpoint(d)[1]["generation"]
            if g >= min_generation:
                return g
        except Exception:  # not there yet
            pass
        time.sleep(0.01)
    raise AssertionError("no checkpoint appeared")


def assert_same_run(a: Path, b: Path, generations: int) -> None:
    ha, hb = history(a), history(b)
    assert [int(r["generation"]) for r in ha] == list(range(generations))
    assert ha == hb
    ba, bb = best(a), best(b)
    assert ba["genome"] == bb["genome"]  # floats from json: bit for bit
    assert ba == bb


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    """The uninterrupted run, 12 generations."""
    d = tmp_path_factory.mktemp("ref") / "run"
    r = animata(*RUN, "--generations", "12", "--out", d)
    assert r.returncode == 0, r.stderr
    return d


def test_sigkill_mid_run_then_resume_equals_uninterrupted(reference, tmp_path):
    d = tmp_path / "run"
    p = start(*RUN, "--generations", "12", "--out", d)
    g = wait_for_checkpoint(p, d)
    p.send_signal(signal.SIGKILL)
    p.communicate()
    assert p.returncode == -signal.SIGKILL
    done = load_checkpoint(d)[1]["generation"]
    assert g <= done < 12, done  # killed mid-run
    r = animata(*RUN, "--generations", "12", "--out", d, "--resume")
    assert r.returncode == 0, r.stderr
    assert_same_run(d, reference, 12)
    assert not list(d.glob(".*.tmp")) and not (d / "checkpoint.next.npz").exists()


def test_repeated_sigkills_at_random_instants(reference, tmp_path):
    """Killed four times at random instants (so some land inside a generation's writes), resumed
    each time: still the uninterrupted run's history and best genome."""
    d = tmp_path / "run"
    rng = np.random.default_rng(1)
    first = True
    kills = 0
    for _ in range(4):
        p = start(*RUN, "--generations", "12", "--out", d, *([] if first else ["--resume"]))
        try:
            wait_for_checkpoint(p, d, 1 if first else load_checkpoint(d)[1]["generation"] + 1)
        except AssertionError:
            p.communicate()
            break  # finished before we could kill it: nothing more to interrupt
        time.sleep(float(rng.uniform(0.0, 0.4)))
        p.send_signal(signal.SIGKILL)
        p.communicate()
        kills += p.returncode == -signal.SIGKILL
        first = False
        load_checkpoint(d)  # valid after every kill
    assert kills >= 2
    r = animata(*RUN, "--generations", "12", "--out", d, "--resume")
    assert r.returncode == 0, r.stderr
    assert_same_run(d, reference, 12)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_sigint_sigterm_exit_cleanly_with_the_resume_command(sig, reference, tmp_path):
    d = tmp_path / "run"
    p = start(*RUN, "--generations", "12", "--out", d)
    wait_for_checkpoint(p, d)
    p.send_signal(sig)
    out, err = p.communicate(timeout=120)
    assert p.returncode == 128 + sig, (p.returncode, err)
    assert "Traceback" not in err, err
    name = signal.Signals(sig).name
    line = next(l for l in err.splitlines() if l.startswith(f"interrupted by {name}"))
    cmd = line.split("Resume with: ", 1)[1]
    assert cmd == f"animata evolve ground --out {shlex.quote(str(d))} --resume"
    # the checkpoint is valid and agrees with history.csv and best.json
    state, meta = load_checkpoint(d)
    g = meta["generation"]
    assert 1 <= g < 12 and state["generation"] == g
    assert [int(r["generation"]) for r in history(d)] == list(range(g))
    assert json.loads(meta["best"]) == best(d)
    assert f"after {g} generation{'s' if g != 1 else ''} ->" in out
    # the printed command, as printed (plus the display options), finishes the run
    argv = shlex.split(cmd)[1:] + ["--no-render", "--no-progress"]
    r = animata(*argv)
    assert r.returncode == 0, r.stderr
    assert_same_run(d, reference, 12)


@pytest.mark.parametrize("optimizer", ["ga", "cmaes"])
def test_resume_equals_uninterrupted_for_both_optimizers(optimizer, tmp_path):
    args = [*RUN, "--optimizer", optimizer, "--steps", "20"]
    whole, part = tmp_path / "whole", tmp_path / "part"
    assert animata(*args, "--generations", "5", "--out", whole).returncode == 0
    assert animata(*args, "--generations", "2", "--out", part).returncode == 0
    assert len(history(part)) == 2
    r = animata(*args, "--generations", "5", "--out", part, "--resume")
    assert r.returncode == 0, r.stderr
    assert_same_run(part, whole, 5)
    if optimizer != "ga":
        return
    # resuming a finished run changes nothing
    before = {n: (part / n).read_bytes() for n in ("history.csv", "best.json", "checkpoint.json")}
    r = animata(*args, "--generations", "5", "--out", part, "--resume")
    assert r.returncode == 0, r.stderr
    assert {n: (part / n).read_bytes() for n in before} == before


def test_resume_without_generations_keeps_the_stored_count(tmp_path):
    """`--resume` alone (the printed command) continues to the run's own generations, not the
    preset default."""
    d = tmp_path / "run"
    args = [a for a in RUN]
    assert animata(*args, "--generations", "3", "--out", d).returncode == 0
    r = animata("evolve", "ground", "--out", d, "--resume", "--no-render", "--no-progress")
    assert r.returncode == 0, r.stderr
    assert len(history(d)) == 3


def test_resume_after_history_and_best_are_lost(reference, tmp_path):
    """The checkpoint alone is enough: history.csv and best.json are rebuilt from it."""
    d = tmp_path / "run"
    assert animata(*RUN, "--generations", "6", "--out", d).returncode == 0
    os.unlink(d / "history.csv")
    (d / "best.json").write_text("{}")
    r = animata(*RUN, "--generations", "12", "--out", d, "--resume")
    assert r.returncode == 0, r.stderr
    assert_same_run(d, reference, 12)


def test_resume_uses_the_runs_copy_of_a_scenario_file(tmp_path):
    """Editing (here: deleting) the scenario file after the start changes neither the resumed run
    nor its result."""
    src = (Path(__file__).resolve().parents[2] / "animata" / "scenarios" / "ground.toml").read_text()
    one = src.split("[[patterns]]")[0] + "[[patterns]]" + src.split("[[patterns]]")[1]  # pattern A only
    sc = tmp_path / "mine.toml"
    sc.write_text(one)
    args = ["evolve", sc, "--population", "4", "--steps", "30", "--seed", "2", "--workers", "1",
            "--no-render", "--no-progress"]
    whole, part = tmp_path / "whole", tmp_path / "part"
    assert animata(*args, "--generations", "4", "--out", whole).returncode == 0
    assert animata(*args, "--generations", "2", "--out", part).returncode == 0
    assert (part / "scenario.toml").read_text() == one
    sc.unlink()
    r = animata(*args, "--generations", "4", "--out", part, "--resume")
    assert r.returncode == 0, r.stderr
    assert_same_run(part, whole, 4)


def test_a_run_of_a_built_in_scenario_keeps_its_copy_and_replays_in_it(tmp_path):
    """A run of a built-in scenario saves the built-in's text, and the run's world is built from that
    copy: a later change to the built-in (here: the copy edited to stand for the old built-in)
    does not move a run made before it."""
    from animata import config
    from animata.run.rundir import RunDir
    from animata.world.scenario import builtin_dir
    out = tmp_path / "run"
    args = ["evolve", "shore", "--population", "4", "--generations", "1", "--steps", "10", "--workers", "1",
            "--no-render", "--no-progress", "--out", out]
    assert animata(*args).returncode == 0
    text = (out / "scenario.toml").read_text()
    assert text == (builtin_dir() / "shore.toml").read_text()
    run = RunDir(out)
    cfg = config.from_dict(config.read_toml(out / "config.toml"), "test")
    assert run.scenario(cfg).patterns[1].start == pytest.approx([1.9, 0.0])
    (out / "scenario.toml").write_text(text.replace("start = [1.9, 0.0]", "start = [2.6, 0.0]"))
    assert run.scenario(cfg).patterns[1].start == pytest.approx([2.6, 0.0])
    from animata.world.load import load_world
    assert run.world(cfg).initial_qpos(1)[0] == pytest.approx(load_world(cfg).initial_qpos(1)[0] + 0.7)
    # a replay in another world is that world, not the run's copy of its own
    from animata.analysis.variants import replay_variant
    held = Path(__file__).resolve().parents[2] / "examples" / "scenarios" / "shore-heldout.toml"
    _, traj, world = replay_variant(out, 0, scenario=str(held), steps=5)
    assert world.scenario.name == "shore-heldout" and traj.meta["scenario"] == "shore-heldout"
