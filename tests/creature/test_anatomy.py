"""Spine, legs and feet of any creature from the creature convention, and the gait metrics that follow."""
from __future__ import annotations

import math
from pathlib import Path

import mujoco
import pytest

from animata.analysis.anatomy import find_anatomy
from animata.creature.loader import load_creature

ROOT = Path(__file__).resolve().parents[2]
SNAKE = ROOT / "examples" / "creatures" / "snake.xml"
WALKER = ROOT / "examples" / "creatures" / "box_walker.xml"


def _model(path=None):
    info = load_creature(str(path) if path else None)
    return mujoco.MjModel.from_xml_string(info.xml) if path is None else mujoco.MjModel.from_xml_path(str(path))


def test_salamander_spine_legs_and_feet():
    m = _model()
    a = find_anatomy(m, "")
    assert [m.body(b).name for b in a.spine] == ["head", *(f"trunk{i}" for i in range(1, 5)),
                                                 *(f"tail{i}" for i in range(1, 5))]
    assert a.lateral_names == [f"spine{i}_z" for i in range(1, 9)]
    assert a.feet == ["foot_fl", "foot_fr", "foot_hl", "foot_hr"]
    assert {f: [m.body(b).name for b in bs] for f, bs in a.legs.items()}["foot_hl"] == ["leg_hl_upper", "leg_hl_lower"]
    assert a.has_wave


def test_snake_spine_is_found_without_spine_names():
    m = _model(SNAKE)
    a = find_anatomy(m, "")
    assert [m.body(b).name for b in a.spine] == [f"seg{i}" for i in range(6)] + ["fin"]
    # yaw hinges only, and only driven ones (the fin's passive hinge is not a CPG joint)
    assert a.lateral_names == [f"j{i}_z" for i in range(1, 6)]
    assert a.feet == [] and a.legs == {} and a.has_wave


def test_box_walker_has_legs_and_a_reason_for_no_wave():
    m = _model(WALKER)
    a = find_anatomy(m, "")
    assert [m.body(b).name for b in a.spine] == ["trunk"]
    assert sorted(a.legs) == ["foot_fl", "foot_fr", "foot_hl", "foot_hr"]
    assert not a.has_wave and "no spine" in a.wave_reason and "leg" in a.wave_reason


@pytest.fixture(scope="module")
def walker_run(tmp_path_factory):
    from run_fixture import tiny_run
    return tiny_run(tmp_path_factory.mktemp("walker") / "run", creature=str(WALKER), steps=120, video=False)


def test_box_walker_run_gets_limb_metrics_and_says_why_no_wave(walker_run, capsys):
    from animata.analysis.report import analyze_run
    from animata.cli.main import main
    c = analyze_run(walker_run)["creatures"][0]
    assert set(c["duty_factor"]) == {"foot_fl", "foot_fr", "foot_hl", "foot_hr"}
    assert all(0.0 <= v <= 1.0 for v in c["duty_factor"].values()) and max(c["duty_factor"].values()) > 0
    assert math.isfinite(c["touchdowns_hz"]) and math.isfinite(c["speed_bl_s"])
    w = c["body_wave"]
    assert w["wave"] == "none" and "no spine" in w["reason"]
    assert main(["analyze", str(walker_run)]) == 0
    text = capsys.readouterr().out
    assert "no spine" in text and "duty factors" in text and "foot_fl" in text
    # the products name the creature by its file
    import pygltflib
    facts = pygltflib.GLTF2().load(str(walker_run / "best.glb")).asset.extras["facts"]
    assert facts["creature"] == "box_walker.xml" and set(facts["duty_factor"]) == set(c["duty_factor"])
