"""A run's best genome replayed and measured: the data behind `animata analyze`, the closing
summary and the comparisons; and the one way results become JSON (non-finite numbers as null)."""
from __future__ import annotations

import math
from pathlib import Path

from animata.analysis.gait import analyze_trajectory
from animata.analysis.variants import replay_variant


def analyze_run(run_dir, pattern: int = 0, scenario: str | None = None, zero_optical: bool = False,
                blind_to_others: bool = False, steps: int | None = None, skip_s: float = 1.0, save=None,
                genome: str = "best", zero_pressure: bool = False) -> dict:
    """Gait metrics of the run's best genome (or generation 0's best) in one start pattern, with the
    replay's own fitness beside the run's record of it (fitness_check: match, mismatch or not comparable)."""
    model, traj, _ = replay_variant(Path(run_dir), pattern, scenario, zero_optical, blind_to_others, steps,
                                    genome, zero_pressure)
    if save:
        traj.save(save)
    out = analyze_trajectory(traj, model, skip_s=skip_s)
    out.update({"run_dir": str(run_dir), "trained_in": traj.meta.get("trained_in"),
                "zero_optical": zero_optical, "blind_to_others": blind_to_others, "zero_pressure": zero_pressure,
                "evolved_on": traj.meta.get("evolved_on", "mujoco")})
    # the replay's own score of this pattern beside the run's record of it: the same simulation
    # must give the same number (a mismatch: an edited best.json, another animata or MuJoCo)
    replay = traj.meta.get("pattern_fitness")
    stored = traj.meta.get("stored_pattern_fitness")
    out["replay_pattern_fitness"], out["stored_pattern_fitness"] = replay, stored
    out["unstable"] = bool(traj.meta.get("unstable"))
    if scenario or zero_optical or zero_pressure or blind_to_others or steps is not None or stored is None \
            or traj.meta.get("evolved_on") == "warp":
        # a variant, another length, no record, or a run scored on MuJoCo Warp (float32 physics:
        # the C engine's replay agrees only within tolerances, docs/scaling.md)
        out["fitness_check"] = "not comparable"
    elif out["unstable"] or replay is None or not math.isclose(replay, stored, rel_tol=1e-9, abs_tol=1e-9):
        out["fitness_check"] = "mismatch"
    else:
        out["fitness_check"] = "match"
    return out


def json_ready(x):
    """x with non-finite floats as None and numpy scalars as Python ones (for json.dumps)."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: json_ready(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_ready(v) for v in x]
    if hasattr(x, "item"):
        return json_ready(x.item())
    return x
