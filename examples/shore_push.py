"""How hard must the shore's pattern B push to leave the water? A passive salamander (no torques)
starts afloat where pattern B of examples/scenarios/shore-b-near.toml starts, facing the beach, and
a constant horizontal force toward the beach, spread evenly over its bodies, stands in for thrust:

    python examples/shore_push.py                    # forces 0.2, 0.5, 1, 3, 6, 10 N, 12 s each
    python examples/shore_push.py --water-density 950 --forces 1,10

For each force: where the head is after 12 s, its height, and how many of the 17 bodies are above
the surface; and, to size the force against a swim, the speed the same push gives in open water
(x = 6 m, over the flat sea bed), over its last 2 of 6 s. Water and contacts are the scenario's
own (animata.world.fluids); docs/results.md, "shore: why water -> land fails", reads the table."""
import argparse
import dataclasses
from pathlib import Path

import mujoco
import numpy as np

from animata import config
from animata.world import scenario as scenario_mod
from animata.world.fluids import apply_forces, fluids
from animata.world.load import load_world

SCENARIO = Path(__file__).resolve().parent / "scenarios" / "shore-b-near.toml"


def push(force: float, seconds: float, water_density: float, start_x: float | None = None):
    """(head x, head z, bodies above the surface, head speed over the last 2 s) after `seconds`."""
    cfg = config.build("quick", overrides={"run": {"scenario": str(SCENARIO)}, "episode": {"physics": "fast"}},
                       scenario_defaults=scenario_mod.load(str(SCENARIO)).config)
    world = load_world(cfg)
    world.scenario = dataclasses.replace(world.scenario, water_density=water_density)
    water, air = fluids(world)
    m, d = world.model, mujoco.MjData(world.model)
    d.qpos[:] = world.initial_qpos(0)
    if start_x is not None:  # the same pose further out, over the flat sea bed
        d.qpos[world.root_qpos[0]] = start_x
    mujoco.mj_forward(m, d)
    bodies = world.creature_bodies[0]
    xfrc = np.zeros((1, m.nbody, 6))
    steps = int(round(seconds / world.dt))
    mark = steps - int(round(2.0 / world.dt))  # the step 2 s before the end
    x_mark = float("nan")
    for k in range(steps):
        xfrc[:] = 0.0
        apply_forces(water, air, xfrc, d.geom_xpos[None], d.geom_xmat[None], d.xpos[None], d.cvel[None],
                     d.subtree_com[None], d.xipos[None])
        xfrc[0, bodies, 0] -= force / len(bodies)  # toward the beach (-x)
        d.xfrc_applied[:] = xfrc[0]
        mujoco.mj_step(m, d, nstep=world.substeps)
        if k == mark:
            x_mark = float(d.xpos[bodies[0], 0])
    head = d.xpos[bodies[0]]
    above = float(np.sum(d.xpos[bodies, 2] > world.scenario.water_surface))
    return float(head[0]), float(head[2]), above, (x_mark - head[0]) / 2.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--forces", default="0.2,0.5,1,3,6,10", help="comma-separated forces, N")
    ap.add_argument("--seconds", type=float, default=12.0)
    ap.add_argument("--water-density", type=float, default=1000.0)
    a = ap.parse_args()
    print(f"{SCENARIO.name}: waterline at x = 0.27 m, start x = 1.0 m; water {a.water_density:g} kg/m^3")
    print("force N | head x m | head z m | bodies above water | open water: speed m/s after 6 s")
    for f in (float(v) for v in a.forces.split(",")):
        x, z, up, _ = push(f, a.seconds, a.water_density)
        glide = push(f, 6.0, a.water_density, start_x=6.0)[3]  # the same force far from the beach
        print(f"{f:7.1f} | {x:8.3f} | {z:8.3f} | {up:.0f} of 17 | {glide:.3f}")


if __name__ == "__main__":
    main()
