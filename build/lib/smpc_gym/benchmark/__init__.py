"""The SMPC-vs-RL benchmark: suites, an executor-agnostic runner, metrics and the report."""

from .metrics import METRICS, aggregate, episode_metrics
from .report import write_report
from .runner import read_rows, run_episode, run_suite
from .suite import DEFAULT_SUITE, Suite, load_suite

__all__ = ["DEFAULT_SUITE", "METRICS", "Suite", "aggregate", "episode_metrics", "load_suite",
           "read_rows", "run_episode", "run_suite", "write_report"]
