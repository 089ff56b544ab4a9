"""`animata analyze DIR --by-sight`: the bars of docs/results.md from the seeing, blind-to-the-others
and zeroed replays, on real tiny runs, against the separate `analyze` replays it stands for."""
import json
import math

import pytest

from animata.analysis import by_sight
from animata.cli.main import main


def _swarm_report(events: int, toward: list[float], length: float = 0.3) -> dict:
    creatures = [{"toward_bl": t, "final_distance_m": 1.0} for t in toward]
    return {"pattern": 0, "pattern_name": "A", "body_length_m": length, "creatures": creatures,
            "swarm": {"creature_contact_events_total": events, "min_toward_bl": min(toward),
                      "mean_toward_bl": sum(toward) / len(toward), "creatures_closer": sum(t > 0 for t in toward)}}


def _single_report(final_m: float, events: int, length: float = 0.3) -> dict:
    return {"pattern": 0, "pattern_name": "A", "body_length_m": length,
            "creatures": [{"final_distance_m": final_m, "min_distance_m": final_m, "obstacle_contact_events": events}]}


def test_the_swarm_rule_needs_every_creature_closer_and_five_times_the_contacts_blind():
    closer = [0.1, 0.2, 0.3, 0.4]
    row = by_sight.swarm_pattern(_swarm_report(10, closer), _swarm_report(50, closer), _swarm_report(0, closer))
    assert row["contact_ratio"] == 5.0 and row["passes"]
    row = by_sight.swarm_pattern(_swarm_report(10, closer), _swarm_report(49, closer), _swarm_report(0, closer))
    assert row["contact_ratio"] == pytest.approx(4.9) and not row["passes"]
    # 0 against 0: nothing was avoided
    row = by_sight.swarm_pattern(_swarm_report(0, closer), _swarm_report(0, closer), _swarm_report(0, closer))
    assert row["contact_ratio"] is None and not row["apart_by_sight"] and not row["passes"]
    assert by_sight.ratio_text(row["contact_events"]) == "-"
    row = by_sight.swarm_pattern(_swarm_report(0, closer), _swarm_report(3, closer), _swarm_report(0, closer))
    assert row["contact_ratio"] is None and by_sight.ratio_text(row["contact_events"]) == "inf" and row["passes"]
    # one creature a hair farther off fails the pattern
    row = by_sight.swarm_pattern(_swarm_report(0, [0.1, 0.2, 0.3, -0.01]), _swarm_report(300, closer),
                                 _swarm_report(0, closer))
    assert row["apart_by_sight"] and not row["every_creature_closer"] and not row["passes"]
    assert by_sight.verdict("swarm", [{"passes": True}, {"passes": False}])["bar_met"] is False
    assert by_sight.verdict("swarm", [{"passes": True}, {"passes": True}])["bar_met"] is True


def test_the_single_rule_needs_arrival_seeing_and_a_worse_blind_replay():
    L = 0.3  # final distances in m; 1 BL = 0.3 m
    assert by_sight.single_pattern(_single_report(0.29, 0), _single_report(0.9, 0))["passes"]
    assert not by_sight.single_pattern(_single_report(0.31, 0), _single_report(0.9, 0))["passes"]
    # blind arrives too: it must collide more for the arrival to be by sight
    assert not by_sight.single_pattern(_single_report(0.1, 2), _single_report(0.2, 2))["passes"]
    assert by_sight.single_pattern(_single_report(0.1, 2), _single_report(0.2, 3))["passes"]
    row = by_sight.single_pattern(_single_report(0.15, 0, L), _single_report(0.6, 0, L))
    assert row["final_bl"] == {"seeing": pytest.approx(0.5), "zero_optical": pytest.approx(2.0)}
    # two of three patterns are enough, one of three is not
    assert by_sight.verdict("single", [{"passes": p} for p in (True, True, False)])["bar_met"]
    assert not by_sight.verdict("single", [{"passes": p} for p in (True, False, False)])["bar_met"]
    assert by_sight.verdict("single", [])["bar_met"] is False


@pytest.fixture(scope="module")
def tiny_runs(tmp_path_factory):
    from animata import config
    from animata.run import evolve
    root = tmp_path_factory.mktemp("by-sight")
    runs = {}
    for name in ("swarm", "obstacle"):
        cfg = config.build("quick", overrides={"run": {"scenario": name, "generations": 1, "workers": 1},
                                               "ga": {"population": 2, "elite": 1}, "episode": {"steps": 40}})
        evolve(cfg, root / name, progress=False, log=lambda s: None)
        runs[name] = root / name
    return runs


def _analyze(capsys, run, *flags):
    assert main(["analyze", str(run), "--all-patterns", "--json", "--no-progress", *flags]) == 0
    return json.loads(capsys.readouterr().out)


@pytest.mark.slow
def test_by_sight_on_a_swarm_run_is_the_three_replays_and_the_rule(tiny_runs, capsys):
    run = tiny_runs["swarm"]
    assert main(["analyze", str(run), "--by-sight", "--json", "--steps", "60"]) == 0
    res = json.loads(capsys.readouterr().out)
    see = _analyze(capsys, run, "--steps", "60")
    blind = _analyze(capsys, run, "--steps", "60", "--blind-to-others")
    zeroed = _analyze(capsys, run, "--steps", "60", "--zero-optical")
    assert res["kind"] == "swarm" and res["steps"] == 60 and len(res["rows"]) == len(see) == 2
    for row, s, b, z in zip(res["rows"], see, blind, zeroed):
        assert row["contact_events"] == {"seeing": s["swarm"]["creature_contact_events_total"],
                                         "blind_to_others": b["swarm"]["creature_contact_events_total"],
                                         "zero_optical": z["swarm"]["creature_contact_events_total"]}
        assert row["mean_toward_bl"]["blind_to_others"] == b["swarm"]["mean_toward_bl"]
        assert row["mean_toward_bl"]["zero_optical"] == z["swarm"]["mean_toward_bl"]
        assert row["creatures_closer"] == sum(c["toward_bl"] > 0 for c in s["creatures"])
        assert row["within_1bl_last_half"] == pytest.approx(
            sum(c["within_1bl_last_half"] for c in s["creatures"]) / 4, rel=1e-12)
        e = row["contact_events"]
        assert row["contact_ratio"] == (e["blind_to_others"] / e["seeing"] if e["seeing"] else None)
        assert row["passes"] == (row["creatures_closer"] == 4 and e["blind_to_others"] > 0
                                 and e["blind_to_others"] >= 5 * e["seeing"])
    assert res["bar_met"] == all(r["passes"] for r in res["rows"])
    # examples/by_sight_table.py: one docs row per pattern, its cells those of the report
    import importlib.util
    from pathlib import Path
    spec = importlib.util.spec_from_file_location(
        "by_sight_table", Path(__file__).resolve().parents[2] / "examples" / "by_sight_table.py")
    table = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(table)
    md = table.rows("r|N=4", res)
    assert len(md) == 2
    for line, row in zip(md, res["rows"]):
        cells = [c.strip() for c in line.strip("|").split("|")]
        e = row["contact_events"]
        assert cells[:3] == ["r", "N=4", row["pattern_name"]]
        assert cells[3] == f"{e['seeing']} / {e['blind_to_others']} / {e['zero_optical']}"
        assert cells[4] == by_sight.ratio_text(e)
        assert cells[-1] == ("yes" if row["passes"] else "no")
    assert main(["analyze", str(run), "--by-sight", "--steps", "60", "--no-progress"]) == 0
    out = capsys.readouterr().out
    lines = out.splitlines()  # title, two header lines, a line per pattern, the bar
    assert len(lines) == 6 and lines[3].startswith("A ") and lines[4].startswith("B ")
    assert lines[-1].startswith("bar (every creature ends closer") and lines[-1].endswith(
        f"{res['patterns_passing']} of 2 patterns pass")


@pytest.mark.slow
def test_by_sight_on_a_lone_creature_is_seeing_against_zeroed(tiny_runs, capsys):
    run = tiny_runs["obstacle"]
    assert main(["analyze", str(run), "--by-sight", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    see, zeroed = _analyze(capsys, run), _analyze(capsys, run, "--zero-optical")
    assert res["kind"] == "single" and len(res["rows"]) == len(see) and res["needed"] == math.ceil(2 * len(see) / 3)
    for row, s, z in zip(res["rows"], see, zeroed):
        L = s["body_length_m"]
        assert row["final_bl"]["seeing"] == pytest.approx(s["creatures"][0]["final_distance_m"] / L, rel=1e-12)
        assert row["final_bl"]["zero_optical"] == pytest.approx(z["creatures"][0]["final_distance_m"] / L, rel=1e-12)
        assert row["obstacle_contact_events"]["zero_optical"] == z["creatures"][0]["obstacle_contact_events"]
    # 40 steps is 0.7 s: nobody arrives, and the report says so
    assert not any(r["arrives"] for r in res["rows"]) and res["bar_met"] is False


@pytest.mark.slow
def test_by_sight_refuses_what_it_cannot_answer(tiny_runs, capsys, tmp_path):
    run = tiny_runs["obstacle"]
    assert main(["analyze", str(run), "--by-sight", "--zero-optical"]) == 2
    err = capsys.readouterr().err
    assert "drop --zero-optical" in err and "Traceback" not in err and err.count("\n") == 1
    dark = tmp_path / "dark.toml"
    dark.write_text('name = "dark"\n[[patterns]]\nname = "A"\nstart = [0.0, 0.0]\nyaw_deg = 0.0\n'
                    'lights = [{ pos = [1.0, 0.0, 0.15], brightness = -1.0 }]\n')
    assert main(["analyze", str(run), "--by-sight", "--scenario", str(dark)]) == 2
    err = capsys.readouterr().err
    assert "has no destination" in err and "Traceback" not in err
