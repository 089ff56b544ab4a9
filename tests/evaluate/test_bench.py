"""animata bench at a tiny size: every figure is there and positive; the raw reference is the
closed loop's own physics (its open-loop replay ends in the same state). Speed is not checked."""
import json
import subprocess
import sys

import pytest

from animata.evaluate.bench import run_bench, run_estimate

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


@pytest.mark.slow
def test_bench_command_prints_json():
    p = subprocess.run([sys.executable, "-m", "animata", "bench", "--population", "2", "--steps", "5",
                        "--threads", "1,2", "--repeat", "1", "--naive-sims", "2", "--json"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    _check(json.loads(p.stdout), [1, 2])


@pytest.mark.slow
def test_bench_takes_config_keys_and_names_the_physics():
    """--set reaches the world: the fast setting halves the physics steps per control period."""
    res = run_bench("ground", population=2, steps=4, threads=[1], repeat=1, naive_sims=2,
                    overrides={"episode": {"physics": "fast"}})
    assert res["setup"]["physics"] == "fast" and res["setup"]["substeps"] == 2
    assert res["stages"]["physics_steps_per_control_period"] == 2
    p = subprocess.run([sys.executable, "-m", "animata", "bench", "--set", "episode.physics=warp"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "episode.physics" in p.stderr and len(p.stderr.strip().splitlines()) == 1


@pytest.mark.slow
def test_bench_refuses_an_unknown_scenario():
    p = subprocess.run([sys.executable, "-m", "animata", "bench", "--scenario", "nowhere"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "nowhere" in p.stderr and len(p.stderr.strip().splitlines()) == 1


def test_run_estimate_is_the_run_size_over_the_rate():
    est = run_estimate(6000.0, population=100, patterns=4, episode_steps=3000, generations=50)
    assert est["generation_s"] == pytest.approx(100 * 4 * 3000 / 6000.0) == pytest.approx(200.0)
    assert est["run_s"] == pytest.approx(50 * 200.0)


@pytest.mark.slow
def test_bench_estimates_a_run_at_its_measured_rate():
    """--generations: the run of that size at the closed loop's own rate (swarm: per world)."""
    res = run_bench("swarm", population=2, steps=5, threads=[1], repeat=1, naive_sims=2,
                    generations=7, episode_steps=40)
    est, s = res["run_estimate"], res["setup"]
    assert (est["population"], est["patterns"], est["episode_steps"], est["generations"]) == (2, s["patterns"], 40, 7)
    assert est["generation_s"] == pytest.approx(2 * s["patterns"] * 40 / res["closed_loop_steps_per_s"])
    assert est["run_s"] == pytest.approx(7 * est["generation_s"])
    assert run_bench("ground", population=2, steps=3, threads=[1], repeat=1, naive_sims=2)["run_estimate"] is None
    p = subprocess.run([sys.executable, "-m", "animata", "bench", "--population", "2", "--steps", "4", "--threads", "1",
                        "--repeat", "1", "--naive-sims", "2", "--generations", "3", "--episode-steps", "120"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    line = [ln for ln in p.stdout.splitlines() if "this run" in ln]
    assert len(line) == 1 and "2 x 4 patterns x 120 steps" in line[0] and "3 generations ~" in line[0]


@pytest.mark.slow
@pytest.mark.parametrize("argv, named", [(["--generations", "0"], "--generations"),
                                         (["--episode-steps", "100"], "--episode-steps"),
                                         (["--generations", "2", "--episode-steps", "-5"], "--episode-steps")])
def test_bench_refuses_a_bad_estimate(argv, named):
    p = subprocess.run([sys.executable, "-m", "animata", "bench", *argv], capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and named in p.stderr and len(p.stderr.strip().splitlines()) == 1, p.stderr
