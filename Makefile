# One-command set-up, demo and tests. Everything runs from the project's .venv.
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
PKGS := src/acc_msgs_py src/acc_controller src/acc_perception src/acc_sim src/acc_bringup
STAMP := $(VENV)/.setup-stamp
SETUP_INPUTS := requirements.txt requirements-nodeps.txt $(foreach p,$(PKGS),$(p)/setup.py $(p)/setup.cfg $(p)/package.xml)
# the compiled controller core (acc_controller.native): rebuilt when a source it depends
# on changes (native.digest_files, a test keeps the two lists equal); where it cannot be
# built the interpreted modules run and say so, and the next make setup tries again
NATIVE_MANIFEST := src/acc_controller/native/acc_controller/manifest.json
NATIVE_SOURCES := $(foreach m,prediction lead_filter mpc supervisor errors idm params,src/acc_controller/acc_controller/$(m).py) \
	$(foreach m,__init__ contract lead_status validate,src/acc_msgs_py/acc_msgs_py/$(m).py)

.PHONY: setup demo test bench clean-venv

setup: $(STAMP) $(NATIVE_MANIFEST)

$(NATIVE_MANIFEST): $(STAMP) $(NATIVE_SOURCES)
	$(VENV)/bin/acc mpc native build --allow-failure

$(STAMP): $(SETUP_INPUTS)
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -r requirements.txt
	$(PY) -m pip install --quiet --no-deps -r requirements-nodeps.txt
	$(PY) -m pip install --quiet --no-deps $(foreach p,$(PKGS),-e $(p))
	@touch $(STAMP)

demo: setup
	$(VENV)/bin/acc run

test: setup
	$(PY) -m pytest -q --durations=25 tests

bench: setup
	$(PY) -m pip install --quiet -r requirements-bench.txt
	$(VENV)/bin/acc bench --out results/bench/bench.json --docs docs/benchmarks.md
	$(PY) scripts/update_readme.py

clean-venv:
	rm -rf $(VENV)
