"""Genome <-> controller: the chromosome is the list of ANN synaptic weights (section 3).

Layout: the layers' weight matrices (n_out, n_in + 1), bias last, flattened row by row and
concatenated. A row is one neuron's incoming synapses, so the crossover of section 3 (swap the
synapses of one output neuron) is a swap of one contiguous slice.
ANN inputs (Table 2): for each sensor S_L, S_I, S_P; then for each DOF cos(theta_A), omega_A/omega_max.
ANN outputs: g_i for each DOF, then b_i for each DOF (the CPG parameters of eq. 6), then, with
`posture=True` (config `cpg.posture` > 0, an extension of the paper), one posture offset o_i per
DOF that shifts the CPG's output: torque_i = gear_i * w_i * tanh((y_i - z_i) / scale + o_i).
The paper's two parameters only change a joint's amplitude and rate around its rest, and y - z
is zero-mean, so without o_i no sensor can make the body hold a bend (steer) (docs/paper.md).
Motor synapses (section 3: "the GA optimizes synaptic weights of ANNs and CPGs"): with
`motor=True` the genome ends with one weight w_i in [-1, 1] per DOF from CPG neuron i to its
actuator, torque_i = gear_i * w_i * tanh((y_i - z_i) / scale). It lets evolution choose each
joint's sign and strength, which the two fixed antagonist groups of the CPG cannot
(docs/paper.md, "CPG output"). With `phase=True` (config `cpg.phase_synapses`) there are two such
synapses per DOF, c_i then s_i (all c, then all s), mixing the neuron's output with its quadrature
so that each joint also gets its own phase (animata/control/cpg.py). With `medium` (config
`cpg.medium_synapses`) the phase synapses come twice, the land set (c, s) then the water set
(c, s), and the medium the sensors read selects between them (animata/control/policy.py). With
`negative` (config `ann.negative_light_input`) each sensor also gives S_L- (eq. 1 over the negative
lights alone), read after the joints' inputs. With `steering` (config `cpg.steering` > 0) the genome
ends with one more weight k_i per DOF, a crossed synapse from the eyes' left-right difference
D = sum_s side_s S_L,s to the joint's torque offset: torque_i = gear_i tanh(... + o_i + steering k_i D)
(animata/control/policy.py; docs/paper.md, "Steering synapses").
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from animata.control.ann import TEMPERATURE

if TYPE_CHECKING:
    from animata.config import Config
    from animata.world.builder import World


@dataclass(frozen=True)
class Layout:
    n_sensors: int
    n_dof: int
    hidden: int
    motor: bool = True
    posture: bool = False
    phase: bool = False
    medium: bool = False  # a second set of phase synapses, for the water (cpg.medium_synapses)
    negative: bool = False  # one more input per sensor, S_L- (ann.negative_light_input), after the joints'
    steering: bool = False  # one crossed synapse per DOF from the eyes' difference (cpg.steering), last

    @property
    def n_inputs(self) -> int:
        return (3 + self.negative) * self.n_sensors + 2 * self.n_dof

    @property
    def n_outputs(self) -> int:
        return (2 + self.posture) * self.n_dof

    @property
    def shapes(self) -> list[tuple[int, int]]:
        if self.hidden:
            return [(self.hidden, self.n_inputs + 1), (self.n_outputs, self.hidden + 1)]
        return [(self.n_outputs, self.n_inputs + 1)]

    @property
    def n_ann_genes(self) -> int:
        return sum(r * c for r, c in self.shapes)

    @property
    def n_genes(self) -> int:
        return self.n_ann_genes + self.n_motor_genes + self.n_steering_genes

    @property
    def n_steering_genes(self) -> int:
        return self.n_dof if self.steering else 0

    @property
    def n_motor_genes(self) -> int:
        if self.phase:
            return (4 if self.medium else 2) * self.n_dof
        return self.n_dof if self.motor else 0

    def motor_weights(self, genomes: np.ndarray) -> np.ndarray:
        """(m, n_dof) CPG-to-actuator synapses (ones when motor synapses are off); (m, 2 n_dof) phase
        synapses with `phase` (land then water, (m, 4 n_dof), with `medium`)."""
        if not self.motor and not self.phase:
            return np.ones((len(genomes), self.n_dof))
        return genomes[:, self.n_ann_genes:self.n_ann_genes + self.n_motor_genes]

    def synapses(self, genomes: np.ndarray) -> np.ndarray:
        """The motor (or phase) synapses, then with `steering` the n_dof steering synapses k_i:
        everything a controller row needs besides the ANN's layers (Policy.act splits them)."""
        motor = self.motor_weights(genomes)
        if not self.steering:
            return motor
        return np.concatenate([motor, genomes[:, self.n_genes - self.n_dof:]], axis=1)

    def cpg_parameters(self, out: np.ndarray, cpg) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """ANN outputs v in (0, 1), (rows, n_outputs) -> g, b (and the posture offsets o, else None).

        cpg: the config's CPG section (g_max, b_min, b_max, posture)."""
        n = self.n_dof
        g = cpg.g_max * out[:, :n]
        b = cpg.b_min + (cpg.b_max - cpg.b_min) * out[:, n:2 * n]
        o = cpg.posture * (2.0 * out[:, 2 * n:3 * n] - 1.0) if self.posture else None
        return g, b, o

    def unpack(self, genomes: np.ndarray) -> list[np.ndarray]:
        """(m, n_genes) -> per-layer weights (m, n_out, n_in + 1), views where possible."""
        out, o = [], 0
        for r, c in self.shapes:
            out.append(genomes[:, o:o + r * c].reshape(len(genomes), r, c))
            o += r * c
        return out

    def constant_genome(self, outputs: np.ndarray, motor: np.ndarray, temperature: float = TEMPERATURE) -> np.ndarray:
        """A hand-set genome whose ANN ignores its inputs and emits `outputs` (n_outputs,) in (0, 1);
        `motor` is the motor (or phase) synapses. For tests and hand-designed gaits."""
        v = np.clip(np.asarray(outputs, dtype=np.float64), 1e-9, 1 - 1e-9)
        genes = np.zeros(self.n_genes)
        r, c = self.shapes[-1]
        last = self.n_ann_genes - r * c
        genes[last:self.n_ann_genes].reshape(r, c)[:, -1] = temperature * np.log(v / (1 - v))
        genes[self.n_ann_genes:self.n_ann_genes + self.n_motor_genes] = motor
        return genes

    def with_negative_input(self, genome: np.ndarray) -> np.ndarray:
        """A genome of this layout without S_L- (n_genes of negative=False) -> the same controller
        with S_L- (negative=True): zero synapses from each S_L- input, so it acts exactly as before
        until evolution gives them weight (run.init_from of a run made without the input)."""
        narrow = dataclasses.replace(self, negative=False)
        genome = np.asarray(genome, dtype=np.float64)
        r, c = narrow.shapes[0]
        first = genome[:r * c].reshape(r, c)
        wide = np.concatenate([first[:, :-1], np.zeros((r, self.n_sensors)), first[:, -1:]], axis=1)
        return np.concatenate([wide.ravel(), genome[r * c:]])

    def output_neuron_slices(self) -> np.ndarray:
        """(n_outputs, 2) gene index ranges [start, stop) of each output neuron's incoming synapses."""
        r, c = self.shapes[-1]
        start = self.n_ann_genes - r * c
        s = start + c * np.arange(r)
        return np.stack([s, s + c], axis=1)


def layout_for(world: "World", cfg: "Config") -> Layout:
    """The controller layout of cfg for the world's creature (its sensors and DOFs)."""
    return Layout(world.n_sensors, world.n_dof, cfg.ann.hidden, cfg.cpg.motor_synapses, cfg.cpg.posture > 0,
                  cfg.cpg.phase_synapses, cfg.cpg.phase_synapses and cfg.cpg.medium_synapses,
                  cfg.ann.negative_light_input, cfg.cpg.steering > 0)
