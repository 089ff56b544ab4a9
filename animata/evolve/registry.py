"""The optimizers by name: make one for a run, restore one from a checkpoint.

Every optimizer has the same two constructors, `from_config(cfg, n_genes, neuron_slices)` and
`from_state(state, cfg)`, and writes its name under the state key "name". The run loop, the
resume checks and the memory estimate go through this table; none branches on a name.
"""
from __future__ import annotations

import numpy as np

from animata.config import Config
from animata.control.controller import Layout
from animata.errors import UserError
from animata.evolve.cmaes import CMAES
from animata.evolve.ga import GA

OPTIMIZERS = {GA.name: GA, CMAES.name: CMAES}
# the key the GA's state used for its name before "name" was the one key (checkpoints written then)
_LEGACY_NAME_KEY = "optimizer"


def optimizer_class(name: str):
    try:
        return OPTIMIZERS[name]
    except KeyError:
        raise UserError(f"unknown optimizer {name!r} (known: {', '.join(OPTIMIZERS)})") from None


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
