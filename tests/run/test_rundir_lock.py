"""The run-directory lock: exclusive between real processes, released on any exit (SIGKILL
included), a stale run.lock taken over, holder() reporting the live process without disturbing it."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from animata.run import lock as rundir_lock
from animata.errors import UserError

HOLD = ("import sys, time; from animata.run import lock as rundir_lock; "
        "h = rundir_lock.acquire(sys.argv[1], 'holder-test'); print('held', flush=True); time.sleep(60)")


def _holder_process(d: Path) -> subprocess.Popen:
    p = subprocess.Popen([sys.executable, "-c", HOLD, str(d)], stdout=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "held"
    return p


def test_second_acquire_refused_naming_the_live_pid(tmp_path):
    p = _holder_process(tmp_path)
    try:
        info = rundir_lock.holder(tmp_path)
        assert info is not None and info["pid"] == p.pid and info["command"] == "holder-test"
        assert isinstance(info["started"], float) and abs(info["started"] - time.time()) < 120
        assert isinstance(info["host"], str) and info["host"]
        with pytest.raises(UserError, match=f"pid {p.pid}"):
            rundir_lock.acquire(tmp_path, "second")
        # probing did not disturb the holder: its record is unchanged and it still holds the lock
        assert rundir_lock.holder(tmp_path) == info
        with pytest.raises(UserError):
            rundir_lock.acquire(tmp_path, "third")
    finally:
        p.send_signal(signal.SIGKILL)
        p.wait()
    # SIGKILL released it: the stale file is recognised (holder None) and taken over
    assert (tmp_path / "run.lock").is_file()
    assert rundir_lock.holder(tmp_path) is None
    h = rundir_lock.acquire(tmp_path, "after")
    try:
        assert rundir_lock.holder(tmp_path)["pid"] == os.getpid()  # same process, separate descriptor
        doc = json.loads((tmp_path / "run.lock").read_text())
        assert doc["pid"] == os.getpid() and doc["command"] == "after"
    finally:
        rundir_lock.release(h)
    assert rundir_lock.holder(tmp_path) is None


@pytest.mark.slow
def test_release_lets_the_next_process_in(tmp_path):
    h = rundir_lock.acquire(tmp_path, "first")
    code = ("import sys; from animata.run import lock as rundir_lock; from animata.errors import UserError\n"
            "try:\n    rundir_lock.acquire(sys.argv[1], 'x')\nexcept UserError as e:\n    print(e); sys.exit(3)\n")
    r = subprocess.run([sys.executable, "-c", code, str(tmp_path)], capture_output=True, text=True)
    assert r.returncode == 3 and f"pid {os.getpid()}" in r.stdout
    rundir_lock.release(h)
    r = subprocess.run([sys.executable, "-c", code, str(tmp_path)], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout


def test_holder_of_a_folder_without_lock_is_none(tmp_path):
    assert rundir_lock.holder(tmp_path) is None
    assert rundir_lock.holder(tmp_path / "missing") is None
    assert not (tmp_path / "run.lock").exists()  # probing creates nothing
