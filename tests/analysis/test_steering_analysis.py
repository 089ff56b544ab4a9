"""animata.analysis.steering: the seeing/blind comparison behind docs/results.md, "Does the light steer?"."""
import pytest

from animata import config
from animata.analysis.steering import markdown, steering_row
from animata.run import evolve

pytestmark = pytest.mark.slow


@pytest.mark.parametrize("gain", [1.0, 8.0])
def test_blind_creature_cannot_tell_pattern_c_from_d(tmp_path, gain):
    """Patterns C and D differ only in the light's sign. Blind (S_L = 0), the creature walks the
    same path in both, so its distance gained toward C's light is exactly the distance D counts
    as fled, negated, and its heading errors add up to 180 degrees. Seeing, with a light that
    reaches the controller, the two differ."""
    cfg = config.build("quick", overrides={"run": {"generations": 1, "seed": 2, "scenario": "ground"},
                                           "ga": {"population": 4}, "episode": {"steps": 90},
                                           "ann": {"light_gain": gain}})
    evolve(cfg, tmp_path / "r", progress=False)
    row = steering_row(tmp_path / "r")
    assert row["light_gain"] == gain and [p["pattern"] for p in row["patterns"]] == ["A", "B", "C", "D"]
    c, d = row["patterns"][2], row["patterns"][3]
    assert c["blind"]["toward_bl"] == pytest.approx(-d["blind"]["toward_bl"], abs=1e-9)
    assert c["blind"]["heading_error_final_deg"] + d["blind"]["heading_error_final_deg"] == pytest.approx(180.0, abs=1e-6)
    assert c["seeing"]["toward_bl"] != pytest.approx(-d["seeing"]["toward_bl"], abs=1e-6)
    table = markdown([row])
    assert table.count("\n") == 2 and "| r | " in table
