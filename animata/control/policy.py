"""The one control step: sensor readings -> ANN (eq. 4-5) -> CPG parameters -> CPG (eq. 6-8) ->
normalised torques, for any number of controller rows (one row = one creature of one simulation).

The evaluator (animata.evaluate.episode), its replays and the naive reference loop of
animata.evaluate.bench all step their controllers here, so the inputs (ann.light_gain,
ann.inputs = centred) and the CPG start state cannot drift between them.
"""
from __future__ import annotations

import numpy as np

from animata import sensors
from animata.config import Config
from animata.control import ann
from animata.control.controller import layout_for
from animata.control.cpg import CPG, start_state
from animata.world.builder import World


def readings(pos: np.ndarray, mat: np.ndarray, lights: np.ndarray, water, pressure_threshold: float,
             negative: bool = False):
    """(readings (..., nsens, 3) of S_L, S_I, S_P; the sensors' x axes) from the sensor sites' poses.

    pos (..., nsens, 3), mat (..., nsens, 9) row-major; lights (..., 1, n_lights, 5) as
    sensors.light_strength takes them; water: the scenario's animata.world.water.Water or None
    (S_P = 0 out of water). negative (ann.negative_light_input): a fourth reading, S_L- of the
    negative lights alone (sensors.light_strengths); column 0 stays eq. (1)'s S_L, which the
    fitness reads."""
    axis = mat[..., [0, 3, 6]]  # site x axis in world coordinates
    up = mat[..., [2, 5, 8]]
    s_neg = ()
    if negative:
        s_l, *s_neg = sensors.light_strengths(pos, axis, lights)
    else:
        s_l = sensors.light_strength(pos, axis, lights)
    s_i = sensors.inclination(up)
    if water is not None:
        s_p = sensors.pressure_signal(water.pressure(pos), pressure_threshold)
    else:
        s_p = np.zeros_like(s_l)
    return np.stack([s_l, s_i, s_p, *s_neg], axis=-1), axis


def body_medium(body_pos: np.ndarray, water, pressure_threshold: float) -> np.ndarray:
    """(...,) the share of a creature's bodies in water by eq. (3)'s test, from their centres
    (..., nb, 3): each body's gauge pressure above the threshold (sensors.medium_sensing = body).
    0 out of water."""
    if water is None:
        return np.zeros(body_pos.shape[:-2])
    return (water.pressure(body_pos) > pressure_threshold).mean(axis=-1)


def eye_difference(s_l: np.ndarray, side: np.ndarray) -> np.ndarray:
    """(n,) D = sum_s side_s S_L,s from the rows' S_L (n, nsens) as the sensors give it (eq. 1,
    without ann.light_gain). D is odd under the body's mirror, and eq. (1) is odd in Br, so a light
    mirrored to the other side, or a negative light in its place, gives -D (a Braitenberg vehicle's
    crossed wiring)."""
    d = s_l[:, 0] * side[0]
    for j in range(1, len(side)):  # a fixed order: the sum does not depend on the batch's shape
        d = d + s_l[:, j] * side[j]
    return d


def steering_offsets(k: np.ndarray, s_l: np.ndarray, side: np.ndarray, gain: float) -> np.ndarray:
    """(n, ndof) torque offsets gain k_i D of the steering synapses k (n, ndof) (eye_difference)."""
    return gain * k * eye_difference(s_l, side)[:, None]


def remembered(d: np.ndarray, s_l: np.ndarray, last: np.ndarray, fade: float) -> np.ndarray:
    """cpg.steering_memory: D where some sensor sees a light (S_L != 0), else the last D times
    `fade` = exp(-dt / memory): a light that leaves the field of view keeps turning the body the way
    it did, for about the memory's time constant."""
    return np.where((s_l != 0.0).any(axis=1), d, last * fade)


class Policy:
    """The controllers of `rows` rows: their layout, input conditioning and CPG state."""

    def __init__(self, world: World, cfg: Config, rows: int):
        self.cfg = cfg
        self.layout = layout_for(world, cfg)
        neg = self.layout.negative  # a fourth reading, S_L- (ann.negative_light_input), read after the joints
        # per reading: S_L, S_I, S_P (and S_L-, at the light's gain)
        # (ann.light_input = false: the ANN's S_L inputs read 0, and the steering synapses alone see)
        light = cfg.ann.light_gain if cfg.ann.light_input else 0.0
        self.input_gain = np.array([light, 1.0, 1.0] + [light] * neg)
        # ann.inputs = centred: each input minus its upright-rest value (S_I = 1, cos(theta_A) = 1)
        self.centred = cfg.ann.inputs == "centred"
        self.input_rest = np.array([0.0, 1.0, 0.0] + [0.0] * neg)
        c = cfg.cpg
        self.cpg = CPG(rows, world.n_dof, c.a, c.tr, c.ta, c.inhibitors, world.dt, c.dt_substeps, c.output_scale)
        self.x0 = start_state(world.n_dof)
        # the phase synapses' mix reads the body's share in water, not the sensors' S_P
        self.reads_body = self.layout.medium and cfg.sensors.medium_sensing == "body"
        self.last_outputs: np.ndarray | None = None  # the ANN outputs of the last act()
        # cpg.steering: each optical sensor's side (+1 left, -1 right, 0 midline) and the synapses' gain
        self.side = np.asarray(world.creature.sensor_side, dtype=np.float64)
        self.steering = cfg.cpg.steering
        tau = cfg.cpg.steering_memory  # the eyes' last difference D, per row, and its fade per period
        self.fade = float(np.exp(-world.dt / tau)) if tau > 0 else None
        self.last_d = np.zeros(rows)

    def controllers(self, genomes: np.ndarray, row_ind: np.ndarray) -> tuple[list[np.ndarray], np.ndarray]:
        """(layer weights, motor synapses) per row; row r runs genome row_ind[r]."""
        weights = [lw[row_ind] for lw in self.layout.unpack(genomes)]
        return weights, self.layout.synapses(genomes)[row_ind]

    def reset(self) -> None:
        """Every row's CPG back to its start state."""
        self.cpg.reset(np.broadcast_to(self.x0, self.cpg.x.shape))
        self.last_d[:] = 0.0

    def medium_mix(self, motor: np.ndarray, reading: np.ndarray, medium: np.ndarray | None = None) -> np.ndarray:
        """(n, 2 n_dof) phase synapses from the land and water sets (n, 4 n_dof): (1 - p) land + p water,
        p = the mean S_P the controller reads (0 in air: the land set exactly; 1 under water: the
        water set exactly), or `medium` (n,), the body's share in water (body_medium), where given.
        An S_P zeroed for the controller (analyze --zero-pressure) keeps the land set."""
        k = 2 * self.layout.n_dof
        if medium is None:
            p = reading[..., 2].reshape(len(motor), -1).mean(axis=1, keepdims=True)
        else:
            p = np.asarray(medium, dtype=np.float64).reshape(len(motor), 1)
        return (1.0 - p) * motor[:, :k] + p * motor[:, k:]

    def act(self, weights: list[np.ndarray], motor: np.ndarray, reading: np.ndarray, angle: np.ndarray,
            omega: np.ndarray, rows: slice = slice(None), medium: np.ndarray | None = None) -> np.ndarray:
        """Normalised torques (n, ndof) of the n rows `rows` from their readings (n, ..., 3) and joint
        angles and velocities (n, ndof); weights and motor hold those rows only. medium (n,): the
        body's share in water for the phase synapses' mix (sensors.medium_sensing = body), else None."""
        n = len(angle)
        cos_a, om = sensors.joint_inputs(angle, omega, self.cfg.sensors.omega_max)
        sensed = reading * self.input_gain  # S_L x ann.light_gain (x 1.0 is exact: the paper's inputs)
        if self.centred:
            sensed = sensed - self.input_rest
            cos_a = cos_a - 1.0
        if self.layout.negative:  # S_L- last, so a genome without it is this one with zero synapses there
            inputs = np.concatenate([sensed[..., :3].reshape(n, -1), cos_a, om, sensed[..., 3].reshape(n, -1)], axis=1)
        else:
            inputs = np.concatenate([sensed.reshape(n, -1), cos_a, om], axis=1)
        out = ann.forward(weights, inputs)
        self.last_outputs = out
        g, b, o = self.layout.cpg_parameters(out, self.cfg.cpg)
        if self.layout.steering:  # the last n_dof synapses are the steering ones (Layout.synapses)
            motor, k = motor[:, :-self.layout.n_dof], motor[:, -self.layout.n_dof:]
            s_l = reading[..., 0].reshape(n, -1)
            d = eye_difference(s_l, self.side)
            if self.fade is not None:
                d = self.last_d[rows] = remembered(d, s_l, self.last_d[rows], self.fade)
            turn = self.steering * k * d[:, None]
            o = turn if o is None else o + turn
        if self.layout.phase:
            if self.layout.medium:  # cpg.medium_synapses: S_P (the sensors' or the body's) picks the set
                motor = self.medium_mix(motor, reading, medium)
            return self.cpg.step(g, b, rows, o, mix=motor)
        return self.cpg.step(g, b, rows, o) * motor
