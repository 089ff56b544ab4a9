"""One declaration per config key (animata/config.py): docs/config.md is made from the declarations
and up to date, every declared range and choice is enforced, LEGACY comes from them, and the
keys that moved to [fitness] still load under their old names."""
from __future__ import annotations

import math
from pathlib import Path

import pytest

from animata import config, config_docs
from animata.errors import UserError

DOCS = Path(__file__).resolve().parents[2] / "docs" / "config.md"


def test_docs_config_md_is_made_from_the_declarations_and_up_to_date():
    assert DOCS.read_text() == config_docs.markdown(), \
        "docs/config.md is out of date: run python -m animata.config_docs > docs/config.md"


def test_every_key_is_declared_with_a_meaning_and_its_docs_row():
    text = DOCS.read_text()
    for sec, f in config.declarations():
        assert f.metadata.get("meaning"), f"{sec}.{f.name} has no meaning"
        assert f"## [{sec}]" in text and f"| `{f.name}`" in text


def _outside(spec: str) -> float:
    """A value just outside one declared range: beside one of its edges."""
    test, _ = config.condition(spec)
    m = config._CONDITION.fullmatch(spec)
    for edge in [config._number(m[g]) for g in ("lo", "hi", "x") if m[g]] or [0.0]:
        for v in (edge - 1, edge, edge + 1, edge * 10):  # edge * 10: past a huge edge, where edge + 1 == edge
            if not test(v):
                return v
    raise AssertionError(f"no value outside {spec!r}")


@pytest.mark.parametrize("sec,name", [(s, f.name) for s, f in config.declarations()
                                      if f.metadata["range"] or f.metadata["choices"]])
def test_every_declared_range_and_choice_is_enforced_in_one_line_naming_the_key(sec, name):
    field = next(x for s, x in config.declarations() if (s, x.name) == (sec, name))
    cur = getattr(getattr(config.Config(), sec), name)
    bad = [int(v) if isinstance(cur, int) else float(v) for v in map(_outside, field.metadata["range"])]
    if field.metadata["choices"]:
        bad.append("no-such-choice")
    for v in bad:
        with pytest.raises(UserError, match=rf"bad config value: {sec}\.{name}( \(\w+\))? must be "):
            config.build(overrides={sec: {name: v}})
    config.validate(config.Config())  # the defaults pass their own declarations


def test_legacy_is_each_declared_legacy_value_and_the_old_runs_keys_stay():
    for (sec, name), old in config.LEGACY.items():
        field = next(x for s, x in config.declarations() if (s, x.name) == (sec, name))
        assert field.metadata["legacy"] == old
    # what a run folder written before each key existed ran with
    assert config.LEGACY[("ann", "light_gain")] == 1.0 and config.LEGACY[("cpg", "phase_synapses")] is False
    assert config.LEGACY[("fitness", "creatures")] == "sum" and config.LEGACY[("fitness", "propulsion_window")] == 0.0
    # 25 before three keys with a legacy value were retired (docs/retired.md), then fitness.facing,
    # then the steering synapses' three keys
    assert len(config.LEGACY) == 26 and config.LEGACY[("fitness", "facing")] == "sensed"
    assert (config.LEGACY[("cpg", "steering")], config.LEGACY[("ann", "light_input")],
            config.LEGACY[("cpg", "steering_memory")]) == (0.0, True, 0.0)


def test_an_old_style_config_with_the_fitness_keys_under_episode_loads_into_fitness():
    """A config.toml written before [fitness] existed: its keys under [episode], old names."""
    old = config.Config().to_dict()
    fit = old.pop("fitness")
    # the keys [episode] held then (fitness.facing came after the section, so never lived there)
    old["episode"].update({k: fit[k] for k in fit if ("episode", k) in config.RENAMED})
    old["episode"].update({"swarm_fitness": "weakest", "propulsion_window": 5.0, "arrival_weight": 3.0})
    cfg = config.from_dict(old, "old config.toml")
    assert (cfg.fitness.creatures, cfg.fitness.propulsion_window, cfg.fitness.arrival_weight) == ("weakest", 5.0, 3.0)
    # a run older still: neither the keys nor the section; they take their legacy values
    older = config.Config().to_dict()
    del older["fitness"]
    assert config.from_dict(older, "older config.toml").fitness == config.FitnessSection()
    # the same key under both names with two values: one line naming both
    both = config.Config().to_dict()
    both["episode"]["swarm_fitness"] = "weakest"
    with pytest.raises(UserError, match=r"'episode.swarm_fitness' is the old name of 'fitness.creatures'"):
        config.from_dict(both, "config.toml")
    # --set and --config files with the old names still work
    assert config.build(overrides={"episode": {"crowding_weight": 0.5}}).fitness.crowding_weight == 0.5


def test_a_checkpoints_fingerprint_is_taken_in_the_layout_it_was_written_in():
    """The fingerprint puts the moved keys back in [episode] under their old names: the one the
    config had before the move (so old checkpoints resume), and a changed fitness key changes it."""
    from animata.run.resume import config_sha
    a = config.build("quick", overrides={"fitness": {"propulsion_window": 5.0, "creatures": "weakest"}})
    b = config.build("quick", overrides={"episode": {"propulsion_window": 5.0, "swarm_fitness": "weakest"}})
    assert a == b and config_sha(a) == config_sha(b)
    assert config_sha(a) != config_sha(config.build("quick"))
    assert config_sha(config.build("quick")) == config_sha(config.build("quick", overrides={"fitness": {}}))


def test_the_range_strings_read_as_written():
    test, phrase = config.condition("[0, 2^63)")
    assert phrase == "in [0, 2^63)" and test(0) and test(2**63 - 1) and not test(2**63) and not test(-1)
    test, phrase = config.condition("(0, 10] body lengths")
    assert phrase == "in (0, 10] body lengths" and not test(0.0) and test(10.0) and not test(10.5)
    test, phrase = config.condition("positive")
    assert not test(0) and test(1e-300) and not test(-math.inf)
    with pytest.raises(ValueError):
        config.condition("between 1 and 2")
