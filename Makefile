# Two commands do all of the set-up on a fresh Debian/Ubuntu machine:
#   make run    virtual environment + install + the console on its embedded defaults
#   make test   the same set-up, then every test: firmware host tests, gpsim scenarios, Python suite
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp

.PHONY: run test venv firmware-virtual pytest firmware-test clean

venv: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $@

# The simulated arm is the real firmware core built for the host.
firmware-virtual:
	$(MAKE) -C firmware virtual

run: $(STAMP) firmware-virtual
	$(BIN)/armconsole

firmware-test:
	$(MAKE) -C firmware test sim

pytest: $(STAMP) firmware-virtual
	$(BIN)/python -m pytest

test: $(STAMP) firmware-test pytest

clean:
	rm -rf $(VENV) firmware/build .pytest_cache .hypothesis
