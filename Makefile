# The two commands of the README: `make demo` and `make test`.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
DATA ?= ../shared/data
OUT ?= out

.PHONY: setup demo test test-fast lint eval bench clean

setup: $(STAMP)

$(STAMP): requirements.txt requirements-train.txt requirements-sim.txt setup.py
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -r requirements.txt -r requirements-train.txt
	# Simulator for the bundled scenes only (not a node dependency): --no-deps skips its GUI packages.
	$(PY) -m pip install --quiet --no-deps -r requirements-sim.txt
	$(PY) -m pip install --quiet --no-deps -e .
	touch $(STAMP)

# The typed output's interface package stgnit_msgs (stgnit_msgs/), built with colcon in the venv from the package
# index's wheels (requirements-msgs.txt) and put on the venv's path (a .pth file); docs/node.md "Typed output".
MSGS_INSTALL := $(VENV)/stgnit_msgs
MSGS_STAMP := $(MSGS_INSTALL)/.built
.PHONY: msgs
setup: $(MSGS_STAMP)
msgs: $(MSGS_STAMP)
$(MSGS_STAMP): $(STAMP) requirements-msgs.txt stgnit_msgs/package.xml stgnit_msgs/CMakeLists.txt $(wildcard stgnit_msgs/msg/*.msg)
	$(PY) -m pip install --quiet -r requirements-msgs.txt
	rm -rf build/stgnit_msgs $(MSGS_INSTALL)
	PATH="$(abspath $(VENV))/bin:$$PATH" CMAKE_PREFIX_PATH="$(abspath $(VENV))" AMENT_PREFIX_PATH="$(abspath $(VENV))" \
	  $(VENV)/bin/colcon --log-base build/stgnit_msgs/log build --base-paths stgnit_msgs --build-base build/stgnit_msgs \
	  --install-base $(MSGS_INSTALL) --cmake-args -DPython3_EXECUTABLE="$(abspath $(PY))"
	$(PY) -c 'import sys, sysconfig, pathlib; v = f"python{sys.version_info[0]}.{sys.version_info[1]}"; pathlib.Path(sysconfig.get_paths()["purelib"], "stgnit_msgs.pth").write_text(str(pathlib.Path("$(MSGS_INSTALL)", "stgnit_msgs", "lib", v, "site-packages").resolve()) + "\n")'
	touch $(MSGS_STAMP)

# Main job: replay a bundled bag (a simulated egocentric scene with occlusion gaps)
# through the node with the shipped default model; summary on stdout, figure + output bag in $(OUT)/demo.
DEMO_BAG ?= bags/sim_doorway
demo: setup
	mkdir -p $(OUT)/demo
	rm -rf $(OUT)/demo/predictions
	$(VENV)/bin/stgnit-replay $(DEMO_BAG) --out $(OUT)/demo/predictions --json $(OUT)/demo/replay.json --png $(OUT)/demo/replay.png
	@echo "figure: $(OUT)/demo/replay.png   figures as JSON: $(OUT)/demo/replay.json   node output bag: $(OUT)/demo/predictions"

test: setup
	$(VENV)/bin/ruff check .
	$(PY) -m pytest -q test

# The inner loop: unit and ROS tests without the slow ones (test/system and @pytest.mark.slow).
test-fast: setup
	$(PY) -m pytest -q -m "not slow" test

lint: setup
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check . || true

eval: setup
	$(VENV)/bin/stgnit-eval --data-root $(DATA) --out $(OUT)/eval

# Latency of the node's timer tick: prints the table, writes bench-results.json and bench-details.json.
BENCH_ARGS ?=
bench: setup
	$(VENV)/bin/stgnit-bench --out bench-results.json --details bench-details.json $(BENCH_ARGS)

clean:
	rm -rf build install log $(OUT)
