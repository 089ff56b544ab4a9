"""Eq. (1)-(3) against analytic values, in isolation and on the real salamander in a real world."""
import math

import mujoco
import numpy as np
import pytest

from animata import config, sensors
from animata.creature.loader import load_creature
from animata.evaluate.episode import Simulator
from animata.world import scenario
from animata.world.builder import build_world


def light(x, y, z, br, falloff=0.0):
    return np.array([[x, y, z, br, falloff]])


@pytest.mark.parametrize("deg", [0, 30, 60, 89, 91, 135, 180])
def test_light_strength_is_br_cos_theta_inside_90_degrees(deg):
    a = math.radians(deg)
    pos, axis = np.zeros(3), np.array([1.0, 0, 0])
    l = light(10 * math.cos(a), 10 * math.sin(a), 0, 0.7)
    expect = 0.7 * math.cos(a) if deg < 90 else 0.0
    assert sensors.light_strength(pos, axis, l) == pytest.approx(expect, abs=1e-12)


def test_negative_light_and_clipping_of_several_lights():
    pos, axis = np.zeros(3), np.array([1.0, 0, 0])
    neg = light(5, 0, 0, -0.5)
    assert sensors.light_strength(pos, axis, neg) == pytest.approx(-0.5)
    two = np.concatenate([light(5, 0, 0, 0.8), light(0, 5, 5, 0.9), light(3, 0, 0, 0.7)])
    # 0.8 + 0 (at 90 deg) + 0.7 = 1.5, clipped to 1
    assert sensors.light_strength(pos, axis, two) == pytest.approx(1.0)
    mixed = np.concatenate([light(5, 0, 0, 0.8), light(5, 0, 0, -0.3)])
    assert sensors.light_strength(pos, axis, mixed) == pytest.approx(0.5)


def test_falloff_scales_nearby_lights_by_inverse_square():
    pos, axis = np.zeros(3), np.array([1.0, 0, 0])
    assert sensors.light_strength(pos, axis, light(0.5, 0, 0, -1, falloff=1.0)) == pytest.approx(-1.0)
    assert sensors.light_strength(pos, axis, light(4.0, 0, 0, -1, falloff=1.0)) == pytest.approx(-1 / 16)


def test_inclination_and_pressure():
    up = np.array([[0, 0, 1.0], [0, math.sin(0.3), math.cos(0.3)], [0, 0, -1.0]])
    assert np.allclose(sensors.inclination(up), [1.0, math.cos(0.3), -1.0])
    assert list(sensors.pressure_signal(np.array([0.0, 5.0, 50.0]), 10.0)) == [0.0, 0.0, 1.0]


def test_joint_inputs_normalise_and_clip():
    c, w = sensors.joint_inputs(np.array([0.0, math.pi / 3]), np.array([5.0, -30.0]), 10.0)
    assert np.allclose(c, [1.0, 0.5]) and np.allclose(w, [0.5, -1.0])


@pytest.mark.parametrize("yaw_deg", [0.0, 20.0, -50.0])
def test_salamander_eyes_read_cos_of_their_angle_to_a_far_light(yaw_deg):
    """Turn the real creature by yaw; each eye looks 30 deg off the head axis (creature file)."""
    info = load_creature(None)
    sc = scenario.load("ground")
    world = build_world(sc, info)
    cfg = config.build("quick")
    sim = Simulator(world, cfg, 1, 1)
    sc.patterns[2].yaw_deg = yaw_deg  # pattern C: light at (100, 0) with Br = +1
    sim.batch.reset()
    sim.qpos[0] = world.initial_qpos(2)
    sim.batch.forward()
    reading, pos, axis = sim.sense(world.lights(2)[None])
    for k, name in enumerate(info.sensors):
        sid = mujoco.mj_name2id(world.model, mujoco.mjtObj.mjOBJ_SITE, "c0/" + name)
        d = np.array([100.0, 0, 0.15]) - sim.site_xpos[0, sid]
        ax = sim.site_xmat[0, sid].reshape(3, 3)[:, 0]
        expect = max(0.0, d @ ax / np.linalg.norm(d))
        eye_yaw = math.degrees(math.atan2(ax[1], ax[0]))
        assert abs(abs(eye_yaw - yaw_deg) - 30.0) < 1.0  # each eye 30 deg off the heading
        assert reading[0, 0, k, 0] == pytest.approx(expect, abs=1e-9)
        assert reading[0, 0, k, 0] == pytest.approx(math.cos(math.radians(eye_yaw)), abs=2e-3)
        assert reading[0, 0, k, 1] == pytest.approx(sim.site_xmat[0, sid][8], abs=1e-12)  # eq. (2)
        assert reading[0, 0, k, 2] == 0.0  # no water: S_P = 0


def test_pitched_creature_reads_cos_of_inclination():
    info = load_creature(None)
    world = build_world(scenario.load("ground"), info)
    sim = Simulator(world, config.build("quick"), 1, 1)
    sim.batch.reset()
    q = world.initial_qpos(2)
    pitch = 0.4
    adr = world.root_qpos[0]
    q[adr + 2] += 1.0  # lift clear of the floor
    q[adr + 3:adr + 7] = [math.cos(pitch / 2), 0, math.sin(pitch / 2), 0]
    sim.qpos[0] = q
    sim.batch.forward()
    reading, _, _ = sim.sense(world.lights(2)[None])
    # the eyes are only yawed relative to the head, so their up axis is the head's: cos(pitch)
    assert np.allclose(reading[0, 0, :, 1], math.cos(pitch), atol=1e-9)
