# The two commands of the README: `make test` and `make demo`. Both build .venv/ when needed.
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST

.PHONY: test demo venv bench clean

$(STAMP): setup.py scripts/setup_venv.sh
	bash scripts/setup_venv.sh

venv: $(STAMP)

# Two workers, one test file per worker at a time (the DDS tests of a file share a domain id).
test: $(STAMP)
	$(PY) -m pytest -q -n 2 --dist loadfile test

demo: $(STAMP)
	$(VENV)/bin/plow-slip demo --out out

bench: $(STAMP)
	$(PY) bench/solve.py

clean:
	rm -rf $(VENV) out build *.egg-info
