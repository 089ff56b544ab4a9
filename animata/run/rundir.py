"""A run directory and every file name in it.

    config.toml        the fully resolved config (a resumed run keeps it)
    history.csv        one row per generation (HISTORY_COLUMNS)
    best.json          the best genome so far and what replays it
    generation0.json   the best of generation 0 (the baseline analysis compares with)
    creature.xml       the creature the run used, if given as a file
    scenario.toml      the scenario the run used (a file's copy, or the built-in's text at the run's start)
    scenario-extra-K.toml  the same for the K-th of run.extra_scenarios (K = 1, 2, ...), if any
    init.json          the genome the search started from, with its source (only with run.init_from)
    checkpoint.json/.npz   everything needed to resume bit for bit (animata.storage)
    run.lock           held by the process writing the run (animata.run.lock)
    summary.json       the closing summary (animata.cli.summary)
    best.mp4, viewer.html, best.glb, plots/   the rendered products (`animata render`)

All writes are atomic (animata.storage).
"""
from __future__ import annotations

import csv
import io
import json
import os
from pathlib import Path

import numpy as np

from animata import config as config_mod
from animata.config import Config
from animata.errors import UserError
from animata.run.lock import LOCK_NAME
from animata.storage import (CHECKPOINT_JSON, CHECKPOINT_NPZ, NEXT_NPZ, atomic_write, atomic_write_text,
                             nearest_existing, unwritable)
from animata.world import scenario as scenario_mod
from animata.world.builder import World
from animata.world.load import load_extra_worlds, load_world, scenario_bytes, scenario_for

CONFIG = "config.toml"
HISTORY = "history.csv"
BEST = "best.json"
GENERATION0 = "generation0.json"
SELECTED = "selected.json"  # a study's choice among its checks (animata/study/runner.py)
CREATURE = "creature.xml"
SCENARIO = "scenario.toml"
INIT = "init.json"
SUMMARY = "summary.json"
LOCK = LOCK_NAME
CHECKPOINT = CHECKPOINT_JSON
# the products `animata render DIR` writes by default (and `animata evolve` at its end)
PRODUCTS = {"video": "best.mp4", "html": "viewer.html", "gltf": "best.glb", "plots": "plots"}

HISTORY_COLUMNS = ["generation", "best", "mean", "std", "best_so_far", "unstable", "evaluations",
                   "seconds", "evals_per_s"]
# any of these in a directory means it holds a run (started or finished)
RUN_MARKERS = (CONFIG, HISTORY, CHECKPOINT, BEST)
# what a forced new run removes: the previous run's own files, nothing else
_RUN_FILES = RUN_MARKERS + (CHECKPOINT_NPZ, NEXT_NPZ, CREATURE, SCENARIO, GENERATION0, INIT, SELECTED)


def extra_scenario_name(k: int) -> str:
    """The file name of the copy of the k-th (from 1) of run.extra_scenarios."""
    return f"scenario-extra-{k}.toml"


def history_text(rows: list[dict]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=HISTORY_COLUMNS, lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    return buf.getvalue()


class RunDir:
    """The files of one run directory (the directory need not exist yet)."""

    def __init__(self, path: str | Path):
        self.path = Path(path)

    def __truediv__(self, name: str) -> Path:
        return self.path / name

    def __str__(self) -> str:
        return str(self.path)

    # -- what is there --------------------------------------------------------------------------
    @property
    def config_file(self) -> Path:
        return self.path / CONFIG

    @property
    def checkpoint_file(self) -> Path:
        return self.path / CHECKPOINT

    def is_run(self) -> bool:
        """A run that finished at least one generation: config.toml and best.json."""
        return (self.path / CONFIG).is_file() and (self.path / BEST).is_file()

    def holds_a_run(self) -> bool:
        """Any trace of a run, finished or not."""
        return any((self.path / m).exists() for m in RUN_MARKERS)

    def history_rows(self) -> list[dict]:
        """history.csv's rows as text ({column: str}); none when it is missing or unreadable."""
        try:
            with (self.path / HISTORY).open() as fh:
                return list(csv.DictReader(fh))
        except OSError:
            return []

    def stored_config(self) -> Config:
        return config_mod.from_dict(config_mod.read_toml(self.config_file), str(self.config_file))

    def load(self) -> tuple[Config, dict]:
        """(cfg, best) of a finished run, or UserError if it is not one."""
        if not self.path.is_dir() or not self.is_run():
            raise UserError(f"{self.path} is not an animata run directory (no {CONFIG} and {BEST})")
        cfg = self.stored_config()
        try:
            best = json.loads((self.path / BEST).read_text())
            np.asarray(best["genome"], dtype=np.float64)
        except (ValueError, KeyError, TypeError):
            raise UserError(f"{self.path / BEST} is malformed") from None
        return cfg, best

    def genome_record(self, which: str) -> dict:
        """best.json (which="best"), generation0.json (which="generation0") or selected.json (which="selected":
        the genome a study chose on its validation cases), as data."""
        names = {"best": BEST, "generation0": GENERATION0, "selected": SELECTED}
        f = self.path / names.get(which, f"{which}.json")
        if which not in names or not f.is_file():
            raise UserError(f"{self.path}: no genome '{which}' (choose best, generation0 or selected; {f.name} missing)")
        return json.loads(f.read_text())

    def scenario(self, cfg: Config) -> scenario_mod.Scenario:
        """The run's scenario (its saved copy wins over the file or built-in of that name)."""
        return scenario_for(cfg, self.path / SCENARIO)

    def extra_copies(self, cfg: Config) -> list[Path]:
        """Where the copies of run.extra_scenarios are (or go), in order."""
        return [self.path / extra_scenario_name(k + 1) for k in range(len(cfg.run.extra_scenarios))]

    def extra_worlds(self, cfg: Config) -> list[World]:
        """The worlds of run.extra_scenarios, from the run's saved copies."""
        return load_extra_worlds(cfg, self.path / CREATURE, self.extra_copies(cfg))

    def world(self, cfg: Config, own_scenario: bool = True) -> World:
        """The run's world, from its saved copies of the creature and scenario if any. own_scenario=False:
        cfg.run.scenario names another world (a replay elsewhere): that one, not the run's copy."""
        return load_world(cfg, self.path / CREATURE, self.path / SCENARIO if own_scenario else None)

    def copies_sha(self) -> dict[str, str]:
        """sha256 of each saved copy of the run's world (scenario, creature, extra scenarios) there is:
        a checkpoint carries them, so that a resume refuses a copy edited since."""
        import hashlib
        out = {}
        names = [SCENARIO, CREATURE] + [extra_scenario_name(k) for k in range(1, config_mod.MAX_EXTRA_SCENARIOS + 1)]
        for name in names:
            f = self.path / name
            if f.is_file():
                out[name] = hashlib.sha256(f.read_bytes()).hexdigest()
        return out

    # -- a new run --------------------------------------------------------------------------------
    def check(self, resume: bool, force: bool) -> None:
        """Refuse an unusable output directory before anything is written (UserError, one line)."""
        out = self.path
        if resume and force:
            raise UserError("--resume and --force contradict each other; choose one")
        if out.is_symlink() and not out.exists():
            raise UserError(f"output directory {out} is a dangling symbolic link (to {os.readlink(out)}); "
                            "remove it, or create the folder it points to")
        if out.exists() and not out.is_dir():
            raise UserError(f"output path {out} exists and is not a directory")
        if resume:
            if not self.checkpoint_file.is_file():
                raise UserError(f"{out}: nothing to resume (no {CHECKPOINT}); run without --resume")
            target = out
        elif out.is_dir():
            if self.holds_a_run() and not force:
                if not self.checkpoint_file.exists():
                    raise UserError(f"{out} already holds a run that never finished a generation (no checkpoint); "
                                    "use --force to overwrite it")
                raise UserError(f"{out} already holds a run; use --resume to continue it or --force to overwrite it")
            target = out
        else:
            target = nearest_existing(out)
            if not target.is_dir():
                raise UserError(f"output directory {out} cannot be created: {target} is not a directory")
        if (why := unwritable(target)) is not None:
            where = "" if target == out else f"cannot create files in {target}: "
            raise UserError(f"output directory {out} is not writable ({where}{why})")

    def create(self) -> None:
        """Create the directory (UserError, one line, if it cannot be)."""
        try:
            self.path.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise UserError(f"output directory {self.path} cannot be created ({e.strerror})") from None

    def start(self, cfg: Config, world: World, force: bool, seed: dict | None = None) -> None:
        """A new run: with force, remove the previous run's files (only those); then save the
        config, the copy of a creature given as a file, the copy of the scenario (file or built-in)
        and the genome the search starts from, if any (seed: animata.evolve.seeding.read_seed)."""
        self.create()
        if force:
            for m in _RUN_FILES + tuple(extra_scenario_name(k) for k in range(1, config_mod.MAX_EXTRA_SCENARIOS + 1)):
                (self.path / m).unlink(missing_ok=True)
        if cfg.run.creature:
            atomic_write_text(self.path / CREATURE, world.creature.xml)
        atomic_write(self.path / SCENARIO, scenario_bytes(cfg.run.scenario))  # built-in or file
        for name, copy in zip(cfg.run.extra_scenarios, self.extra_copies(cfg)):
            atomic_write(copy, scenario_bytes(name))
        if seed is not None:
            atomic_write_text(self.path / INIT, json.dumps(seed))
        atomic_write_text(self.config_file, cfg.to_toml())

    # -- after each generation ------------------------------------------------------------------
    def write_generation(self, history: list[dict], best_text: str, generation: int) -> None:
        atomic_write_text(self.path / HISTORY, history_text(history))
        atomic_write_text(self.path / BEST, best_text)
        if generation == 0:  # the baseline that analysis compares the evolved best with
            atomic_write_text(self.path / GENERATION0, best_text)
