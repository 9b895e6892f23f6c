# Two commands do all the set-up on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3
VENV   ?= .venv
BIN     = $(VENV)/bin
STAMP   = $(VENV)/.installed-stamp

.PHONY: demo test bench figures install clean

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

demo: $(STAMP)
	$(BIN)/vismap demo

test: $(STAMP) $(GLTF_VALIDATOR)
	$(BIN)/python -m pytest -q

bench: $(STAMP)
	$(BIN)/vismap bench

figures: $(STAMP)
	$(BIN)/vismap figures -o docs/figures

clean:
	rm -rf $(VENV) build *.egg-info demo-out scenes/generated tests/gltf/node_modules
