"""A real (tiny) evolved run with its products, for the tests that compare products with each other."""
from __future__ import annotations

from pathlib import Path


def tiny_run(out: Path, scenario: str = "ground", creature: str | None = None, steps: int = 150,
             video: bool = True) -> Path:
    """Evolve 1 generation of 4 (``steps`` control steps), then write every product into ``out``."""
    from animata import config
    from animata.render import gl
    from animata.run import evolve
    gl.setup()
    run = {"scenario": scenario, "generations": 1, "workers": 1}
    if creature:
        run["creature"] = str(Path(creature).resolve())
    cfg = config.build("quick", overrides={"run": run, "ga": {"population": 4, "elite": 1},
                                           "episode": {"steps": steps}})
    evolve(cfg, out, progress=False, log=lambda s: None)
    from animata.render.products import render_products
    from animata.run.replay import replay_run
    model, traj = replay_run(out, 0)
    render_products(model, traj, out, video="best.mp4" if video else None, html="viewer.html", gltf="best.glb",
                    plots="plots", history_csv=out / "history.csv", progress=False)
    return out
