# omni_gym developer entry points.  Everything runs inside ./.venv, built by `make venv`.
#
# Variables (override on the command line, e.g. `make test PYTEST_ARGS="-q -k kinematics"`):
#   PYTHON       interpreter used to create the venv          (default: python3)
#   TORCH_SPEC   pip arguments used to install torch          (default: torch==2.13.0, else torch)
#   PYTEST_ARGS  arguments passed to pytest by `make test`    (default: -q -n 2 tests)
#   MUJOCO_GL    MuJoCo OpenGL backend for test/demo          (default: egl)

PYTHON      ?= python3
VENV        := .venv
VPY         := $(VENV)/bin/python
VPIP        := $(VPY) -m pip
STAMP       := $(VENV)/.stamp
# The editable install records which omni_gym dirs are namespace packages, so redo it
# when a package __init__.py appears (or changes) -- not only when pyproject.toml does.
PKG_INITS   := $(wildcard omni_gym/__init__.py omni_gym/*/__init__.py)
TORCH_SPEC  ?=
PYTEST_ARGS ?= -q -n 2 tests
MUJOCO_GL   ?= egl

.PHONY: venv test demo lint bench validate clean

venv: $(STAMP)

$(STAMP): pyproject.toml $(PKG_INITS)
	test -x $(VPY) || $(PYTHON) -m venv $(VENV)
	$(VPIP) install --upgrade pip
ifneq ($(strip $(TORCH_SPEC)),)
	$(VPIP) install $(TORCH_SPEC)
else
	@# torch==2.13.0 is a local CPU wheel on the project machines; elsewhere fall back to PyPI.
	$(VPIP) install torch==2.13.0 || $(VPIP) install torch
endif
	$(VPIP) install -e ".[train,dev,render,ray,sysid]"
	touch $@

test: venv
	MUJOCO_GL=$(MUJOCO_GL) $(VPY) -m pytest $(PYTEST_ARGS)

demo: venv
	MUJOCO_GL=$(MUJOCO_GL) $(VPY) -m baselines.demo --out runs/demo

lint: venv
	$(VPY) -m ruff check omni_gym baselines tests

bench: venv
	$(VPY) -m baselines.benchmark_speed

validate: venv
	$(VPY) -m baselines.validate_mapping

clean:
	rm -rf $(VENV) runs build dist .pytest_cache .ruff_cache .hypothesis *.egg-info
	find . -name __pycache__ -type d -prune -exec rm -rf {} +
	rm -f MUJOCO_LOG.TXT
