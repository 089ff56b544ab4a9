"""A finished run says what emerged: the closing summary of `animata evolve` and `animata render`
holds the numbers of `animata analyze --json` for the same run, and how to open each product."""
import json
import re
import subprocess
import sys

import pytest

from animata.cli import summary


def animata(*argv, cwd=None):
    return subprocess.run([sys.executable, "-m", "animata", *map(str, argv)], capture_output=True, text=True,
                          timeout=600, cwd=cwd)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("summary") / "run"
    r = animata("evolve", "ground", "--preset", "quick", "--population", "6", "--generations", "2",
                "--steps", "150", "--seed", "2", "--no-render", "--out", out)
    assert r.returncode == 0, r.stderr[-2000:]
    return out, r.stdout


def _analyze(out, *extra):
    r = animata("analyze", out, "--all-patterns", "--json", *extra)
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads(r.stdout)


def _printed(stdout: str) -> list[tuple[str, str, str, str]]:
    """(gait, speed, toward, final heading error) of each printed pattern row, best and gen 0 in turn."""
    return re.findall(r"^ +(?:pattern \S+|gen 0) +(\S+) +(\S+) BL/s +(\S+) BL (?:toward|away from) the light"
                      r" +final heading error (\S+) deg", stdout, re.M)


@pytest.mark.slow
def test_summary_numbers_equal_analyze_json(run):
    out, stdout = run
    best, base = _analyze(out), _analyze(out, "--genome", "generation0")
    assert len(best) == 4
    # the printed rows: best of pattern k, then generation 0's best of pattern k
    rows = _printed(stdout)
    assert len(rows) == 8, stdout
    for k in range(4):
        for got, a in ((rows[2 * k], best[k]), (rows[2 * k + 1], base[k])):
            c = a["creatures"][0]
            assert got == (c["gait"], f"{c['speed_bl_s']:.3g}", f"{c['toward_bl']:+.2f}",
                           f"{c['heading_error_final_deg']:.0f}"), (got, k)
    # the head: the best's generation and fitness, and generation 0's best fitness
    assert re.search(rf"best of generation {best[0]['generation']}, fitness {best[0]['fitness']:.5g} "
                     rf"\(generation 0's best {base[0]['fitness']:.5g}, x", stdout), stdout
    # summary.json holds the same values unrounded
    data = json.loads((out / "summary.json").read_text())
    for side, ref in ((data["best"], best), (data["generation0"]["patterns"], base)):
        for h, a in zip(side, ref):
            c = a["creatures"][0]
            assert (h["gait"], h["speed_bl_s"], h["toward_bl"], h["heading_error_final_deg"]) == \
                (c["gait"], c["speed_bl_s"], c["toward_bl"], c["heading_error_final_deg"])
    assert data["fitness"] == best[0]["fitness"] and data["generation0"]["fitness"] == base[0]["fitness"]
    # --no-render: nothing to open, and how to make it
    assert f"open: nothing rendered; write the products with: animata render {out}" in stdout


@pytest.mark.slow
def test_render_ends_with_the_summary_and_each_product_once(run):
    out, _ = run
    r = animata("render", out, "--no-video", "--force")
    assert r.returncode == 0, r.stderr[-2000:]
    assert "what emerged: ground" in r.stdout and len(_printed(r.stdout)) == 8
    viewer = (out / "viewer.html").resolve().as_uri()
    assert f"viewer   open {viewer} in a browser" in r.stdout
    assert re.search(rf"^  glTF     {re.escape(str((out / 'best.glb').resolve()))}  \(", r.stdout, re.M)
    for name in ("viewer.html", "best.glb"):  # the product list is printed once, not twice
        assert (r.stdout + r.stderr).count(name) == 1, (name, r.stdout, r.stderr)


def test_blender_line_only_when_the_command_is_registered(tmp_path, monkeypatch):
    (tmp_path / "best.glb").write_bytes(b"glb")
    monkeypatch.setattr(summary, "blender_command_exists", lambda: False)
    assert "animata blender" not in "\n".join(summary.open_lines(tmp_path))
    monkeypatch.setattr(summary, "blender_command_exists", lambda: True)
    assert f"(animata blender {tmp_path})" in "\n".join(summary.open_lines(tmp_path))
    from animata.cli.main import COMMANDS
    import importlib.util
    registered = "blender" in COMMANDS and importlib.util.find_spec("animata.cli.blender") is not None
    monkeypatch.undo()
    assert summary.blender_command_exists() == registered


def test_swarm_and_obstacles_headline_sums_contacts():
    r = {"pattern": 0, "pattern_name": "A", "pattern_fitness": 1.0, "flee": False,
         "creatures": [{"gait": "walking", "speed_bl_s": 0.2, "toward_bl": 1.0, "heading_error_final_deg": 10.0,
                        "obstacle_contact_events": 2, "creature_contact_events": 3},
                       {"gait": "crawling", "speed_bl_s": 0.4, "toward_bl": 2.0, "heading_error_final_deg": 30.0,
                        "obstacle_contact_events": 1, "creature_contact_events": 3}]}
    h = summary.headline(r, obstacles=True)
    assert h["gait"] == "walking/crawling" and h["speed_bl_s"] == pytest.approx(0.3)
    assert h["toward_bl"] == 1.5 and h["heading_error_final_deg"] == 20.0
    assert h["obstacle_contact_events"] == 3 and h["creature_contact_events"] == 6 and h["creatures"] == 2
    assert "obstacle contacts 3, creature contacts 6" in summary.row(h)
    assert "obstacle_contact_events" not in summary.headline(r)
