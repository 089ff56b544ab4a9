"""The wheel must carry the built three.js viewer bundle: without it `animata evolve` cannot write
viewer.html. Everything else about the package is in pyproject.toml."""
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

BUNDLE = Path("animata", "render", "viewer", "dist", "viewer.js")  # relative: setup runs in the source tree


class BuildPyWithViewer(build_py):
    def run(self):
        # an editable install reads the tree itself, where `make setup` builds the bundle after it
        if not self.editable_mode and not BUNDLE.is_file():
            raise SystemExit(f"error: the viewer bundle {BUNDLE} is not built: run `make viewer` first "
                             "(a wheel without it cannot write viewer.html)")
        super().run()


setup(cmdclass={"build_py": BuildPyWithViewer})
