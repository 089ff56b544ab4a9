"""Bad input is refused with ONE line naming the problem, exit code 2, no traceback, and nothing
written: every case runs a real `animata` process against a copy of an existing run directory
(with --force where that would otherwise be allowed to overwrite it) and checks that the copy is
byte-identical afterwards.

`python tests/cli/test_bad_input.py` prints the table of cases and their messages (docs/robustness.md).
"""
from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
ANIMATA = [sys.executable, "-m", "animata"]
SNAKE = ROOT / "examples" / "creatures" / "snake.xml"
SMALL = ["--population", "4", "--steps", "20", "--generations", "2", "--seed", "3", "--workers", "1",
         "--no-render", "--no-progress"]


def animata(*args, cwd=None, timeout=120) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.run([*ANIMATA, *map(str, args)], capture_output=True, text=True, cwd=cwd,
                          timeout=timeout, env=env)


def snapshot(d: Path) -> dict[str, str]:
    """name -> sha256 of every file under d (names included: a new or removed file shows)."""
    return {str(p.relative_to(d)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(d.rglob("*")) if p.is_file()}


@pytest.fixture(scope="session")
def base_run(tmp_path_factory) -> Path:
    """One small finished run, made once; tests work on copies."""
    d = tmp_path_factory.mktemp("base") / "run"
    r = animata("evolve", "ground", *SMALL, "--out", d)
    assert r.returncode == 0, r.stderr
    return d


# -- the inputs ----------------------------------------------------------------------------
def _files(t: Path) -> dict[str, Path]:
    """Bad files of every kind, written into t."""
    f = {}

    def w(name: str, text: str) -> None:
        f[name] = t / name
        f[name].write_text(text)
    w("unknown_key.toml", "[ga]\npopsize = 10\n")
    w("unknown_section.toml", "[genetics]\npopulation = 10\n")
    w("wrong_type.toml", '[ga]\npopulation = "many"\n')
    w("pm_high.toml", "[ga]\nmutation_rate = 1.5\n")
    w("pc_low.toml", "[ga]\ncrossover_rate = -0.1\n")
    w("malformed.toml", "[ga\npopulation = 10\n")
    w("nan.toml", "[episode]\ncontrol_hz = nan\n")
    f["binary.toml"] = t / "binary.toml"
    f["binary.toml"].write_bytes(bytes(range(128, 256)) * 3)
    w("bad_integrator.toml", '[episode]\nintegrator = "leapfrog"\n')
    w("bright_scenario.toml", 'name = "bright"\n[[patterns]]\nlights = [{ pos = [1.0, 0.0, 0.1], brightness = 2.0 }]\n')
    w("malformed_scenario.toml", 'name = "broken"\n[[patterns]\nlights = []\n')
    w("nopattern_scenario.toml", 'name = "empty"\n')
    w("scenario_key.toml", 'name = "k"\n[world]\ngravityy = 9.8\n[[patterns]]\n')
    w("scenario_config.toml", 'name = "c"\n[config.ann]\nlight_gian = 8.0\n[[patterns]]\n')
    snake = SNAKE.read_text()
    w("malformed.xml", snake[: len(snake) // 2])
    w("not_mjcf.xml", "<html><body>hello</body></html>\n")
    w("no_actuators.xml", re.sub(r"<actuator>.*?</actuator>", "", snake, flags=re.S))
    w("no_sensors.xml", re.sub(r'\s*<site name="sensor[^>]*/>', "", snake))
    w("two_roots.xml", snake.replace("<worldbody>", '<worldbody>\n    <body name="extra"><geom size="0.1"/></body>'))
    w("bad_ctrlrange.xml", snake.replace('<motor ctrlrange="-1 1"/>', '<motor ctrlrange="-5 5"/>'))
    w("not_compilable.xml", snake.replace('joint="j1_z"', 'joint="no_such_joint"'))
    w("below_floor_creature.xml", snake.replace('<body name="seg0" childclass="snake" pos="0 0 0.031">',
                                                '<body name="seg0" childclass="snake" pos="0 0 -0.5">'))
    w("slide_motor.xml", snake.replace('<joint name="j1_z"', '<joint name="j1_z" type="slide"', 1))
    w("position_actuator.xml", snake.replace("</actuator>",
                                             '  <position name="extra" joint="j1_z" ctrlrange="-1 1" kp="1"/>\n  </actuator>'))
    w("negative_gravity.toml", 'name = "g"\n[world]\ngravity = -9.81\n[[patterns]]\n'
                               'lights = [{ pos = [1.0, 0.0, 0.1] }]\n')
    w("below_floor_start.toml", 'name = "low"\n[[patterns]]\nstart_z = -0.5\nlights = [{ pos = [1.0, 0.0, 0.1] }]\n')
    w("no_lights.toml", 'name = "dark"\n[[patterns]]\nname = "A"\n')
    w("light_counts.toml", 'name = "n"\n[[patterns]]\nlights = [{ pos = [1.0, 0.0, 0.1] }]\n[[patterns]]\n'
                           'lights = [{ pos = [1.0, 0.0, 0.1] }, { pos = [2.0, 0.0, 0.1] }]\n')
    w("water_below_floor.toml", 'name = "w"\n[world]\nwater_surface = -1.0\n[[patterns]]\n'
                                'lights = [{ pos = [1.0, 0.0, 0.1] }]\n')
    w("regular_file", "not a directory\n")
    (t / "half-run").mkdir()
    (t / "half-run" / "config.toml").write_text("")  # killed before its first checkpoint
    return f


def cases(t: Path, run: Path) -> list[tuple[str, list, str]]:
    """(what, argv, a fragment the message must contain); `run` is an existing run directory."""
    f = _files(t)
    ev = ["evolve", "ground", *SMALL]
    force = ["--out", run, "--force"]  # would overwrite `run` if the input were accepted
    return [
        ("unknown scenario", ["evolve", "atlantis", *SMALL, *force], "unknown scenario 'atlantis'"),
        ("scenario file not found", ["evolve", t / "nowhere.toml", *SMALL, *force], "scenario file not found"),
        ("unknown preset", [*ev, "--preset", "fast", *force], "unknown preset 'fast'"),
        ("unknown config key", [*ev, "--config", f["unknown_key.toml"], *force], "unknown config key 'ga.popsize'"),
        ("unknown config section", [*ev, "--config", f["unknown_section.toml"], *force],
         "unknown config section 'genetics'"),
        ("config value of the wrong type", [*ev, "--config", f["wrong_type.toml"], *force],
         "'ga.population' must be int"),
        ("config file not found", [*ev, "--config", t / "nowhere.toml", *force], "cannot read"),
        ("malformed config TOML", [*ev, "--config", f["malformed.toml"], *force], "malformed TOML"),
        ("config file not UTF-8", [*ev, "--config", f["binary.toml"], *force], "not UTF-8 text"),
        ("non-finite config value", [*ev, "--config", f["nan.toml"], *force],
         "episode.control_hz must be a finite number, got nan"),
        ("negative seed", [*ev, "--seed", "-1", *force], "run.seed must be in [0, 2^63), got -1"),
        ("population < 2", [*ev, "--population", "1", *force], "ga.population must be >= 2, got 1"),
        ("P_M > 1", [*ev, "--config", f["pm_high.toml"], *force], "mutation_rate (P_M) must be in [0, 1], got 1.5"),
        ("P_C < 0", [*ev, "--config", f["pc_low.toml"], *force], "crossover_rate (P_C) must be in [0, 1], got -0.1"),
        ("zero steps", [*ev, "--steps", "0", *force], "episode.steps must be positive, got 0"),
        ("negative steps", [*ev, "--steps", "-5", *force], "episode.steps must be positive, got -5"),
        ("zero generations", [*ev, "--generations", "0", *force], "run.generations must be >= 1, got 0"),
        ("--set without SECTION.KEY=VALUE", [*ev, "--set", "posture=1", *force], "expected SECTION.KEY=VALUE"),
        ("--set of an unknown key", [*ev, "--set", "cpg.postur=1.0", *force], "unknown config key 'cpg.postur'"),
        ("--set with a value of the wrong type", [*ev, "--set", "cpg.posture=strong", *force],
         "'cpg.posture' must be float"),
        ("light gain out of range", [*ev, "--set", "ann.light_gain=0", *force], "ann.light_gain must be in (0, 100]"),
        ("posture offset out of range", [*ev, "--set", "cpg.posture=-1", *force], "cpg.posture must be in [0, 5]"),
        ("unknown integrator", [*ev, "--config", f["bad_integrator.toml"], *force], "episode.integrator must be"),
        ("retired option", [*ev, "--set", "ann.light_skip=true", *force], "ann.light_skip = true was retired"),
        ("non-integer option", [*ev, "--population", "many", *force], "invalid int value: 'many'"),
        ("brightness outside [-1, 1] in a scenario", ["evolve", f["bright_scenario.toml"], *SMALL, *force],
         "must be in [-1, 1], got 2.0"),
        ("malformed scenario TOML", ["evolve", f["malformed_scenario.toml"], *SMALL, *force], "malformed TOML"),
        ("scenario without patterns", ["evolve", f["nopattern_scenario.toml"], *SMALL, *force],
         "needs at least one [[patterns]]"),
        ("unknown scenario key", ["evolve", f["scenario_key.toml"], *SMALL, *force],
         "unknown scenario key 'world.gravityy'"),
        ("unknown config key in a scenario's [config]", ["evolve", f["scenario_config.toml"], *SMALL, *force],
         "unknown config key 'ann.light_gian'"),
        ("creature file missing", [*ev, "--creature", t / "nowhere.xml", *force], "file not found"),
        ("malformed creature XML", [*ev, "--creature", f["malformed.xml"], *force], "malformed XML"),
        ("creature not MJCF", [*ev, "--creature", f["not_mjcf.xml"], *force], "not an MJCF file"),
        ("creature MuJoCo cannot compile", [*ev, "--creature", f["not_compilable.xml"], *force],
         "MuJoCo cannot compile it"),
        ("creature without actuators", [*ev, "--creature", f["no_actuators.xml"], *force], "no <motor> actuator"),
        ("creature without sensors", [*ev, "--creature", f["no_sensors.xml"], *force],
         "no <site> whose name starts with 'sensor'"),
        ("creature with two root bodies", [*ev, "--creature", f["two_roots.xml"], *force],
         "exactly one top-level body"),
        ("creature motor ctrlrange not [-1, 1]", [*ev, "--creature", f["bad_ctrlrange.xml"], *force],
         "it must be [-1, 1]"),
        ("output path under a regular file", [*ev, "--out", f["regular_file"] / "run"], "is not a directory"),
        ("output path is a regular file", [*ev, "--out", f["regular_file"]], "exists and is not a directory"),
        ("output directory not writable (/proc)", [*ev, "--out", "/proc/animata-run"], "is not writable"),
        ("output directory already holds a run", [*ev, "--out", run], "already holds a run"),
        ("output directory holds a run that never finished a generation", [*ev, "--out", t / "half-run"],
         "never finished a generation"),
        ("--resume and --force together", [*ev, "--out", run, "--resume", "--force"], "contradict each other"),
        ("--resume with no checkpoint", [*ev, "--out", t / "empty-dir", "--resume"], "nothing to resume"),
        ("--resume with a contradicting option", ["evolve", "ground", "--population", "6", "--out", run,
                                                  "--resume", "--no-render", "--no-progress"],
         "ga.population = 6 differs from the run's 4"),
        ("population too large for memory", [*ev, "--population", str(10**7), *force], "GiB is available"),
        ("steps beyond any episode (2^70)", [*ev, "--steps", str(2**70), *force], "episode.steps must be <= 1000000000"),
        ("integer beyond TOML's 64 bits", [*ev, "--set", f"ga.tournament={2**70}", *force], "must be below 2^63"),
        ("more physics threads than memory allows", [*ev, "--workers", "1000000", *force], "reduce run.workers"),
        ("CMA-ES with population 2", [*ev, "--optimizer", "cmaes", "--population", "2", *force],
         "ga.population must be >= 3 for run.optimizer = 'cmaes'"),
        ("gravity of the wrong sign", ["evolve", f["negative_gravity.toml"], *SMALL, *force],
         "'world.gravity' is the downward acceleration"),
        ("start below the floor", ["evolve", f["below_floor_start.toml"], *SMALL, *force], "below the floor"),
        ("creature below the floor", [*ev, "--creature", f["below_floor_creature.xml"], *force], "below the floor"),
        ("pattern without lights", ["evolve", f["no_lights.toml"], *SMALL, *force], "'patterns[0]' has no lights"),
        ("patterns with different light counts", ["evolve", f["light_counts.toml"], *SMALL, *force],
         "every pattern needs the same number of lights"),
        ("water surface below the floor", ["evolve", f["water_below_floor.toml"], *SMALL, *force],
         "is not above the floor"),
        ("empty --out", [*ev, "--out", ""], "--out is empty"),
        ("motor on a slide joint", [*ev, "--creature", f["slide_motor.xml"], *force],
         "motor 'm1_z' is on the slide joint 'j1_z'"),
        ("position actuator (not driven)", [*ev, "--creature", f["position_actuator.xml"], *force],
         "actuator 'extra' is not a <motor>"),
        ("analyze --skip nan", ["analyze", run, "--skip", "nan"], "--skip must be a finite number"),
        ("analyze --skip longer than the episode", ["analyze", run, "--skip", "100"], "leaves nothing to analyse"),
        ("analyze --save to a folder that cannot be written", ["analyze", run, "--save", "/proc/replay.npz"],
         "is not writable"),
        ("analyze --save to a missing folder", ["analyze", run, "--save", t / "nowhere" / "replay.npz"],
         "does not exist"),
        ("analyze --steps beyond memory", ["analyze", run, "--steps", "1000000000"], "GiB is available"),
        ("render into a folder that cannot be written", ["render", run, "--video", "/proc/best.mp4", "--force"],
         "is not writable"),
        ("render a directory that is not a run", ["render", t], "is not an animata run directory"),
        ("render --resolution 10x", ["render", run, "--resolution", "10x", "--force"], "--resolution must be WIDTHxHEIGHT"),
        ("render --resolution odd", ["render", run, "--resolution", "641x480", "--force"], "must be even"),
        ("render --resolution huge", ["render", run, "--resolution", "100000x480", "--force"], "between 16x16"),
        ("render --camera nonsense", ["render", run, "--camera", "nonsense", "--force"], "--camera must be one of"),
        ("render --fps 0", ["render", run, "--fps", "0", "--force"], "--fps must be in (0, 240]"),
        ("render --fps nan", ["render", run, "--fps", "nan", "--force"], "--fps must be a finite number"),
        ("render --steps 5", ["render", run, "--steps", "5", "--force"], "--steps must be in [10,"),
        ("render --steps and --duration", ["render", run, "--steps", "50", "--duration", "2", "--force"],
         "not both"),
        ("render --duration -1", ["render", run, "--duration", "-1", "--force"], "--duration must be > 0"),
        ("render --samples 99", ["render", run, "--samples", "99", "--force"], "--samples must be in [0, 16]"),
        ("render --patterns 99", ["render", run, "--patterns", "99", "--force"], "--patterns: scenario"),
        ("render --patterns x", ["render", run, "--patterns", "x", "--force"], "--patterns must be 'all'"),
        ("analyze a directory that is not a run", ["analyze", t], "is not an animata run directory"),
        ("status of a directory that is not a run", ["status", t], "is not an animata run directory"),
    ]


def _present(command: str) -> bool:
    return command in animata("--help").stdout


def _check(r: subprocess.CompletedProcess, fragment: str) -> str:
    err = r.stderr.strip()
    assert r.returncode == 2, (r.returncode, r.stderr[-2000:])
    assert "Traceback" not in r.stderr and "Traceback" not in r.stdout, r.stderr
    assert len(err.splitlines()) == 1, err  # exactly one line
    assert err.startswith("animata: error: "), err
    assert fragment in err, (fragment, err)
    return err


def _ids():
    import tempfile
    with tempfile.TemporaryDirectory() as t:
        return [c[0] for c in cases(Path(t), Path(t))]


@pytest.mark.parametrize("what", _ids())
def test_refused_with_one_line_and_nothing_written(what, base_run, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(base_run, run)
    (tmp_path / "empty-dir").mkdir()
    argv, fragment = next((a, fr) for w, a, fr in cases(tmp_path, run) if w == what)
    if argv[0] in ("render", "analyze") and not _present(argv[0]):
        pytest.skip("command not present")
    before = snapshot(run)
    listing = sorted(os.listdir(tmp_path))
    r = animata(*argv, cwd=tmp_path)
    _check(r, fragment)
    assert snapshot(run) == before, "the existing run directory was modified"
    assert sorted(os.listdir(tmp_path)) == listing, "a file or directory was created"
    assert not Path("/proc/animata-run").exists()


def _corrupt(run: Path, how: str, other: Path) -> str:
    """Damage the checkpoint of `run` in one way; return the fragment its refusal must contain."""
    cj, cn = run / "checkpoint.json", run / "checkpoint.npz"
    if how == "npz byte flipped":
        b = bytearray(cn.read_bytes())
        b[len(b) // 2] ^= 0xFF
        cn.write_bytes(bytes(b))
        return "checksum mismatch (corrupt, truncated or modified checkpoint)"
    if how == "npz truncated":
        cn.write_bytes(cn.read_bytes()[:100])
        return "checksum mismatch"
    if how == "npz missing":
        cn.unlink()
        return "checkpoint.npz missing"
    if how == "json truncated":
        cj.write_text(cj.read_text()[:200])
        return "not valid JSON"
    if how == "json empty":
        cj.write_text("")
        return "not valid JSON"
    if how == "json tampered":  # a plausible edit: same format, valid JSON, one value changed
        doc = json.loads(cj.read_text())
        doc["state"]["best_fitness"] = 1e9
        cj.write_text(json.dumps(doc))
        return "the checkpoint's JSON was modified"
    if how == "json foreign format":
        cj.write_text(json.dumps({"format": "someone-elses-checkpoint", "data": [1, 2, 3]}))
        return "not an animata checkpoint (format 'someone-elses-checkpoint'"
    if how == "json is a list":
        cj.write_text("[1, 2, 3]")
        return "not an animata checkpoint"
    if how == "checkpoint of another run":  # consistent in itself, but another seed's
        shutil.copy(other / "checkpoint.json", cj)
        shutil.copy(other / "checkpoint.npz", cn)
        return "checkpoint belongs to a different configuration"
    if how.startswith("re-saved "):  # checksums right (written by save_checkpoint), content wrong
        from animata.storage import load_checkpoint, save_checkpoint
        state, meta = load_checkpoint(run)
        if how == "re-saved with a population of the wrong shape":
            state["population"] = state["population"][:, :10]
            frag = "checkpoint population has shape (4, 10)"
        elif how == "re-saved without the RNG state":
            del state["rng"]
            frag = "checkpoint state is incomplete or inconsistent (KeyError: 'rng')"
        elif how == "re-saved as another optimizer's":
            state["name"] = "cmaes"
            frag = "checkpoint was written by optimizer 'cmaes' but the run uses 'ga'"
        else:
            meta["generation"] = 7
            frag = "checkpoint generation 2 does not match its metadata (7)"
        save_checkpoint(run, state, meta)
        return frag
    if how == "config.toml edited":
        cfg = run / "config.toml"
        cfg.write_text(cfg.read_text().replace("seed = 3", "seed = 4"))
        return "checkpoint belongs to a different configuration"
    if how == "config.toml malformed":
        (run / "config.toml").write_text("[run\n")
        return "malformed TOML"
    raise AssertionError(how)


RESUME = ["evolve", "ground", "--resume", "--generations", "3", "--no-render", "--no-progress"]
CORRUPTIONS = ["npz byte flipped", "npz truncated", "npz missing", "json truncated", "json empty",
               "json tampered", "json foreign format", "json is a list", "checkpoint of another run",
               "config.toml edited", "config.toml malformed", "re-saved with a population of the wrong shape",
               "re-saved without the RNG state", "re-saved as another optimizer's",
               "re-saved with a wrong generation"]


@pytest.fixture(scope="session")
def other_run(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("other") / "run"
    args = list(SMALL)
    args[args.index("--seed") + 1] = "4"
    r = animata("evolve", "ground", *args, "--out", d)
    assert r.returncode == 0, r.stderr
    return d


@pytest.mark.parametrize("how", CORRUPTIONS)
def test_damaged_checkpoint_is_refused_never_half_loaded(how, base_run, other_run, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(base_run, run)
    fragment = _corrupt(run, how, other_run)
    before = snapshot(run)
    r = animata(*RESUME, "--out", run)
    _check(r, fragment)
    assert snapshot(run) == before


if __name__ == "__main__":  # the table of docs/robustness.md
    import tempfile
    with tempfile.TemporaryDirectory() as td:
        t = Path(td)
        base = t / "run"
        assert animata("evolve", "ground", *SMALL, "--out", base).returncode == 0
        other = t / "other"
        a = list(SMALL)
        a[a.index("--seed") + 1] = "4"
        assert animata("evolve", "ground", *a, "--out", other).returncode == 0
        (t / "empty-dir").mkdir()

        def row(what: str, r: subprocess.CompletedProcess, intact: bool) -> str:
            msg = r.stderr.strip().replace(td, "…")
            one = len(msg.splitlines()) == 1 and "Traceback" not in r.stderr
            return (f"| {what} | {r.returncode} | `{msg}` | {'yes' if intact else 'NO'}"
                    f"{'' if one else ' (NOT one line)'} |")
        print("| bad input | exit code | message (stderr) | folder intact |\n|---|---|---|---|")
        for what, argv, _ in cases(t, base):
            before, listing = snapshot(base), sorted(os.listdir(t))
            r = animata(*argv, cwd=t)
            print(row(what, r, snapshot(base) == before and sorted(os.listdir(t)) == listing))
        for how in CORRUPTIONS:
            run = t / "c"
            shutil.rmtree(run, ignore_errors=True)
            shutil.copytree(base, run)
            _corrupt(run, how, other)
            before = snapshot(run)
            r = animata(*RESUME, "--out", run, cwd=t)
            print(row(f"resume: {how}", r, snapshot(run) == before))
