# hybrid_robot_dynamics -- development / CI entry points.
#   make venv    Python 3.12 venv with pinned deps (requirements.txt) + this package (editable)
#   make build   colcon build -> install/
#   make test    build, then pytest test/
#   make demo    simulate "general" into out/, run it through the node (out/demo.*), then the
#                closed loop over DDS with the simulated robot (out/closed_loop.png)
#   make bench   run bench/bench_*.py
#   make env     print how to get the ROS environment (source scripts/env.sh)
#   make clean / distclean

SHELL := /bin/bash
.SHELLFLAGS := -eu -o pipefail -c
.DEFAULT_GOAL := build

VENV      := .venv
VPY       := $(VENV)/bin/python
COLCON    := $(VENV)/bin/colcon
STAMP     := $(VENV)/.installed
REQS      := requirements.txt
PIP_PIN   := pip==26.3
# Override with `make PYTHON312=/path/to/python3.12 venv`.
PYTHON312 ?=

export PIP_DISABLE_PIP_VERSION_CHECK := 1
export PIP_NO_INPUT := 1

.PHONY: venv build test demo bench env clean distclean

venv: $(STAMP)

# Re-installs only when the requirements or the package metadata change.
$(STAMP): $(REQS) setup.py setup.cfg package.xml
	@py="$(PYTHON312)"; \
	if [ -z "$$py" ] && [ -x "$(VPY)" ]; then py="$(VPY)"; fi; \
	if [ -z "$$py" ]; then \
	  for c in python3.12 \
	           "$${PYENV_ROOT:-$$HOME/.pyenv}"/versions/3.12*/bin/python \
	           /usr/local/bin/python3.12 /usr/bin/python3.12 python3 python; do \
	    if "$$c" -c 'import sys, venv, ensurepip; sys.exit(sys.version_info[:2] != (3, 12))' >/dev/null 2>&1; then \
	      py="$$c"; break; \
	    fi; \
	  done; \
	fi; \
	if [ -z "$$py" ] || ! "$$py" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 12))' >/dev/null 2>&1; then \
	  echo "error: no working Python 3.12 (with venv/ensurepip) found." >&2; \
	  echo "       The ros-jazzy-* wheels are cp312 only. Install Python 3.12, e.g." >&2; \
	  echo "         apt install python3.12 python3.12-venv      or   pyenv install 3.12" >&2; \
	  echo "       or pass it explicitly: make PYTHON312=/path/to/python3.12 venv" >&2; \
	  exit 1; \
	fi; \
	echo ">> using $$py ($$("$$py" -c 'import sys; print(sys.version.split()[0])'))"; \
	if [ ! -x "$(VPY)" ]; then "$$py" -m venv "$(VENV)"; fi
	touch "$(VENV)/COLCON_IGNORE"
	$(VPY) -m pip install -q --upgrade "$(PIP_PIN)"
	$(VPY) -m pip install -q -r $(REQS)
	@# --no-build-isolation: build with the pinned setuptools<80 from the venv
	@# instead of fetching the newest setuptools into an isolated build env.
	@# editable_mode=compat: a plain .pth with the repo root, so packages and
	@# subpackages added after this install are importable too (the default
	@# "lenient" mode freezes the package list found at install time).
	$(VPY) -m pip install -q --no-deps --no-build-isolation \
	  --config-settings editable_mode=compat -e .
	touch $@

build: $(STAMP)
	$(COLCON) build --base-paths . --build-base build --install-base install \
	  --event-handlers console_direct- console_cohesion+ summary+

test: build
	$(VPY) -m pytest test/ -q

# The main job: the library on the paper's example (simulate), then the same pass through the
# running node over DDS (inverse_dynamics_node + setpoint_publisher as separate processes).
demo: build
	mkdir -p out
	$(VPY) -m hybrid_robot_dynamics simulate --scenario general --csv out/general.csv --plot out/general.png
	source scripts/env.sh && $(VPY) -m hybrid_robot_dynamics.ros.demo --out out
	source scripts/env.sh && $(VPY) -m hybrid_robot_dynamics.ros.closed_loop_demo --out out

bench: $(STAMP)
	@shopt -s nullglob; files=(bench/bench_*.py); \
	if [ $${#files[@]} -eq 0 ]; then echo "no bench/bench_*.py found"; exit 0; fi; \
	for f in "$${files[@]}"; do echo ">> $$f"; $(VPY) "$$f"; done

env:
	@echo "# To use the colcon install together with the venv's ROS wheels, run in bash:"
	@echo "source $(CURDIR)/scripts/env.sh"

clean:
	rm -rf build install log out

distclean: clean
	rm -rf $(VENV) *.egg-info
