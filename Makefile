# The two quick-start commands: `make demo` and `make test`. Each sets up .venv itself.
VENV ?= .venv
PY := $(VENV)/bin/python

.PHONY: setup demo test lint bench clean
setup:
	@bash scripts/setup.sh

demo: setup
	@$(VENV)/bin/twinframe run configs/hammer_nail.yaml

test: setup lint
	@$(PY) -m pytest

# The layers (import-linter contracts in pyproject.toml) and pyflakes/pycodestyle errors.
lint: setup
	@$(VENV)/bin/lint-imports --no-cache >/dev/null || $(VENV)/bin/lint-imports --no-cache
	@$(VENV)/bin/ruff check --quiet --output-format concise .

bench: setup
	@for b in benchmarks/*.py; do $(PY) $$b || exit 1; done

clean:
	rm -rf $(VENV) artifacts/objects artifacts/index artifacts/runs artifacts/runs.sqlite artifacts/locks
