"""docs/config.md, made from the config keys' declarations (animata/config.py):

    python -m animata.config_docs > docs/config.md

tests/core/test_config_docs.py fails when the page in docs/ is not what this prints.
"""
from __future__ import annotations

import dataclasses

from animata import config

_INTRO = """\
# Config keys

<!-- Made by `python -m animata.config_docs > docs/config.md` from the declarations in
animata/config.py; do not edit by hand (tests/core/test_config_docs.py checks it is up to date). -->

A run's config has the sections below; every run directory holds its resolved config as
`config.toml`, and `animata evolve --config FILE` reads the same format. Each key is declared once
in `animata/config.py` (its default, the paper's value, its value for old run folders, its range or
choices and its meaning); the validation, the legacy values and this page are made from that
declaration.

Columns: **default** is what a run gets when nothing sets the key. **paper** is the paper's value,
where Tables 3-5 give one, or, for a key that extends the paper, the value at which the code is
the paper as written (docs/paper.md); empty where the paper is silent. **old runs** is the value a
run folder written before the key existed is read with (`LEGACY`): such a run's config.toml lacks
the key, and it replays and resumes with this value. **range / choices** is what validation accepts.

## Where a run's values come from

Lowest first; each one overrides the ones before it:

1. the defaults on this page;
2. the scenario's recipe: its `[config.SECTION]` tables and its `[fitness]` table (docs/scenarios.md).
   Every built-in scenario's recipe holds its measured budget, so `animata evolve SCENARIO` with no
   flags runs it in an hour or less on 2 cores (ground, water, obstacle: 48 x 30 generations x
   600 steps; obstacle-course: 40 x 15 x 3000 on the fast physics; swarm: 48 x 30 x 1200 on the
   fast physics, propulsion toward the destination; shore: 40 x 25 x 1200), and `animata evolve`
   prints its estimate of the wall time before the first generation;
3. the `--preset` given on the command line (`paper`: Tables 4-5's budget, 200 x 100 x 3000;
   `quick`: 48 x 30 x 600; `literal` and `paper-literal`: those budgets with the literal
   controller); none given = the recipe;
4. the `--config FILE`;
5. the command line: `--set SECTION.KEY=VALUE` and the options such as `--steps`.

A preset is a controller and a budget: it holds no `[fitness]` key, so a scenario's fitness terms
stay whatever the preset, while `--preset literal` gives the literal controller in every world
(in `obstacle-course` too, whose recipe asks for `ann.light_gain = 8`). A scenario's second set of
phase synapses (`cpg.medium_synapses`) is dropped where the preset has no phase synapses.

## The [fitness] section and its old key names

The fitness is a list of terms (animata/fitness/terms.py): eq. (11) propulsion, eq. (12) facing,
then the arrival and crowding factors where their weights are above 0, then the reduction over
creatures and patterns (eq. 13). The `[fitness]` keys below choose and weigh them; with their
defaults the fitness is eq. (11)-(13) exactly. A scenario may give them in its own `[fitness]`
table. Presets never set them.

These keys lived in `[episode]` before; the old names are still read, in run folders
(`config.toml`, checkpoints), scenario files, `--config` files and `--set`, and map to the new ones
(`RENAMED` in animata/config.py). A run's checkpoint fingerprint is taken in the old layout, so
runs written before the move resume and replay with the same result.

| old key | new key |
|---|---|
"""


def _value(v) -> str:
    """A value as TOML writes it."""
    if v is config.NOT_GIVEN:
        return ""
    if isinstance(v, bool):
        return f"`{str(v).lower()}`"
    if isinstance(v, str):
        return f'`"{v}"`'
    return f"`{v!r}`"


def _valid(f: dataclasses.Field) -> str:
    m = f.metadata
    if m.get("choices"):
        return config.alternatives(m["choices"])
    if m.get("range"):
        return "; ".join(config.condition(spec)[1] for spec in m["range"])
    return ""


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def markdown() -> str:
    out = [_INTRO]
    for (old_sec, old), (sec, new) in config.RENAMED.items():
        out.append(f"| `{old_sec}.{old}` | `{sec}.{new}` |\n")
    cfg = config.Config()
    for sec in dataclasses.fields(cfg):
        section = getattr(cfg, sec.name)
        out.append(f"\n## [{sec.name}]\n\n")
        out.append("| key | default | paper | old runs | range / choices | meaning |\n|---|---|---|---|---|---|\n")
        for f in dataclasses.fields(section):
            m = f.metadata
            name = f"`{f.name}`" + (f" ({m['symbol']})" if m.get("symbol") else "")
            out.append(f"| {name} | {_value(getattr(section, f.name))} | {_value(m['paper'])} | {_value(m['legacy'])} "
                       f"| {_cell(_valid(f))} | {_cell(m['meaning'])} |\n")
    out.append("\nKeys that depend on other keys (`_cross_checks` in animata/config.py): `ga.elite` must be "
               "below `ga.population` (with the GA), and CMA-ES needs `ga.population` >= 3; `cpg.inhibitors` must "
               "be even; `cpg.b_min` <= `cpg.b_max`; `cpg.medium_synapses` needs "
               "`cpg.phase_synapses`; `sensors.medium_sensing = \"body\"` needs `cpg.medium_synapses`; "
               "`run.extra_scenarios` runs on `--engine local` and `warp`, with one `run.extra_weights` entry each or "
               "none; every number must be finite, and every integer below 2^63.\n")
    out.append("\n## Retired\n\nMeasured as dead ends and removed after animata 0.1.0; docs/retired.md gives the "
               "measurement behind each. A stored run or file that holds the value named still loads (the "
               "code computes exactly that); any other value is refused in one line.\n\n")
    for (sec, k), neutral in config.RETIRED_KEYS.items():
        out.append(f"- `{sec}.{k}` (the key; runs without it had {_value(neutral)})\n")
    for (sec, k), values in config.RETIRED_VALUES.items():
        out.append(f"- `{sec}.{k}` = {', '.join(_value(v) for v in values)} (the value; the key stays)\n")
    return "".join(out)


if __name__ == "__main__":
    print(markdown(), end="")
