"""Gait metrics against synthetic signals with known answers."""
from __future__ import annotations

import math

import numpy as np
import pytest

from animata.analysis import gait

FPS = 60.0


def _wave(freq, lag_rad, n=8, T=600, amp=0.3, noise=0.0, seed=0):
    """x_k(t) = amp sin(2 pi f t - k lag): joint k + 1 lags joint k by ``lag_rad``."""
    t = np.arange(T) / FPS
    k = np.arange(n)
    x = amp * np.sin(2 * np.pi * freq * t[:, None] - k[None, :] * lag_rad)
    if noise:
        x += noise * np.random.default_rng(seed).standard_normal(x.shape)
    return x


@pytest.mark.parametrize("freq", [0.7, 1.3, 2.9])
def test_dominant_frequency_of_a_known_sine(freq):
    f, per = gait.dominant_frequency(_wave(freq, 0.4, noise=0.05), FPS)
    assert f == pytest.approx(freq, abs=0.02)
    assert np.allclose(per, freq, atol=0.05)


def test_travelling_wave_lag_frequency_and_waves_per_length():
    n, lag = 8, 2 * np.pi / 8  # one full wave over 8 joints spaced 1/8 body length apart
    x = _wave(1.5, lag, n=n, noise=0.02)
    pos = (np.arange(n) + 0.5) / n
    r = gait.body_wave(x, FPS, pos)
    assert r["frequency_hz"] == pytest.approx(1.5, abs=0.02)
    assert np.allclose(r["phase_lag_deg"], 45.0, atol=3.0)
    assert r["waves_per_body_length"] == pytest.approx(1.0, abs=0.05)
    assert r["wave"] == "travelling head-to-tail"
    assert r["collinearity"] < 0.2
    assert r["shared_by"] == 1.0


def test_wave_running_tail_to_head_has_negative_lag():
    x = _wave(1.0, -0.5, n=6)
    r = gait.body_wave(x, FPS, np.linspace(0.1, 0.9, 6))
    assert np.allclose(r["phase_lag_deg"], -np.degrees(0.5), atol=2.0)
    assert r["wave"] == "travelling tail-to-head"
    assert r["waves_per_body_length"] < 0


def test_half_wave_per_body_is_still_travelling():
    n = 8
    x = _wave(2.0, np.pi / n, n=n)
    r = gait.body_wave(x, FPS, np.arange(n) / n)
    assert r["waves_per_body_length"] == pytest.approx(0.5, abs=0.03)
    assert r["wave"] == "travelling head-to-tail"


def test_standing_wave_is_classified_standing():
    # walking-like: the trunk joints in phase, the tail joints in anti-phase (pi between girdles)
    t = np.arange(600) / FPS
    s = np.sin(2 * np.pi * 1.2 * t)
    sign = np.array([1, 1, 1, 1, -1, -1, -1, -1])
    amp = np.array([0.2, 0.3, 0.3, 0.2, 0.2, 0.3, 0.3, 0.2])
    x = s[:, None] * sign * amp + 0.01 * np.random.default_rng(1).standard_normal((600, 8))
    r = gait.body_wave(x, FPS, np.arange(8) / 8)
    assert r["wave"] == "standing"
    assert r["collinearity"] > 0.95
    lags = np.abs(r["phase_lag_deg"])
    assert np.all((lags < 10) | (lags > 170))


def test_still_body_has_no_wave():
    r = gait.body_wave(np.zeros((300, 8)), FPS, np.arange(8) / 8)
    assert r["wave"] == "none"


def test_duty_factor_and_touchdowns_of_a_known_contact_pattern():
    # foot 0: 40 frames on, 60 off, 6 cycles -> duty 0.4, 5 touchdowns after the first stance
    cyc = np.r_[np.ones(40), np.zeros(60)]
    c0 = np.tile(cyc, 6)
    c1 = np.ones(600)  # always down: duty 1, no steps
    c2 = np.zeros(600)
    c3 = c0.copy()
    c3[[10, 20, 30]] = 0  # one-frame flicker during stance must not count as steps
    con = np.stack([c0, c1, c2, c3], axis=1)
    assert np.allclose(gait.duty_factors(con), [0.4, 1.0, 0.0, 0.395])
    assert list(gait.touchdowns(con)) == [5, 0, 0, 5]


def test_contact_events_count_onsets():
    assert gait.events(np.array([0, 0, 2, 3, 0, 1, 0, 0, 1, 1])) == 3
    assert gait.events(np.array([1, 0, 1])) == 2
    assert gait.events(np.zeros(5)) == 0


def test_heading_error_of_a_known_path():
    # moving along +x toward a target on the x axis, first facing 30 deg off, then straight
    T = 100
    pos = np.stack([np.linspace(0, 1, T), np.zeros(T)], axis=1)
    yaw = np.r_[np.full(50, np.radians(30)), np.zeros(50)]
    e = gait.heading_errors(pos, yaw, np.array([10.0, 0.0]))
    assert np.degrees(e[:50]) == pytest.approx(np.full(50, 30.0))
    assert np.degrees(e[50:]) == pytest.approx(np.zeros(50), abs=1e-9)
    # fleeing from the same point: the heading error is 180 - 30 / 180
    ef = gait.heading_errors(pos, yaw, np.array([10.0, 0.0]), flee=True)
    assert np.degrees(ef[0]) == pytest.approx(150.0)
    # target to the left (+y): facing +x is 90 deg off
    e2 = gait.heading_errors(np.zeros((1, 2)), np.zeros(1), np.array([0.0, 5.0]))
    assert np.degrees(e2[0]) == pytest.approx(90.0)


def test_yaw_of_quat():
    for deg in (-170, -45, 0, 30, 120):
        h = math.radians(deg) / 2
        q = np.array([math.cos(h), 0, 0, math.sin(h)])
        assert math.degrees(gait.yaw_of_quat(q)) == pytest.approx(deg)


def test_path_metrics_speed_and_displacement():
    T = 601  # 10 s at 60 Hz
    x = np.linspace(0, 2.0, T)
    com = np.stack([x, np.zeros(T), np.zeros(T)], axis=1)
    m = gait.path_metrics(com, FPS, 0.5, np.array([5.0, 0.0, 0.0]))
    assert m["speed_m_s"] == pytest.approx(0.2)
    assert m["speed_bl_s"] == pytest.approx(0.4)
    assert m["toward_m"] == pytest.approx(2.0)
    assert m["toward_bl"] == pytest.approx(4.0)
    assert m["straightness"] == pytest.approx(1.0)
    assert m["within_1bl_s"] == 0.0 and m["within_1bl_last_half"] == 0.0  # ends 3 m = 6 BL short
    away = gait.path_metrics(com, FPS, 0.5, np.array([5.0, 0.0, 0.0]), flee=True)
    assert away["toward_m"] == pytest.approx(-2.0)


def test_path_metrics_tell_staying_at_the_destination_from_walking_past_it():
    """2 m along x at 0.2 m/s past a target at x = 1 m, BL 0.5 m: within 1 BL from x = 0.5 to 1.5 m,
    i.e. from 2.5 s to 7.5 s = 5 s, and 5 s of the second half's 5 s: 2.5 s, a share of one half."""
    T = 601
    com = np.stack([np.linspace(0, 2.0, T), np.zeros(T), np.zeros(T)], axis=1)
    past = gait.path_metrics(com, FPS, 0.5, np.array([1.0, 0.0, 0.0]))
    assert past["within_1bl_s"] == pytest.approx(5.0, abs=2 / FPS)
    assert past["within_1bl_last_half"] == pytest.approx(0.5, abs=2 / T)
    # the same approach, then circling the target at 0.3 m from 5 s on: the whole second half is near
    x = np.minimum(np.linspace(0, 2.0, T), 1.0 - 0.3)
    ang = np.clip(np.arange(T) - 300, 0, None) * 0.05
    stay = np.stack([np.where(np.arange(T) < 300, x, 1.0 - 0.3 * np.cos(ang)), np.where(np.arange(T) < 300, 0.0,
                     0.3 * np.sin(ang)), np.zeros(T)], axis=1)
    m = gait.path_metrics(stay, FPS, 0.5, np.array([1.0, 0.0, 0.0]))
    assert m["within_1bl_last_half"] == 1.0 and m["final_distance_m"] == pytest.approx(0.3)


def test_cost_of_transport_known_work():
    # 2 N m at 3 rad/s for 10 s = 60 J; m g d = 2 kg * 10 * 3 m = 60 -> CoT 1
    tau = np.full((600, 1), 2.0)
    om = np.full((600, 1), -3.0)
    assert gait.cost_of_transport(tau, om, 1 / 60, 2.0, 10.0, 3.0) == pytest.approx(1.0)
    assert gait.cost_of_transport(tau, om, 1 / 60, 2.0, 10.0, 0.0) == math.inf


def test_gait_classification_rule():
    assert gait.classify_gait(0.01, 0.0, 0.5, 1.0) == "stationary"
    assert gait.classify_gait(0.2, 1.0, 0.0, 0.0) == "swimming"
    assert gait.classify_gait(0.2, 0.0, 0.5, 1.0) == "walking"
    assert gait.classify_gait(0.2, 1.0, 0.5, 1.0) == "walking"  # walking on the bottom
    assert gait.classify_gait(0.2, 0.0, 0.6, 0.0) == "crawling"
    assert gait.classify_gait(0.2, 0.0, 0.1, 0.0) == "other"


# -- on a real (tiny) run ---------------------------------------------------------------------
@pytest.fixture(scope="module")
def tiny_swarm_run(tmp_path_factory):
    from animata import config
    from animata.run import evolve
    out = tmp_path_factory.mktemp("run") / "swarm"
    cfg = config.build("quick", overrides={"run": {"scenario": "swarm", "generations": 1, "workers": 1},
                                           "ga": {"population": 2, "elite": 1}, "episode": {"steps": 40}})
    evolve(cfg, out, progress=False, log=lambda s: None)
    return out


@pytest.mark.slow
def test_replay_variant_reproduces_the_fitness_and_variants_change_only_what_they_say(tiny_swarm_run):
    import json
    from animata.analysis.variants import replay_variant
    best = json.loads((tiny_swarm_run / "best.json").read_text())
    _, t, _ = replay_variant(tiny_swarm_run, 0)
    assert t.meta["pattern_fitness"] == pytest.approx(best["pattern_fitness"][0], rel=1e-12)
    _, tz, _ = replay_variant(tiny_swarm_run, 0, zero_optical=True)
    assert np.all(tz.sensors[..., 0] == 0.0) and np.any(t.sensors[..., 0] != 0.0)
    assert np.array_equal(tz.sensors[..., 2], t.sensors[..., 2])
    _, tb, _ = replay_variant(tiny_swarm_run, 0, blind_to_others=True)
    # without the others the first reading is the destination light alone: it differs
    assert not np.array_equal(tb.sensors[0, :, :, 0], t.sensors[0, :, :, 0])
    _, tg, w = replay_variant(tiny_swarm_run, 0, scenario="ground")
    assert tg.meta["scenario"] == "ground" and tg.meta["trained_in"] == "swarm" and w.n_creatures == 1


@pytest.mark.slow
def test_analyze_cli_json_and_text(tiny_swarm_run, capsys):
    import json
    from animata.cli.main import main
    assert main(["analyze", str(tiny_swarm_run), "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["scenario"] == "swarm" and len(r["creatures"]) == 4
    for c in r["creatures"]:
        for k in ("speed_bl_s", "toward_m", "heading_error_mean_deg", "body_wave", "duty_factor",
                  "obstacle_contact_events", "creature_contact_events", "cost_of_transport", "gait"):
            assert k in c
    sw, toward = r["swarm"], [c["toward_bl"] for c in r["creatures"]]
    assert sw["min_toward_bl"] == min(toward) and sw["creatures_closer"] == sum(t > 0 for t in toward)
    # toward = (start distance - final distance) / body length, creature by creature
    for c in r["creatures"]:
        assert abs(c["toward_m"] - (c["start_distance_m"] - c["final_distance_m"])) < 1e-9
    assert main(["analyze", str(tiny_swarm_run), "--zero-optical"]) == 0
    text = capsys.readouterr().out
    assert "optical sensors zeroed" in text and "creature 3:" in text
    assert main(["analyze", str(tiny_swarm_run), "--pattern", "9"]) == 2
