# slosh: sloshing control in the tilting phases of pouring, on ROS 2 Jazzy.
#   make demo   set up, then tune and pour 20 % (forward tilt, Pour, backward tilt); prints the
#               pour error
#   make test   set up, then lint and run every test (.ci/run: this on 3.12, a smoke set on others)
#   make setup  venv (Python 3.12 preferred; SLOSH_PYTHON=3.11|3.12|3.13 chooses), pinned wheels,
#               CMake fix, colcon build (idempotent, quick when unchanged)

SHELL := /bin/bash
.SHELLFLAGS := -eo pipefail -c
.DEFAULT_GOAL := test

# Every recipe that needs the project environment runs through $(IN_ENV).
IN_ENV = source env.sh || exit 1;
PYTEST_ARGS ?=
POUR_ARGS ?=

.PHONY: setup test lint ruff hadolint pytest demo bench clean

setup:
	bash tools/setup.sh

lint: setup
	status=0; \
	for step in ruff hadolint; do $(MAKE) --no-print-directory $$step || status=1; done; \
	exit $$status

ruff:
	$(IN_ENV) ruff check .

hadolint:
	$(IN_ENV) hadolint docker/Dockerfile

# pytest exits with 5 when it collected no tests: that is a failure too (any non-zero is).
# Two workers by default (pytest-xdist; each worker reserves its own share of ROS domains):
# beside a busy loop on 2 cores a fresh clone's suite took 354 s on two, 503 s serially.
# PYTEST_WORKERS=0 runs it serially.
PYTEST_WORKERS ?= 2
pytest:
	$(IN_ENV) python -m pytest -n $(PYTEST_WORKERS) $(PYTEST_ARGS)

# All three run even when one fails (for the full picture); any failure fails the target.
test: setup
	status=0; \
	for step in ruff hadolint pytest; do \
		$(MAKE) --no-print-directory $$step || { status=1; echo "make test: $$step FAILED"; }; \
	done; \
	exit $$status

demo: setup
	$(IN_ENV) slosh-pour $(POUR_ARGS)

bench: setup
	$(IN_ENV) shopt -s nullglob; status=0; ran=0; \
	for f in bench/*.py; do echo "== $$f"; ran=1; python "$$f" || status=1; done; \
	if [ "$$ran" = 0 ]; then echo "no bench/*.py yet"; fi; exit $$status

clean:
	rm -rf ros2_ws/build ros2_ws/install ros2_ws/log .pytest_cache .ruff_cache .hypothesis
	rm -f .venv/.slosh-stamps/build
	find . -path ./.venv -prune -o -name __pycache__ -type d -prune -exec rm -rf {} +
