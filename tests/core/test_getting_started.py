"""examples/00_getting_started.py drives ask / evaluate / tell through animata.load, and its numbers
are `animata evolve`'s: the best fitness of each generation is history.csv's, and the best so far is
best.json's, to the last bit. So the facade is the run loop's pieces, not a copy of them."""
from __future__ import annotations

import csv
import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SIZE = ["--population", "6", "--steps", "40", "--seed", "3", "--workers", "1"]


def _run(args, **kw) -> subprocess.CompletedProcess:
    r = subprocess.run([sys.executable, *map(str, args)], capture_output=True, text=True, timeout=300,
                       env=dict(os.environ, PYTHONUNBUFFERED="1"), **kw)
    assert r.returncode == 0, r.stderr
    return r


@pytest.mark.slow
def test_the_example_gives_animata_evolves_history(tmp_path):
    out = _run([ROOT / "examples" / "00_getting_started.py", *SIZE], cwd=tmp_path).stdout
    gens = re.findall(r"^generation (\d+): best fitness (\S+)$", out, re.M)
    assert [g for g, _ in gens] == ["0", "1"], out
    best = [float(x) for _, x in gens]
    assert all(math.isfinite(b) and b > 0 for b in best), out
    so_far = float(re.search(r"^best so far (\S+)$", out, re.M).group(1))
    assert so_far == max(best)

    run = tmp_path / "run"
    _run(["-m", "animata", "evolve", "ground", "--preset", "quick", "--generations", "2", *SIZE,
          "--no-render", "--no-progress", "--out", run])
    with (run / "history.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert [r["best"] for r in rows] == [f"{b:.6g}" for b in best]
    assert json.loads((run / "best.json").read_text())["fitness"] == so_far  # bit for bit


def test_an_unknown_override_is_refused_in_one_line():
    import animata
    from animata.errors import UserError
    with pytest.raises(UserError, match="unknown override 'popsize'"):
        animata.load("ground", preset="quick", popsize=12)
    with pytest.raises(UserError, match="unknown config key 'ga.popsize'"):
        animata.load("ground", preset="quick", **{"ga.popsize": 12})


def test_short_and_dotted_overrides_reach_the_config():
    from animata.api import overrides_table
    table = overrides_table("water", {"population": 12, "cpg.posture": 0.0, "seed": 4})
    assert table == {"run": {"scenario": "water", "seed": 4}, "ga": {"population": 12}, "cpg": {"posture": 0.0}}
