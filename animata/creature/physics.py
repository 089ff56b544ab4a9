"""Physics constants of the creature room, and the small scenes that measured them.

Numbers here were measured, not guessed; the tables are in docs/creature.md
(section "Physics stability") and the tests in tests/world/test_physics_stability.py re-measure them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

CONTROL_DT = 1.0 / 60.0  # s, one control period (the controller runs at 60 Hz)

# Integrator and physics substeps per control period (timestep = CONTROL_DT / DEFAULT_SUBSTEPS).
# Measured (docs/creature.md, "Physics stability"; tests/world/test_physics_stability.py): the
# salamander on a plane in air under random +-1 square-wave torques switching every 0.25 s
# for 20 s. Rule: the cheapest setting with zero MuJoCo warnings on 3 seeds at the nominal
# torques AND on 4 seeds at doubled torques (margin for saturated evolved controllers).
# - Euler and implicitfast at 1 substep (16.7 ms) blow up ("unstable" warning + reset).
# - Euler and implicitfast at 2 substeps pass the nominal drive but blow up at 2x torque.
# - Euler x4 (0.22 s per simulated 20 s, one core) and RK4 x1 (0.23 s) pass everything and
#   cost the same within noise; implicitfast x4 costs 0.58 s (it differentiates the fluid
#   forces). We take Euler x4: RK4's 16.7 ms step is under MuJoCo's 2-step minimum for the
#   contact time constant (0.02 s), which MuJoCo then clamps to 33 ms: softer contacts, 44 mm
#   worst penetration vs 29 mm, restitution 0.30 vs 0.25. MuJoCo's Euler integrates joint
#   damping implicitly, which keeps the light limbs stable.
DEFAULT_INTEGRATOR = "euler"
DEFAULT_SUBSTEPS = 4
DEFAULT_TIMESTEP = CONTROL_DT / DEFAULT_SUBSTEPS


@dataclass(frozen=True)
class PhysicsSetting:
    """A named, versioned physics setting (config `episode.physics`); a run records its name.

    spine_damping: linear damping (N*m*s/rad) on the creature's joints whose names start with
    "spine" (the built-in salamander's trunk and tail); None keeps the creature's own.
    """
    integrator: str
    substeps: int
    spine_damping: float | None = None


# "standard": the setting every run before the "fast" one used (Euler x4, the creature's own joints).
# "fast": half the physics steps. Plain Euler x2 passes the nominal drive but fails the doubled-torque
# margin on 16 of 16 seeds: a light head whipped by the trunk spins the free root at over 100 rad/s,
# about 1 rad per 8.3 ms step, and Euler diverges. Doubling the trunk joints' damping (0.3 -> 0.6)
# keeps that whip below the step's reach: 0 of 16 seeds warn (docs/creature.md, "A cheaper setting").
# It is a different creature (a stiffer-feeling trunk), so it is opt-in, not the default.
SETTINGS = {
    "standard": PhysicsSetting(DEFAULT_INTEGRATOR, DEFAULT_SUBSTEPS),
    "fast": PhysicsSetting("euler", 2, spine_damping=0.6),
}
SPINE_PREFIX = "spine"

GRAVITY = 9.81  # m/s^2
AIR_DENSITY = 1.2  # kg/m^3
AIR_VISCOSITY = 1.8e-5  # Pa*s

# --- Table 1 contact parameters and their MuJoCo mapping ---------------------------------
# MuJoCo has one Coulomb (sliding) coefficient per contact, and its soft contact never truly
# sticks, so there is no separate static/dynamic value. We use the STATIC coefficient as the
# cone's bound: it decides whether a planted foot holds or slips, which is what propels a
# walking creature; while sliding, a body then feels mu*N with mu = static (at most 2x Table
# 1's dynamic value). The dynamic values are kept below for the record.
BODY_FRICTION = 0.2  # Table 1, body static friction
BODY_DYNAMIC_FRICTION = 0.1  # Table 1 (not representable in MuJoCo; documented)
LIMB_FRICTION = 0.9  # Table 1, limb static friction
# The limb's dynamic value is lost from the paper's text; we assume the body's ratio
# (dynamic / static = 0.5), i.e. 0.45. Not used by MuJoCo, documented for completeness.
LIMB_DYNAMIC_FRICTION = 0.45
TORSIONAL_FRICTION = 0.005  # MuJoCo defaults (unused with condim=3)
ROLLING_FRICTION = 0.0001
RESTITUTION = 0.2  # Table 1, body and limbs

# Contact spring time constant (solref[0]). MuJoCo needs >= 2 timesteps (it clamps smaller
# values); 0.02 s (MuJoCo's default) = 4.8 steps of the default 4.17 ms. Spheres dropped from
# 0.05-0.5 m then bounce with mean restitution 0.25 (single drops 0.17-0.35; the scatter
# comes from where in a step the contact begins). The linear spring-damper formula below
# would give exactly 0.2; MuJoCo's soft contact bounces a little higher (0.26-0.28 even at
# 1 ms steps): its impedance (solimp 0.9-0.95) lets part of gravity through and the contact
# lets go when the force reaches zero, before the spring is relaxed.
CONTACT_TIMECONST = 0.02


def contact_dampratio(restitution: float) -> float:
    """solref damping ratio of a linear spring-damper whose bounce has this restitution.

    A damped oscillator released at contact leaves after half a period with speed ratio
    e = exp(-zeta*pi/sqrt(1-zeta^2)), hence zeta = -ln(e) / sqrt(pi^2 + ln(e)^2).
    """
    if not 0.0 < restitution < 1.0:
        raise ValueError("restitution must be in (0, 1)")
    le = math.log(restitution)
    return round(-le / math.sqrt(math.pi**2 + le**2), 4)


INTEGRATORS = {
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "rk4": mujoco.mjtIntegrator.mjINT_RK4,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
}


def set_options(spec: mujoco.MjSpec, integrator: str = DEFAULT_INTEGRATOR,
                substeps: int = DEFAULT_SUBSTEPS, air: bool = True, gravity: bool = True) -> None:
    """Set timestep, integrator, gravity and (optionally) air on a world spec."""
    spec.option.timestep = CONTROL_DT / substeps
    spec.option.integrator = INTEGRATORS[integrator]
    spec.option.gravity = [0.0, 0.0, -GRAVITY if gravity else 0.0]
    spec.option.density = AIR_DENSITY if air else 0.0
    spec.option.viscosity = AIR_VISCOSITY if air else 0.0


def set_spine_damping(spec: mujoco.MjSpec, damping: float | None, prefix: str = "") -> int:
    """Give every joint of `spec` named `prefix` + "spine..." this linear damping; returns how many."""
    if damping is None:
        return 0
    n = 0
    for j in spec.joints:
        if j.name.startswith(prefix + SPINE_PREFIX):
            d = np.array(j.damping, dtype=float)
            d[0] = damping
            j.damping = d
            n += 1
    return n


def ground_scene(info, integrator: str = DEFAULT_INTEGRATOR, substeps: int = DEFAULT_SUBSTEPS,
                 air: bool = True, n: int = 1, z: float = 0.0, setting: str | None = None):
    """A plane plus `n` copies of the creature (prefixes c0/, c1/, ...), compiled.

    This is the creature room's own test bench; the product's worlds live in animata.world.
    `setting` (a SETTINGS name) overrides integrator and substeps and applies its joint damping.
    Returns (model, data).
    """
    from animata.creature.loader import attach_creature

    spec = mujoco.MjSpec()
    if setting is not None:
        integrator, substeps = SETTINGS[setting].integrator, SETTINGS[setting].substeps
    set_options(spec, integrator, substeps, air=air)
    spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[20, 20, 0.1])
    for k in range(n):
        attach_creature(spec, info, f"c{k}/", (0.0, 1.5 * k, z), 0.0)
    if setting is not None:
        for k in range(n):
            set_spine_damping(spec, SETTINGS[setting].spine_damping, f"c{k}/")
    model = spec.compile()
    return model, mujoco.MjData(model)


def warning_count(data: mujoco.MjData) -> int:
    """Total of MuJoCo's warning counters (instability resets, contact/constraint overflow...)."""
    return int(sum(int(w.number) for w in data.warning))


def random_drive(model, data, substeps: int, seconds: float = 20.0, switch_s: float = 0.25,
                 seed: int = 0) -> dict:
    """Drive every actuator with random +-1 square waves switching every `switch_s` seconds.

    Returns {"warnings", "max_qvel", "finite", "max_penetration_m"} measured over the run.
    """
    rng = np.random.default_rng(seed)
    periods = int(round(seconds / CONTROL_DT))
    per_switch = max(1, int(round(switch_s / CONTROL_DT)))
    max_qvel = 0.0
    max_pen = 0.0
    finite = True
    for t in range(periods):
        if t % per_switch == 0:
            data.ctrl[:] = rng.choice([-1.0, 1.0], size=model.nu)
        for _ in range(substeps):
            mujoco.mj_step(model, data)
        if not np.all(np.isfinite(data.qvel)):
            finite = False
            break
        max_qvel = max(max_qvel, float(np.max(np.abs(data.qvel))))
        if data.ncon:
            max_pen = max(max_pen, float(-np.min(data.contact.dist[: data.ncon])))
    return {
        "warnings": warning_count(data),
        "max_qvel": max_qvel,
        "finite": finite,
        "max_penetration_m": max_pen,
    }


def passive_drop_energy(info, integrator: str, substeps: int, height: float = 0.1,
                        seconds: float = 2.0) -> dict:
    """Drop the creature passively (no control, no air) from `height` above its standing pose.

    Returns, in units of m*g*height:
    - "freefall_drift": largest |E - E0| before the first contact (exact physics: 0);
    - "rise_after_contact": largest rise of E above its running minimum after the first
      contact (a passive system only loses energy; MuJoCo's soft-contact spring energy is not
      in data.energy, so a bounce shows a small rise, about e^2 of the impact energy).
    """
    model, data = ground_scene(info, integrator, substeps, air=False, z=height)
    model.opt.enableflags |= mujoco.mjtEnableBit.mjENBL_ENERGY
    mujoco.mj_forward(model, data)
    mujoco.mj_energyPos(model, data)
    mujoco.mj_energyVel(model, data)
    e0 = float(data.energy[0] + data.energy[1])
    scale = float(np.sum(model.body_mass)) * GRAVITY * height
    drift, rise, emin, touched = 0.0, 0.0, math.inf, False
    for _ in range(int(round(seconds / model.opt.timestep))):
        mujoco.mj_step(model, data)
        e = float(data.energy[0] + data.energy[1])
        touched = touched or data.ncon > 0
        if not touched:
            drift = max(drift, abs(e - e0))
        else:
            emin = min(emin, e)
            rise = max(rise, e - emin)
    return {"freefall_drift": drift / scale, "rise_after_contact": rise / scale}


def bounce_restitution(timestep: float = DEFAULT_TIMESTEP, integrator: str = DEFAULT_INTEGRATOR,
                       restitution: float = RESTITUTION, timeconst: float = CONTACT_TIMECONST,
                       height: float = 0.5, radius: float = 0.05, geom: str = "sphere") -> float:
    """Drop a sphere (or capsule lying flat) with the creature's contact parameters on a plane.

    Returns the measured restitution e = v_out / v_in, both read from ballistic heights:
    v_in = sqrt(2 g height) (the drop) and v_out = sqrt(2 g apex) (the first bounce's apex).
    """
    spec = mujoco.MjSpec()
    spec.option.timestep = timestep
    spec.option.integrator = INTEGRATORS[integrator]
    spec.option.gravity = [0, 0, -GRAVITY]
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[5, 5, 0.1])
    body = spec.worldbody.add_body(pos=[0, 0, height + radius])
    body.add_freejoint()
    g = body.add_geom(size=[radius, 2 * radius, 0], density=1000.0, priority=1,
                      solref=[timeconst, contact_dampratio(restitution)])
    if geom == "sphere":
        g.type = mujoco.mjtGeom.mjGEOM_SPHERE
    else:
        g.type = mujoco.mjtGeom.mjGEOM_CAPSULE
        g.fromto = [-2 * radius, 0, 0, 2 * radius, 0, 0]
    model = spec.compile()
    data = mujoco.MjData(model)
    touched = False
    apex = 0.0
    for _ in range(int(3.0 / timestep)):
        mujoco.mj_step(model, data)
        gap = data.qpos[2] - radius
        if not touched:
            touched = data.ncon > 0
        elif data.ncon == 0:
            apex = max(apex, gap)
            if data.qvel[2] < 0.0:  # past the first apex
                break
    # ballistic: v = sqrt(2 g h) before (from the drop height) and after (from the apex)
    return float(math.sqrt(max(apex, 0.0) / height))
