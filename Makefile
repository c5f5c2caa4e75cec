# `make check`, `make test` and `make demo` each create .venv on first use (idempotent), then run.
# `make check`: the fast unit tier for the edit loop (not `slow`, not `expensive`; see
# tests/conftest.py). `make test`: what CI runs (.ci/run): ruff, every test but `expensive`,
# the docs build with warnings as errors. `make demo` is the default benchmark suite
# (`smpc-gym bench`): report in out/bench/report.md.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
EXTRAS ?= dev,rl,highway,ray,video,docs
PYTEST := $(BIN)/python -m pytest -q
# timing-sensitive tests (episode timeouts counted from submission, signals to process
# groups): run on their own after the parallel part, so no other test competes for the cores
SERIAL := tests/test_workers.py

.PHONY: check test demo bench lint typecheck docs clean

$(STAMP): pyproject.toml constraints.txt
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -c constraints.txt -e ".[$(EXTRAS)]"
	touch $(STAMP)

check: $(STAMP)
	$(PYTEST) -m "not slow and not expensive" -n 2 --durations=10

test: $(STAMP)
	$(BIN)/ruff check smpc_gym tests benchmarks
	$(PYTEST) -m "not expensive" -n 2 --dist loadfile --durations=15 \
		$(foreach f,$(SERIAL),--ignore=$(f))
	$(PYTEST) -m "not expensive" --durations=15 $(SERIAL)
	$(BIN)/mkdocs build --strict --quiet

demo: $(STAMP)
	$(BIN)/smpc-gym bench --workers 2 --out out/bench

bench: $(STAMP)
	$(BIN)/python benchmarks/performance_page.py --out docs/performance.md

lint: $(STAMP)
	$(BIN)/ruff check smpc_gym tests benchmarks

typecheck: $(STAMP)
	$(BIN)/mypy smpc_gym

docs: $(STAMP)
	$(BIN)/mkdocs build --strict

clean:
	rm -rf $(VENV) out site .mypy_cache
