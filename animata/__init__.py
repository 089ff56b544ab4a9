"""animata: virtual creatures that learn to move in simulated worlds, rendered as animation."""

__version__ = "0.2.0"  # the one place; pyproject.toml reads it, CHANGELOG.md says what changed


def load(scenario: str = "ground", preset: str | None = None, **kwargs):
    """An experiment in memory: its config, world, optimizer and evaluator (animata.api.load).

    animata.load("ground", preset="quick", population=12, seed=0), or any key as "section.key":
    animata.load("water", **{"cpg.posture": 0.0}). Imported on first use, so that importing a
    module of the package does not build the whole stack."""
    from animata.api import load as _load
    return _load(scenario, preset, **kwargs)
