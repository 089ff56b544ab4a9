"""Run configuration: typed sections, presets, TOML in and out, validation with one-line errors.

A resolved config is written to every run directory as config.toml; `animata evolve --config FILE`
reads the same format. Unknown keys and out-of-range values are refused (UserError).
"""
from __future__ import annotations

import dataclasses
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import tomli_w

from animata.errors import UserError


@dataclass
class RunSection:
    scenario: str = "ground"
    seed: int = 0
    generations: int = 100
    optimizer: str = "ga"  # ga | cmaes
    workers: int = 0  # physics threads; 0 = all cores
    engine: str = "local"  # local | ray | warp (MuJoCo Warp, the whole loop on one device)
    device: str = ""  # with engine = "warp": a Warp device, "cuda:0" or "cpu"; "" = a GPU if any, else the CPU
    creature: str = ""  # path to an MJCF creature; "" = built-in salamander
    # A run directory (its best.json) or a genome .json whose genome starts the search: the GA's first
    # population is that genome and mutants of it, CMA-ES's mean is it (animata.evolve.seeding).
    # "" = the paper's random start.
    init_from: str = ""
    # More scenarios the same genome is trained in beside run.scenario (names or .toml files): each
    # is evaluated like run.scenario and its eq. (13) sum adds to the fitness, so that one controller
    # is selected for several worlds at once (a swarm of four and of eight). The run's config is
    # run.scenario's; these scenarios' [config] tables are not applied. [] = run.scenario alone.
    extra_scenarios: list = field(default_factory=list)
    # What each extra scenario's fitness is multiplied by before it is added ([] = 1 for each): the
    # worlds' eq. (13) sums may differ by orders of magnitude (docs/optimizers.md), and a plain sum
    # then selects for the largest alone.
    extra_weights: list = field(default_factory=list)


@dataclass
class GASection:
    population: int = 200  # Table 4
    mutation_rate: float = 0.05  # Table 4, P_M: per-gene probability of replacement by U[-1, 1]
    crossover_rate: float = 0.1  # Table 4, P_C: per-pair probability of the output-neuron swap
    elite: int = 2  # best individuals copied unchanged (paper silent; see docs/paper.md)
    tournament: int = 3  # tournament size for parent selection (paper silent)
    init_range: float = 1.0  # initial genes ~ U[-init_range, init_range]
    # Reading of the paper's mutation (docs/paper.md, "Mutation"): "gene" = every gene is replaced
    # with probability P_M; "chromosome" = each child, with probability P_M, gets one gene replaced;
    # "genes" = each child gets on average `mutation_genes` genes replaced (a rate per gene of
    # mutation_genes / n_genes, independent of the genome's size).
    mutation: str = "gene"
    mutation_genes: float = 4.0


@dataclass
class CMAESSection:
    sigma0: float = 0.3
    diagonal: str = "auto"  # auto | true | false


# The evaluation back ends; "local" and "ray" run MuJoCo's C engine (their results are identical),
# "warp" runs MuJoCo Warp in float32 (its results agree with them within tolerances, docs/scaling.md).
ENGINES = ("local", "ray", "warp")


def engine_family(engine: str) -> str:
    """The physics an engine runs: "mujoco" (the C engine: local, ray) or "warp"."""
    return "warp" if engine == "warp" else "mujoco"


# The names of the physics settings (their values live in animata/creature/physics.py SETTINGS).
PHYSICS_SETTINGS = ("standard", "fast")


@dataclass
class EpisodeSection:
    steps: int = 3000  # Table 5: 3000 steps = 50 s
    control_hz: float = 60.0  # Table 5: time resolution 1/60 s
    # A named physics setting (animata/creature/physics.py SETTINGS): "standard" (Euler x4, what every
    # earlier run used) or "fast" (Euler x2 with a damped trunk, about half the physics cost).
    physics: str = "standard"
    substeps: int = 0  # physics steps per control period; 0 = the physics setting's
    integrator: str = ""  # "" = the physics setting's
    max_speed: float = 20.0  # body lengths/s; a sensor faster than this marks a simulation unstable
    # Eq. (11) over windows of this many seconds: each window adds the sensors' net displacement
    # along their axes at the window's start, divided by the control period. 0 = per control
    # period, the literal reading. A creature circling on the spot earns its whole path under the
    # literal reading and nothing over a window longer than one circle (docs/paper.md, "Circling
    # on the spot"); a straight walk earns the same under both.
    propulsion_window: float = 0.0
    # The space eq. (11) measures propulsion in: "3d" = the sensor's velocity along its optical
    # axis, the literal reading; "horizontal" = both projected on the ground plane. In water, where
    # height costs nothing, a creature that pitches its nose up while rising and down while sinking
    # earns V on the spot under "3d" (docs/paper.md, "Bobbing on the spot"); "horizontal" pays
    # for ground covered only. On flat ground the two are nearly the same.
    propulsion_plane: str = "3d"
    # The axis eq. (11) projects each sensor's velocity on: "optical" = its optical axis, the
    # literal reading; "destination" = the horizontal direction from the sensor to the destination
    # (the brightest positive light; the optical axis where there is none), taken at the window's
    # start, and each pattern's V floored at 0. V then pays for ground gained toward the
    # destination only: walking on past it pays back what approaching earned, and stopping there
    # costs nothing (docs/paper.md, "Propulsion toward the destination").
    propulsion_axis: str = "optical"
    # Not in the paper: each pattern's V L (eq. 13) times 1 + arrival_weight x a, a = the share of
    # its start distance to the destination (the brightest positive light) that the creature's
    # centre of mass has closed at the end of the episode, in [0, 1]. Eq. (1) and (12) cannot tell
    # facing the light from afar from being at it; this pays for being there when time is up
    # (docs/paper.md, "Arriving counts"). 0 = eq. (13) exactly.
    arrival_weight: float = 0.0
    # When a (above) is measured: "end" = once, when time is up; "mean" = its mean over every
    # control period of the episode, so that arriving early and staying pays and walking on past
    # the destination loses what it had earned (docs/paper.md, "Staying counts").
    arrival_measure: str = "end"
    # How the creatures of a swarm make one fitness (the paper is silent): "sum" = each creature's
    # V L added up; "weakest" = n_creatures times the weakest creature's V L in each pattern, so that
    # a controller scores only as well as its worst-placed creature does (docs/paper.md, "A swarm
    # scores as its weakest member"). The same for one creature.
    swarm_fitness: str = "sum"
    # Not in the paper: each creature's V L (times the arrival factor) loses crowding_weight x q of
    # its magnitude, q = the share of control periods in which the centre of mass of one of its
    # bodies lies within crowding_distance body lengths of one of another creature's.
    # The others are seen as negative lights (eq. 1), but the sum of V L pays as much for a pile at
    # the destination as for a ring around it; this makes touching the others cost (docs/paper.md,
    # "Crowding costs"). 0 = off; one creature is never crowded.
    crowding_weight: float = 0.0
    crowding_distance: float = 0.2


@dataclass
class ANNSection:
    hidden: int = 8  # hidden sigmoid neurons; 0 = inputs connect straight to the outputs
    temperature: float = 4.0  # T of eq. (5); paper gives no value (docs/paper.md)
    # The ANN reads S_L times this gain (the fitness's L keeps S_L); 1 = the literal inputs.
    # With weights in [-1, 1] and T = 4 the light alone moves an output by under 5 %; a larger
    # gain lets it matter more (docs/paper.md, "Sight steers"; 1 in `literal`).
    light_gain: float = 8.0
    # "raw" = Table 2's inputs as they are; "centred" = each input minus its value in the upright
    # rest pose (S_I - 1, cos(theta_A) - 1), so that near-constant inputs do not act as a large
    # random bias that drowns the light (docs/paper.md, "ANN inputs").
    inputs: str = "centred"
    # The optical inputs S_L also connect straight to the output neurons, past the hidden layer's
    # bottleneck (docs/paper.md, "Sight steers"): one more synapse per output neuron and sensor.
    light_skip: bool = False
    # The ANN reads S_P times this gain (1 = the literal input). S_P is 0 or 1 on every sensor at
    # once, so with weights in [-1, 1] and T = 4 the medium moves an output by a few per cent only
    # (docs/paper.md, "The pressure input's path to the CPG").
    pressure_gain: float = 1.0
    # Extension (false = off, as in the paper): each optical sensor also gives the ANN S_L-, eq. (1)
    # over the negative lights alone (obstacles, the other creatures), clipped to [-1, 0]. Eq. (1)'s
    # S_L sums the destination and the others into one number, so an eye cannot tell "the light is
    # ahead" from "fewer others are ahead" (docs/paper.md, "A second optical channel"). The fitness
    # still reads S_L.
    negative_light_input: bool = False


@dataclass
class CPGSection:
    a: float = 1.070772  # Table 3 synaptic weight a_ij
    tr: float = 1.181958  # Table 3 rise time constant T_r
    ta: float = 0.153337  # Table 3 adaptation time lag T_a
    inhibitors: int = 10  # in-degree of the antagonist ring (see docs/paper.md, eq. 6)
    g_max: float = 1.0  # ANN output v in (0,1) -> g_i = g_max * v
    b_min: float = 12.0  # ANN output v -> b_i = b_min + (b_max - b_min) * v  (0.5 .. 1.9 Hz)
    b_max: float = 40.0
    output_scale: float = 0.03  # torque = gear * tanh((y - z) / output_scale)
    dt_substeps: int = 4  # Euler substeps of the CPG per control period
    motor_synapses: bool = True  # evolved CPG-to-actuator weights (animata/control/controller.py)
    # Extension (0 = off, as in `literal`): > 0 adds one ANN output per DOF, a posture offset o
    # in [-posture, posture] inside the torque's tanh, so that sensors can bend the body (steer).
    posture: float = 1.0
    # Two CPG-to-actuator synapses per DOF that mix each neuron's output with its quadrature, so
    # each joint gets its own phase (animata/control/cpg.py); replaces motor_synapses when true.
    phase_synapses: bool = True
    # Extension (0 = off): > 0 adds one ANN output q_i per DOF that shifts the quadrature synapse,
    # s_i + phase_modulation * (2 q_i - 1), so the sensors (S_P: the medium) can change each joint's
    # phase, e.g. a standing wave on land and a travelling wave in water (animata/control/cpg.py).
    # Needs phase_synapses.
    phase_modulation: float = 0.0
    # Extension (false = off): a second set of phase synapses (c_i, s_i) for the water. The joints
    # mix each neuron's output by (1 - p) (land set) + p (water set), p the mean S_P of the sensors
    # (0 in air, 1 under water), so the medium the head is in selects the body wave directly,
    # as a drive level selects the gait in a salamander's spinal cord (docs/paper.md, "The
    # pressure input's path to the CPG"). Needs phase_synapses.
    medium_synapses: bool = False


@dataclass
class SensorSection:
    omega_max: float = 10.0  # rad/s, normalises omega_A (Table 2); larger values are clipped
    pressure_threshold: float = 0.0  # Pa of gauge pressure above which S_P = 1 (eq. 3)
    # Where cpg.medium_synapses reads the medium: "head" = the mean S_P of the sensors (the
    # paper's two, on the head); "body" = the share of the creature's bodies whose own gauge
    # pressure exceeds the threshold, one pressure reading per body like a lateral line
    # (docs/paper.md, "The medium read along the body"). The ANN reads the sensors' S_P either way.
    medium_sensing: str = "head"


@dataclass
class Config:
    run: RunSection = field(default_factory=RunSection)
    ga: GASection = field(default_factory=GASection)
    cmaes: CMAESSection = field(default_factory=CMAESSection)
    episode: EpisodeSection = field(default_factory=EpisodeSection)
    ann: ANNSection = field(default_factory=ANNSection)
    cpg: CPGSection = field(default_factory=CPGSection)
    sensors: SensorSection = field(default_factory=SensorSection)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def to_toml(self) -> str:
        return tomli_w.dumps(self.to_dict())


# The controller this project shipped before sight could steer, value for value (docs/paper.md,
# "Sight steers"): raw inputs, T = 4, the light at gain 1, no posture offsets, one motor synapse
# per DOF, per-gene mutation. Kept runnable so the comparison can always be rerun.
LITERAL_CONTROLLER = {
    "ann": {"inputs": "raw", "light_gain": 1.0, "light_skip": False},
    "cpg": {"posture": 0.0, "phase_synapses": False},
    "ga": {"mutation": "gene"},
}
_QUICK_BUDGET = {"run": {"generations": 30}, "ga": {"population": 48}, "episode": {"steps": 600}}


def _merge(*parts: dict) -> dict:
    out: dict = {}
    for p in parts:
        for section, vals in p.items():
            out.setdefault(section, {}).update(vals)
    return out


PRESETS: dict[str, dict] = {
    # Tables 3-5 exactly: population 200, P_M 0.05, P_C 0.1, 1/60 s, 3000 steps; the readings
    # of what the paper leaves open are the defaults above (docs/paper.md). The paper does not
    # give the number of generations; 100 is our choice.
    "paper": {},
    # Reduced so that a 2-core machine shows locomotion in a few minutes (docs/paper.md).
    "quick": _QUICK_BUDGET,
    # The quick and paper budgets with the literal controller, for side-by-side comparisons.
    "literal": _merge(_QUICK_BUDGET, LITERAL_CONTROLLER),
    "paper-literal": LITERAL_CONTROLLER,
}


def _check_section(name: str, obj: Any, values: dict, source: str) -> None:
    known = {f.name: f for f in dataclasses.fields(obj)}
    for key, val in values.items():
        if key not in known:
            raise UserError(f"{source}: unknown config key '{name}.{key}' (known: {', '.join(known)})")
        cur = getattr(obj, key)
        if isinstance(cur, bool) or isinstance(val, bool):
            ok = isinstance(val, type(cur))
        elif isinstance(cur, float):
            ok = isinstance(val, (int, float))
            val = float(val) if ok else val
        else:
            ok = isinstance(val, type(cur))
        if not ok:
            raise UserError(f"{source}: '{name}.{key}' must be {type(cur).__name__}, got {val!r}")
        setattr(obj, key, list(val) if isinstance(val, list) else val)


def apply(cfg: Config, values: dict, source: str = "config") -> Config:
    for section, vals in values.items():
        if not hasattr(cfg, section) or section.startswith("_") or section in ("to_dict", "to_toml"):
            raise UserError(f"{source}: unknown config section '{section}'")
        if not isinstance(vals, dict):
            raise UserError(f"{source}: '{section}' must be a table")
        _check_section(section, getattr(cfg, section), vals, source)
    return cfg


MAX_COUNT = 10**9  # generations, control steps: beyond any run, below every integer limit
MAX_EXTRA_SCENARIOS = 16  # run.extra_scenarios: each is a whole batch of simulations more


# The episode's named readings: key -> the values it takes (the first is the paper's, the default).
_EPISODE_CHOICES = {"propulsion_plane": ("3d", "horizontal"), "arrival_measure": ("end", "mean"),
                    "propulsion_axis": ("optical", "destination"), "swarm_fitness": ("sum", "weakest")}
# What the Warp engine's fitness kernel computes: (key, the one value it supports, what it does).
_WARP_FITNESS = (("propulsion_plane", "3d", "measures eq. (11) in 3-D"),
                 ("propulsion_window", 0.0, "sums eq. (11) per control period"),
                 ("propulsion_axis", "optical", "projects eq. (11) on the optical axis"),
                 ("swarm_fitness", "sum", "sums the creatures"),
                 ("arrival_weight", 0.0, "computes eq. (13) only"),
                 ("crowding_weight", 0.0, "has no crowding cost"))
# What the Warp engine's controller kernels compute: (section, key, the one value, what they do).
_WARP_CONTROLLER = (("ann", "negative_light_input", False, "read one optical input per sensor"),
                    ("sensors", "medium_sensing", "head", "read the medium at the sensors"))


def _quoted(value) -> str:
    return f'"{value}"' if isinstance(value, str) else f"{value:g}"


def validate(cfg: Config) -> Config:
    """Refuse values outside their meaningful range, with the key in the message."""
    def need(cond: bool, msg: str) -> None:
        if not cond:
            raise UserError(f"bad config value: {msg}")
    for sec in dataclasses.fields(cfg):  # TOML has nan and inf: no setting means either
        for f in dataclasses.fields(getattr(cfg, sec.name)):
            v = getattr(getattr(cfg, sec.name), f.name)
            need(not isinstance(v, float) or math.isfinite(v), f"{sec.name}.{f.name} must be a finite number, got {v}")
    need(0 <= cfg.run.seed < 2**63, f"run.seed must be in [0, 2^63), got {cfg.run.seed}")
    need(cfg.ga.population >= 2, f"ga.population must be >= 2, got {cfg.ga.population}")
    need(0.0 <= cfg.ga.mutation_rate <= 1.0, f"ga.mutation_rate (P_M) must be in [0, 1], got {cfg.ga.mutation_rate}")
    need(0.0 <= cfg.ga.crossover_rate <= 1.0, f"ga.crossover_rate (P_C) must be in [0, 1], got {cfg.ga.crossover_rate}")
    if cfg.run.optimizer == "cmaes":  # CMA-ES has no elite; pycma needs three samples a generation
        need(cfg.ga.population >= 3, f"ga.population must be >= 3 for run.optimizer = 'cmaes', got {cfg.ga.population}")
    else:
        need(0 <= cfg.ga.elite < cfg.ga.population, f"ga.elite must be in [0, population), got {cfg.ga.elite}")
    need(cfg.ga.tournament >= 1, f"ga.tournament must be >= 1, got {cfg.ga.tournament}")
    need(cfg.ga.init_range > 0, f"ga.init_range must be > 0, got {cfg.ga.init_range}")
    need(cfg.ga.mutation in ("gene", "chromosome", "genes"),
         f"ga.mutation must be 'gene', 'chromosome' or 'genes', got {cfg.ga.mutation!r}")
    need(cfg.ga.mutation_genes > 0, f"ga.mutation_genes must be > 0, got {cfg.ga.mutation_genes}")
    need(cfg.ann.inputs in ("raw", "centred"), f"ann.inputs must be 'raw' or 'centred', got {cfg.ann.inputs!r}")
    need(cfg.run.generations >= 1, f"run.generations must be >= 1, got {cfg.run.generations}")
    need(cfg.run.generations <= MAX_COUNT, f"run.generations must be <= {MAX_COUNT}, got {cfg.run.generations}")
    need(cfg.run.workers >= 0, f"run.workers must be >= 0, got {cfg.run.workers}")
    need(cfg.run.optimizer in ("ga", "cmaes"), f"run.optimizer must be 'ga' or 'cmaes', got {cfg.run.optimizer!r}")
    need(cfg.run.engine in ENGINES, f"run.engine must be 'local', 'ray' or 'warp', got {cfg.run.engine!r}")
    need(cfg.run.device == "" or cfg.run.device == "cpu" or re.fullmatch(r"cuda(:\d+)?", cfg.run.device) is not None,
         f"run.device must be 'cpu', 'cuda' or 'cuda:N' (or empty: a GPU if any), got {cfg.run.device!r}")
    extra = cfg.run.extra_scenarios
    need(all(isinstance(e, str) and e.strip() for e in extra),
         f"run.extra_scenarios must be a list of scenario names or .toml files, got {extra!r}")
    need(len(extra) <= MAX_EXTRA_SCENARIOS, f"run.extra_scenarios holds at most {MAX_EXTRA_SCENARIOS} scenarios, got {len(extra)}")
    weights = cfg.run.extra_weights
    need(all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) and 0 <= x <= 1e6
             for x in weights), f"run.extra_weights must be numbers in [0, 1e6], got {weights!r}")
    need(not weights or len(weights) == len(extra),
         f"run.extra_weights has {len(weights)} weights for {len(extra)} run.extra_scenarios (one each, or none)")
    need(not extra or cfg.run.engine == "local",
         f"run.extra_scenarios is supported by --engine local only, not {cfg.run.engine!r}")
    need(cfg.episode.steps >= 1, f"episode.steps must be positive, got {cfg.episode.steps}")
    need(cfg.episode.steps <= MAX_COUNT, f"episode.steps must be <= {MAX_COUNT} ({MAX_COUNT / 60 / 86400:.0f} days "
         f"at 60 Hz), got {cfg.episode.steps}")
    need(cfg.episode.control_hz > 0, f"episode.control_hz must be positive, got {cfg.episode.control_hz}")
    need(cfg.episode.max_speed > 0, f"episode.max_speed must be > 0, got {cfg.episode.max_speed}")
    need(0.0 <= cfg.episode.propulsion_window <= 3600.0,
         f"episode.propulsion_window must be in [0, 3600] seconds, got {cfg.episode.propulsion_window}")
    need(0.0 <= cfg.episode.arrival_weight <= 100.0,
         f"episode.arrival_weight must be in [0, 100], got {cfg.episode.arrival_weight}")
    need(0.0 <= cfg.episode.crowding_weight <= 100.0,
         f"episode.crowding_weight must be in [0, 100], got {cfg.episode.crowding_weight}")
    need(0.0 < cfg.episode.crowding_distance <= 10.0,
         f"episode.crowding_distance must be in (0, 10] body lengths, got {cfg.episode.crowding_distance}")
    for key, choices in _EPISODE_CHOICES.items():
        value = getattr(cfg.episode, key)
        need(value in choices, f"episode.{key} must be {' or '.join(map(_quoted, choices))}, got {value!r}")
    if cfg.run.engine == "warp":  # the first key its fitness kernel cannot compute, in one line
        for key, literal, kernel in _WARP_FITNESS:
            value = getattr(cfg.episode, key)
            need(value == literal, f"episode.{key} = {_quoted(value)} is not supported by --engine warp yet "
                                   f"(its fitness kernel {kernel}): use --engine local or ray")
        for sec, key, literal, kernel in _WARP_CONTROLLER:
            value = getattr(getattr(cfg, sec), key)
            need(value == literal, f"{sec}.{key} = {_quoted(value) if isinstance(value, str) else str(value).lower()} is not supported by --engine warp yet "
                                   f"(its controller kernels {kernel}): use --engine local or ray")
    need(cfg.episode.physics in PHYSICS_SETTINGS,
         f"episode.physics must be one of {', '.join(PHYSICS_SETTINGS)}, got {cfg.episode.physics!r}")
    need(cfg.episode.substeps >= 0, f"episode.substeps must be >= 0, got {cfg.episode.substeps}")
    need(cfg.episode.integrator in ("", "implicitfast", "implicit", "euler", "rk4"),
         f"episode.integrator must be implicitfast, implicit, euler or rk4, got {cfg.episode.integrator!r}")
    need(cfg.ann.hidden >= 0, f"ann.hidden must be >= 0, got {cfg.ann.hidden}")
    need(0.0 < cfg.ann.light_gain <= 100.0, f"ann.light_gain must be in (0, 100], got {cfg.ann.light_gain}")
    need(cfg.ann.temperature > 0, f"ann.temperature must be > 0, got {cfg.ann.temperature}")
    need(cfg.cpg.tr > 0 and cfg.cpg.ta > 0, "cpg.tr and cpg.ta must be > 0")
    need(cfg.cpg.inhibitors >= 0 and cfg.cpg.inhibitors % 2 == 0, f"cpg.inhibitors must be even and >= 0, got {cfg.cpg.inhibitors}")
    need(cfg.cpg.b_max >= cfg.cpg.b_min >= 0, "cpg.b_min must be in [0, b_max]")
    need(cfg.cpg.g_max > 0 and cfg.cpg.output_scale > 0, "cpg.g_max and cpg.output_scale must be > 0")
    need(0.0 <= cfg.cpg.posture <= 5.0, f"cpg.posture must be in [0, 5], got {cfg.cpg.posture}")
    need(0.0 <= cfg.cpg.phase_modulation <= 5.0, f"cpg.phase_modulation must be in [0, 5], got {cfg.cpg.phase_modulation}")
    need(cfg.cpg.phase_modulation == 0.0 or cfg.cpg.phase_synapses,
         "cpg.phase_modulation > 0 needs cpg.phase_synapses = true (it shifts their quadrature synapse)")
    need(not cfg.cpg.medium_synapses or cfg.cpg.phase_synapses,
         "cpg.medium_synapses = true needs cpg.phase_synapses = true (it is a second set of them, for the water)")
    need(0.0 < cfg.ann.pressure_gain <= 100.0, f"ann.pressure_gain must be in (0, 100], got {cfg.ann.pressure_gain}")
    need(cfg.cpg.dt_substeps >= 1, f"cpg.dt_substeps must be >= 1, got {cfg.cpg.dt_substeps}")
    need(cfg.sensors.medium_sensing in ("head", "body"),
         f'sensors.medium_sensing must be "head" or "body", got {cfg.sensors.medium_sensing!r}')
    need(cfg.sensors.medium_sensing == "head" or cfg.cpg.medium_synapses,
         'sensors.medium_sensing = "body" needs cpg.medium_synapses = true (the body\'s reading picks their set)')
    need(cfg.sensors.omega_max > 0, f"sensors.omega_max must be > 0, got {cfg.sensors.omega_max}")
    need(cfg.cmaes.sigma0 > 0, f"cmaes.sigma0 must be > 0, got {cfg.cmaes.sigma0}")
    need(cfg.cmaes.diagonal in ("auto", "true", "false"), "cmaes.diagonal must be auto, true or false")
    for sec in dataclasses.fields(cfg):  # what config.toml can hold: TOML integers are 64-bit
        for f in dataclasses.fields(getattr(cfg, sec.name)):
            v = getattr(getattr(cfg, sec.name), f.name)
            need(not isinstance(v, int) or isinstance(v, bool) or -2**63 <= v < 2**63,
                 f"{sec.name}.{f.name} must be below 2^63 (a TOML integer), got {v}")
    return cfg


def read_toml(path: str | Path) -> dict:
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as e:
        raise UserError(f"cannot read {p}: {e.strerror}") from None
    except UnicodeDecodeError as e:
        raise UserError(f"malformed TOML in {p}: not UTF-8 text (byte {e.start})") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise UserError(f"malformed TOML in {p}: {e}") from None


def build(preset: str = "paper", file: str | Path | None = None, overrides: dict | None = None,
          scenario_defaults: dict | None = None) -> Config:
    """Preset, then the scenario's own [config] defaults, then the config file, then command-line
    overrides; validated."""
    if preset not in PRESETS:
        raise UserError(f"unknown preset '{preset}' (known: {', '.join(PRESETS)})")
    cfg = apply(Config(), PRESETS[preset], f"preset {preset}")
    if scenario_defaults:
        apply(cfg, scenario_defaults, "scenario [config]")
        # a scenario's second set of phase synapses (the shore's) has nothing to act on in a controller
        # without phase synapses (the literal one): it is dropped there, not refused
        if not cfg.cpg.phase_synapses:
            cfg.cpg.medium_synapses = False
            cfg.sensors.medium_sensing = "head"
    if file is not None:
        apply(cfg, read_toml(file), str(file))
    if overrides:
        apply(cfg, overrides, "command line")
    return validate(cfg)


# Keys added after runs were already being made, with the value that reproduces those runs. A
# saved config.toml holds every key, so a missing one means a run made before the key existed.
LEGACY = {("ann", "light_gain"): 1.0, ("cpg", "posture"): 0.0, ("ann", "inputs"): "raw",
          ("cpg", "phase_synapses"): False, ("ga", "mutation"): "gene", ("ga", "mutation_genes"): 4.0,
          ("ann", "light_skip"): False, ("episode", "physics"): "standard",
          ("run", "device"): "", ("ann", "pressure_gain"): 1.0, ("cpg", "phase_modulation"): 0.0,
          ("episode", "propulsion_window"): 0.0, ("episode", "propulsion_plane"): "3d", ("cpg", "medium_synapses"): False,
          ("episode", "arrival_weight"): 0.0, ("episode", "arrival_measure"): "end",
          ("episode", "propulsion_axis"): "optical", ("run", "init_from"): "",
          ("episode", "swarm_fitness"): "sum", ("episode", "crowding_weight"): 0.0,
          ("episode", "crowding_distance"): 0.2, ("ann", "negative_light_input"): False,
          ("run", "extra_scenarios"): [], ("run", "extra_weights"): [], ("sensors", "medium_sensing"): "head"}


def from_dict(values: dict, source: str) -> Config:
    """A stored run's config (config.toml, checkpoint): keys it predates take their LEGACY value."""
    values = {k: dict(v) if isinstance(v, dict) else v for k, v in values.items()}
    for (section, key), old in LEGACY.items():
        if isinstance(values.get(section), dict):
            values[section].setdefault(key, old)
    return validate(apply(Config(), values, source))
