"""Options retired as measured dead ends (docs/retired.md): a stored config that holds one at the
value every run without it had still loads and replays; any other value is refused in one line
that names the option, before anything is written."""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from animata import config
from animata.errors import UserError

DATA = Path(__file__).resolve().parents[1] / "data" / "pre_split_runs"

# (section, key, a value some old run might hold other than the neutral one)
RETIRED = [("ann", "light_skip", True), ("ann", "pressure_gain", 8.0), ("cpg", "phase_modulation", 1.0),
           ("ann", "temperature", 1.0), ("ga", "mutation", "chromosome")]


def _stored() -> dict:
    return config.read_toml(DATA / "ga" / "config.toml")


def test_the_retired_table_is_what_docs_retired_md_lists():
    page = (Path(__file__).resolve().parents[2] / "docs" / "retired.md").read_text()
    names = [f"{s}.{k}" for s, k in config.RETIRED_KEYS] + [f"{s}.{k}" for s, k in config.RETIRED_VALUES]
    assert sorted(names) == sorted({f"{s}.{k}" for s, k, _ in RETIRED})
    for name in names:
        assert f"`{name}" in page, name


@pytest.mark.parametrize("section, key", list(config.RETIRED_KEYS))
def test_a_stored_config_with_a_retired_key_at_its_neutral_value_loads_as_without_it(section, key):
    values = _stored()
    values[section][key] = config.RETIRED_KEYS[(section, key)]
    without = _stored()
    without[section].pop(key, None)
    got, want = config.from_dict(values, "old run"), config.from_dict(without, "old run")
    assert got == want and not hasattr(getattr(got, section), key)
    assert got.to_dict() == want.to_dict()


def test_the_old_fixture_holds_the_retired_keys_and_loads():
    values = _stored()
    assert values["ann"]["temperature"] == 4.0 and values["ann"]["light_skip"] is False
    cfg = config.from_dict(values, "old run")
    assert cfg.run.optimizer == "ga" and cfg.ga.population == 4


@pytest.mark.parametrize("section, key, value", RETIRED)
def test_a_non_neutral_value_is_refused_in_one_line_naming_the_option(section, key, value):
    values = _stored()
    values[section][key] = value
    with pytest.raises(UserError) as e:
        config.from_dict(values, "runs/x/config.toml")
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith("runs/x/config.toml: ")
    assert f"{section}.{key} = " in msg and "retired" in msg and "animata 0.1.0" in msg
    with pytest.raises(UserError, match=f"{section}.{key} = .* retired"):  # and on the command line
        config.build("quick", overrides={section: {key: value}})


def test_a_run_that_used_a_retired_option_is_refused_by_the_command_and_left_as_it_was(tmp_path):
    run = tmp_path / "old"
    shutil.copytree(DATA / "ga", run)
    cfg = run / "config.toml"
    cfg.write_text(cfg.read_text().replace("light_skip = false", "light_skip = true"))
    before = {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in run.iterdir()}
    r = subprocess.run([sys.executable, "-m", "animata", "analyze", str(run), "--json"], capture_output=True,
                       text=True, timeout=120, env=dict(os.environ, PYTHONUNBUFFERED="1"))
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "ann.light_skip = true was retired" in lines[0], r.stderr
    assert "Traceback" not in r.stderr and r.stdout == ""
    assert {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in run.iterdir()} == before


def test_the_fingerprint_of_an_old_checkpoint_is_unchanged():
    """ann.temperature was in every checkpoint's config fingerprint: a run made before its retirement
    still passes the resume check (its bit-for-bit resume: tests/run/test_old_checkpoints.py)."""
    from animata.run.resume import config_sha
    meta = json.loads((DATA / "ga" / "checkpoint.json").read_text())
    stored = config.from_dict(_stored(), "old run")
    assert meta["meta"]["config_sha"] == config_sha(stored)
