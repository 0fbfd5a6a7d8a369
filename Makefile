# Two commands set everything up on a machine with Python 3 and make:
#   make run    installs into .venv, then runs the main job
#   make test   installs into .venv, then runs the test suite
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: run test test-all test-install lint bench reproduce clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[dev,cluster]"
	touch $(STAMP)

# The main job: the paper's VSCM case (beta = 7) solved on Drake from zero torques,
# replayed in both engines, plotted and recorded, executed in 32 perturbed worlds per engine
# open loop and with MPC; everything lands in out/vscm_beta7. Then a goal within reach and
# off the face's normal (tasks/sideways.yaml), executed open loop, by the sustained push and
# by the contact-implicit MPC in 16 of the same worlds (out/sideways); it ends with both tables.
run: $(STAMP)
	$(BIN)/drake-cito task --beta 7
	$(BIN)/drake-cito solve --contact-model vscm --beta 7 --engine drake --no-robustness --output out/vscm_beta7
	$(BIN)/drake-cito compare-engines --result out/vscm_beta7
	$(BIN)/drake-cito plot --result out/vscm_beta7
	$(BIN)/drake-cito record --result out/vscm_beta7 --engine both --output out/vscm_beta7/recording.html
	$(BIN)/drake-cito robustness --result out/vscm_beta7 --controller open-loop mpc --scales 1 0.5 2 --quiet
	$(BIN)/drake-cito record --result out/vscm_beta7 --engine both --controller mpc --output out/vscm_beta7/recording_mpc.html
	$(BIN)/drake-cito report --from out/vscm_beta7 --output out/vscm_beta7/report.html
	$(BIN)/drake-cito solve --task tasks/sideways.yaml --contact-model vscm --method paper --solver ddp --engine mujoco --no-robustness --output out/sideways
	$(BIN)/drake-cito robustness --result out/sideways --controller open-loop push mpc --samples 16 --quiet
	@cat out/vscm_beta7/robustness.md
	@cat out/sideways/robustness.md

test: $(STAMP)
	$(BIN)/python -m pytest -q

test-all: $(STAMP)
	$(BIN)/python -m pytest -q -m "not install"

# The wheel (not an editable install) in a fresh venv, a solve from outside the tree.
test-install: $(STAMP)
	$(BIN)/python -m pytest -q -m install tests/test_install.py

lint: $(STAMP)
	$(BIN)/ruff check drake_cito scripts tests

bench: $(STAMP)
	$(BIN)/python scripts/bench_rollout.py
	$(BIN)/python scripts/bench_solve.py --output out/bench

reproduce: $(STAMP)
	$(BIN)/drake-cito reproduce --engine drake --output out/reproduce_drake
	$(BIN)/drake-cito reproduce --engine mujoco --output out/reproduce_mujoco

clean:
	rm -rf $(VENV) build *.egg-info
