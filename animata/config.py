"""Run configuration: typed sections, presets, TOML in and out, validation with one-line errors.

A resolved config is written to every run directory as config.toml; `animata evolve --config FILE`
reads the same format. Unknown keys and out-of-range values are refused (UserError). Each key is
declared once (`key` below); docs/config.md is made from the declarations (animata/config_docs.py).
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


# -- the keys -------------------------------------------------------------------------------------
# Every key is declared once, as its section's dataclass field made by `key`: its default, a
# one-line meaning, the paper's value (where the paper gives one, or where the key is an extension
# whose off value is the paper as written), its legacy value (what a run folder written before the
# key existed ran with: LEGACY below), and its valid range or choices. `validate`, `LEGACY` and
# docs/config.md (animata/config_docs.py) are made from these declarations; the checks that tie
# several keys together are the short list in `_cross_checks`.
#
# A range is a string (or several, each checked on its own): "[lo, hi]" with ( or ) for an open
# end, ">= x", "> x", "<= x", "< x", or "positive"; words after it are part of the message
# ("[0, 3600] seconds"). Numbers may be written 2^63.

NOT_GIVEN = type("NotGiven", (), {"__repr__": lambda self: "NOT_GIVEN", "__bool__": lambda self: False})()


def key(default, meaning: str, *, paper=NOT_GIVEN, legacy=NOT_GIVEN, range=(), choices=(), symbol: str = ""):
    """A config key's one declaration (a dataclass field; see above)."""
    meta = {"meaning": meaning, "paper": paper, "legacy": legacy,
            "range": (range,) if isinstance(range, str) else tuple(range), "choices": tuple(choices),
            "symbol": symbol}
    if isinstance(default, list):
        return field(default_factory=lambda: list(default), metadata=meta)
    return field(default=default, metadata=meta)


MAX_COUNT = 10**9  # generations, control steps: beyond any run, below every integer limit
MAX_EXTRA_SCENARIOS = 16  # run.extra_scenarios: each is a whole batch of simulations more

# The evaluation back ends; "local" and "ray" run MuJoCo's C engine (their results are identical),
# "warp" runs MuJoCo Warp in float32 (its results agree with them within tolerances, docs/scaling.md).
ENGINES = ("local", "ray", "warp")


def engine_family(engine: str) -> str:
    """The physics an engine runs: "mujoco" (the C engine: local, ray) or "warp"."""
    return "warp" if engine == "warp" else "mujoco"


# The names of the physics settings (their values live in animata/creature/physics.py SETTINGS).
PHYSICS_SETTINGS = ("standard", "fast")


@dataclass
class RunSection:
    scenario: str = key("ground", "the world: a scenario name (`animata scenarios`) or a scenario .toml file")
    seed: int = key(0, "seed of the optimizer's random numbers (the physics has none)", range="[0, 2^63)")
    generations: int = key(100, "generations to evolve (the paper gives none)", range=(">= 1", f"<= {MAX_COUNT}"))
    # the names of the optimizers and engines live in their registries (animata/evolve/registry.py
    # OPTIMIZERS, animata/evaluate/base.py ENGINES), which refuse others before a run writes anything
    optimizer: str = key("ga", "the search: a name of animata/evolve/registry.py OPTIMIZERS (docs/optimizers.md)",
                         paper="ga")
    workers: int = key(0, "physics threads; 0 = all cores", range=">= 0")
    engine: str = key("local", "evaluation back end, a name of animata/evaluate/base.py ENGINES: MuJoCo's C engine "
                      "here (local) or on Ray, or MuJoCo Warp")
    device: str = key("", 'with engine = "warp": a Warp device, "cuda:N" or "cpu"; "" = a GPU if any, else the CPU',
                      legacy="")
    creature: str = key("", 'path to an MJCF creature; "" = the built-in salamander')
    init_from: str = key("", 'a run directory or genome .json whose genome starts the search; "" = a random start',
                         legacy="")
    extra_scenarios: list = key([], "more scenarios the same genome is trained in; their eq. (13) sums add up",
                                legacy=[])
    extra_weights: list = key([], "what each extra scenario's fitness is multiplied by ([] = 1 each)", legacy=[])


@dataclass
class GASection:
    population: int = key(200, "individuals per generation", paper=200, range=">= 2")
    mutation_rate: float = key(0.05, "per-gene probability of replacement by U[-1, 1]", paper=0.05, range="[0, 1]",
                               symbol="P_M")
    crossover_rate: float = key(0.1, "per-pair probability of the output-neuron swap", paper=0.1, range="[0, 1]",
                                symbol="P_C")
    elite: int = key(2, "best individuals copied unchanged (the paper is silent)", range=">= 0")
    tournament: int = key(3, "tournament size of parent selection (the paper is silent)", range=">= 1")
    init_range: float = key(1.0, "initial genes ~ U[-init_range, init_range] (a finite width)", paper=1.0,
                            range=("> 0", "<= 1e300"))
    mutation: str = key("gene", 'reading of the mutation: every gene with P_M ("gene"), or mutation_genes genes a '
                        'child ("genes")', paper="gene", legacy="gene", choices=("gene", "genes"))
    mutation_genes: float = key(4.0, 'with mutation = "genes": genes replaced per child on average', legacy=4.0,
                                range="> 0")


@dataclass
class CMAESSection:
    sigma0: float = key(0.3, "CMA-ES's initial step size", range="> 0")
    diagonal: str = key("auto", "diagonal covariance (sep-CMA): auto = for large genomes", choices=("auto", "true", "false"))


@dataclass
class EpisodeSection:
    steps: int = key(3000, "control steps per episode (3000 = 50 s)", paper=3000,
                     range=("positive", f"<= {MAX_COUNT} ({MAX_COUNT / 60 / 86400:.0f} days at 60 Hz)"))
    control_hz: float = key(60.0, "control periods per second (time resolution 1/60 s); the physics timestep is a "
                            "fraction of its period", paper=60.0, range="[1, 100000] Hz")
    physics: str = key("standard", 'named physics setting (animata/creature/physics.py): "standard" (Euler x4) or '
                       '"fast" (Euler x2, damped trunk)', legacy="standard", choices=PHYSICS_SETTINGS)
    substeps: int = key(0, "physics steps per control period; 0 = the physics setting's", range=">= 0")
    integrator: str = key("", 'MuJoCo integrator; "" = the physics setting\'s',
                          choices=("", "implicitfast", "implicit", "euler", "rk4"))
    max_speed: float = key(20.0, "body lengths/s; a sensor faster than this marks a simulation unstable", range="> 0")


@dataclass
class FitnessSection:
    """The terms of the fitness (animata/fitness/terms.py). Run folders and scenarios written before
    this section held these keys under [episode] (`RENAMED`)."""
    propulsion_window: float = key(0.0, "eq. (11) summed over windows of this many seconds (net displacement per "
                                   "window); 0 = per control period", paper=0.0, legacy=0.0, range="[0, 3600] seconds")
    propulsion_plane: str = key("3d", 'eq. (11) in 3-D ("3d") or projected on the ground plane ("horizontal")',
                                paper="3d", legacy="3d", choices=("3d", "horizontal"))
    propulsion_axis: str = key("optical", 'eq. (11) along each sensor\'s optical axis, or along the line to the '
                               'destination ("destination": V floored at 0)', paper="optical", legacy="optical",
                               choices=("optical", "destination"))
    arrival_weight: float = key(0.0, "each V L times 1 + w a, a = the share of the start distance to the destination "
                                "closed; 0 = eq. (13)", paper=0.0, legacy=0.0, range="[0, 100]")
    arrival_measure: str = key("end", 'when a is measured: when time is up ("end") or its mean over the episode '
                               '("mean")', paper="end", legacy="end", choices=("end", "mean"))
    facing: str = key("sensed", 'eq. (12)\'s L as printed, S_L summed ("sensed": 0 for a light behind), or the text\'s '
                      '"cosine of the angle between the sensor and the light" over the full circle, times Br '
                      '("cosine": facing away from a negative light earns +1)', paper="sensed", legacy="sensed",
                      choices=("sensed", "cosine"))
    creatures: str = key("sum", "how a swarm's creatures make one V L per pattern: their sum, or n times the weakest "
                         "one's", paper="sum", legacy="sum", choices=("sum", "weakest"))
    crowding_weight: float = key(0.0, "each V L loses w q of its magnitude, q = the share of the episode a creature "
                                 "spends near another; 0 = off", paper=0.0, legacy=0.0, range="[0, 100]")
    crowding_distance: float = key(0.2, "body lengths between bodies' centres of mass below which creatures crowd",
                                   legacy=0.2, range="(0, 10] body lengths")


@dataclass
class ANNSection:
    hidden: int = key(8, "hidden sigmoid neurons; 0 = inputs connect straight to the outputs", range=">= 0")
    light_gain: float = key(8.0, "the ANN reads S_L times this gain (the fitness's L keeps S_L); 1 = literal",
                            paper=1.0, legacy=1.0, range="(0, 100]")
    inputs: str = key("centred", 'Table 2\'s inputs as they are ("raw"), or minus their upright rest values '
                      '("centred")', paper="raw", legacy="raw", choices=("raw", "centred"))
    light_input: bool = key(True, "the ANN reads S_L (and S_L-); false: the eyes reach the CPG through the steering "
                            "synapses alone (cpg.steering), so every response to a light is odd in its side and in Br",
                            paper=True, legacy=True)
    negative_light_input: bool = key(False, "each optical sensor also gives S_L-, eq. (1) over the negative lights "
                                     "alone", paper=False, legacy=False)


@dataclass
class CPGSection:
    a: float = key(1.070772, "synaptic weight a_ij of the CPG's neurons", paper=1.070772)
    tr: float = key(1.181958, "rise time constant T_r", paper=1.181958, range="> 0")
    ta: float = key(0.153337, "adaptation time lag T_a", paper=0.153337, range="> 0")
    inhibitors: int = key(10, "in-degree of the antagonist ring (docs/paper.md, eq. 6)", range=">= 0")
    g_max: float = key(1.0, "ANN output v in (0, 1) -> g_i = g_max v", range="> 0")
    b_min: float = key(12.0, "ANN output v -> b_i = b_min + (b_max - b_min) v (0.5-1.9 Hz)", range=">= 0")
    b_max: float = key(40.0, "the top of b_i's range (above)")
    output_scale: float = key(0.03, "torque = gear tanh((y - z) / output_scale)", range="> 0")
    dt_substeps: int = key(4, "Euler substeps of the CPG per control period", range=">= 1")
    motor_synapses: bool = key(True, "evolved CPG-to-actuator weights, one per DOF")
    posture: float = key(1.0, "> 0 adds one ANN output per DOF, a posture offset in [-posture, posture]", paper=0.0,
                         legacy=0.0, range="[0, 5]")
    steering: float = key(0.0, "> 0 adds evolved crossed synapses from the eyes' left-right difference to each DOF's "
                          "torque offset, o_i += steering k_i sum_s side_s S_L,s (docs/paper.md, \"Steering synapses\")",
                          paper=0.0, legacy=0.0, range="[0, 20]")
    steering_memory: float = key(0.0, "seconds: when no sensor sees a light, the steering synapses keep reading the "
                                 "eyes' last difference, fading with this time constant; 0 = they read 0 "
                                 "(docs/paper.md, \"Steering synapses\")", paper=0.0, legacy=0.0, range="[0, 60] seconds")
    phase_synapses: bool = key(True, "two CPG-to-actuator synapses per DOF that give each joint its own phase",
                               paper=False, legacy=False)
    medium_synapses: bool = key(False, "a second set of phase synapses for the water, mixed by the medium",
                                paper=False, legacy=False)


@dataclass
class SensorSection:
    omega_max: float = key(10.0, "rad/s that normalises omega_A (Table 2); larger values are clipped", range="> 0")
    pressure_threshold: float = key(0.0, "Pa of gauge pressure above which S_P = 1 (eq. 3)")
    medium_sensing: str = key("head", 'where cpg.medium_synapses reads the medium: the head sensors\' S_P ("head"), '
                              'or the share of bodies under water ("body")', paper="head", legacy="head",
                              choices=("head", "body"))


@dataclass
class Config:
    run: RunSection = field(default_factory=RunSection)
    ga: GASection = field(default_factory=GASection)
    cmaes: CMAESSection = field(default_factory=CMAESSection)
    episode: EpisodeSection = field(default_factory=EpisodeSection)
    fitness: FitnessSection = field(default_factory=FitnessSection)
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
    "ann": {"inputs": "raw", "light_gain": 1.0, "light_input": True},
    "cpg": {"posture": 0.0, "phase_synapses": False, "steering": 0.0, "steering_memory": 0.0},
    "ga": {"mutation": "gene"},
}
_QUICK_BUDGET = {"run": {"generations": 30}, "ga": {"population": 48}, "episode": {"steps": 600}}


def _merge(*parts: dict) -> dict:
    out: dict = {}
    for p in parts:
        for section, vals in p.items():
            out.setdefault(section, {}).update(vals)
    return out


# A preset is a controller and a budget, never a fitness: it holds no [fitness] key, so a
# scenario's fitness terms stay whatever the preset (tests/world/test_scenarios.py).
# The paper's budget, Tables 4-5 (the number of generations is our choice: the paper gives none).
PAPER_BUDGET = {"run": {"generations": 100}, "ga": {"population": 200}, "episode": {"steps": 3000}}

PRESETS: dict[str, dict] = {
    # Tables 3-5 exactly: population 200, P_M 0.05, P_C 0.1, 1/60 s, 3000 steps; the readings
    # of what the paper leaves open are the defaults above (docs/paper.md). It sets the budget
    # explicitly, since a scenario's recipe (its [config]) may give a smaller one.
    "paper": PAPER_BUDGET,
    # Reduced so that a 2-core machine shows locomotion in a few minutes (docs/paper.md).
    "quick": _QUICK_BUDGET,
    # The quick and paper budgets with the literal controller, for side-by-side comparisons.
    "literal": _merge(_QUICK_BUDGET, LITERAL_CONTROLLER),
    "paper-literal": _merge(PAPER_BUDGET, LITERAL_CONTROLLER),
}

# Keys that moved: their old place -> their new one. Run folders, scenarios and config files that
# give the old name still load (apply maps them), and a run's fingerprint is taken in the old
# layout (animata/run/resume.py), so checkpoints written before the move still resume.
RENAMED = {("episode", k): ("fitness", k) for k in ("propulsion_window", "propulsion_plane", "propulsion_axis",
                                                     "arrival_weight", "arrival_measure", "crowding_weight",
                                                     "crowding_distance")}
RENAMED[("episode", "swarm_fitness")] = ("fitness", "creatures")


def upgrade(values: dict, source: str = "config") -> dict:
    """`values` ({section: {key: value}}) with every old key name (RENAMED) moved to its new place;
    a key given under both names with two values is refused."""
    if not any(isinstance(values.get(sec), dict) and k in values[sec] for sec, k in RENAMED):
        return values
    out = {s: dict(v) if isinstance(v, dict) else v for s, v in values.items()}
    for (sec, old), (new_sec, new) in RENAMED.items():
        if isinstance(out.get(sec), dict) and old in out[sec]:
            val = out[sec].pop(old)
            target = out.setdefault(new_sec, {})
            if not isinstance(target, dict):
                continue  # refused by apply: "'fitness' must be a table"
            if new in target and target[new] != val:
                raise UserError(f"{source}: '{sec}.{old}' is the old name of '{new_sec}.{new}'; give one of them")
            target[new] = val
    return out


# Options measured as dead ends and removed after animata 0.1.0 (docs/retired.md): (section, key) ->
# the value every run that did without them had. A file that holds that value still loads (the key
# is dropped: the code computes exactly that); any other value is refused in one line.
RETIRED_KEYS = {("ann", "light_skip"): False, ("ann", "pressure_gain"): 1.0, ("cpg", "phase_modulation"): 0.0,
                ("ann", "temperature"): 4.0}
# Values of kept keys retired the same way: (section, key) -> the retired values.
RETIRED_VALUES = {("ga", "mutation"): ("chromosome",)}


def _retired(source: str, name: str, key: str, val) -> UserError:
    shown = str(val).lower() if isinstance(val, bool) else _quoted(val) if isinstance(val, (str, int, float)) else repr(val)
    return UserError(f"{source}: {name}.{key} = {shown} was retired after animata 0.1.0 (docs/retired.md); "
                     "run or replay it with animata 0.1.0")


def _check_section(name: str, obj: Any, values: dict, source: str) -> None:
    known = {f.name: f for f in dataclasses.fields(obj)}
    for k, val in values.items():
        if (name, k) in RETIRED_KEYS:
            neutral = RETIRED_KEYS[(name, k)]
            if type(val) is type(neutral) or (isinstance(neutral, float) and type(val) is int):
                if val == neutral:
                    continue
            raise _retired(source, name, k, val)
        if val in RETIRED_VALUES.get((name, k), ()):
            raise _retired(source, name, k, val)
        if k not in known:
            raise UserError(f"{source}: unknown config key '{name}.{k}' (known: {', '.join(known)})")
        cur = getattr(obj, k)
        if isinstance(cur, bool) or isinstance(val, bool):  # bool is an int to Python, never to a config
            ok = isinstance(val, bool) and isinstance(cur, bool)
        elif isinstance(cur, float):
            ok = isinstance(val, (int, float))
            val = float(val) if ok else val
        else:
            ok = isinstance(val, type(cur))
        if not ok:
            raise UserError(f"{source}: '{name}.{k}' must be {type(cur).__name__}, got {val!r}")
        setattr(obj, k, list(val) if isinstance(val, list) else val)


def apply(cfg: Config, values: dict, source: str = "config") -> Config:
    values = upgrade(values, source)
    for section, vals in values.items():
        if not hasattr(cfg, section) or section.startswith("_") or section in ("to_dict", "to_toml"):
            raise UserError(f"{source}: unknown config section '{section}'")
        if not isinstance(vals, dict):
            raise UserError(f"{source}: '{section}' must be a table")
        _check_section(section, getattr(cfg, section), vals, source)
    return cfg


def declarations(cfg: Config | None = None):
    """(section, dataclasses.Field) of every key, in their declaration order."""
    cfg = cfg or Config()
    for sec in dataclasses.fields(cfg):
        for f in dataclasses.fields(getattr(cfg, sec.name)):
            yield sec.name, f


def _quoted(value) -> str:
    return f'"{value}"' if isinstance(value, str) else f"{value:g}"


def alternatives(choices) -> str:
    """'"a", "b" or "c"': a key's choices as its messages and docs/config.md write them."""
    q = [_quoted(c) for c in choices]
    return q[0] if len(q) == 1 else f"{', '.join(q[:-1])} or {q[-1]}"


_CONDITION = re.compile(r"\s*(?:(?P<open>[\[(])\s*(?P<lo>[^,\s]+)\s*,\s*(?P<hi>[^\])\s]+)\s*(?P<close>[\])])"
                        r"|(?P<op>>=|<=|>|<)\s*(?P<x>[^\s]+)|(?P<positive>positive))(?P<rest>.*)")


def _number(text: str) -> float:
    base, _, power = text.partition("^")
    return float(base) ** int(power) if power else float(text)


def condition(spec: str):
    """A range string -> (test(value) -> bool, the phrase after "must be")."""
    m = _CONDITION.fullmatch(spec)
    if m is None:
        raise ValueError(f"bad range declaration {spec!r}")
    if m["positive"]:
        return (lambda v: v > 0), spec.strip()
    if m["op"]:
        x, op = _number(m["x"]), m["op"]
        test = {">=": lambda v: v >= x, ">": lambda v: v > x, "<=": lambda v: v <= x, "<": lambda v: v < x}[op]
        return test, spec.strip()
    lo, hi = _number(m["lo"]), _number(m["hi"])
    low_ok = (lambda v: v > lo) if m["open"] == "(" else (lambda v: v >= lo)
    high_ok = (lambda v: v < hi) if m["close"] == ")" else (lambda v: v <= hi)
    return (lambda v: low_ok(v) and high_ok(v)), f"in {spec.strip()}"


def _declared_checks(cfg: Config, need) -> None:
    """Each key against its own declaration: its range, or its choices."""
    for sec, f in declarations(cfg):
        v = getattr(getattr(cfg, sec), f.name)
        name = f"{sec}.{f.name}" + (f" ({f.metadata['symbol']})" if f.metadata.get("symbol") else "")
        for spec in f.metadata.get("range", ()):
            test, phrase = condition(spec)
            need(test(v), f"{name} must be {phrase}, got {v}")
        choices = f.metadata.get("choices", ())
        if choices:
            need(v in choices, f"{name} must be {alternatives(choices)}, got {v!r}")


def _cross_checks(cfg: Config, need) -> None:
    """What one key's declaration cannot say: values that depend on other keys, lists, patterns."""
    if cfg.run.optimizer == "cmaes":  # CMA-ES has no elite; pycma needs three samples a generation
        need(cfg.ga.population >= 3, f"ga.population must be >= 3 for run.optimizer = 'cmaes', got {cfg.ga.population}")
    else:
        need(0 <= cfg.ga.elite < cfg.ga.population, f"ga.elite must be in [0, population), got {cfg.ga.elite}")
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
    need(not extra or cfg.run.engine in ("local", "warp"),
         f"run.extra_scenarios is supported by --engine local and warp only, not {cfg.run.engine!r}")
    need(cfg.cpg.inhibitors % 2 == 0, f"cpg.inhibitors must be even and >= 0, got {cfg.cpg.inhibitors}")
    need(cfg.ann.light_input or cfg.cpg.steering > 0,
         "ann.light_input = false needs cpg.steering > 0 (else nothing reads the optical sensors)")
    need(cfg.cpg.steering_memory == 0 or cfg.cpg.steering > 0,
         "cpg.steering_memory > 0 needs cpg.steering > 0 (it is the steering synapses' memory)")
    need(cfg.cpg.b_max >= cfg.cpg.b_min, "cpg.b_min must be in [0, b_max]")
    need(not cfg.cpg.medium_synapses or cfg.cpg.phase_synapses,
         "cpg.medium_synapses = true needs cpg.phase_synapses = true (it is a second set of them, for the water)")
    need(cfg.sensors.medium_sensing == "head" or cfg.cpg.medium_synapses,
         'sensors.medium_sensing = "body" needs cpg.medium_synapses = true (the body\'s reading picks their set)')


def validate(cfg: Config) -> Config:
    """Refuse values outside their meaningful range, with the key in the message."""
    def need(cond: bool, msg: str) -> None:
        if not cond:
            raise UserError(f"bad config value: {msg}")
    for sec, f in declarations(cfg):  # TOML has nan and inf: no setting means either
        v = getattr(getattr(cfg, sec), f.name)
        need(not isinstance(v, float) or math.isfinite(v), f"{sec}.{f.name} must be a finite number, got {v}")
    _declared_checks(cfg, need)
    _cross_checks(cfg, need)
    for sec, f in declarations(cfg):  # what config.toml can hold: TOML integers are 64-bit
        v = getattr(getattr(cfg, sec), f.name)
        need(not isinstance(v, int) or isinstance(v, bool) or -2**63 <= v < 2**63,
             f"{sec}.{f.name} must be below 2^63 (a TOML integer), got {v}")
    return cfg


def read_toml(path: str | Path, what: str = "file") -> dict:
    from animata.storage import read_input
    p = Path(path)
    text = read_input(p, what)  # a regular file of bounded size (not /dev/zero), a BOM dropped
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise UserError(f"malformed TOML in {p}: {e}") from None


def build(preset: str | None = None, file: str | Path | None = None, overrides: dict | None = None,
          scenario_defaults: dict | None = None) -> Config:
    """The run's config, validated. Lowest first: the defaults declared above, the scenario's recipe
    (its [config] and [fitness] tables), the preset (None = none given: the defaults, which are
    the paper preset's), the config file, the command-line overrides. A preset given on the command
    line thus wins over the scenario's controller (`--preset literal` is literal in every world);
    presets hold no fitness key, so the scenario's fitness terms stay."""
    if preset is not None and preset not in PRESETS:
        raise UserError(f"unknown preset '{preset}' (known: {', '.join(PRESETS)})")
    cfg = Config()
    if scenario_defaults:
        apply(cfg, scenario_defaults, "scenario [config]")
    if preset is not None:
        apply(cfg, PRESETS[preset], f"preset {preset}")
    if scenario_defaults and not cfg.cpg.phase_synapses:
        # a scenario's second set of phase synapses (the shore's) has nothing to act on in a controller
        # without phase synapses (the literal one): it is dropped there, not refused
        cfg.cpg.medium_synapses = False
        cfg.sensors.medium_sensing = "head"
    if file is not None:
        apply(cfg, read_toml(file, "config"), str(file))
    if overrides:
        apply(cfg, overrides, "command line")
    return validate(cfg)


# Keys added after runs were already being made, with the value that reproduces those runs (each
# key's `legacy`). A saved config.toml holds every key, so a missing one means a run made before
# the key existed.
LEGACY = {(sec, f.name): f.metadata["legacy"] for sec, f in declarations()
          if f.metadata.get("legacy") is not NOT_GIVEN}


def from_dict(values: dict, source: str) -> Config:
    """A stored run's config (config.toml, checkpoint): old key names take their new place
    (RENAMED), and keys it predates take their LEGACY value."""
    values = upgrade({k: dict(v) if isinstance(v, dict) else v for k, v in values.items()}, source)
    if isinstance(values.get("episode"), dict):  # a run's config: one written before [fitness] lacks it
        values.setdefault("fitness", {})
    for (section, k), old in LEGACY.items():
        if isinstance(values.get(section), dict):
            values[section].setdefault(k, list(old) if isinstance(old, list) else old)
    return validate(apply(Config(), values, source))
