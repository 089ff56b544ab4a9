"""Integrator/substep choice, free fall and the restitution mapping, measured."""

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from animata.creature import load_creature
from animata.creature import physics as P

SNAKE = Path(__file__).resolve().parents[2] / "examples" / "creatures" / "snake.xml"


@pytest.fixture(scope="module")
def sal():
    return load_creature()


def test_default_setting_is_the_documented_one():
    assert (P.DEFAULT_INTEGRATOR, P.DEFAULT_SUBSTEPS) == ("euler", 4)
    assert P.DEFAULT_TIMESTEP == pytest.approx(1 / 240)
    assert P.CONTACT_TIMECONST >= 2 * P.DEFAULT_TIMESTEP  # MuJoCo would clamp it otherwise


@pytest.mark.parametrize("seed", [0, 1])
def test_default_setting_is_stable_under_random_square_wave_drive(sal, seed):
    model, data = P.ground_scene(sal)
    r = P.random_drive(model, data, P.DEFAULT_SUBSTEPS, seconds=20.0, seed=seed)
    assert r["warnings"] == 0
    assert r["finite"]
    assert r["max_qvel"] < 100.0  # measured 32-36 rad/s (a leg whipping at its joint limit)
    assert r["max_penetration_m"] < 0.06  # measured 29 mm worst case


def test_default_setting_keeps_a_margin_at_double_torque(sal):
    model, data = P.ground_scene(sal)
    model.actuator_gear[:, 0] *= 2.0
    r = P.random_drive(model, data, P.DEFAULT_SUBSTEPS, seconds=20.0, seed=10)
    assert r["warnings"] == 0 and r["finite"] and r["max_qvel"] < 100.0


def test_half_the_substeps_fails_the_margin(sal):
    """Why not cheaper: Euler with 2 substeps blows up at doubled torque (MuJoCo warns)."""
    model, data = P.ground_scene(sal, "euler", 2)
    model.actuator_gear[:, 0] *= 2.0
    r = P.random_drive(model, data, 2, seconds=20.0, seed=10)
    assert r["warnings"] > 0


# -- the "fast" setting: Euler x2 with a damped trunk ------------------------------------------
def test_the_config_names_every_physics_setting():
    from animata import config as C
    assert set(C.PHYSICS_SETTINGS) == set(P.SETTINGS) and C.EpisodeSection.physics in P.SETTINGS


def test_fast_setting_is_half_the_steps_and_damps_only_the_trunk(sal):
    model, _ = P.ground_scene(sal, setting="fast")
    assert model.opt.timestep == pytest.approx(1 / 120)
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, model.dof_jntid[i]) or "" for i in range(model.nv)]
    spine = [i for i, n in enumerate(names) if n.startswith("c0/spine")]
    legs = [i for i, n in enumerate(names) if i >= 6 and not n.startswith("c0/spine")]
    assert len(spine) == 24 and len(legs) == 12
    assert np.all(model.dof_damping[spine] == 0.6) and np.all(model.dof_damping[legs] == 0.3)
    std, _ = P.ground_scene(sal, setting="standard")
    assert std.opt.timestep == pytest.approx(1 / 240) and np.all(std.dof_damping[6:] == 0.3)


@pytest.mark.parametrize("seed", [0, 1])
def test_fast_setting_is_stable_under_random_square_wave_drive(sal, seed):
    model, data = P.ground_scene(sal, setting="fast")
    r = P.random_drive(model, data, 2, seconds=20.0, seed=seed)
    assert r["warnings"] == 0 and r["finite"] and r["max_qvel"] < 100.0
    assert r["max_penetration_m"] < 0.06


@pytest.mark.slow
def test_fast_setting_keeps_the_margin_at_double_torque(sal):
    """The rule the standard setting passes, on more seeds: none of 8 warns (measured 0 of 16)."""
    model, data = P.ground_scene(sal, setting="fast")
    model.actuator_gear[:, 0] *= 2.0
    for seed in range(8):
        mujoco.mj_resetData(model, data)
        r = P.random_drive(model, data, 2, seconds=20.0, seed=seed)
        assert r["warnings"] == 0 and r["finite"] and r["max_qvel"] < 100.0, seed


@pytest.mark.slow
def test_fast_settings_damping_is_what_keeps_the_margin(sal):
    """Without the trunk's damping, Euler x2 warns on most seeds at doubled torque (14 of 16)."""
    model, data = P.ground_scene(sal, "euler", 2)
    model.actuator_gear[:, 0] *= 2.0
    failing = 0
    for seed in range(8):
        mujoco.mj_resetData(model, data)
        failing += P.random_drive(model, data, 2, seconds=20.0, seed=seed)["warnings"] > 0
    assert failing >= 4


def test_four_salamanders_together_stay_stable_at_the_fast_setting(sal):
    model, data = P.ground_scene(sal, n=4, setting="fast")
    r = P.random_drive(model, data, 2, seconds=10.0, seed=3)
    assert r["warnings"] == 0 and r["finite"] and r["max_qvel"] < 100.0


def test_four_salamanders_together_stay_stable(sal):
    model, data = P.ground_scene(sal, n=4)
    r = P.random_drive(model, data, P.DEFAULT_SUBSTEPS, seconds=10.0, seed=3)
    assert r["warnings"] == 0 and r["finite"] and r["max_qvel"] < 100.0


def test_snake_example_steps_stably():
    info = load_creature(str(SNAKE))
    model, data = P.ground_scene(info)
    assert model.nu == 10
    r = P.random_drive(model, data, P.DEFAULT_SUBSTEPS, seconds=20.0, seed=0)
    assert r["warnings"] == 0 and r["finite"] and r["max_qvel"] < 100.0


def test_passive_drop_only_loses_energy_and_comes_to_rest(sal):
    e = P.passive_drop_energy(sal, P.DEFAULT_INTEGRATOR, P.DEFAULT_SUBSTEPS, height=0.1)
    # Euler's first-order lag in free fall: |dE| = m g^2 dt t / 2 -> 2.8 % of m g h here
    assert e["freefall_drift"] < 0.04
    assert e["rise_after_contact"] < 0.01  # measured 0.0001
    model, data = P.ground_scene(sal, air=False, z=0.1)
    steps = int(round(1.0 / model.opt.timestep))
    for _ in range(3 * steps):
        mujoco.mj_step(model, data)
    q0 = data.qpos.copy()
    vmax = 0.0
    for _ in range(steps):
        mujoco.mj_step(model, data)
        vmax = max(vmax, float(np.max(np.abs(data.qvel))))
    assert P.warning_count(data) == 0
    # at rest: what remains is a sub-milliradian contact jitter of the light head (measured
    # 0.05 rad/s at ~30 Hz, 0.3 mrad) and a soft-contact creep of ~0.3 mm/s
    assert vmax < 0.2
    assert np.max(np.abs(data.qpos[:3] - q0[:3])) < 0.002
    assert np.max(np.abs(data.qpos - q0)) < 0.01


def _falling_ball(integrator):
    spec = mujoco.MjSpec()
    P.set_options(spec, integrator, P.DEFAULT_SUBSTEPS, air=False)
    b = spec.worldbody.add_body(pos=[0, 0, 10.0])
    b.add_freejoint()
    b.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.05, 0, 0], density=1000.0)
    m = spec.compile()
    return m, mujoco.MjData(m)


def test_vacuum_free_fall_follows_the_parabola():
    m, d = _falling_ball(P.DEFAULT_INTEGRATOR)
    dt, g, z0 = m.opt.timestep, P.GRAVITY, 10.0
    n = int(round(1.0 / dt))
    worst = 0.0
    for k in range(1, n + 1):
        mujoco.mj_step(m, d)
        t = k * dt
        # semi-implicit Euler: v_k = -g t_k, z_k = z0 - g dt^2 k (k + 1) / 2, exactly
        assert d.qpos[2] == pytest.approx(z0 - g * dt * dt * k * (k + 1) / 2, abs=1e-9)
        assert d.qvel[2] == pytest.approx(-g * t, abs=1e-9)
        worst = max(worst, abs(d.qpos[2] - (z0 - g * t * t / 2)))
    # against the continuous parabola: the known first-order lag g dt t / 2 (20 mm after a
    # 4.9 m fall in 1 s, 0.4 %)
    assert worst == pytest.approx(g * dt * 1.0 / 2, rel=1e-6)
    assert worst < 0.021
    # RK4 integrates the parabola exactly
    m, d = _falling_ball("rk4")
    for _ in range(n):
        mujoco.mj_step(m, d)
    assert d.qpos[2] == pytest.approx(z0 - g * (n * dt) ** 2 / 2, abs=1e-9)


@pytest.mark.parametrize("geom", ["sphere", "capsule"])
def test_drop_bounce_restitution_is_near_table1(geom):
    """Table 1 gives e = 0.2. Measured at the default step, drops from 0.05-0.5 m: mean 0.25,
    each drop 0.17-0.35. Tolerance: mean within 0.2 +- 0.07 (MuJoCo's soft contact bounces
    higher than the linear spring-damper the damping ratio is computed for), each drop within
    0.1-0.45 (where in a 4 ms step the contact starts moves single values by about +-0.1)."""
    es = [P.bounce_restitution(geom=geom, height=h) for h in np.linspace(0.05, 0.5, 10)]
    assert abs(np.mean(es) - 0.2) < 0.07, es
    assert min(es) > 0.1 and max(es) < 0.45, es


def test_restitution_follows_the_damping_ratio():
    """The mapping works: a less damped contact bounces higher, a more damped one lower."""
    def mean_e(e):
        return np.mean([P.bounce_restitution(restitution=e, height=h) for h in (0.2, 0.3, 0.4)])
    lo, mid, hi = mean_e(0.05), mean_e(0.2), mean_e(0.6)
    assert lo < mid < hi
    assert hi > 0.45 and lo < 0.15
    assert math.isclose(P.contact_dampratio(0.2), 0.4559, abs_tol=1e-4)


def test_a_run_stored_before_physics_settings_reads_as_standard():
    """config.toml files written before `episode.physics` existed have no such key: they load as
    "standard" (their own physics), and their config hash, which resume checks, is unchanged."""
    from animata import config as C
    from animata.run.resume import config_sha as _config_sha
    from animata.world.load import load_world as world_for
    cfg = C.build("quick")
    d = cfg.to_dict()
    del d["episode"]["physics"]
    old = C.from_dict(d, "old config.toml")
    assert old.episode.physics == "standard"
    assert _config_sha(old) == _config_sha(cfg)
    assert _config_sha(C.build("quick", None, {"episode": {"physics": "fast"}})) != _config_sha(cfg)
    w = world_for(old)
    assert w.substeps == 4 and w.model.opt.timestep == pytest.approx(1 / 240)


@pytest.mark.slow
def test_fast_setting_on_a_creature_without_a_trunk_says_so_once():
    """The snake's joints are not named spine*: the setting says so in one line per process (not one
    per world built), and only its substeps apply."""
    import subprocess
    import sys
    code = ("from animata import config\nfrom animata.world.load import load_world\n"
            f"c = config.build('paper', None, {{'run': {{'creature': {str(SNAKE)!r}}}, "
            "'episode': {'physics': 'fast'}})\n"
            "ws = [load_world(c) for _ in range(2)]\nprint(ws[0].substeps, ws[0].model.opt.timestep)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    sub, dt = r.stdout.split()
    assert int(sub) == 2 and float(dt) == pytest.approx(1 / 120)
    lines = [l for l in r.stderr.splitlines() if l.strip()]
    assert len(lines) == 1 and "spine" in lines[0] and lines[0].startswith("animata: warning:")
