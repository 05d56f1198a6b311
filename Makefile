# The two set-up commands of the README. Each installs what it needs itself.
VENV ?= .venv
export PYOPENGL_PLATFORM ?= egl
export COLORTERM ?= truecolor

.PHONY: run check test bench

## make run: the TUI (and its daemon) on the bundled sample archive;
## options through ARGS, e.g. make run ARGS="--graphics halfblock"
ARGS ?=
run:
	@scripts/setup.sh run
	@$(VENV)/bin/avatar tui archive $(ARGS); status=$$?; \
	  echo "make run: the avatar command is $(VENV)/bin/avatar (or first: . $(VENV)/bin/activate, then just avatar)"; \
	  exit $$status

## make check: lint, formatting, layer contracts and types (docs/developing.md); all of them
## run, and it fails if any failed. pre-commit runs the first three on each commit.
CHECKS = "ruff check ." "ruff format --check ." "lint-imports" "mypy"
check:
	@scripts/setup.sh test
	@failed=; for c in $(CHECKS); do \
	  echo "== $$c"; $(VENV)/bin/$$c || failed="$$failed [$$c]"; \
	done; \
	if [ -n "$$failed" ]; then echo "make check: FAILED:$$failed" >&2; exit 1; fi

## make test: the checks, then the whole test suite
test: check
	@$(VENV)/bin/python -m pytest -n 2 -q $(PYTEST_ARGS)

bench:
	@scripts/setup.sh test
	@for b in bench/*.py; do echo "== $$b"; $(VENV)/bin/python $$b || exit 1; done
