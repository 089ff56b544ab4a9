"""The optimizers by name: make one for a run, restore one from a checkpoint.

Every optimizer has the same two constructors, `from_config(cfg, n_genes, neuron_slices)` and
`from_state(state, cfg)`, and writes its name under the state key "name". The run loop, the
resume checks, the memory estimate, the config's check of run.optimizer and the command line's
--optimizer choices go through this table; none branches on a name or lists the names again.
"""
from __future__ import annotations

import numpy as np

from animata.config import Config
from animata.control.controller import Layout
from animata.errors import UserError


def _ga():
    from animata.evolve.ga import GA
    return GA


def _cmaes():
    from animata.evolve.cmaes import CMAES  # pycma (a second to import) only when a CMA-ES is wanted
    return CMAES


# name -> the optimizer's class, imported when it is first asked for (the command line reads the names)
OPTIMIZERS = {"ga": _ga, "cmaes": _cmaes}
# the key the GA's state used for its name before "name" was the one key (checkpoints written then)
_LEGACY_NAME_KEY = "optimizer"


def optimizer_class(name: str):
    try:
        return OPTIMIZERS[name]()
    except (KeyError, TypeError):
        raise UserError(f"unknown optimizer {name!r} (run.optimizer; known: {', '.join(OPTIMIZERS)})") from None


def make(cfg: Config, layout: Layout, init: np.ndarray | None = None):
    """The optimizer cfg.run.optimizer over genomes of `layout`, seeded with cfg.run.seed, its search
    started from the genome `init` if given (run.init_from)."""
    return optimizer_class(cfg.run.optimizer).from_config(cfg, layout.n_genes, layout.output_neuron_slices(), init)


def state_name(state: dict) -> str:
    """The name of the optimizer that wrote `state` ("" if it names none)."""
    return str(state.get("name", state.get(_LEGACY_NAME_KEY, "")))


def restore(state: dict, cfg: Config):
    """The optimizer that wrote `state`, continuing exactly where it stopped."""
    return optimizer_class(state_name(state)).from_state(state, cfg)
