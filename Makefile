# The two commands of the quick start:
#   make demo   set up everything, evolve the salamander on the ground (quick preset), write its animation
#   make test   set up everything, run the whole test suite
#   make check  the fast subset, for the inner loop: no slow, rendering, browser, Blender, Ray or Warp test
VENV ?= .venv
PY := $(VENV)/bin/python
PIP := $(PY) -m pip
VIEWER := animata/render/viewer
APT_PACKAGES := libegl1 libegl-mesa0 libgl1-mesa-dri libosmesa6 chromium blender python3-numpy
OUT ?= runs/quick-$(shell date +%Y%m%d-%H%M%S)
LOCK := requirements.lock
LOWEST := requirements-lowest.txt
# throwaway environments of `make lock` and `make lowest`, outside the tree
LOCK_VENV ?= /tmp/animata-lock-venv
LOWEST_VENV ?= /tmp/animata-lowest-venv
# what `make lowest` runs on the lower bounds: physics, CPG, fitness, CMA-ES, glTF, plots, the video,
# and one whole `animata evolve` with every product
LOWEST_TESTS := tests/control/test_cpg.py tests/creature/test_creature.py tests/fitness/test_fitness.py \
  tests/evolve/test_cmaes.py tests/render/test_render_gltf.py tests/render/test_render_plots.py tests/render/test_render_video.py tests/cli/test_cli_evolve.py

.PHONY: setup system viewer demo test check bench bench-gpu gpu-check lock lowest wheel clean

# The exact versions come from the lock (every extra: test, ray, warp), animata itself from the tree;
# `pip check` fails when the lock falls outside pyproject.toml's ranges.
$(VENV)/.installed: pyproject.toml $(LOCK)
	python3 -m venv $(VENV)
	$(PIP) install -q --upgrade pip
	$(PIP) install -q -r $(LOCK)
	$(PIP) install -q --no-deps -e .
	$(PIP) check
	touch $@

setup: $(VENV)/.installed viewer

# System packages: headless OpenGL (EGL, OSMesa fallback) for video, Chromium for the viewer's tests,
# Blender (+ the numpy its glTF importer needs) for `animata blender` and its test.
system:
	@missing=""; for p in $(APT_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
	  echo "installing system packages:$$missing"; \
	  if [ "$$(id -u)" = 0 ]; then SUDO=""; else SUDO=sudo; fi; \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq $$missing >/dev/null; \
	fi

$(VIEWER)/dist/viewer.js: $(VIEWER)/package.json $(wildcard $(VIEWER)/src/*)
	cd $(VIEWER) && npm ci --no-audit --no-fund --loglevel=error && npm run build --silent

viewer: $(VIEWER)/dist/viewer.js

demo: system setup
	$(VENV)/bin/animata evolve ground --out $(OUT)

test: system setup
	$(PY) -m pytest -q -n 2 --dist loadgroup

FAST := not slow and not rendering and not browser and not blender and not ray and not warp
check: setup
	$(PY) -m pytest -q -n 2 --dist loadgroup -m "$(FAST)"

bench: setup
	$(VENV)/bin/animata bench --scenario ground
	$(VENV)/bin/animata bench --scenario water

# On a machine with an NVIDIA GPU: one paper generation (200 x 4 x 3000) on the Warp engine, its
# scaling to 1,000 and 5,000 individuals, and its agreement with the C engine (docs/scaling.md).
bench-gpu: setup
	$(VENV)/bin/animata bench --engine warp --device cuda:0 --population 200 --steps 3000 --repeat 1 \
	  --scaling 200,1000,5000 --scaling-steps 300 --json

# On a machine with an NVIDIA GPU, in 8 minutes or less on one H100: the Warp bench scaled to 1,000 and
# 5,000 individuals, the agreement with the C engine on every built-in scenario, one study's time to bar
# (scripts/gpu_check.py; tests/evaluate/test_gpu_check.py runs the same script on Warp's CPU device, tiny).
gpu-check: setup
	$(PY) scripts/gpu_check.py --device cuda:0 --out runs/gpu-check

# Refresh the lock: the newest versions pyproject.toml's ranges allow, resolved in a fresh environment.
# Then `make test` on them, and commit requirements.lock with what changed in CHANGELOG.md.
lock:
	rm -rf $(LOCK_VENV)
	python3 -m venv $(LOCK_VENV)
	$(LOCK_VENV)/bin/pip install -q --upgrade pip
	$(LOCK_VENV)/bin/pip install -q -e '.[test,ray,warp]'
	{ sed -n '/^#/!q;p' $(LOCK); $(LOCK_VENV)/bin/pip freeze --exclude animata; } > $(LOCK).tmp
	mv $(LOCK).tmp $(LOCK)
	rm -rf $(LOCK_VENV)

# The lower bounds of pyproject.toml's ranges (requirements-lowest.txt), installed and tested.
lowest: viewer
	rm -rf $(LOWEST_VENV)
	python3 -m venv $(LOWEST_VENV)
	$(LOWEST_VENV)/bin/pip install -q -r $(LOWEST)
	$(LOWEST_VENV)/bin/pip install -q --no-deps -e .
	$(LOWEST_VENV)/bin/pip check
	$(LOWEST_VENV)/bin/python -m pytest -q -p no:cacheprovider $(LOWEST_TESTS)
	rm -rf $(LOWEST_VENV)

# The wheel (dist/animata-X.Y.Z-py3-none-any.whl), with the viewer bundle, scenarios, creature and zoo.
wheel: setup
	rm -rf build
	$(PIP) wheel -q --no-deps . -w dist

clean:
	rm -rf $(VENV) $(VIEWER)/node_modules $(VIEWER)/dist build dist animata.egg-info
