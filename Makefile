# The two commands of the quick start:
#   make demo   set up everything, evolve the salamander on the ground (quick preset), write its animation
#   make test   set up everything, run the whole test suite
VENV ?= .venv
PY := $(VENV)/bin/python
PIP := $(PY) -m pip
VIEWER := animata/render/viewer
APT_PACKAGES := libegl1 libegl-mesa0 libgl1-mesa-dri libosmesa6 chromium blender python3-numpy
OUT ?= runs/quick-$(shell date +%Y%m%d-%H%M%S)

.PHONY: setup system viewer demo test bench bench-gpu clean

$(VENV)/.installed: pyproject.toml
	python3 -m venv $(VENV)
	$(PIP) install -q --upgrade pip
	$(PIP) install -q -e '.[test,ray,warp]'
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
	$(VENV)/bin/animata evolve ground --preset quick --out $(OUT)

test: system setup
	$(PY) -m pytest -q -n 2 --dist loadgroup

bench: setup
	$(VENV)/bin/animata bench --scenario ground
	$(VENV)/bin/animata bench --scenario water

# On a machine with an NVIDIA GPU: one paper generation (200 x 4 x 3000) on the Warp engine, its
# scaling to 1,000 and 5,000 individuals, and its agreement with the C engine (docs/scaling.md).
bench-gpu: setup
	$(VENV)/bin/animata bench --engine warp --device cuda:0 --population 200 --steps 3000 --repeat 1 \
	  --scaling 200,1000,5000 --scaling-steps 300 --json

clean:
	rm -rf $(VENV) $(VIEWER)/node_modules $(VIEWER)/dist
