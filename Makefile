# Two entry points for a fresh clone: `make demo` and `make test`. Both create .venv if
# missing and are idempotent (stamp files are redone only when pyproject.toml changes).
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
PIP := $(PY) -m pip --disable-pip-version-check -q

.PHONY: demo test install clean-venv

$(VENV)/.stamp-base: pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	# torch/torchvision first, by exact version, so pip takes the local wheels.
	$(PIP) install torch==2.14.1 torchvision==0.29.1
	$(PIP) install -e .
	# A single OpenCV build: drop the GUI one if anything pulled it in.
	$(PIP) uninstall -y opencv-python >/dev/null 2>&1 || true
	touch $@

$(VENV)/.stamp-test: $(VENV)/.stamp-base
	$(PIP) install -e '.[test]'
	# trackeval's own deps pull in opencv-python and matplotlib; import needs only
	# numpy, scipy, tabulate, pycocotools (see shared spec), so install it alone.
	$(PIP) install --no-deps trackeval==1.3.0
	$(PIP) uninstall -y opencv-python >/dev/null 2>&1 || true
	touch $@

install: $(VENV)/.stamp-base

demo: $(VENV)/.stamp-base
	$(VENV)/bin/motskit demo --out demo_out

test: $(VENV)/.stamp-test
	$(PY) -m pytest -q

clean-venv:
	rm -rf $(VENV)
