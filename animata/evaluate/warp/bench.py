"""`animata bench --engine warp`: the MuJoCo Warp engine's speed, its scaling with the number of
worlds, and its agreement with the C engine, measured side by side in one run.

The keys are the C bench's (animata.evaluate.bench) where they mean the same thing:
- raw_steps_per_s: physics alone on the device (the substeps and the pose update of every world,
  with the controls and fluid forces the closed loop left in place), no controller kernels.
- closed_loop_steps_per_s: the Warp engine's whole control period (sensors, ANN, CPG, torques,
  fluid forces, physics, fitness), a CUDA graph on a GPU.
- naive_steps_per_s and c_engine_steps_per_s: MuJoCo's C engine on this machine's cores, the naive
  per-simulation loop and animata's batched evaluator, on the same genomes.
- thread_scaling / thread_speedup, the overlap figures and stages: None (one device, no C timers;
  see worlds_per_s instead); results_identical_across_threads_and_overlap: two runs on the device.
- worlds_per_s: closed-loop steps/s at each population of `scaling` (x the scenario's patterns).
- paper_generation_s: 200 x 4 x 3000 steps at the rate measured with 200 individuals (else at
  the bench's population).
- agreement: the Warp engine's fitness of the bench's genomes against the C engine's (the largest
  relative difference, and Spearman's rank correlation), and whether a second run on the same
  device gives the same numbers bit for bit.
"""
from __future__ import annotations

import os
import platform
import time

import numpy as np

from animata.evaluate.bench import (PAPER_STEPS_PER_GENERATION, bench_config, bench_setup, estimate_line,
                                    genomes_for, naive_steps_per_s, run_estimate)


def spearman(a: np.ndarray, b: np.ndarray) -> float:
    """Spearman's rank correlation of two samples without ties (finite values)."""
    ra = np.argsort(np.argsort(a)).astype(float)
    rb = np.argsort(np.argsort(b)).astype(float)
    ra -= ra.mean()
    rb -= rb.mean()
    den = np.sqrt((ra * ra).sum() * (rb * rb).sum())
    return float((ra * rb).sum() / den) if den > 0 else 1.0


def _timed(fn) -> tuple[float, float]:
    c0, t0 = time.process_time(), time.perf_counter()
    fn()
    return time.perf_counter() - t0, time.process_time() - c0


def run_warp_bench(scenario: str = "ground", population: int = 50, steps: int = 200, device: str = "",
                   repeat: int = 2, scaling: list[int] | None = None, scaling_steps: int = 20,
                   naive_sims: int | None = None, seed: int = 0, log=None, overrides: dict | None = None,
                   generations: int | None = None, episode_steps: int | None = None) -> dict:
    """generations (and episode_steps): also price a run of that size at the Warp closed loop's rate,
    as the C bench does."""
    from animata.evaluate.episode import Simulator
    from animata.evaluate.warp.engine import WarpSimulator, init_warp, resolve_device
    say = log or (lambda s: None)
    wp = init_warp()
    import mujoco
    import mujoco_warp
    device = resolve_device(device)
    cfg, w, patterns, genomes, nsim = bench_setup(scenario, population, steps, seed, overrides)
    load0 = os.getloadavg()[0] if hasattr(os, "getloadavg") else None

    say(f"Warp engine on {device}: {nsim} worlds (compiles its kernels on first use)")
    sim = WarpSimulator(w, cfg, population, device)
    t_first, _ = _timed(lambda: sim.run(genomes, 1))
    first = sim.run(genomes, steps)
    best = {"closed": np.inf, "raw": np.inf}
    cpu = {"closed": np.inf, "raw": np.inf}
    identical = True
    for r in range(repeat):
        say(f"repetition {r + 1}/{repeat}")
        out = {}
        dt, c = _timed(lambda: out.setdefault("r", sim.run(genomes, steps)))
        best["closed"], cpu["closed"] = min(best["closed"], dt), min(cpu["closed"], c)
        identical &= bool(np.array_equal(out["r"].fitness, first.fitness))
        dt, c = _timed(lambda: _physics_only(sim, steps))
        best["raw"], cpu["raw"] = min(best["raw"], dt), min(cpu["raw"], c)
    closed = nsim * steps / best["closed"]
    raw = nsim * steps / best["raw"]

    say("C engine on the same genomes (all cores)")
    c_sim = Simulator(w, cfg, nsim, 0)
    c_res = None
    c_best = np.inf
    for _ in range(repeat):
        out = {}
        dt, _c = _timed(lambda: out.setdefault("r", c_sim.run(genomes, patterns, steps)))
        c_best, c_res = min(c_best, dt), out["r"]
    c_rate = nsim * steps / c_best
    procs = os.cpu_count() or 1
    n_naive = min(nsim, naive_sims or max(2 * procs, nsim // 16))
    say(f"naive reference: {n_naive} simulations on {procs} processes")
    naive, naive_cpu = naive_steps_per_s(cfg, genomes, patterns, steps, procs, n_naive)

    ok = np.isfinite(first.fitness) & np.isfinite(c_res.fitness)
    rel = np.abs(first.fitness[ok] - c_res.fitness[ok]) / np.maximum(np.abs(c_res.fitness[ok]), 1e-9)
    scaling = list(scaling if scaling is not None else [200, 1000, 5000])
    worlds = {}
    for n in scaling:
        say(f"scaling: {n} individuals x {len(patterns)} patterns, {scaling_steps} steps")
        s = sim if n == population else WarpSimulator(w, cfg, n, device)
        g = genomes_for(bench_config(scenario, n, scaling_steps, seed, overrides), w, seed)
        s.run(g, 1)  # compile / capture outside the timing
        dt, _c = _timed(lambda: s.run(g, scaling_steps))
        worlds[str(n)] = n * len(patterns) * scaling_steps / dt
        if s is not sim:
            del s
    paper_rate = worlds.get("200", closed)
    load1 = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    return {
        "raw_steps_per_s": raw,
        "closed_loop_steps_per_s": closed,
        "ratio_closed_to_raw": closed / raw,
        "naive_steps_per_s": naive,
        "speedup_vs_naive": closed / naive,
        "c_engine_steps_per_s": c_rate,
        "speedup_vs_c_engine": closed / c_rate,
        "thread_scaling": None,
        "thread_speedup": None,
        "worlds_per_s": worlds,
        "paper_generation_s": PAPER_STEPS_PER_GENERATION / paper_rate,
        "paper_run_100_generations_min": 100 * PAPER_STEPS_PER_GENERATION / paper_rate / 60,
        "run_estimate": run_estimate(closed, population, len(patterns), episode_steps or steps, generations),
        "closed_loop_no_overlap_steps_per_s": None,  # the C engine's pipeline; nothing to overlap on a device
        "overlap_speedup": None,
        "cpu_us_per_step": {"raw": 1e6 * cpu["raw"] / (nsim * steps), "closed_loop": 1e6 * cpu["closed"] / (nsim * steps),
                            "naive": 1e6 * naive_cpu},
        # host CPU time per step: on a GPU the host only launches (a graph per control period)
        "cpu_ratio_closed_to_raw": cpu["raw"] / cpu["closed"],
        "cpu_speedup_vs_naive": naive_cpu / (cpu["closed"] / (nsim * steps)),
        "stages": None,  # MuJoCo's C timers; MuJoCo Warp has none per stage
        # wall time per step of the controller's kernels (closed loop minus physics alone)
        "controller_us_per_step": 1e6 * (best["closed"] - best["raw"]) / (nsim * steps),
        "controller_cpu_us_per_step": 1e6 * (cpu["closed"] - cpu["raw"]) / (nsim * steps),
        "raw_replays_closed_loop": False,  # raw continues from the loop's end state, it is no replay
        "results_identical_across_threads_and_overlap": identical,  # here: two runs on the same device
        "first_call_s": t_first,
        "closed_loop_episode_s": best["closed"],  # one whole evaluation of the bench's population
        "agreement": {"genomes": int(ok.sum()), "fitness_max_rel_diff": float(rel.max()) if rel.size else None,
                      "fitness_median_rel_diff": float(np.median(rel)) if rel.size else None,
                      "fitness_spearman": spearman(first.fitness[ok], c_res.fitness[ok]) if ok.sum() > 1 else None,
                      "unstable_warp": int(first.unstable.sum()), "unstable_c": int(c_res.unstable.sum()),
                      "same_device_identical": identical},
        "setup": {"engine": "warp", "device": device, "scenario": w.scenario.name, "population": population,
                  "patterns": len(patterns), "simulations": nsim, "steps": steps, "substeps": w.substeps,
                  "physics": cfg.episode.physics, "repeat": repeat, "scaling_steps": scaling_steps,
                  "naive_simulations": n_naive, "cpu_count": os.cpu_count(), "mujoco": mujoco.__version__,
                  "mujoco_warp": getattr(mujoco_warp, "__version__", "?"), "warp": wp.config.version,
                  "python": platform.python_version(), "cuda_graph": sim.graph is not None,
                  "step": "one control period (1/60 s) of one simulation",
                  "load_average_start_end": [load0, load1]},
    }


def _physics_only(sim, steps: int) -> None:
    """The physics of `steps` control periods of every world, the controls left as they are."""
    wp, mjw = sim.wp, sim.mjw
    with wp.ScopedDevice(sim.device):
        for _ in range(steps):
            for _ in range(sim.world.substeps):
                mjw.step(sim.m, sim.d)
            mjw.kinematics(sim.m, sim.d)
            mjw.com_pos(sim.m, sim.d)
            mjw.com_vel(sim.m, sim.d)
        wp.synchronize_device(sim.device)


def format_text(res: dict) -> str:
    s, a = res["setup"], res["agreement"]
    lines = [f"animata bench --engine warp: device {s['device']}, scenario {s['scenario']}, physics {s['physics']}, "
             f"{s['simulations']} worlds ({s['population']} x {s['patterns']} patterns) x {s['steps']} steps, "
             f"{s['substeps']} substeps, best of {s['repeat']}, CUDA graph {s['cuda_graph']}"]
    lines.append(f"  raw physics on the device         {res['raw_steps_per_s']:12.0f} steps/s")
    lines.append(f"  closed loop (Warp engine)         {res['closed_loop_steps_per_s']:12.0f} steps/s"
                 f"   ratio to raw {res['ratio_closed_to_raw']:.3f}")
    lines.append(f"  C engine, batched, all cores      {res['c_engine_steps_per_s']:12.0f} steps/s"
                 f"   Warp / C {res['speedup_vs_c_engine']:.3f}x")
    lines.append(f"  naive (mj_step loop per process)  {res['naive_steps_per_s']:12.0f} steps/s"
                 f"   Warp / naive {res['speedup_vs_naive']:.3f}x")
    lines.append("  worlds/s by population: " + ", ".join(f"{k} ind: {v:,.0f}" for k, v in res["worlds_per_s"].items()))
    lines.append(f"  one paper generation (200 x 4 x 3000 steps) ~ {res['paper_generation_s']:.1f} s; "
                 f"100 generations ~ {res['paper_run_100_generations_min']:.1f} min")
    if res.get("run_estimate"):
        lines.append(estimate_line(res["run_estimate"]))
    lines.append(f"  agreement with the C engine over {a['genomes']} genomes: fitness rel. diff max "
                 f"{a['fitness_max_rel_diff']:.3g}, median {a['fitness_median_rel_diff']:.3g}, rank correlation "
                 f"{a['fitness_spearman']:.3f}; unstable warp {a['unstable_warp']} / C {a['unstable_c']}; "
                 f"same device twice identical: {a['same_device_identical']}")
    return "\n".join(lines)
