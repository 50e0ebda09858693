# The two set-up commands of the README: `make demo` and `make test`.
# Each one creates the virtual environment and installs what is missing (as root, the
# system library libusb-1.0-0 that Open3D and pyrealsense2 need).

PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
DEMO_OUT ?= out/demo

.PHONY: demo test lint setup clean

$(STAMP): pyproject.toml
	@if ! ldconfig -p 2>/dev/null | grep -q libusb-1.0.so.0; then \
	  if [ "$$(id -u)" = "0" ]; then \
	    (apt-get install -y --no-install-recommends libusb-1.0-0 || \
	     (apt-get update && apt-get install -y --no-install-recommends libusb-1.0-0)); \
	  else \
	    echo "libusb-1.0-0 is missing: run 'sudo apt-get install libusb-1.0-0'"; exit 1; \
	  fi; \
	fi
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

setup: $(STAMP)

demo: $(STAMP)
	$(BIN)/wallguard demo --out $(DEMO_OUT)

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/mypy interfaces avoidance perception robot datasets wallguard

test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/mypy interfaces avoidance perception robot datasets wallguard
	$(BIN)/python -m pytest

clean:
	rm -rf $(VENV) build *.egg-info out
