"""Scenarios are data: a TOML file per world (animata/scenarios/*.toml, or a user's own file).

Fields (all documented in docs/scenarios.md):
  name, description
  [world]  gravity, air_density, air_viscosity, floor (bool), floor_friction, floor_size,
           water_surface (z of the surface; absent = no water), terrain = [{shape, pos, size, euler}]
  [water]  model (reactive | resistive: the water's force model, docs/water.md; absent = resistive,
           the model every run before it had, so a run's saved scenario replays as it ran)
  [creatures] count, layout (row | ring), spacing, perceive_brightness, perceive_radius
  [[patterns]] name, start = [x, y], start_z, yaw_deg, lights = [{pos, brightness, falloff}]
               (the start patterns of eq. 13; start_z absent = the creature file's root height)
  [[obstacles]] shape (box | cylinder | sphere), pos, size, brightness (a negative light at its centre),
               falloff (m; 0 = eq. 1 exactly, > 0 scales Br by min(1, (falloff / r)^2))
  [config.SECTION] config defaults this world asks for (e.g. [config.ann] light_gain = 8.0)
  [fitness]    the world's fitness terms (the config's [fitness] keys, docs/config.md); the same as
               [config.fitness]. Both are the scenario's recipe: applied over the built-in defaults,
               below --preset, --config and the command line. Files that give the fitness keys under
               [config.episode] (their old place) still load.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

from animata import config as config_mod
from animata.config import read_toml
from animata.errors import UserError


@dataclass
class Light:
    pos: tuple[float, float, float]
    brightness: float
    falloff: float = 0.0  # m; 0 = eq. (1) exactly (no distance term)


@dataclass
class Pattern:
    name: str
    start: tuple[float, float]
    yaw_deg: float
    lights: list[Light]
    start_z: float | None = None  # height of the creature's root; None = the creature file's


@dataclass
class Solid:
    shape: str
    pos: tuple[float, float, float]
    size: tuple[float, ...]
    euler_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    brightness: float = 0.0  # obstacles: a light at the centre (negative = obstacle)
    falloff: float = 0.0  # obstacles: distance falloff of that light (m), 0 = none


@dataclass
class Scenario:
    name: str
    description: str
    gravity: float = 9.81
    air_density: float = 1.2
    air_viscosity: float = 1.8e-5
    floor: bool = True
    floor_friction: float = 1.0
    floor_size: float = 200.0
    water_surface: float | None = None
    # kg/m^3. The creature's bodies are 1000 (the paper's), so 1000 makes it exactly neutral: under
    # water its feet press on nothing and it cannot walk on the bottom (docs/water.md).
    water_density: float = 1000.0
    # "resistive" (drag and buoyancy) or "reactive" (those plus the added-mass forces; docs/water.md)
    water_model: str = "resistive"
    terrain: list[Solid] = field(default_factory=list)
    n_creatures: int = 1
    spacing: float = 1.5  # body lengths: between neighbours (row) or the ring's radius (ring)
    layout: str = "row"
    perceive_brightness: float = -1.0
    perceive_radius: float = 1.0  # in creature body lengths
    patterns: list[Pattern] = field(default_factory=list)
    obstacles: list[Solid] = field(default_factory=list)
    source: str = ""
    config: dict = field(default_factory=dict)  # {section: {key: value}} config defaults of this world

    @property
    def has_water(self) -> bool:
        return self.water_surface is not None

    def all_lights(self, pattern: int) -> list[Light]:
        """Pattern lights plus the obstacles' negative lights (static lights only)."""
        out = list(self.patterns[pattern].lights)
        out += [Light(o.pos, o.brightness, o.falloff) for o in self.obstacles if o.brightness != 0.0]
        return out


_TOP = {"name", "description", "world", "water", "creatures", "patterns", "obstacles", "config", "fitness"}
_WATER = {"model"}
WATER_MODELS = ("resistive", "reactive")
_WORLD = {"gravity", "air_density", "air_viscosity", "floor", "floor_friction", "floor_size", "water_surface", "water_density",
          "terrain"}
_CREATURES = {"count", "layout", "spacing", "perceive_brightness", "perceive_radius"}
_PATTERN = {"name", "start", "start_z", "yaw_deg", "lights"}
_LIGHT = {"pos", "brightness", "falloff"}
_SOLID = {"shape", "pos", "size", "euler_deg", "brightness", "falloff"}
_SIZES = {"box": 3, "cylinder": 2, "sphere": 1}


MAX_GRAVITY = 1000.0  # m/s^2: about 100 g; beyond it no creature of ours stands, and MuJoCo's steps blow up
MAX_REACH_M = 1e5  # a start farther out than this loses the millimetres of float64 the contacts need


def _keys(d: dict, allowed: set, where: str, src: str) -> None:
    if not isinstance(d, dict):
        raise UserError(f"{src}: '{where}' must be a table")
    for k in d:
        if k not in allowed:
            raise UserError(f"{src}: unknown scenario key '{where}.{k}' (known: {', '.join(sorted(allowed))})")


def _num(v, where: str, src: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise UserError(f"{src}: '{where}' must be a finite number, got {v!r}")
    return float(v)


def _vec(v, n: int, where: str, src: str) -> tuple:
    if not isinstance(v, list) or len(v) != n:
        raise UserError(f"{src}: '{where}' must be a list of {n} numbers, got {v!r}")
    return tuple(_num(x, where, src) for x in v)


def _brightness(v, where: str, src: str) -> float:
    b = _num(v, where, src)
    if not -1.0 <= b <= 1.0:
        raise UserError(f"{src}: brightness '{where}' must be in [-1, 1], got {b}")
    return b


def _falloff(v, where: str, src: str) -> float:
    f = _num(v, where, src)
    if f < 0:
        raise UserError(f"{src}: '{where}' must be >= 0 (m), got {f}")
    return f


def _solid(d: dict, where: str, src: str) -> Solid:
    _keys(d, _SOLID, where, src)
    shape = d.get("shape", "box")
    if shape not in _SIZES:
        raise UserError(f"{src}: '{where}.shape' must be one of {', '.join(_SIZES)}, got {shape!r}")
    size = _vec(d.get("size"), _SIZES[shape], f"{where}.size", src)
    if min(size) <= 0:
        raise UserError(f"{src}: '{where}.size' must be positive, got {list(size)}")
    return Solid(shape, _vec(d.get("pos"), 3, f"{where}.pos", src), size,
                 _vec(d.get("euler_deg", [0, 0, 0]), 3, f"{where}.euler_deg", src),
                 _brightness(d.get("brightness", 0.0), f"{where}.brightness", src),
                 _falloff(d.get("falloff", 0.0), f"{where}.falloff", src))


def parse(data: dict, src: str) -> Scenario:
    _keys(data, _TOP, "scenario", src)
    name = data.get("name")
    if not isinstance(name, str) or not name:
        raise UserError(f"{src}: scenario needs a 'name'")
    sc = Scenario(name=name, description=str(data.get("description", "")), source=src)
    w = data.get("world", {})
    _keys(w, _WORLD, "world", src)
    for k in ("gravity", "air_density", "air_viscosity", "floor_friction", "floor_size"):
        if k in w:
            setattr(sc, k, _num(w[k], f"world.{k}", src))
    if not 0 <= sc.gravity <= MAX_GRAVITY:
        raise UserError(f"{src}: 'world.gravity' is the downward acceleration (m/s^2, 9.81 on Earth) and "
                        f"must be in [0, {MAX_GRAVITY:g}], got {sc.gravity:g}")
    if sc.air_density < 0 or sc.air_viscosity < 0 or sc.floor_friction < 0 or sc.floor_size <= 0:
        raise UserError(f"{src}: world densities, viscosity and friction must be >= 0 and floor_size > 0")
    if "floor" in w:
        if not isinstance(w["floor"], bool):
            raise UserError(f"{src}: 'world.floor' must be true or false")
        sc.floor = w["floor"]
    if "water_surface" in w:
        sc.water_surface = _num(w["water_surface"], "world.water_surface", src)
        if sc.floor and sc.water_surface <= 0:
            raise UserError(f"{src}: 'world.water_surface' = {sc.water_surface:g} is not above the floor "
                            "(z = 0): there would be no water; raise it or drop it")
    if "water_density" in w:
        sc.water_density = _num(w["water_density"], "world.water_density", src)
        if not 100.0 <= sc.water_density <= 5000.0:
            raise UserError(f"{src}: 'world.water_density' must be in [100, 5000] kg/m^3, got {sc.water_density:g}")
    sc.terrain = [_solid(t, f"world.terrain[{i}]", src) for i, t in enumerate(w.get("terrain", []))]
    wt = data.get("water", {})
    _keys(wt, _WATER, "water", src)
    if wt and sc.water_surface is None:
        raise UserError(f"{src}: a [water] table but no water: set 'world.water_surface' or drop [water]")
    if "model" in wt:
        if wt["model"] not in WATER_MODELS:
            raise UserError(f"{src}: 'water.model' must be one of {', '.join(WATER_MODELS)}, got {wt['model']!r}")
        sc.water_model = wt["model"]
    c = data.get("creatures", {})
    _keys(c, _CREATURES, "creatures", src)
    if "count" in c:
        if not isinstance(c["count"], int) or isinstance(c["count"], bool) or not 1 <= c["count"] <= 64:
            raise UserError(f"{src}: 'creatures.count' must be an integer in [1, 64], got {c['count']!r}")
        sc.n_creatures = c["count"]
    if "spacing" in c:
        sc.spacing = _num(c["spacing"], "creatures.spacing", src)
    if "layout" in c:
        if c["layout"] not in ("row", "ring"):
            raise UserError(f"{src}: 'creatures.layout' must be 'row' or 'ring', got {c['layout']!r}")
        sc.layout = c["layout"]
    if "perceive_brightness" in c:
        sc.perceive_brightness = _brightness(c["perceive_brightness"], "creatures.perceive_brightness", src)
    if "perceive_radius" in c:
        sc.perceive_radius = _num(c["perceive_radius"], "creatures.perceive_radius", src)
    pats = data.get("patterns")
    if not isinstance(pats, list) or not pats:
        raise UserError(f"{src}: scenario needs at least one [[patterns]] entry")
    for i, p in enumerate(pats):
        where = f"patterns[{i}]"
        _keys(p, _PATTERN, where, src)
        lights = []
        for j, l in enumerate(p.get("lights", [])):
            _keys(l, _LIGHT, f"{where}.lights[{j}]", src)
            lights.append(Light(_vec(l.get("pos"), 3, f"{where}.lights[{j}].pos", src),
                                _brightness(l.get("brightness", 1.0), f"{where}.lights[{j}].brightness", src),
                                _falloff(l.get("falloff", 0.0), f"{where}.lights[{j}].falloff", src)))
        sz = p.get("start_z")
        sc.patterns.append(Pattern(str(p.get("name", chr(ord("A") + i))),
                                   _vec(p.get("start", [0, 0]), 2, f"{where}.start", src),
                                   _num(p.get("yaw_deg", 0.0), f"{where}.yaw_deg", src), lights,
                                   None if sz is None else _num(sz, f"{where}.start_z", src)))
    reach = sc.floor_size / 2 if sc.floor else MAX_REACH_M  # beyond the floor's edge it falls for ever
    for i, pat in enumerate(sc.patterns):
        if max(abs(pat.start[0]), abs(pat.start[1])) > reach:
            raise UserError(f"{src}: 'patterns[{i}].start' = {list(pat.start)} is outside the world "
                            f"({'the floor spans' if sc.floor else 'positions are kept within'} +-{reach:g} m)")
        if pat.start_z is not None and abs(pat.start_z) > MAX_REACH_M:
            raise UserError(f"{src}: 'patterns[{i}].start_z' = {pat.start_z:g} is outside the world (+-{MAX_REACH_M:g} m)")
    sc.obstacles = [_solid(o, f"obstacles[{i}]", src) for i, o in enumerate(data.get("obstacles", []))]
    cfg = data.get("config", {})
    if not isinstance(cfg, dict) or not all(isinstance(v, dict) for v in cfg.values()):
        raise UserError(f"{src}: 'config' must hold tables like [config.ann] (config sections)")
    cfg = config_mod.upgrade(cfg, f"{src} [config]")  # fitness keys under [config.episode]: their old place
    fit = data.get("fitness", {})
    if not isinstance(fit, dict):
        raise UserError(f"{src}: 'fitness' must be a table of fitness keys (docs/config.md)")
    if fit:
        if any(k in cfg.get("fitness", {}) and cfg["fitness"][k] != v for k, v in fit.items()):
            raise UserError(f"{src}: [fitness] and [config.fitness] give different values; give one of them")
        cfg = {**cfg, "fitness": {**cfg.get("fitness", {}), **fit}}
    config_mod.apply(config_mod.Config(), cfg, f"{src} [config]")  # unknown keys or types: refused now
    sc.config = cfg
    counts = [len(sc.all_lights(i)) for i in range(len(sc.patterns))]
    for i, n in enumerate(counts):
        if n == 0:
            raise UserError(f"{src}: 'patterns[{i}]' has no lights (and the scenario no obstacle lights): its "
                            "fitness term L (eq. 12) would be 0 for every individual; give it "
                            "lights = [{ pos = [x, y, z], brightness = 1.0 }]")
        if n != counts[0]:
            raise UserError(f"{src}: every pattern needs the same number of lights (the simulations of a "
                            f"generation run as one batch): 'patterns[{i}]' has {n}, 'patterns[0]' has {counts[0]}")
    return sc


def builtin_dir():
    return resources.files("animata") / "scenarios"


def builtin_names() -> list[str]:
    return sorted(p.name[:-5] for p in builtin_dir().iterdir() if p.name.endswith(".toml"))


def source(name_or_path: str) -> tuple[Path, str]:
    """(file, label for messages) of a scenario TOML file by path or a built-in scenario by name."""
    if name_or_path.endswith(".toml") or "/" in name_or_path:
        p = Path(name_or_path)
        if not p.exists() and not p.is_symlink():
            raise UserError(f"scenario file not found: {p}")
        return p, str(p)  # a device, a folder or a FIFO: read_toml says which
    if name_or_path not in builtin_names():
        raise UserError(f"unknown scenario '{name_or_path}' (known: {', '.join(builtin_names())}; "
                        "or give a path to a scenario .toml)")
    return Path(str(builtin_dir() / f"{name_or_path}.toml")), f"scenario {name_or_path}"


def load(name_or_path: str) -> Scenario:
    """A built-in scenario by name, or a scenario TOML file by path."""
    p, label = source(name_or_path)
    return parse(read_toml(p, "scenario file"), label)
