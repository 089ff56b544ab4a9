"""Are the eyes connected? Probes of how much the light changes what a controller does.

Three numbers, for a run's genome and for random genomes (generation 0 of a GA):
- the ANN output change between two light bearings (patterns A and B: the light 45 deg to the
  right, then to the left), against the ripple the joint feedback puts on the same outputs;
- the change of the torque signals that it causes: their mean (a held bend) and amplitude;
- the seeing-minus-blind heading difference after `steps` control periods: the same genome in
  the same start, once with its optical sensors and once with S_L = 0.

Everything runs as one batch of simulations (all genomes x starts x seeing/blind), through the
same Simulator as the fitness, so the numbers are those of the evolved controller as it runs.
`held_out` replays genomes at start bearings a run never trained on.
"""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from animata.analysis.gait import wrap, yaw_of_quat
from animata.config import Config
from animata.control.controller import layout_for
from animata.evaluate.episode import Simulator
from animata.run.rundir import RunDir
from animata.world.builder import World
from animata.world.scenario import Light, Pattern


RANDOM_GENOMES = 16
PROBE_STEPS = 300  # 5 s at 60 Hz: the seeing-minus-blind heading difference is read after this
HELD_OUT_YAWS = [90.0, -90.0, 135.0, -135.0]  # start bearings no built-in pattern trains on
HELD_OUT_S = 20.0


class _Probe(Simulator):
    """A Simulator that records the root pose, ANN outputs and torques of every simulation, and
    blinds (S_L = 0, and S_L- = 0) the simulations from `blind_from` on (None: none)."""

    def __init__(self, world: World, cfg: Config, nsim: int, nthread: int, blind_from: int | None):
        super().__init__(world, cfg, nsim, nthread, overlap=False)  # one part: one record per period
        self.blind_from = blind_from
        self._root = np.arange(7) + int(world.root_qpos[0])
        self._rec_root, self._rec_out, self._rec_torque = [], [], []

    def sense(self, static_lights, part=None):
        reading, pos, axis = super().sense(static_lights, part)
        if self.blind_from is not None:
            reading = reading.copy()
            reading[self.blind_from:, ..., 0] = 0.0
            if reading.shape[-1] > 3:  # S_L- (ann.negative_light_input) is sight too
                reading[self.blind_from:, ..., 3] = 0.0
        self._rec_root.append(self.qpos[:, self._root].copy())
        return reading, pos, axis

    def act(self, weights, reading, part=None, motor=None):
        torque, angle = super().act(weights, reading, part, motor)
        self._rec_out.append(self.last_outputs.copy())
        self._rec_torque.append(torque.copy())
        return torque, angle


def bearing_world(world: World, yaws_deg: list[float], brightness: float = 1.0, distance: float = 100.0) -> World:
    """A copy of `world` whose patterns start the creature at each yaw, facing away from a light
    `distance` m along +x at the first pattern's start height (yaw +45 = light 45 deg to the right)."""
    p0 = world.scenario.patterns[0]
    z = p0.lights[0].pos[2] if p0.lights else 0.15
    pats = [Pattern(name=f"yaw{y:+g}", start=tuple(p0.start), yaw_deg=float(y),
                    lights=[Light((p0.start[0] + distance, p0.start[1], z), brightness)], start_z=p0.start_z)
            for y in yaws_deg]
    sc = dataclasses.replace(world.scenario, patterns=pats, obstacles=[])
    return dataclasses.replace(world, scenario=sc)


def simulate(world: World, cfg: Config, genomes: np.ndarray, yaws_deg: list[float], steps: int,
             blind: bool, nthread: int = 0, brightness: float = 1.0, distance: float = 100.0) -> dict:
    """Run every genome at every start yaw, seeing (and blind, if `blind`). Arrays are indexed
    [vision (0 seeing, 1 blind), genome, yaw, time]. The light: `brightness` (-1: an obstacle's
    negative light), `distance` m ahead at yaw 0."""
    w = bearing_world(world, yaws_deg, brightness, distance)
    genomes = np.asarray(genomes, dtype=np.float64)
    n_g, n_y = len(genomes), len(yaws_deg)
    views = 2 if blind else 1
    # one batch: individuals = (vision, genome), patterns = yaws
    all_g = np.concatenate([genomes] * views)
    sim = _Probe(w, cfg, len(all_g) * n_y, nthread, n_g * n_y if blind else None)
    res = sim.run(all_g, list(range(n_y)), steps)
    ncre = w.n_creatures
    root = np.array(sim._rec_root)  # (T, nsim, 7)
    out = np.array(sim._rec_out)[:, ::ncre]  # creature 0 of each simulation
    torque = np.array(sim._rec_torque)[:, ::ncre]

    def shape(a):  # (T, nsim, ...) -> (views, genome, yaw, T, ...)
        a = np.moveaxis(a, 0, 1)
        return a.reshape((views, n_g, n_y) + a.shape[1:])
    light = np.array([[p.lights[0].pos[0], p.lights[0].pos[1]] for p in w.scenario.patterns])
    return {"root": shape(root), "outputs": shape(out), "torque": shape(torque), "light_xy": light,
            "unstable": res.unstable.reshape(views, n_g), "fitness": res.fitness.reshape(views, n_g),
            "dt": w.dt, "length_m": w.creature.length_m}


def heading_error(root: np.ndarray, light_xy: np.ndarray, last: int) -> np.ndarray:
    """Mean heading error (deg) over the `last` frames: root (..., yaw, T, 7) -> (..., yaw)."""
    pos, yaw = root[..., -last:, :2], yaw_of_quat(root[..., -last:, 3:7])
    d = light_xy[:, None, :] - pos
    want = np.arctan2(d[..., 1], d[..., 0])
    return np.degrees(np.abs(wrap(yaw - want)).mean(axis=-1))


def toward_bl(root: np.ndarray, light_xy: np.ndarray, length_m: float) -> np.ndarray:
    """Decrease of the root's distance to the light over the episode, in body lengths: (..., yaw)."""
    d0 = np.linalg.norm(light_xy - root[..., 0, :2], axis=-1)
    d1 = np.linalg.norm(light_xy - root[..., -1, :2], axis=-1)
    return (d0 - d1) / length_m


def probe(world: World, cfg: Config, genomes: np.ndarray, steps: int = 300, nthread: int = 0) -> dict:
    """The three sensitivity numbers over `genomes`, in patterns A and B (yaw +45 and -45)."""
    r = simulate(world, cfg, genomes, [45.0, -45.0], steps, blind=True, nthread=nthread)
    half = r["outputs"].shape[3] // 2  # the second half: after the start transient
    out = r["outputs"][0, :, :, half:]  # seeing: (genome, yaw, T, n_out)
    mean = out.mean(axis=2)
    change = np.abs(mean[:, 0] - mean[:, 1])  # (genome, n_out)
    ripple = out.std(axis=2).mean(axis=1)
    tq = r["torque"][0, :, :, half:]
    d_bend = np.abs(tq.mean(axis=2)[:, 0] - tq.mean(axis=2)[:, 1])  # (genome, ndof)
    amp = tq.std(axis=2)
    d_amp = np.abs(amp[:, 0] - amp[:, 1]) / np.maximum(amp.mean(axis=1), 1e-9)
    d_phase = _relative_phase_change(tq)
    yaw_end = yaw_of_quat(r["root"][..., -1, 3:7])  # (views, genome, yaw)
    dh = np.degrees(np.abs(wrap(yaw_end[0] - yaw_end[1])))  # seeing minus blind, per genome and yaw
    last = max(1, int(round(1.0 / r["dt"])))
    he = heading_error(r["root"], r["light_xy"], last)  # (views, genome, yaw)
    ok = ~(r["unstable"][0] | r["unstable"][1])
    q = lambda a, p=50: float(np.percentile(a[ok], p)) if ok.any() else math.nan  # noqa: E731
    return {
        "genomes": int(len(genomes)), "stable": int(ok.sum()), "seconds": steps * r["dt"],
        "ann_output_change_median": q(np.median(change, axis=1)),
        "ann_output_change_p95": q(np.percentile(change, 95, axis=1)),
        "ann_output_ripple_median": q(np.median(ripple, axis=1)),
        "torque_mean_change_median": q(np.median(d_bend, axis=1)),
        "torque_amplitude_change_median": q(np.median(d_amp, axis=1)),
        "torque_phase_change_deg_median": q(np.median(d_phase, axis=1)),
        "seeing_minus_blind_heading_deg_median": q(dh.mean(axis=1)),
        "seeing_minus_blind_heading_deg_max": float(dh[ok].max()) if ok.any() else math.nan,
        "final_heading_error_deg_median": {"seeing": q(he[0].mean(axis=1)), "blind": q(he[1].mean(axis=1))},
    }


def _relative_phase_change(tq: np.ndarray) -> np.ndarray:
    """|change| (deg) of each DOF's phase relative to the strongest DOF, between the two starts:
    tq (genome, 2, T, ndof) -> (genome, ndof). Phases at the FFT peak of the summed power."""
    x = tq - tq.mean(axis=2, keepdims=True)
    F = np.fft.rfft(x, axis=2)  # (genome, 2, freq, ndof)
    power = (np.abs(F) ** 2).sum(axis=(1, 3))
    power[:, 0] = 0.0
    k = power.argmax(axis=1)
    Z = F[np.arange(len(F)), :, k]  # (genome, 2, ndof)
    ref = np.abs(Z).sum(axis=1).argmax(axis=1)
    rel = Z * np.conj(Z[np.arange(len(Z)), :, ref])[:, :, None]
    return np.degrees(np.abs(wrap(np.angle(rel[:, 0]) - np.angle(rel[:, 1]))))


def held_out(world: World, cfg: Config, genome: np.ndarray, yaws_deg: list[float], steps: int,
             nthread: int = 0) -> list[dict]:
    """One genome at start yaws the training never used, seeing and blind: per yaw, the final
    heading error (mean over the last second) and the distance gained toward the light."""
    r = simulate(world, cfg, np.asarray(genome)[None], list(yaws_deg), steps, blind=True, nthread=nthread)
    last = max(1, int(round(1.0 / r["dt"])))
    he = heading_error(r["root"], r["light_xy"], last)[:, 0]  # (views, yaw)
    tw = toward_bl(r["root"], r["light_xy"], r["length_m"])[:, 0]
    return [{"yaw_deg": float(y), "heading_error_final_deg": {"seeing": float(he[0, i]), "blind": float(he[1, i])},
             "toward_bl": {"seeing": float(tw[0, i]), "blind": float(tw[1, i])}}
            for i, y in enumerate(yaws_deg)]


def run_report(run_dir: Path) -> dict:
    """`animata analyze DIR --sensitivity` as data: the probes of the run's best genome and of random
    genomes, and the best genome at start bearings it never trained on."""
    run = RunDir(run_dir)
    cfg, best = run.load()
    world = run.world(cfg)
    genome = np.asarray(best["genome"], dtype=np.float64)
    layout = layout_for(world, cfg)
    rng = np.random.default_rng(cfg.run.seed)
    r = cfg.ga.init_range
    random = rng.uniform(-r, r, size=(RANDOM_GENOMES, layout.n_genes))
    steps = int(round(HELD_OUT_S * world.dt ** -1))
    held = held_out(world, cfg, genome, HELD_OUT_YAWS, steps)
    he = np.array([[h["heading_error_final_deg"]["seeing"], h["heading_error_final_deg"]["blind"]] for h in held])
    return {"run_dir": str(run_dir), "scenario": cfg.run.scenario, "generation": best.get("generation"),
            "best": probe(world, cfg, genome[None], PROBE_STEPS),
            "random": probe(world, cfg, random, PROBE_STEPS),
            "held_out": {"seconds": HELD_OUT_S, "yaws": held,
                         "heading_error_final_deg_median": {"seeing": float(np.median(he[:, 0])),
                                                            "blind": float(np.median(he[:, 1]))}}}
