# Two commands do all the set-up on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3
VENV   ?= .venv
BIN     = $(VENV)/bin
STAMP   = $(VENV)/.installed-stamp

.PHONY: demo test test-fast bench figures install clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[test]'
	touch $(STAMP)

# the Khronos glTF-Validator for the tests (tests/gltf_validation.py); without node or npm the
# tests that need it skip
GLTF_VALIDATOR = tests/gltf/node_modules/.installed-stamp
$(GLTF_VALIDATOR): tests/gltf/package.json tests/gltf/package-lock.json
	@if command -v npm >/dev/null 2>&1; then \
	    npm ci --prefix tests/gltf --no-audit --no-fund --silent && touch $@ || \
	    echo "warning: npm could not install gltf-validator; the glTF validation tests will skip" >&2; \
	else echo "warning: npm not found; the glTF validation tests will skip" >&2; fi

install: $(STAMP)

# bytecode for vismap's own sources (incremental: ~30 ms when current). Where the environment
# sets PYTHONDONTWRITEBYTECODE, as these machines do, every command would otherwise compile
# them again: ~0.07 s of each `vismap` start-up
COMPILE = $(BIN)/python -m compileall -q baker viewer scenes >/dev/null

demo: $(STAMP)
	$(COMPILE)
	$(BIN)/vismap demo

# the full suite (the README's test command; CI runs it), with the 20 slowest tests reported
test: $(STAMP) $(GLTF_VALIDATOR)
	$(COMPILE)
	$(BIN)/python -m pytest -q --durations=20

# the edit loop: everything but the tests marked slow
test-fast: $(STAMP) $(GLTF_VALIDATOR)
	$(COMPILE)
	$(BIN)/python -m pytest -q -m "not slow" --durations=20

bench: $(STAMP)
	$(COMPILE)
	$(BIN)/vismap bench

figures: $(STAMP)
	$(COMPILE)
	$(BIN)/vismap figures -o docs/figures

clean:
	rm -rf $(VENV) build *.egg-info demo-out scenes/generated tests/gltf/node_modules
