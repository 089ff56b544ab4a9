"""The margin study behind the physics settings: `python -m animata.creature.stability`.

Each row is one physics variant of the built-in salamander on a plane, driven by random +-1 square
waves switching every 0.25 s for 20 s (animata.creature.physics.random_drive): MuJoCo warnings on
3 seeds at the nominal torques, how many of 16 seeds warn at doubled torques, the largest joint
speed, and one core's seconds per simulated 20 s. The rule a setting must pass: no warning at all.
Prints a Markdown table (docs/creature.md, "A cheaper setting").
"""
from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np

from animata.creature import load_creature
from animata.creature import physics as P


def _spine(model) -> list[int]:
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, model.dof_jntid[i]) or ""
             for i in range(model.nv)]
    return [i for i, n in enumerate(names) if n.startswith("c0/" + P.SPINE_PREFIX)]


def _hinges(model) -> list[int]:
    return [i for i in range(model.nv) if model.jnt_type[model.dof_jntid[i]] == mujoco.mjtJoint.mjJNT_HINGE]


# label -> (a physics setting's name, or (integrator, substeps); a change to the compiled model).
# The settings' rows build exactly what the product runs (physics.SETTINGS), not a copy of it.
VARIANTS = {
    "standard (euler x4)": ("standard", None),
    "euler x3": (("euler", 3), None),
    "euler x2": (("euler", 2), None),
    "euler x2, implicitfast": (("implicitfast", 2), None),
    "euler x2, hinge armature 0.02": (("euler", 2), lambda m: m.dof_armature.__setitem__(_hinges(m), 0.02)),
    "euler x2, hinge armature 0.05": (("euler", 2), lambda m: m.dof_armature.__setitem__(_hinges(m), 0.05)),
    "euler x2, root rotation damping 0.05": (("euler", 2), lambda m: m.dof_damping.__setitem__([3, 4, 5], 0.05)),
    "euler x2, limb damping 0.6": (("euler", 2), lambda m: m.dof_damping.__setitem__(
        sorted(set(_hinges(m)) - set(_spine(m))), 0.6)),
    "euler x2, trunk damping 0.45": (("euler", 2), lambda m: m.dof_damping.__setitem__(_spine(m), 0.45)),
    "euler x2, trunk quadratic damping 0.02": (("euler", 2), lambda m: m.dof_dampingpoly.__setitem__(
        (_spine(m), 0), 0.02)),
    "fast (euler x2, trunk damping 0.6)": ("fast", None),
    "fast, PGS 10 iterations": ("fast", lambda m: (setattr(m.opt, "solver", mujoco.mjtSolver.mjSOL_PGS),
                                                   setattr(m.opt, "iterations", 10))),
    "fast, Newton capped at 3 iterations": ("fast", lambda m: setattr(m.opt, "iterations", 3)),
    "implicit x2": (("implicit", 2), None),
    "implicit x1": (("implicit", 1), None),
}


def measure(label: str, seeds_double: int = 16, seconds: float = 20.0) -> dict:
    base, change = VARIANTS[label]
    info = load_creature()
    if isinstance(base, str):
        model, data = P.ground_scene(info, setting=base)
        substeps = P.SETTINGS[base].substeps
    else:
        model, data = P.ground_scene(info, *base)
        substeps = base[1]
    if change is not None:
        change(model)
    nominal, vmax, wall = [], 0.0, []
    for seed in range(3):
        mujoco.mj_resetData(model, data)
        t0 = time.process_time()
        r = P.random_drive(model, data, substeps, seconds=seconds, seed=seed)
        wall.append(time.process_time() - t0)
        nominal.append(r["warnings"])
        vmax = max(vmax, r["max_qvel"])
    model.actuator_gear[:, 0] *= 2.0
    failing = 0
    for seed in range(seeds_double):
        mujoco.mj_resetData(model, data)
        failing += P.random_drive(model, data, substeps, seconds=seconds, seed=seed)["warnings"] > 0
    return {"label": label, "nominal_warnings": nominal, "double_torque_failing": failing,
            "double_torque_seeds": seeds_double, "max_qvel": vmax, "cpu_s_per_20s": float(np.median(wall))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m animata.creature.stability", description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=16, help="seeds at doubled torque (default 16)")
    ap.add_argument("--only", nargs="*", default=None, help="variant labels to measure (default: all)")
    args = ap.parse_args(argv)
    labels = args.only or list(VARIANTS)
    print("| variant | nominal warnings (seeds 0-2) | 2x torque: seeds that warn | max abs qvel (nominal) "
          "| CPU s per 20 s |")
    print("|---|---|---|---|---|")
    for lab in labels:
        r = measure(lab, args.seeds)
        print(f"| {lab} | {r['nominal_warnings']} | {r['double_torque_failing']} of {r['double_torque_seeds']} "
              f"| {r['max_qvel']:.3g} | {r['cpu_s_per_20s']:.2f} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
