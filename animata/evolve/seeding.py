"""A search started from an evolved genome instead of the paper's random population (run.init_from).

What a user does with it: evolve in one world, then go on in a harder one from what was learnt
(the swarm of four, then eight; the ground, then the shore) without paying again for the walk.
The source is a run directory (its best.json) or any JSON file with a "genome" list, such as
best.json or generation0.json. The genome is read as this run's controller reads genomes, so it
must have this run's gene count (or be this controller without the S_L- input, which is added
with zero synapses); anything else is refused in one line before a file is written.
The run directory keeps a copy (init.json), so the run reproduces without its source.
"""
from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np

from animata.errors import UserError

RECORD_KEYS = ("fitness", "generation", "scenario", "optimizer")


def source_file(path: str | Path) -> Path:
    """The JSON file a run.init_from value names: a run directory's best.json, or the file itself."""
    p = Path(path)
    return p / "best.json" if p.is_dir() else p


def read_seed(path: str | Path, layout, bounds: tuple[float, float] = (-1.0, 1.0)) -> dict:
    """{"from": path, "genome": [...], and the source's fitness/generation/scenario/optimizer if given},
    checked against this run's controller layout (animata.control.controller.Layout) and the genes'
    bounds. A genome made without S_L- for a layout with it (ann.negative_light_input) is taken in
    with zero synapses from S_L-, so it starts as the controller it was ("widened" in the record)."""
    n_genes = layout.n_genes
    f = source_file(path)
    try:
        data = json.loads(f.read_text())
    except FileNotFoundError:
        raise UserError(f"run.init_from: {f} does not exist (give a run directory or a genome .json file)") from None
    except IsADirectoryError:
        raise UserError(f"run.init_from: {f} is a directory without best.json") from None
    except OSError as e:
        raise UserError(f"run.init_from: cannot read {f} ({e.strerror})") from None
    except (ValueError, UnicodeDecodeError) as e:
        raise UserError(f"run.init_from: {f} is not valid JSON ({e})") from None
    genome = data.get("genome") if isinstance(data, dict) else None
    if not isinstance(genome, list) or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                               for v in genome):
        raise UserError(f"run.init_from: {f} has no \"genome\" list of numbers")
    widened = layout.negative and len(genome) == dataclasses.replace(layout, negative=False).n_genes
    if len(genome) != n_genes and not widened:
        raise UserError(f"run.init_from: {f} holds a genome of {len(genome)} genes, this run's controller has "
                        f"{n_genes} (the source must use the same creature, sensors and controller)")
    lo, hi = bounds
    if not all(math.isfinite(v) and lo <= v <= hi for v in genome):
        raise UserError(f"run.init_from: {f} has genes outside [{lo:g}, {hi:g}] or not finite")
    if widened:
        genome = layout.with_negative_input(np.asarray(genome, dtype=np.float64)).tolist()
    seed = {"from": str(path), "genome": [float(v) for v in genome]}
    if widened:
        seed["widened"] = "S_L- synapses added at 0 (ann.negative_light_input)"
    seed.update({k: data[k] for k in RECORD_KEYS if k in data})
    return seed


def genome_of(seed: dict | None) -> np.ndarray | None:
    return None if seed is None else np.asarray(seed["genome"], dtype=np.float64)
