"""`animata compare`: equal budgets, the threshold crossing, the plot and table, refusals, reuse."""
from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from animata.analysis import compare
from animata.cli.main import main
from animata.errors import UserError


def _history(opt, seed, best_so_far, pop=10, secs=2.0):
    b = np.asarray(best_so_far, dtype=float)
    n = len(b)
    return compare.History(opt, seed, np.arange(1, n + 1) * pop, b, np.arange(1, n + 1) * secs)


# ---- threshold logic on synthetic histories -------------------------------------------------

def test_crossing_is_the_first_generation_at_or_above_the_threshold():
    h = _history("ga", 0, [1, 3, 3, 7, 9], pop=10, secs=2.5)
    assert compare.crossing(h, 3.0) == (20.0, 5.0)  # generation 1 reaches 3 exactly: 2 x 10 evaluations
    assert compare.crossing(h, 4.0) == (40.0, 10.0)
    assert compare.crossing(h, 0.5) == (10.0, 2.5)
    assert compare.crossing(h, 9.5) == (math.inf, math.inf)


def test_summary_medians_default_threshold_and_not_reached():
    hs = [_history("ga", 0, [1, 2, 4, 8]), _history("ga", 1, [1, 1, 1, 2]), _history("ga", 2, [5, 6, 7, 10]),
          _history("cmaes", 0, [2, 2, 2, 2]), _history("cmaes", 1, [1, 1, 1, 1]), _history("cmaes", 2, [0, 3, 3, 3])]
    c = compare.summarize(hs)
    # finals 8, 2, 10, 2, 1, 3 -> median 2.5 -> threshold 1.25
    assert c.threshold == pytest.approx(1.25)
    assert "half the median" in c.threshold_rule
    ga, cm = c.summary["ga"], c.summary["cmaes"]
    assert (ga["final_best_median"], ga["final_best_min"], ga["final_best_max"]) == (8.0, 2.0, 10.0)
    assert ga["reached"] == 3 and ga["evals_to_threshold_median"] == 20.0  # crossings at 20, 40, 10
    assert cm["reached"] == 2 and cm["evals_to_threshold_median"] == 20.0  # 10, never, 20
    assert ga["seconds_to_threshold_median"] == 4.0
    # a given threshold only cmaes seed 0 and ga seeds 0, 2 reach: cmaes median is "never"
    c2 = compare.summarize(hs, threshold=2.0)
    assert c2.threshold_rule == "given"
    assert c2.summary["cmaes"]["reached"] == 2 and c2.summary["cmaes"]["evals_to_threshold_median"] == 20.0
    c3 = compare.summarize(hs, threshold=5.0)
    assert c3.summary["cmaes"]["reached"] == 0 and math.isinf(c3.summary["cmaes"]["evals_to_threshold_median"])
    assert c3.summary["ga"]["reached"] == 2 and c3.summary["ga"]["evals_to_threshold_median"] == 40.0  # 40, never, 10
    assert "not reached" in compare.table_text(c3) and "not reached" in compare.csv_text(c3)
    assert json.loads(compare.json_text(c3))["optimizers"]["cmaes"]["evals_to_threshold_median"] is None


def test_default_threshold_of_negative_fitness_is_not_halved():
    thr, rule = compare.default_threshold([_history("ga", 0, [-5, -4]), _history("ga", 1, [-3, -2])])
    assert thr == pytest.approx(-3.0) and "not halved" in rule


def test_parse_list_refuses_bad_lists():
    assert compare.parse_list("0, 1,2", "seeds", int) == [0, 1, 2]
    for bad in ("", "0,x", "1,1"):
        with pytest.raises(UserError):
            compare.parse_list(bad, "seeds", int)
    with pytest.raises(UserError, match="unknown optimizer"):
        compare.run_configs("ground", ["ga", "pso"], [0])


# ---- a tiny real comparison -----------------------------------------------------------------

def _png_pixels(path):
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    from PIL import Image
    with Image.open(path) as im:
        im.verify()  # checksums and structure
    with Image.open(path) as im:
        return np.asarray(im.convert("RGB")).astype(int)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = tmp_path_factory.mktemp("cmp") / "c"
    argv = ["compare", "ground", "--population", "6", "--generations", "2", "--steps", "30",
            "--seeds", "0,1", "--workers", "1", "--out", str(out)]
    assert main(argv) == 0
    return out, argv


@pytest.mark.slow
def test_tiny_compare_writes_runs_csv_and_equal_budgets(tiny):
    out, _ = tiny
    for o in ("ga", "cmaes"):
        for s in (0, 1):
            assert (out / f"{o}-seed{s}" / "history.csv").is_file()
    rows = list(csv.DictReader((out / "compare.csv").open()))
    assert [r["optimizer"] for r in rows] == ["ga", "cmaes"]
    assert set(rows[0]) == set(compare.CSV_COLUMNS)
    assert all(r["runs"] == "2" and r["evaluations"] == "12" for r in rows)
    # the budgets really were equal: per-generation evaluation counts match, run for run
    per = {(o, s): [int(r["evaluations"]) for r in csv.DictReader((out / f"{o}-seed{s}" / "history.csv").open())]
           for o in ("ga", "cmaes") for s in (0, 1)}
    assert all(v == [6, 6] for v in per.values())
    hs = [compare.load_history(out / f"{o}-seed{s}") for o in ("ga", "cmaes") for s in (0, 1)]
    assert {h.optimizer for h in hs} == {"ga", "cmaes"} and all(h.evaluations[-1] == 12 for h in hs)
    # the csv agrees with a summary recomputed from the runs
    c = compare.summarize(hs)
    for r in rows:
        s = c.summary[r["optimizer"]]
        assert float(r["final_best_median"]) == pytest.approx(s["final_best_median"], rel=1e-5)
        assert float(r["threshold"]) == pytest.approx(c.threshold, rel=1e-5)
        assert float(r["final_best_min"]) <= float(r["final_best_median"]) <= float(r["final_best_max"])
    data = json.loads((out / "compare.json").read_text())
    assert len(data["runs"]) == 4 and data["threshold"] == pytest.approx(c.threshold)


@pytest.mark.slow
def test_tiny_compare_plot_is_a_real_png(tiny):
    out, _ = tiny
    img = _png_pixels(out / "compare.png")
    assert img.shape[0] > 200 and img.shape[1] > 300
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 20  # lines, band, text: not blank
    # both optimizer colours are drawn (tab:blue 1f77b4, tab:orange ff7f0e)
    for rgb in ((0x1f, 0x77, 0xb4), (0xff, 0x7f, 0x0e)):
        assert (np.abs(img - np.array(rgb)).sum(axis=2) < 30).sum() > 50


@pytest.mark.slow
def test_existing_results_are_refused_then_reused(tiny, capsys):
    out, argv = tiny
    with pytest.raises(UserError, match="already holds comparison results"):
        compare.check_out(out, force=False, resume_runs=False)
    assert main(argv) == 2
    before = (out / "ga-seed0" / "history.csv").read_text()
    capsys.readouterr()
    assert main(argv + ["--resume-runs", "--json"]) == 0
    cap = capsys.readouterr()
    assert cap.err.count("reused ") == 4
    assert json.loads(cap.out)["optimizers"]["ga"]["runs"] == 2
    assert (out / "ga-seed0" / "history.csv").read_text() == before
    # a different configuration in the same directory is refused, not silently mixed in
    assert main(argv[:-2] + ["--out", str(out), "--resume-runs", "--steps", "31"]) == 2
    assert main(argv + ["--force", "--resume-runs"]) == 2
