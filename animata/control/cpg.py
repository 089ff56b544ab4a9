"""The Matsuoka CPG of eq. (6)-(8) with the Table 3 constants, one neuron per actuated DOF.

Topology (docs/paper.md, "CPG topology"): the DOF neurons sit on a ring in creature order; neuron i
is inhibited, with the printed weight a_ij = 1.070772, by the `inhibitors` nearest neurons of odd
ring distance (distance 1, 3, 5, ...). That graph is bipartite (even vs odd neurons, two
antagonist groups) and each neuron has in-degree k, so the antiphase mode has eigenvalue -k*a.
Matsuoka's condition 1 + T_r/T_a < k*a < 1 + b then holds with the printed T_r, T_a for k >= 9
and b > k*a - 1: with k = 10 the network oscillates for b from about 10.7 upward (0.2-2 Hz),
and b, the ANN's "frequency" output, sets the rate. The torque is tanh((y - z) / scale):
y - z is exactly zero-mean over a period (T_a dz/dt = y - z), which gives torques of both signs.

Phase synapses (cpg.phase_synapses, docs/paper.md "CPG phase synapses"): the ring locks its neurons
into two antiphase groups, so on its own every joint swings at phase 0 or pi. But z is the low-pass
of y with T_a dz/dt = y - z, so z's oscillating part lags y - z by exactly 90 deg at any frequency;
z_i - z_{i+1} (its antiphase neighbour) removes the mean. With two evolved synapses per DOF the
output mixes the two, u_i = (c_i (y_i - z_i) + s_i QUADRATURE_GAIN (z_i - z_{i+1})) / scale, so each
joint gets its own phase and amplitude (neighbouring spine joints can hold a lag: a travelling wave).
"""
from __future__ import annotations

import numpy as np

# std(y - z) / std(z_i - z_{i+1}) of the ring at b = 20 (1.1 Hz): 0.55 (0.27 at b = 12, 0.93 at
# b = 40; docs/paper.md, "CPG phase synapses"), so the two mixed signals have similar amplitude.
QUADRATURE_GAIN = 0.55


def inhibitor_table(n: int, k: int) -> np.ndarray:
    """(n, k) indices of the neurons that inhibit each neuron: odd ring distances 1, 3, ..."""
    if k == 0 or n < 2:
        return np.zeros((n, 0), dtype=np.int64)
    half = k // 2
    offsets = []
    for m in range(half):
        d = 2 * m + 1
        offsets += [d, -d]
    idx = (np.arange(n)[:, None] + np.array(offsets)[None, :]) % n
    return idx


def inhibition_matrix(n: int, k: int, a: float) -> np.ndarray:
    """Dense a_ij (for analysis and tests); the simulation uses inhibitor_table."""
    A = np.zeros((n, n))
    for i, row in enumerate(inhibitor_table(n, k)):
        for j in row:
            A[i, j] += a
    return A


def start_state(n: int) -> np.ndarray:
    """The CPG's x at the start of every episode: a fixed asymmetric start (0.1 on the even
    neurons) breaks the symmetry between the two antagonist groups."""
    return np.where(np.arange(n) % 2 == 0, 0.1, 0.0)


class CPG:
    """State x, z of shape (rows, n); stepped with explicit Euler substeps."""

    def __init__(self, rows: int, n: int, a: float, tr: float, ta: float, inhibitors: int,
                 dt: float, substeps: int, output_scale: float):
        self.table = inhibitor_table(n, inhibitors)
        self.a, self.tr, self.ta = a, tr, ta
        self.h = dt / substeps
        self.substeps = substeps
        self.scale = output_scale
        self.partner = (np.arange(n) + 1) % n  # the antiphase neighbour (ring distance 1)
        self.x = np.zeros((rows, n))
        self.z = np.zeros((rows, n))

    def reset(self, x0: np.ndarray | None = None) -> None:
        self.x[:] = 0.0 if x0 is None else x0
        self.z[:] = 0.0

    def _inhibition(self, y: np.ndarray) -> np.ndarray:
        """sum_j a_ij y_j, added in a fixed order: numpy's axis reductions may reorder the sum
        by array shape, which would make a simulation's result depend on its batch size."""
        if not self.table.shape[1]:
            return np.zeros_like(y)
        acc = y[:, self.table[:, 0]]
        for c in range(1, self.table.shape[1]):
            acc += y[:, self.table[:, c]]
        return self.a * acc

    @property
    def y(self) -> np.ndarray:
        """Eq. (8)."""
        return np.maximum(self.x, 0.0)

    def step(self, g: np.ndarray, b: np.ndarray, rows: slice = slice(None),
             offset: np.ndarray | None = None, mix: np.ndarray | None = None) -> np.ndarray:
        """Advance one control period with parameters g, b (rows, n); return the torque signal in (-1, 1).

        rows: the state rows to advance (a slice: the others are left as they are).
        offset: optional posture offsets o (rows, n) added inside the tanh (cpg.posture).
        mix: optional phase synapses (rows, 2 n): c then s of each DOF (cpg.phase_synapses)."""
        x, z, h = self.x[rows], self.z[rows], self.h
        for _ in range(self.substeps):
            y = np.maximum(x, 0.0)
            inh = self._inhibition(y)
            dx = (-x - inh - b * z + g) / self.tr  # eq. (6)
            dz = (y - z) / self.ta  # eq. (7)
            x += h * dx
            z += h * dz
        u = np.maximum(x, 0.0) - z
        if mix is not None:
            n = u.shape[1]
            u = mix[:, :n] * u + mix[:, n:] * (QUADRATURE_GAIN * (z - z[:, self.partner]))
        u = u / self.scale
        return np.tanh(u if offset is None else u + offset)
