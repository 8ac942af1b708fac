# Two commands do all the set-up on a fresh machine: `make demo` and `make test`.
PY ?= python3
VENV := .venv
VPY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo test test-loaded venv clean bench

$(STAMP): pyproject.toml setup.py
	test -x $(VPY) || $(PY) -m venv $(VENV)
	$(VPY) -m pip install --quiet --upgrade pip
	$(VPY) -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

venv: $(STAMP)

# The main job: a fast headless virtual-operator session of bentinck2020 into a fresh
# directory, its subject analysis with every registered method, and the report.
demo: $(STAMP)
	SDL_VIDEODRIVER=dummy PYGAME_HIDE_SUPPORT_PROMPT=1 $(VPY) -m analysis demo

test: $(STAMP)
	SDL_VIDEODRIVER=dummy PYGAME_HIDE_SUPPORT_PROMPT=1 $(VPY) -m pytest -m "not bench" -q

# The suite as a busy CI machine runs it: a CPU-bound loop on every core and no right to
# real-time priority (scripts/loaded.py; the loops stop with the suite, or after 1 h).
test-loaded: $(STAMP)
	SDL_VIDEODRIVER=dummy PYGAME_HIDE_SUPPORT_PROMPT=1 $(VPY) scripts/loaded.py --no-rtprio \
	    --max-s 3600 -- $(VPY) -m pytest -m "not bench" -q

# Benchmarks (minutes; see docs/benchmarks.md).  Not part of `make test`.
bench: $(STAMP)
	SDL_VIDEODRIVER=dummy $(VPY) -m experiment bench
	$(VPY) -m hoid bench nm
	$(VPY) -m hoid bench ssid
	$(VPY) -m analysis bench

clean:
	rm -rf $(VENV) build *.egg-info
