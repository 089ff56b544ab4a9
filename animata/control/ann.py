"""The ANN of eq. (4)-(5): sigmoid neurons with temperature T, one weight set per row.

T is fixed at 4 (TEMPERATURE): the paper gives no value, and T = 1-2 saturated random genomes'
outputs and walked worse (docs/paper.md, "Sight steers"; the key ann.temperature is retired,
docs/retired.md).

Weights are per row (each row is one creature of one simulation), so the forward pass is a
stacked matrix-vector product. Each row is computed on its own, so a row's result does not
depend on how many rows are evaluated together (the basis of thread- and engine-independence).
"""
from __future__ import annotations

import numpy as np

TEMPERATURE = 4.0  # T of eq. (5): every run's value


def sigmoid(u: np.ndarray, temperature: float) -> np.ndarray:
    """Eq. (5): v = 1 / (exp(-u / T) + 1). exp may overflow to inf for a very negative u: v is then
    exactly 0, which is the right limit, so numpy's overflow warning is silenced."""
    with np.errstate(over="ignore"):
        return 1.0 / (np.exp(-u / temperature) + 1.0)


def layer(weights: np.ndarray, inputs: np.ndarray, temperature: float) -> np.ndarray:
    """Eq. (4)-(5) for one layer. weights (rows, n_out, n_in + 1) with the bias last; inputs (rows, n_in)."""
    # Stacked matrix-vector products: each row's sum runs the same way whatever the number of
    # rows (tests/evaluate/test_invariance.py checks this bit for bit).
    u = np.matmul(weights[:, :, :-1], inputs[:, :, None])[:, :, 0] + weights[:, :, -1]
    return sigmoid(u, temperature)


def forward(layers: list[np.ndarray], inputs: np.ndarray, temperature: float = TEMPERATURE) -> np.ndarray:
    v = inputs
    for w in layers:
        v = layer(w, v, temperature)
    return v
