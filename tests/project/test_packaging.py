"""animata as a package: pyproject.toml's ranges, the lock and the lower bounds agree, the version is
said in one place, and a wheel built from the tree works on its own in a fresh environment
(README.md, "Use it as a library")."""
from __future__ import annotations

import base64
import json
import os
import re
import shutil
import struct
import subprocess
import sys
import sysconfig
import tomllib
import zipfile
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

import animata
from animata.render import integrity
from animata.render.html import BUNDLE
from animata.world import scenario

ROOT = Path(__file__).resolve().parents[2]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
PROJECT = PYPROJECT["project"]


def _pins(path: Path) -> dict[str, str]:
    """name -> version of a file of exact pins (`name==version` a line; comments and blanks skipped)."""
    pins = {}
    for line in path.read_text(encoding="utf-8").splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        name, sep, version = line.partition("==")
        assert sep and not name.startswith("-") and ";" not in version, f"{path.name}: not an exact pin: {line}"
        pins[canonicalize_name(name)] = version.strip()
    return pins


def _requirements(*extras: str) -> list[Requirement]:
    lines = list(PROJECT["dependencies"]) + [r for e in extras for r in PROJECT["optional-dependencies"][e]]
    return [Requirement(r) for r in lines]


def _lower_bound(req: Requirement) -> str:
    (low,) = [s.version for s in req.specifier if s.operator == ">="]
    return low


ALL = _requirements(*PROJECT["optional-dependencies"])


def test_every_requirement_is_a_range_with_one_lower_bound():
    assert ALL, "no requirements read"
    for req in ALL:
        ops = sorted(s.operator for s in req.specifier)
        assert "==" not in ops and "===" not in ops, f"{req}: an exact pin belongs in requirements.lock"
        assert ops.count(">=") == 1, f"{req}: needs one lower bound"
        assert set(ops) <= {">=", "<"}, req


def test_the_lowest_file_pins_the_runtime_lower_bounds_and_pytests():
    want = {canonicalize_name(r.name): Version(_lower_bound(r)) for r in _requirements()}
    pytest_req = next(r for r in _requirements("test") if r.name == "pytest")
    want["pytest"] = Version(_lower_bound(pytest_req))
    assert {k: Version(v) for k, v in _pins(ROOT / "requirements-lowest.txt").items()} == want  # 4.0 == 4.0.0


def test_the_lock_pins_every_requirement_inside_its_range():
    lock = _pins(ROOT / "requirements.lock")
    assert "animata" not in lock
    for req in ALL:
        name = canonicalize_name(req.name)
        assert name in lock, f"requirements.lock lacks {req.name}"
        assert req.specifier.contains(lock[name]), f"requirements.lock has {req.name}=={lock[name]}, outside {req}"


def test_one_version_everywhere():
    assert PYPROJECT["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "animata.__version__"}
    assert re.fullmatch(r"\d+\.\d+\.\d+", animata.__version__)
    r = subprocess.run([sys.executable, "-m", "animata", "--version"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and r.stdout == f"animata {animata.__version__}\n", (r.stdout, r.stderr)
    # the newest release in the changelog is this one
    releases = re.findall(r"^## \[(\d+\.\d+\.\d+)\]", (ROOT / "CHANGELOG.md").read_text(encoding="utf-8"), re.M)
    assert releases and releases[0] == animata.__version__


def _run(cmd, **kw) -> subprocess.CompletedProcess:
    r = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, timeout=600, **kw)
    assert r.returncode == 0, f"{cmd[:3]}... exited {r.returncode}:\n{r.stdout[-2000:]}\n{r.stderr[-3000:]}"
    return r


def _glb_complete(b: bytes) -> bool:
    return len(b) >= 12 and b[:4] == b"glTF" and struct.unpack_from("<I", b, 8)[0] == len(b)


def _source(tmp_path: Path, *skip: str) -> Path:
    """The files a build reads, copied: the build writes build/ and an egg-info beside them, not
    into the tree."""
    src = tmp_path / "src"
    src.mkdir()
    for name in ("pyproject.toml", "setup.py", "README.md"):
        shutil.copy2(ROOT / name, src / name)
    shutil.copytree(ROOT / "animata", src / "animata",
                    ignore=shutil.ignore_patterns("node_modules", "__pycache__", "*.egg-info", *skip))
    return src


@pytest.mark.slow
def test_a_wheel_without_the_viewer_bundle_is_refused(tmp_path):
    src = _source(tmp_path, "dist")
    assert not (src / "animata" / "render" / "viewer" / "dist").exists()
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", str(src), "-w", str(tmp_path / "wheels")],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode != 0
    assert "the viewer bundle animata/render/viewer/dist/viewer.js is not built: run `make viewer` first" in r.stdout + r.stderr
    assert not list(tmp_path.glob("wheels/*.whl"))


@pytest.mark.slow
@pytest.mark.xdist_group("render")
def test_the_wheel_works_on_its_own(tmp_path):
    """Built from a copy of the tree, installed into a fresh venv, run from a folder with no checkout."""
    if not BUNDLE.is_file():
        pytest.fail(f"viewer bundle not built: {BUNDLE} (make viewer)")
    src = _source(tmp_path)
    _run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", src, "-w", tmp_path / "wheels"])
    (wheel,) = (tmp_path / "wheels").glob("animata-*.whl")
    assert wheel.name == f"animata-{animata.__version__}-py3-none-any.whl"

    # the data files the package reads at run time travel inside it
    data = [p for pattern in ("scenarios/*.toml", "creature/*.xml", "render/viewer/dist/viewer.js",
                              "zoo/**/*.json", "zoo/**/*.toml", "zoo/**/*.npz")
            for p in (ROOT / "animata").glob(pattern)]
    names = set(zipfile.ZipFile(wheel).namelist())
    assert len([p for p in data if p.suffix == ".toml"]) >= 6
    missing = [str(p.relative_to(ROOT)) for p in data if p.relative_to(ROOT).as_posix() not in names]
    assert missing == []

    # a fresh environment: no checkout on the path, no user site, not the project's venv. Its
    # dependencies are the project venv's (the lock's versions, no download): each of that venv's
    # packages linked into one folder, animata's own entries and every .pth left out, so nothing
    # there can import the checkout; pip check then holds them against the wheel's requirements.
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    env["PYTHONNOUSERSITE"] = "1"
    deps = tmp_path / "deps"
    deps.mkdir()
    for entry in Path(sysconfig.get_paths()["purelib"]).iterdir():
        name = entry.name.lower()
        if not (name.startswith(("animata", "__editable__", "pip", "setuptools", "_distutils_hack", "__pycache__"))
                or name.endswith(".pth")):
            (deps / entry.name).symlink_to(entry)
    venv = tmp_path / "venv"
    _run([getattr(sys, "_base_executable", sys.executable), "-m", "venv", venv], env=env)
    bin_ = venv / "bin"
    site = Path(_run([bin_ / "python", "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                     env=env).stdout.strip())
    (site / "project-dependencies.pth").write_text(f"{deps}\n")
    _run([bin_ / "python", "-m", "pip", "install", "-q", "--no-index", "--no-deps", "--no-compile", wheel],
         env=env, cwd=tmp_path)
    assert "No broken requirements" in _run([bin_ / "python", "-m", "pip", "check"], env=env, cwd=tmp_path).stdout
    work = tmp_path / "work"
    work.mkdir()
    where = json.loads(_run([bin_ / "python", "-c", "import animata, json, sys, importlib.metadata as m; "
                             "print(json.dumps([animata.__file__, sys.path, "
                             "[d.version for d in m.distributions() if d.metadata['Name'] == 'animata']]))"],
                            env=env, cwd=work).stdout)
    assert Path(where[0]).resolve().is_relative_to(venv.resolve()), where[0]
    assert not [p for p in where[1] if p and Path(p).resolve().is_relative_to(ROOT)], where[1]
    assert where[2] == [animata.__version__]  # one animata installed: the wheel's

    assert _run([bin_ / "animata", "--version"], env=env, cwd=work).stdout == f"animata {animata.__version__}\n"
    listed = [r["name"] for r in json.loads(_run([bin_ / "animata", "scenarios", "--json"], env=env, cwd=work).stdout)]
    assert listed == sorted(p.stem for p in (ROOT / "animata" / "scenarios").glob("*.toml"))

    r = _run([bin_ / "animata", "evolve", "ground", "--population", "4", "--generations", "1", "--steps", "120",
              "--out", "run", "--no-progress"], env=env, cwd=work)
    run = work / "run"
    assert "best fitness" in r.stdout
    assert integrity.complete("gltf", run / "best.glb")
    assert integrity.complete("video", run / "best.mp4")

    # the viewer is whole: one page, the three.js bundle inline as built, and every pattern's animation
    page = run / "viewer.html"
    assert integrity.complete("html", page)
    text = page.read_text(encoding="utf-8")
    scripts = re.findall(r"<script>(.*?)</script>", text, re.S)
    bundle = BUNDLE.read_text(encoding="utf-8")
    assert scripts == [bundle]
    three = json.loads((BUNDLE.parent.parent / "package.json").read_text())["dependencies"]["three"]
    assert re.search(r'__THREE__="(\d+)"', bundle).group(1) == three.split(".")[1]  # three.js r187 = 0.187.0
    payload = re.search(r'<script id="animata-data" type="application/json">(.*?)</script>', text, re.S)
    viewer = json.loads(payload.group(1))
    assert viewer["facts"]["scenario"] == "ground"
    assert len(viewer["scenes"]) == len(scenario.load("ground").patterns)  # one glb per start pattern
    for scene in viewer["scenes"]:
        assert _glb_complete(base64.b64decode(scene["glb"])), scene["label"]
