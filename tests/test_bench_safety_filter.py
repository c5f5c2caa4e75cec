"""benchmarks/bench_safety_filter.py's own logic, without running episodes: the per-agent
planner settings after '@', and the per-outcome rows with and without solve counts."""

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def bench():
    path = ROOT / "benchmarks" / "bench_safety_filter.py"
    spec = importlib.util.spec_from_file_location("bench_safety_filter", path)
    mod = importlib.util.module_from_spec(spec)
    with pytest.MonkeyPatch.context() as mp:
        mp.setitem(sys.modules, "bench_safety_filter", mod)
        spec.loader.exec_module(mod)
        yield mod


def test_settings_after_the_at_sign_are_keyword_arguments(bench):
    assert bench.planner_settings("ppo+filter") == ("ppo+filter", {})
    assert bench.planner_settings("ppo+filter@horizon=40:p=0.8:certify=false") == (
        "ppo+filter", {"horizon": 40, "p": 0.8, "certify": False})
    assert bench.planner_settings("smpc@solver=piqp") == ("smpc", {"solver": "piqp"})
    for bad in ("ppo+filter@horizon", "ppo+filter@=40", "smpc@p=0.9:horizon"):
        with pytest.raises(ValueError, match="key=value"):
            bench.planner_settings(bad)


def _episode(solves):
    kinds = ["certified", "pass", "filtered", "fallback"]
    return {"seed": 1, "steps": 4, "cpu": [1e-3, 2e-3, 5e-3, 9e-3],
            "wall": [1e-3, 2e-3, 5e-3, 9e-3], "kinds": kinds, "solves": solves, "plans": 4,
            "distances": [0.1, 0.2], "collision": False, "collision_at_fault": False,
            "bound_violation": False, "ret": 1.0}


def test_outcome_rows_give_solves_only_where_they_were_counted(bench):
    rows = bench._row("Crosswind", "ppo+filter@horizon=40", "this", [_episode([0, 1, 2, 3])],
                      True)
    assert len(rows) == 5  # the cell, then one row per outcome seen
    assert "| 50.0% | 25.0% |" in rows[0]  # modified and fallback shares: a filter's row
    assert "fallback steps (1; QP solves median 3, max 3)" in rows[4]
    old = bench._row("Crosswind", "ppo+filter", "ref", [_episode([float("nan")] * 4)], True)
    assert "fallback steps (1) |" in old[4] and "QP solves" not in "".join(old)


def test_unknown_settings_and_refused_values_are_named(bench):
    assert bench.settings_problem({"horizon": 40, "certify": False}, filtered=True) is None
    assert "unknown setting(s) horizn" in bench.settings_problem({"horizn": 40}, True)
    assert "certify" in bench.settings_problem({"certify": False}, filtered=False)
    assert "horizon" in bench.settings_problem({"horizon": "abc"}, True)
