"""A study file: one behaviour, trained over several seeds and stages, tested on held-out cases
against controls (the same genomes with the needed sense zeroed), judged by bars.

    name = "ground-pursuit"
    behaviour = "walks to a light it sees, from start bearings it never trained on"
    seeds = [0, 1, 2, 3, 4]
    check_every = 5                 # generations between time-to-bar checks (0 = at the end only)

    [[stages]]                      # run in order; a later stage may start from an earlier one
    name = "walk"
    scenario = "ground"             # a built-in name or a .toml file (relative to the study file)
    preset = ""                     # optional: a --preset
    set = { "ga.population" = 48 }  # optional: --set KEY=VALUE pairs
    generations = 30                # optional: overrides the recipe's
    init_from = ""                  # optional: "stage:NAME" (this seed's earlier stage) or "zoo:NAME"

    [[validation]]                  # optional, same tables as [[tests]], cases no test uses: measured at
    ...                             # every check; the final genome is the check's best that holds most
                                    # validation bars (runner.pick), not the last generation's best

    arm_of = "ground"               # optional: an arm of that study; without [[tests]] of its own it
                                    # takes that study's tests and validation

    [[tests]]                       # every test's bars must hold for a seed to pass
    name = "pursuit"
    kind = "bearings"               # bearings | by_sight | analyze (animata/study/measure.py)
    control = "optical"             # optical | pressure | others: the sense zeroed in the control
    ...kind's own keys...
    bars = [{ metric = "heading_error_deg", max = 30 }, { metric = "heading_gain_deg", min = 30 }]

Relative scenario paths are read relative to the study file. Every check refuses a bad value in one
line (UserError) before anything runs.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

from animata.errors import UserError

STUDIES_DIR = Path(__file__).resolve().parent.parent / "studies"
MIN_SEEDS = 5  # what a study needs to say "k of n seeds" with any weight (tiny test studies may say less)
KINDS = ("bearings", "by_sight", "analyze")
CONTROLS = ("optical", "pressure", "others")
_NAME = re.compile(r"[a-z0-9][a-z0-9_-]{0,63}")


@dataclass(frozen=True)
class Bar:
    metric: str
    min: float | None = None
    max: float | None = None

    def holds(self, value) -> bool:
        if value is None or not isinstance(value, (int, float)) or math.isnan(value):
            return False
        return (self.min is None or value >= self.min) and (self.max is None or value <= self.max)

    def text(self) -> str:
        parts = ([f">= {self.min:g}"] if self.min is not None else []) + ([f"<= {self.max:g}"] if self.max is not None else [])
        return f"{self.metric} {' and '.join(parts)}"


@dataclass(frozen=True)
class Stage:
    name: str
    scenario: str
    preset: str = ""
    set: dict = field(default_factory=dict)
    generations: int = 0  # 0 = the recipe's
    init_from: str = ""


@dataclass(frozen=True)
class Test:
    name: str
    kind: str
    control: str
    bars: tuple
    params: dict


@dataclass(frozen=True)
class Study:
    name: str
    behaviour: str
    seeds: tuple
    stages: tuple
    tests: tuple
    check_every: int
    path: Path
    notes: str = ""
    arm_of: str = ""  # another study this one is an arm of (the same tests, one search lever changed)
    validation: tuple = ()  # [[validation]]: chooses the final genome among the checks (never a test case)

    @property
    def last_stage(self) -> Stage:
        return self.stages[-1]


def _need(cond: bool, where: str, msg: str) -> None:
    if not cond:
        raise UserError(f"{where}: {msg}")


def _str(d: dict, key: str, where: str, default: str | None = None) -> str:
    v = d.get(key, default)
    _need(isinstance(v, str), where, f"'{key}' must be a string, got {v!r}")
    return v


def _name(d: dict, where: str) -> str:
    """A study's, stage's or test's name: lower-case letters, digits, - or _ (it names folders)."""
    v = _str(d, "name", where)
    _need(_NAME.fullmatch(v) is not None, where, f"'name' must be lower-case letters, digits, - or _, got {v!r}")
    return v


def resolve_scenario(text: str, base: Path) -> str:
    """A stage's or test's scenario: a built-in name as it is, a .toml path made absolute (relative to
    the study file's folder)."""
    if text.endswith(".toml"):
        p = Path(text)
        return str(p if p.is_absolute() else (base / p).resolve())
    return text


def _bars(raw, where: str) -> tuple:
    _need(isinstance(raw, list) and raw, where, "'bars' must be a non-empty list of {metric, min/max} tables")
    out = []
    for i, b in enumerate(raw):
        w = f"{where} bar {i + 1}"
        _need(isinstance(b, dict), w, "must be a table")
        unknown = set(b) - {"metric", "min", "max"}
        _need(not unknown, w, f"unknown key(s) {', '.join(sorted(unknown))}")
        metric = _str(b, "metric", w)
        lo, hi = b.get("min"), b.get("max")
        for k, v in (("min", lo), ("max", hi)):
            _need(v is None or (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)),
                  w, f"'{k}' must be a finite number, got {v!r}")
        _need(lo is not None or hi is not None, w, "needs 'min' or 'max'")
        out.append(Bar(metric, None if lo is None else float(lo), None if hi is None else float(hi)))
    return tuple(out)


def parse(data: dict, path: Path) -> Study:
    where = str(path)
    known = {"name", "behaviour", "seeds", "stages", "tests", "validation", "check_every", "notes", "arm_of"}
    unknown = set(data) - known
    _need(not unknown, where, f"unknown key(s) {', '.join(sorted(unknown))} (known: {', '.join(sorted(known))})")
    name = _name(data, where)
    seeds = data.get("seeds")
    _need(isinstance(seeds, list) and seeds and all(isinstance(s, int) and not isinstance(s, bool) and 0 <= s < 2**63
                                                     for s in seeds),
          where, f"'seeds' must be a non-empty list of integers in [0, 2^63), got {seeds!r}")
    _need(len(set(seeds)) == len(seeds), where, f"'seeds' repeats a seed: {seeds!r}")
    every = data.get("check_every", 0)
    _need(isinstance(every, int) and not isinstance(every, bool) and 0 <= every <= 10**6, where,
          f"'check_every' must be an integer >= 0, got {every!r}")
    base = path.parent
    raw_stages = data.get("stages")
    _need(isinstance(raw_stages, list) and raw_stages, where, "needs at least one [[stages]] table")
    stages: list[Stage] = []
    for i, s in enumerate(raw_stages):
        w = f"{where} stage {i + 1}"
        _need(isinstance(s, dict), w, "must be a table")
        unknown = set(s) - {"name", "scenario", "preset", "set", "generations", "init_from"}
        _need(not unknown, w, f"unknown key(s) {', '.join(sorted(unknown))}")
        sname = _name(s, w)
        _need(all(st.name != sname for st in stages), w, f"stage name {sname!r} is used twice")
        sets = s.get("set", {})
        _need(isinstance(sets, dict) and all(isinstance(k, str) and k.count(".") == 1 for k in sets), w,
              "'set' must be a table of \"SECTION.KEY\" = value")
        gens = s.get("generations", 0)
        _need(isinstance(gens, int) and not isinstance(gens, bool) and 0 <= gens <= 10**6, w,
              f"'generations' must be an integer >= 0, got {gens!r}")
        init = _str(s, "init_from", w, "")
        if init.startswith("stage:"):
            _need(any(st.name == init[6:] for st in stages), w, f"init_from {init!r} names no earlier stage")
        else:
            _need(init == "" or init.startswith("zoo:"), w, f"init_from must be 'stage:NAME' or 'zoo:NAME', got {init!r}")
        sets = dict(sets)
        if isinstance(sets.get("run.creature"), str) and sets["run.creature"]:  # a path: relative to the study file
            c = Path(sets["run.creature"])
            sets["run.creature"] = str(c if c.is_absolute() else (base / c).resolve())
        preset = _str(s, "preset", w, "")
        from animata.config import PRESETS
        _need(preset == "" or preset in PRESETS, w, f"unknown preset {preset!r} (known: {', '.join(PRESETS)})")
        stages.append(Stage(sname, resolve_scenario(_str(s, "scenario", w), base), preset, sets, gens, init))
    arm_of = _str(data, "arm_of", where, "")
    if arm_of and "tests" not in data:
        # an arm without tests of its own is judged exactly as the study it is an arm of: its tests, its
        # validation (so that a comparison changes one search lever and nothing else)
        _need("validation" not in data, where, "an arm without [[tests]] takes its validation from "
              f"{arm_of!r} too: give both or neither")
        _need(arm_of != name, where, "'arm_of' names the study itself")
        parent = load(arm_of)
        tests, validation = parent.tests, parent.validation
    else:
        tests = _tests(data.get("tests"), where, base, "tests")
        validation = _tests(data.get("validation", []), where, base, "validation") if "validation" in data else ()
    if validation:
        _need(every > 0, where, "[[validation]] needs check_every > 0: the final genome is chosen among the checks")
        _disjoint(validation, tests, where)
    return Study(name, _str(data, "behaviour", where), tuple(seeds), tuple(stages), tuple(tests), every, path,
                 _str(data, "notes", where, ""), arm_of, tuple(validation))


def _tests(raw_tests, where: str, base: Path, label: str) -> tuple:
    """[[tests]] or [[validation]]: the same tables (kind, control, the kind's keys, bars)."""
    table = label if label == "validation" else "tests"
    _need(isinstance(raw_tests, list) and raw_tests, where, f"needs at least one [[{table}]] table")
    tests: list[Test] = []
    for i, t in enumerate(raw_tests):
        w = f"{where} {'validation' if label == 'validation' else 'test'} {i + 1}"
        _need(isinstance(t, dict), w, "must be a table")
        tname = _name(t, w)
        kind = _str(t, "kind", w)
        _need(kind in KINDS, w, f"'kind' must be one of {', '.join(KINDS)}, got {kind!r}")
        control = _str(t, "control", w)
        _need(control in CONTROLS, w, f"'control' must be one of {', '.join(CONTROLS)}, got {control!r}")
        params = {k: v for k, v in t.items() if k not in ("name", "kind", "control", "bars")}
        if "scenario" in params:
            params["scenario"] = resolve_scenario(_str(params, "scenario", w), base)
        from animata.study import measure
        measure.check_params(kind, params, w)
        bars = _bars(t.get("bars"), w)
        for b in bars:
            _need(b.metric in measure.METRICS[kind], w,
                  f"bar metric {b.metric!r} is not measured by kind {kind!r} (it measures: {', '.join(measure.METRICS[kind])})")
        tests.append(Test(tname, kind, control, bars, params))
    _need(len({t.name for t in tests}) == len(tests), where, f"two [[{table}]] tables share a name")
    return tuple(tests)


def _disjoint(validation, tests, where: str) -> None:
    """A validation case is never a test case: it chooses the genome, so a shared case would test on
    what chose it."""
    for v in validation:
        for t in tests:
            if v.kind == "bearings" and t.kind == "bearings":
                same = float(v.params.get("brightness", 1.0)) == float(t.params.get("brightness", 1.0))
                shared = {float(y) for y in v.params["yaws"]} & {float(y) for y in t.params["yaws"]}
                _need(not (same and shared), where, f"validation {v.name} shares bearing(s) "
                      f"{', '.join(f'{y:g}' for y in sorted(shared))} with test {t.name}: a validation case must not be a test case")
            elif "scenario" in v.params and "scenario" in t.params:
                _need(Path(v.params["scenario"]).resolve() != Path(t.params["scenario"]).resolve(), where,
                      f"validation {v.name} replays test {t.name}'s scenario: a validation case must not be a test case")


def load(name_or_path: str) -> Study:
    """A study by name (animata/studies/NAME.toml) or by path."""
    from animata.config import read_toml
    p = Path(name_or_path)
    if not name_or_path.endswith(".toml"):
        p = STUDIES_DIR / f"{name_or_path}.toml"
        if not p.is_file():
            raise UserError(f"unknown study '{name_or_path}' (known: {', '.join(names()) or 'none'})")
    elif not p.is_file():
        raise UserError(f"study file {p} not found")
    return parse(read_toml(p), p.resolve())


def names() -> list[str]:
    return sorted(p.stem for p in STUDIES_DIR.glob("*.toml"))
