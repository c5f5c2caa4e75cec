# `make test` and `make demo` each create .venv on first use (idempotent), then run.
# `make demo` is the default benchmark suite (`smpc-gym bench`): report in out/bench/report.md.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
EXTRAS ?= dev,rl,highway,ray,video

.PHONY: test demo bench lint clean

$(STAMP): pyproject.toml constraints.txt
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -c constraints.txt -e ".[$(EXTRAS)]"
	touch $(STAMP)

test: $(STAMP)
	$(BIN)/python -m pytest -q -m "not expensive"

demo: $(STAMP)
	$(BIN)/smpc-gym bench --workers 2 --out out/bench

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_env.py
	$(BIN)/python benchmarks/bench_planner.py
	$(BIN)/python benchmarks/bench_highway.py
	$(BIN)/python benchmarks/bench_rl.py

lint: $(STAMP)
	$(BIN)/ruff check smpc_gym tests benchmarks

clean:
	rm -rf $(VENV) out
