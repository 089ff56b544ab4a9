"""The main job as a user runs it: `animata evolve` ends with every animation product."""
import json
import subprocess
import sys

import pytest

pytestmark = pytest.mark.rendering


@pytest.mark.xdist_group("render")
def test_evolve_writes_the_animation_products(tmp_path):
    out = tmp_path / "run"
    # a relative --out, as users type it
    r = subprocess.run([sys.executable, "-m", "animata", "evolve", "ground", "--preset", "quick",
                        "--population", "4", "--generations", "2", "--steps", "40", "--out", "run",
                        "--no-progress"], capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    for name in ("config.toml", "history.csv", "best.json", "best.mp4", "viewer.html", "best.glb"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    pngs = sorted(p.name for p in (out / "plots").glob("*.png"))
    assert {"fitness.png", "trajectory.png", "footfall.png"} <= set(pngs), pngs
    best = json.loads((out / "best.json").read_text())
    assert len(best["genome"]) == best["n_genes"]
    assert "best fitness" in r.stdout
