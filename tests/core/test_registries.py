"""The optimizer and engine names live in one registry each (evolve/registry.py OPTIMIZERS,
evaluate/base.py ENGINES): the command line's choices are theirs, each registered optimizer is the
class of that name, and a name neither holds is refused in one line before a run writes anything."""
from __future__ import annotations

import pytest

from animata import config
from animata.errors import UserError
from animata.evaluate.base import ENGINES, engine_factory
from animata.evolve import registry


def _choices(parser, dest: str) -> list:
    evolve = next(a for a in parser._actions if a.dest == "command").choices["evolve"]
    return next(a for a in evolve._actions if a.dest == dest).choices


def test_the_command_lines_choices_are_the_registries():
    from animata.cli.main import parser
    p = parser()
    assert _choices(p, "optimizer") == list(registry.OPTIMIZERS) == ["ga", "cmaes"]
    assert _choices(p, "engine") == list(ENGINES) == ["local", "ray", "warp"]


@pytest.mark.parametrize("name", list(registry.OPTIMIZERS))
def test_each_registered_optimizer_is_the_class_of_its_name(name):
    cls = registry.optimizer_class(name)
    assert cls.name == name
    assert callable(cls.from_config) and callable(cls.from_state)


@pytest.mark.parametrize("make, name, what", [(registry.optimizer_class, "de", "run.optimizer"),
                                              (engine_factory, "gpu", "run.engine")])
def test_an_unknown_name_is_refused_in_one_line(make, name, what):
    with pytest.raises(UserError) as e:
        make(name)
    assert "\n" not in str(e.value) and f"{name!r}" in str(e.value) and what in str(e.value)


def test_the_run_loop_refuses_an_unknown_engine_before_writing(tmp_path):
    from animata.run import evolve
    cfg = config.build("quick", overrides={"run": {"engine": "gpu", "generations": 1}, "ga": {"population": 4},
                                           "episode": {"steps": 5}})
    out = tmp_path / "run"
    with pytest.raises(UserError, match="unknown engine 'gpu'"):
        evolve(cfg, out, progress=False, log=lambda s: None)
    assert not out.exists()
