"""How much memory a run and a replay need, and how much this machine (or its cgroup) has left:
a run that would not fit is refused up front with one line, never killed halfway."""
from __future__ import annotations

import os
from pathlib import Path

from animata.config import Config
from animata.control.controller import layout_for
from animata.errors import UserError
from animata.evolve import registry
from animata.world.builder import World


def memory_estimate(cfg: Config, world: World) -> dict[str, int]:
    """Bytes a run's evaluation needs, by part, from the compiled model and the controller layout.

    - per thread: one MjData (mujoco.batch keeps one per thread; its nbuffer + arena, as allocated);
    - per simulation: its state row (mj_stateSize of mjSTATE_INTEGRATION) and the derived fields
      the loop binds (site/body poses, plus geom poses and velocities when a fluid acts, and the
      water model's per-geom temporaries);
    - per controller row (simulation x creature): its copy of the ANN weights, the ANN and CPG
      activations and the sensor arrays, with numpy temporaries (factor 4);
    - per individual: the optimizer's population, parents, children and the run loop's copy.
    Checked against the peak RSS of real evaluations in tests/run/test_checkpoint.py.
    """
    import mujoco
    m = world.model
    d = mujoco.MjData(m)
    f8 = 8
    threads = cfg.run.workers or (os.cpu_count() or 1)
    n_pat, n_cre = len(world.scenario.patterns), world.n_creatures
    nsim = cfg.ga.population * n_pat
    rows = nsim * n_cre
    lay = layout_for(world, cfg)
    state = mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_INTEGRATION) * f8
    bound = (m.nsite * 12 + m.nbody * 3) * f8 + len(mujoco.mjtWarning.__members__) * 2 * 4
    if world.scenario.has_water or world.scenario.air_density > 0:
        bound += (m.ngeom * 12 + m.nbody * 12 + m.nbody * 6) * f8
    if world.scenario.has_water:  # the water model's per-geom buoyancy/drag temporaries
        bound += m.ngeom * 64 * f8
    n_lights = max(len(world.scenario.all_lights(p)) for p in range(n_pat)) + n_cre - 1
    act = lay.n_inputs + lay.hidden + lay.n_outputs + 6 * world.n_dof + world.n_sensors * (n_lights * 5 + 12)
    row = (lay.n_genes + 4 * act) * f8
    ind = 4 * lay.n_genes * f8
    opt = registry.optimizer_class(cfg.run.optimizer).memory_bytes(lay.n_genes, cfg)
    return {"threads": threads * (d.nbuffer + d.narena), "simulations": nsim * (state + bound),
            "controller": rows * row, "optimizer": cfg.ga.population * ind + opt, "nsim": nsim}


def available_memory() -> int | None:
    """Bytes this process may still allocate: MemAvailable, capped by a cgroup limit if any."""
    avail = None
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                avail = int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    if avail is None:
        try:
            avail = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_AVPHYS_PAGES")
        except (ValueError, OSError):
            return None
    try:
        lim = Path("/sys/fs/cgroup/memory.max").read_text().strip()
        cur = int(Path("/sys/fs/cgroup/memory.current").read_text().strip())
        if lim != "max":
            avail = min(avail, int(lim) - cur)
    except (OSError, ValueError):
        pass
    return avail


def estimate_memory(cfg: Config, world: World, limit_fraction: float = 0.8) -> int:
    """Refuse up front a run whose simulations would not fit in memory; return the estimate (bytes)."""
    parts = memory_estimate(cfg, world)
    nsim = parts.pop("nsim")
    est = sum(parts.values())
    avail = available_memory()
    if avail is not None and est > limit_fraction * avail:
        if parts["threads"] >= max(parts["simulations"], parts["controller"], parts["optimizer"]):
            threads = cfg.run.workers or (os.cpu_count() or 1)
            raise UserError(f"run would need about {est / 2**30:.1f} GiB, most of it for {threads} physics threads "
                            f"(one MuJoCo workspace each), but only {avail / 2**30:.1f} GiB is available; "
                            f"reduce run.workers (--workers; this machine has {os.cpu_count()} cores)")
        raise UserError(f"run would need about {est / 2**30:.1f} GiB for {nsim} simulations "
                        f"({cfg.ga.population} individuals x {len(world.scenario.patterns)} patterns) but only "
                        f"{avail / 2**30:.1f} GiB is available; reduce ga.population or the creature/scenario size")
    return est


def replay_memory(world: World, steps: int) -> int:
    """Bytes a recorded replay of `steps` control steps needs: the Recorder keeps one frame per
    step (qpos, body poses, controls, CPG, angles, sensors, contacts) as small arrays in lists,
    then copies them into the Trajectory (factor 2), plus numpy's per-array overhead."""
    m = world.model
    n = world.n_creatures
    floats = (m.nq + m.nbody * 7 + m.nu + 2 * n * world.n_dof + n * world.n_sensors * 3
              + n * world.feet.shape[1] + 2 * n)
    return (steps + 1) * (2 * 8 * floats + 10 * 112)


def check_replay_memory(world: World, steps: int, limit_fraction: float = 0.8) -> int:
    """Refuse up front a replay whose recording would not fit in memory (UserError); the estimate."""
    est = replay_memory(world, steps)
    avail = available_memory()
    if avail is not None and est > limit_fraction * avail:
        raise UserError(f"recording {steps} steps would need about {est / 2**30:.1f} GiB but only "
                        f"{avail / 2**30:.1f} GiB is available; use fewer --steps")
    return est
