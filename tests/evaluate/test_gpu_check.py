"""`make gpu-check` runs scripts/gpu_check.py on a GPU; here the same script runs on Warp's CPU device
at a tiny size: the Warp bench and its scaling, the agreement with the C engine on every built-in
scenario, and one study's time to bar on the Warp engine."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("mujoco_warp")
pytestmark = [pytest.mark.slow, pytest.mark.warp]

ROOT = Path(__file__).resolve().parents[2]


def test_gpu_check_script_runs_tiny_on_the_cpu_device(tmp_path):
    out = tmp_path / "gpu-check"
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "gpu_check.py"), "--device", "cpu", "--tiny",
                        "--out", str(out)], capture_output=True, text=True, timeout=1800)
    assert r.returncode == 0, r.stderr[-3000:]
    summary = json.loads((out / "gpu-check.json").read_text())
    assert summary == json.loads(r.stdout.strip().splitlines()[-1])
    assert summary["bench"]["rc"] == 0 and summary["bench"]["result"] is not None
    listed = json.loads(subprocess.run([sys.executable, "-m", "animata", "scenarios", "--json"], capture_output=True,
                                       text=True, timeout=120).stdout)
    names = {s["name"] if isinstance(s, dict) else s for s in listed}
    assert set(summary["agreement"]) == names  # every built-in scenario
    for sc, a in summary["agreement"].items():
        assert a["rc"] == 0 and a["agreement"] is not None, sc
    assert summary["study"]["rc"] == 0
    assert summary["study"]["success_rate"] in (0.0, 1.0)  # one seed: it met the bar or it did not
    assert (out / "study" / "seed-0" / "checks.json").is_file()
