"""Hand-set genomes for the controller tests: a walk or a swim whose ANN ignores its sensors."""
import numpy as np

from animata import config
from animata.control.controller import layout_for


def cfg_for(scenario: str, preset: str = "quick", **sections):
    """The preset's config for the scenario; sections: {section: {key: value}} overrides."""
    return config.build(preset, overrides={"run": {"scenario": scenario}, **sections})


def handset(cfg, world, bend: float, waves: float = 0.0, walk: bool = False, g: float = 0.9,
            b: float = 0.5) -> np.ndarray:
    """A genome that ignores its sensors. Every spine yaw joint holds the bend `bend` (a posture
    offset) and, unless `walk`, swings with a lag growing `waves` cycles from head to tail. With
    `walk` the spine is still and the legs trot instead: diagonal pairs in phase, each leg's lift
    (x hinge) a quarter cycle ahead of its swing (z hinge), the right legs mirrored."""
    lay = layout_for(world, cfg)
    n = world.n_dof
    joint = {j: i for i, j in enumerate(world.creature.dof_joints)}
    spine = [joint[f"spine{k}_z"] for k in range(1, 9)]
    out = np.full(lay.n_outputs, 0.5)
    out[:n], out[n:2 * n] = g, b
    out[2 * n + np.array(spine)] = 0.5 + 0.5 * bend / cfg.cpg.posture
    c, s = np.zeros(n), np.zeros(n)

    def swing(i: int, lag: float) -> None:
        sign = -1.0 if i % 2 else 1.0  # the ring's odd neurons swing in antiphase to the even ones
        c[i], s[i] = sign * np.cos(lag), sign * np.sin(lag)
    if walk:
        for leg, lag in (("shoulder_l", 0.0), ("hip_r", 0.0), ("shoulder_r", np.pi), ("hip_l", np.pi)):
            mirror = 0.0 if leg.endswith("_l") else np.pi
            swing(joint[leg + "_z"], lag + mirror)
            swing(joint[leg + "_x"], lag + np.pi / 2 + mirror)
    else:
        for k, i in enumerate(spine):
            swing(i, 2 * np.pi * waves * k / len(spine))
    return lay.constant_genome(out, np.concatenate([c, s]))
