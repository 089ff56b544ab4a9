"""Prescribed travelling waves in water: stride length and slip of the salamander, per water model.

    python -m animata.world.swim_sweep [--seconds 10] [--frequency 1.5] [--models resistive,reactive]
                                       [--amplitudes 0.15,0.3,0.45] [--wavelengths 0.6,0.8,1.0]

Every actuator becomes a stiff position servo (the body's torque limits do not bound the wave; its
torques are internal, so the water's forces alone move the body): the spine's yaw joints follow
theta_i(t) = A sin(2 pi (f t - s_i / lambda)), s_i the joint's distance from the snout, the spine's
pitch and roll hold their rest pose, the legs are laid back along the body (--legs spread: held out). Every wave runs in one batch, driven as the
evaluator drives a creature (water forces once per control period, held for its physics steps).
Prints one row per (model, A, lambda): the tail tip's lateral amplitude, the swimming speed U
(body lengths/s, the centre of mass's horizontal speed over the second half), stride length
U / (f L) and slip U / V (V = f lambda, the wave's speed), and the servo's tracking error.
docs/water.md holds the table and the published figures it is compared with.
"""
from __future__ import annotations

import argparse
import copy
import sys

import mujoco
import numpy as np
from mujoco import batch as mjbatch

KP, KV = 40.0, 0.4  # N m / rad, N m s / rad: a servo about 10x stiffer than the water's torques


def _floats(text: str) -> list[float]:
    return [float(x) for x in text.split(",") if x.strip()]


def servo_model(model: mujoco.MjModel) -> mujoco.MjModel:
    """A copy of model whose actuators are position servos on their joints, without torque limits."""
    m = copy.copy(model)
    for a in range(m.nu):
        m.actuator_gear[a] = 0.0
        m.actuator_gear[a, 0] = 1.0
        m.actuator_gainprm[a] = 0.0
        m.actuator_gainprm[a, 0] = KP
        m.actuator_biasprm[a] = 0.0
        m.actuator_biasprm[a, 1:3] = (-KP, -KV)
        m.actuator_gaintype[a] = int(mujoco.mjtGain.mjGAIN_FIXED)
        m.actuator_biastype[a] = int(mujoco.mjtBias.mjBIAS_AFFINE)
        m.actuator_dyntype[a] = int(mujoco.mjtDyn.mjDYN_NONE)
        m.actuator_ctrllimited[a] = 0
        m.actuator_forcelimited[a] = 0
    m.opt.integrator = int(mujoco.mjtIntegrator.mjINT_IMPLICITFAST)  # the servo's damping, implicitly
    return m


def sweep(models=("resistive", "reactive"), amplitudes=(0.15, 0.3, 0.45), wavelengths=(0.6, 0.8, 1.0),
          frequency: float = 1.5, seconds: float = 10.0, physics: str = "standard",
          legs: str = "folded") -> list[dict]:
    """One row per (model, amplitude, wavelength) of the measured swim."""
    from animata import config
    from animata.world.fluids import fluids
    from animata.world.load import load_world
    cfg = config.build("quick", overrides={"run": {"scenario": "water", "workers": 1},
                                            "episode": {"physics": physics}})
    out = []
    for kind in models:
        world = load_world(cfg)
        world.scenario.water_model = kind
        m = servo_model(world.model)
        world.model = m
        water, _ = fluids(world)
        L = world.creature.length_m
        names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, m.actuator_trnid[a, 0]) for a in range(m.nu)]
        yaw = [a for a, n in enumerate(names) if n.split("/")[-1].startswith("spine") and n.endswith("_z")]
        # distance of each yaw joint from the snout, along the rest pose
        d = mujoco.MjData(m)
        d.qpos[:] = world.initial_qpos(0)
        mujoco.mj_kinematics(m, d)
        head = world.root_body[0]
        snout = d.xpos[head] + d.xmat[head].reshape(3, 3) @ np.array([0.07, 0.0, 0.0])
        s = np.array([np.linalg.norm(d.xanchor[m.actuator_trnid[a, 0]] - snout) for a in yaw]) / L
        rest = np.zeros(m.nu)
        if legs == "folded":  # laid back along the body, as salamanders swim (Frolich and Biewener 1992)
            for a, nm in enumerate(names):
                j = nm.split("/")[-1]
                if j in ("shoulder_l_z", "hip_l_z"):
                    rest[a] = 1.2
                elif j in ("shoulder_r_z", "hip_r_z"):
                    rest[a] = -1.2
        combos = [(A, lam) for A in amplitudes for lam in wavelengths]
        n = len(combos)
        b = mjbatch.Batch(m, n, 1)
        qpos, ctrl = b.bind("qpos"), b.bind("ctrl")
        views = {k: b.bind(k) for k in ("geom_xpos", "geom_xmat", "xpos", "cvel", "subtree_com", "xipos")}
        xfrc = b.bind("xfrc_applied")
        qvel = b.bind("qvel")
        qpos[:] = world.initial_qpos(2)  # pattern C: heading +x
        b.forward(stage=mujoco.mjtStage.mjSTAGE_VEL)
        water.reset()
        A = np.array([c[0] for c in combos])[:, None]
        lam = np.array([c[1] for c in combos])[:, None]
        jq = m.jnt_qposadr[m.actuator_trnid[yaw, 0]]
        tip_y, err2 = [], np.zeros(n)
        steps = int(round(seconds / world.dt))
        half = steps // 2
        com0 = None
        for k in range(steps):
            t = k * world.dt
            ctrl[:] = rest
            ctrl[:, yaw] = A * np.sin(2 * np.pi * (frequency * t - s[None, :] / lam))
            xfrc[:] = water.forces(views["geom_xpos"], views["geom_xmat"], views["xpos"], views["cvel"],
                                   views["subtree_com"], xipos=views["xipos"])
            b.step(nstep=world.substeps, stage=mujoco.mjtStage.mjSTAGE_VEL)
            err2 += ((qpos[:, jq] - ctrl[:, yaw]) ** 2).mean(axis=1)
            if k == half:
                com0 = views["subtree_com"][:, head, :2].copy()
            if k >= half:
                # lateral position of the tail's last body, across the swimming line
                tip_y.append(views["xpos"][:, world.creature_bodies[0, -1], 1].copy())
        warnings = np.asarray(b.warning)[:, :, 1].sum(axis=1)
        com1 = views["subtree_com"][:, head, :2]
        U = np.linalg.norm(com1 - com0, axis=1) / ((steps - half) * world.dt) / L
        tip = np.array(tip_y)
        # the swimming line drifts a little: lateral amplitude about the line fitted through the tip's track
        tt = np.arange(len(tip))
        amp = np.empty(n)
        for i in range(n):
            fit = np.polyval(np.polyfit(tt, tip[:, i], 1), tt)
            amp[i] = 0.5 * (np.percentile(tip[:, i] - fit, 99) - np.percentile(tip[:, i] - fit, 1)) / L
        for i, (a, lm) in enumerate(combos):
            out.append(dict(model=kind, amplitude_rad=a, wavelength_L=lm, tail_amplitude_L=float(amp[i]),
                            speed_bl_s=float(U[i]), stride_L=float(U[i] / frequency),
                            slip=float(U[i] / (frequency * lm)),
                            tracking_rms_rad=float(np.sqrt(err2[i] / steps)), warnings=int(warnings[i]),
                            finite=bool(np.isfinite(qvel[i]).all())))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m animata.world.swim_sweep", description=__doc__.split("\n")[0])
    ap.add_argument("--models", default="resistive,reactive")
    ap.add_argument("--amplitudes", default="0.15,0.3,0.45", help="joint amplitudes, rad")
    ap.add_argument("--wavelengths", default="0.6,0.8,1.0", help="body lengths")
    ap.add_argument("--frequency", type=float, default=1.5, help="Hz")
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--physics", default="standard")
    ap.add_argument("--legs", choices=("folded", "spread"), default="folded",
                    help="legs laid back along the body (default) or held out sideways (the rest pose)")
    a = ap.parse_args(argv)
    rows = sweep(tuple(a.models.split(",")), tuple(_floats(a.amplitudes)), tuple(_floats(a.wavelengths)),
                 a.frequency, a.seconds, a.physics, a.legs)
    print(f"f = {a.frequency:g} Hz, {a.seconds:g} s, legs {a.legs}, speed over the second half")
    print("| model | A (rad) | lambda (L) | tail amplitude (L) | U (BL/s) | stride (L/cycle) | slip U/V | "
          "tracking (rad) | warnings |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['model']} | {r['amplitude_rad']:.2f} | {r['wavelength_L']:.2f} | {r['tail_amplitude_L']:.3f} | "
              f"{r['speed_bl_s']:.3f} | {r['stride_L']:.3f} | {r['slip']:.3f} | {r['tracking_rms_rad']:.3f} | "
              f"{r['warnings']} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
