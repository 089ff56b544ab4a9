"""Checkpoint files: atomic, checksummed, pickle-free, crash-safe at every instant; and the memory
estimate that refuses impossible runs up front."""
from __future__ import annotations

import hashlib
import json
import os
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from animata import config
from animata.errors import UserError
from animata.storage import NEXT_NPZ, atomic_write_text, load_checkpoint, save_checkpoint

ROOT = Path(__file__).resolve().parents[2]


def _state(k: int) -> dict:
    rng = np.random.default_rng(k)
    return {"optimizer": "ga", "generation": k, "population": rng.uniform(-1, 1, (6, 50)),
            "best_fitness": -np.inf if k == 0 else float(k) / 3, "neuron_slices": np.arange(8).reshape(4, 2),
            "rng": json.dumps(rng.bit_generator.state)}


def _same(a: dict, b: dict) -> None:
    assert set(a) == set(b)
    for k in a:
        if isinstance(a[k], np.ndarray):
            assert a[k].dtype == b[k].dtype and np.array_equal(a[k], b[k]), k
        else:
            assert a[k] == b[k] and type(a[k]) is type(b[k]), (k, a[k], b[k])


def test_roundtrip_is_exact_and_files_are_plain(tmp_path):
    for k in (0, 1, 2):
        st = _state(k)
        save_checkpoint(tmp_path, st, {"generation": k, "config_sha": "x" * 64})
        got, meta = load_checkpoint(tmp_path)
        _same(st, got)
        assert meta == {"generation": k, "config_sha": "x" * 64}
    names = sorted(os.listdir(tmp_path))
    assert names == ["checkpoint.json", "checkpoint.npz"], names  # no temp files, no .next left over
    doc = json.loads((tmp_path / "checkpoint.json").read_text())
    assert doc["sha256"] == hashlib.sha256((tmp_path / "checkpoint.npz").read_bytes()).hexdigest()
    # the npz holds only plain arrays: it loads with pickle disabled
    with np.load(tmp_path / "checkpoint.npz", allow_pickle=False) as z:
        assert sorted(z.files) == ["neuron_slices", "population"]
    mode = (tmp_path / "checkpoint.json").stat().st_mode & 0o777
    umask = os.umask(0)
    os.umask(umask)
    assert mode == 0o666 & ~umask  # as open() would create it, not mkstemp's 0600


def test_crash_between_commit_and_rename_is_recovered(tmp_path):
    """The json is the commit point: new json + checkpoint.next.npz (old checkpoint.npz) loads the new."""
    save_checkpoint(tmp_path, _state(1), {"generation": 1})
    old_npz = (tmp_path / "checkpoint.npz").read_bytes()
    save_checkpoint(tmp_path, _state(2), {"generation": 2})
    # reconstruct the instant after step 2 of save_checkpoint: json new, npz old, next = new arrays
    os.replace(tmp_path / "checkpoint.npz", tmp_path / NEXT_NPZ)
    (tmp_path / "checkpoint.npz").write_bytes(old_npz)
    got, meta = load_checkpoint(tmp_path)
    assert meta["generation"] == 2
    _same(_state(2), got)


def test_crash_before_commit_keeps_the_previous_checkpoint(tmp_path):
    save_checkpoint(tmp_path, _state(1), {"generation": 1})
    json1 = (tmp_path / "checkpoint.json").read_bytes()
    npz1 = (tmp_path / "checkpoint.npz").read_bytes()
    save_checkpoint(tmp_path, _state(2), {"generation": 2})
    # the instant after step 1: new arrays in .next, json and npz still the previous ones
    os.replace(tmp_path / "checkpoint.npz", tmp_path / NEXT_NPZ)
    (tmp_path / "checkpoint.npz").write_bytes(npz1)
    (tmp_path / "checkpoint.json").write_bytes(json1)
    got, meta = load_checkpoint(tmp_path)
    assert meta["generation"] == 1
    _same(_state(1), got)


_HAMMER = r"""
import sys, numpy as np
sys.path.insert(0, sys.argv[2])
from test_checkpoint import _state
from animata.storage import save_checkpoint
from pathlib import Path
d = Path(sys.argv[1])
k = 0
print("ready", flush=True)
while True:
    k += 1
    save_checkpoint(d, _state(k % 50), {"generation": k % 50})
"""


@pytest.mark.slow
def test_sigkill_at_random_instants_never_leaves_a_broken_checkpoint(tmp_path):
    """A process saving checkpoints in a loop is SIGKILLed 12 times at random instants: every time,
    what is on disk loads and is one complete checkpoint (its arrays belong to its generation)."""
    save_checkpoint(tmp_path, _state(0), {"generation": 0})
    rng = np.random.default_rng(0)
    seen = set()
    for _ in range(12):
        p = subprocess.Popen([sys.executable, "-c", _HAMMER, str(tmp_path), str(Path(__file__).resolve().parent)],
                             stdout=subprocess.PIPE, text=True)
        assert p.stdout.readline().strip() == "ready"
        time.sleep(float(rng.uniform(0.02, 0.25)))
        p.send_signal(signal.SIGKILL)
        p.wait()
        p.stdout.close()
        assert p.returncode == -signal.SIGKILL
        got, meta = load_checkpoint(tmp_path)
        _same(_state(meta["generation"]), got)
        seen.add(meta["generation"])
    assert len(seen) > 3  # the kills really landed at different points of the loop


@pytest.mark.slow
def test_every_generation_leaves_a_valid_checkpoint(tmp_path):
    from animata.run import evolve
    cfg = config.build("paper", None, {"run": {"seed": 5, "generations": 3, "workers": 1},
                                       "ga": {"population": 4}, "episode": {"steps": 20}})
    snaps = []
    import animata.run.loop as run_mod
    real = run_mod.save_checkpoint

    def spy(run_dir, state, meta):  # a real save, then a real load of what was just written
        real(run_dir, state, meta)
        snaps.append(load_checkpoint(run_dir))
    run_mod.save_checkpoint = spy
    try:
        evolve(cfg, tmp_path / "run", progress=False)
    finally:
        run_mod.save_checkpoint = real
    assert [m["generation"] for _, m in snaps] == [1, 2, 3]
    for st, m in snaps:
        assert st["generation"] == m["generation"] and len(m["history"]) == m["generation"]
        assert json.loads(m["best"])["generation"] < m["generation"]


def test_atomic_write_replaces_whole_or_not_at_all(tmp_path):
    p = tmp_path / "f.txt"
    atomic_write_text(p, "old")
    with pytest.raises(FileNotFoundError):
        atomic_write_text(tmp_path / "missing-dir" / "f.txt", "x")
    assert p.read_text() == "old"
    atomic_write_text(p, "new" * 1000)
    assert p.read_text() == "new" * 1000
    assert sorted(os.listdir(tmp_path)) == ["f.txt"]


# -- memory ------------------------------------------------------------------------------
_MEASURE = r"""
import resource, sys, json
from animata import config
from animata.control.controller import layout_for
from animata.evolve import registry
from animata.run.memory import memory_estimate
from animata.world.load import load_world
from animata.evaluate.local import LocalEvaluator
scen, pop = sys.argv[1], int(sys.argv[2])
cfg = config.build("paper", None, {"run": {"scenario": scen, "workers": 1}, "ga": {"population": pop},
                                   "episode": {"steps": 3}})
def status(key):  # bytes of one /proc/self/status field
    with open("/proc/self/status") as f:
        return next(int(l.split()[1]) * 1024 for l in f if l.startswith(key + ":"))
w = load_world(cfg)
# the peak of the evaluation alone: reset the high-water mark once the interpreter, numpy and MuJoCo
# are loaded (Linux: 5 > clear_refs sets VmHWM to the current RSS)
with open("/proc/self/clear_refs", "w") as f:
    f.write("5")
base = status("VmRSS")
opt = registry.make(cfg, layout_for(w, cfg))
ev = LocalEvaluator(w, cfg, pop)
ev.evaluate(opt.ask())
e = memory_estimate(cfg, w)
print(json.dumps({"peak": status("VmHWM") - base,
                  "estimate": e["threads"] + e["simulations"] + e["controller"] + e["optimizer"]}))
"""


def _measure(scenario: str, pop: int) -> dict:
    r = subprocess.run([sys.executable, "-c", _MEASURE, scenario, str(pop)], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["ground", "water"])
def test_memory_estimate_matches_a_real_evaluation(scenario):
    """Memory per extra individual: the estimate's slope is between 0.8 and 6 times the slope of the
    peak RSS of real evaluations (fresh processes with 100 and 500 individuals; the slope cancels
    what the interpreter, numpy and MuJoCo take whatever the population). The estimate counts every
    allocated buffer; a 3-step episode leaves some of their pages untouched, and how many are resident
    depends on the machine's allocator and page settings, hence the room above (measured 1.2-1.6 here,
    5.0 on another machine of the same kind)."""
    lo, hi = _measure(scenario, 100), _measure(scenario, 500)
    measured = (hi["peak"] - lo["peak"]) / 400
    estimated = (hi["estimate"] - lo["estimate"]) / 400
    assert measured > 0
    # never much below what is really used (that would let an impossible run start), and not far above
    assert 0.8 <= estimated / measured <= 6.0, (estimated, measured)


def test_estimate_uses_the_compiled_model():
    import mujoco
    from animata.run.memory import memory_estimate
    from animata.world.load import load_world
    cfg = config.build("paper", None, {"run": {"workers": 2}, "ga": {"population": 10}})
    w = load_world(cfg)
    e = memory_estimate(cfg, w)
    d = mujoco.MjData(w.model)
    assert e["threads"] == 2 * (d.nbuffer + d.narena)
    assert e["nsim"] == 10 * len(w.scenario.patterns)
    cfg2 = config.build("paper", None, {"run": {"workers": 2}, "ga": {"population": 20}})
    e2 = memory_estimate(cfg2, w)
    assert e2["simulations"] == 2 * e["simulations"] and e2["controller"] == 2 * e["controller"]


def test_absurd_population_is_refused_before_allocating():
    from animata.run.memory import estimate_memory
    from animata.world.load import load_world
    cfg = config.build("paper", None, {"ga": {"population": 10**7}})
    w = load_world(cfg)
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    with pytest.raises(UserError, match=r"run would need about \d+\.\d GiB for 40000000 simulations"):
        estimate_memory(cfg, w)
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before < 200 * 1024  # KiB: nothing big
    small = config.build("paper", None, {"ga": {"population": 8}})
    assert 0 < estimate_memory(small, w) < 2**30


def test_a_save_after_a_crash_between_commit_and_rename_keeps_the_committed_checkpoint(tmp_path, monkeypatch):
    """Crash 1 lands after checkpoint.json (generation 2) is committed but before its arrays are
    renamed into place; the next save (generation 3) then crashes before its own commit. What is
    on disk must still load as generation 2, whose arrays then exist only as checkpoint.next.npz
    unless the second save finished the first commit before writing its own arrays."""
    from animata import storage
    save_checkpoint(tmp_path, _state(1), {"generation": 1})
    real_replace = storage.os.replace

    def crash_on_rename(src, dst):
        if str(src).endswith(storage.NEXT_NPZ):
            raise KeyboardInterrupt  # the process dies here
        return real_replace(src, dst)
    monkeypatch.setattr(storage.os, "replace", crash_on_rename)
    with pytest.raises(KeyboardInterrupt):
        save_checkpoint(tmp_path, _state(2), {"generation": 2})
    monkeypatch.setattr(storage.os, "replace", real_replace)
    real_text = storage.atomic_write_text

    def crash_on_commit(path, text):
        raise KeyboardInterrupt
    monkeypatch.setattr(storage, "atomic_write_text", crash_on_commit)
    with pytest.raises(KeyboardInterrupt):
        save_checkpoint(tmp_path, _state(3), {"generation": 3})
    monkeypatch.setattr(storage, "atomic_write_text", real_text)
    got, meta = load_checkpoint(tmp_path)
    assert meta["generation"] == 2
    _same(_state(2), got)
