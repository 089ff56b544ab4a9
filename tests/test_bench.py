"""animata bench at a tiny size: every figure is there and positive; the raw reference is the
closed loop's own physics (its open-loop replay ends in the same state). Speed is not checked."""
import json
import subprocess
import sys

import pytest

from animata.evaluate.bench import run_bench

KEYS = ("raw_steps_per_s", "closed_loop_steps_per_s", "ratio_closed_to_raw", "naive_steps_per_s",
        "speedup_vs_naive", "paper_generation_s", "closed_loop_no_overlap_steps_per_s", "overlap_speedup",
        "thread_speedup", "cpu_ratio_closed_to_raw", "cpu_speedup_vs_naive")


def _check(res: dict, threads: list[int]) -> None:
    for k in KEYS:
        assert isinstance(res[k], float) and res[k] > 0, k
    assert set(res["thread_scaling"]) == {str(t) for t in threads}
    assert all(v > 0 for v in res["thread_scaling"].values())
    assert all(v > 0 for v in res["cpu_us_per_step"].values())
    assert res["raw_replays_closed_loop"] is True
    assert res["results_identical_across_threads_and_overlap"] is True
    s = res["setup"]
    assert s["simulations"] == s["population"] * s["patterns"]
    # the implied paper generation is 200 x 4 x 3000 steps at the measured closed-loop rate
    assert res["paper_generation_s"] == pytest.approx(200 * 4 * 3000 / res["closed_loop_steps_per_s"])
    # where a physics step goes: MuJoCo's timers, the named stages within the whole step
    st = res["stages"]
    us = st["us_per_physics_step"]
    top = ("position", "velocity", "actuation", "constraint_solver", "advance")
    assert us["step"] > 0 and all(us[k] >= 0 for k in top)
    assert sum(us[k] for k in top) <= us["step"] * 1.0001
    assert sum(us[k] for k in ("kinematics", "inertia", "collision", "make_constraints",
                                "project_constraints")) <= us["position"] * 1.0001
    assert us["other"] == pytest.approx(us["step"] - sum(us[k] for k in top), abs=1e-9)
    assert st["physics_steps_per_control_period"] == s["substeps"]
    assert st["us_per_control_period"] == pytest.approx(us["step"] * s["substeps"])
    assert st["nefc_mean"] >= 0 and st["solver_iterations_mean"] >= 0


@pytest.mark.parametrize("scenario", ["ground", "water"])
def test_bench_reports_every_figure(scenario):
    res = run_bench(scenario, population=2, steps=6, threads=[1, 2], repeat=1, naive_sims=2)
    _check(res, [1, 2])
    assert res["setup"]["scenario"] == scenario


def test_bench_command_prints_json():
    p = subprocess.run([sys.executable, "-m", "animata", "bench", "--population", "2", "--steps", "5",
                        "--threads", "1,2", "--repeat", "1", "--naive-sims", "2", "--json"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    _check(json.loads(p.stdout), [1, 2])


def test_bench_takes_config_keys_and_names_the_physics():
    """--set reaches the world: the fast setting halves the physics steps per control period."""
    res = run_bench("ground", population=2, steps=4, threads=[1], repeat=1, naive_sims=2,
                    overrides={"episode": {"physics": "fast"}})
    assert res["setup"]["physics"] == "fast" and res["setup"]["substeps"] == 2
    assert res["stages"]["physics_steps_per_control_period"] == 2
    p = subprocess.run([sys.executable, "-m", "animata", "bench", "--set", "episode.physics=warp"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "episode.physics" in p.stderr and len(p.stderr.strip().splitlines()) == 1


def test_bench_refuses_an_unknown_scenario():
    p = subprocess.run([sys.executable, "-m", "animata", "bench", "--scenario", "nowhere"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "nowhere" in p.stderr and len(p.stderr.strip().splitlines()) == 1
