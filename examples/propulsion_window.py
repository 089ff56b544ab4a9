"""Re-score stored runs' best genomes under eq. (11) summed over windows (fitness.propulsion_window):

    python examples/propulsion_window.py runs/swarm-s0 runs/swarm-s1 runs/swarm-s2
    python examples/propulsion_window.py --horizontal runs/shore-b-s0   # also eq. (11) in the ground plane

Each genome is replayed in its own scenario at its own episode length, once per window length;
W = 0 is the literal per-period sum, so its fitness equals the run's (docs/paper.md, "Circling on
the spot"). With --horizontal each window is scored again with fitness.propulsion_plane =
"horizontal" (docs/paper.md, "Bobbing on the spot")."""
import json
import sys
from pathlib import Path

import numpy as np

from animata import config
from animata.evaluate.episode import Simulator
from animata.world.load import load_world

WINDOWS_S = (0.0, 1.0, 2.5, 5.0, 10.0)


def main(runs: list[str], horizontal: bool = False) -> None:
    for run in map(Path, runs):
        best = json.loads((run / "best.json").read_text())
        genome = np.array(best["genome"])[None]
        # one world and one simulator per run; Simulator.run reads the window from cfg each time
        cfg = config.from_dict(config.read_toml(run / "config.toml"), str(run / "config.toml"))
        w = load_world(cfg)
        patterns = list(range(len(w.scenario.patterns)))
        sim = Simulator(w, cfg, len(patterns), nthread=1)
        cells = []
        for plane in ("3d", "horizontal") if horizontal else (cfg.fitness.propulsion_plane,):
            cfg.fitness.propulsion_plane = plane
            tag = f" {plane}" if horizontal else ""
            for win in WINDOWS_S:
                cfg.fitness.propulsion_window = win
                r = sim.run(genome, patterns, cfg.episode.steps)
                cells.append(f"W={win:g} s{tag}: f {r.fitness[0]:.3g}, V {r.V.sum():.0f}, L {r.L.sum():.0f}")
        print(f"{run.name}: " + " | ".join(cells), flush=True)


if __name__ == "__main__":
    args = sys.argv[1:]
    main([a for a in args if a != "--horizontal"], "--horizontal" in args)
