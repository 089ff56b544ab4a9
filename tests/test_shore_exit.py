"""The measurement behind docs/results.md, "why water -> land fails": a push the size of a swim's
thrust cannot beach the salamander, a push of about 10 N can (examples/shore_push.py)."""
import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _push_module():
    spec = importlib.util.spec_from_file_location("shore_push", ROOT / "examples" / "shore_push.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_near_start_is_afloat_under_water_0_7_m_off_the_waterline():
    from animata.world import scenario as scenario_mod
    sc = scenario_mod.load(str(ROOT / "examples" / "scenarios" / "shore-b-near.toml"))
    (b,) = sc.patterns
    assert b.name == "B" and sc.has_water and b.start_z < sc.water_surface
    waterline_x = (0.5 - sc.water_surface) / 0.36397  # the ramp falls tan(20 deg) from (0, 0.5)
    assert 0.6 < b.start[0] - waterline_x < 0.8
    assert sc.config["cpg"]["medium_synapses"] is True


@pytest.mark.parametrize("force,out", [(0.5, False), (10.0, True)])
def test_a_swim_sized_push_leaves_it_in_the_water_and_ten_newtons_beach_it(force, out):
    push = _push_module().push
    head_x, head_z, above, _ = push(force, 12.0, 1000.0)
    assert head_x < 1.0  # it moved toward the beach either way
    if out:
        assert above >= 5 and head_z > 0.43 and head_x < 0.3  # a third of it out, head at the waterline
    else:
        assert above == 0 and head_z < 0.4 and head_x > 0.4  # stopped under water on the ramp


def test_the_open_water_glide_at_0_2_n_is_as_slow_as_the_evolved_swimmers():
    _, _, _, glide = _push_module().push(0.2, 6.0, 1000.0, start_x=6.0)
    assert 0.05 < glide < 0.15  # m/s; the evolved swimmers cover 0.05-0.14 m/s
