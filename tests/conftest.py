"""Test-suite settings.

* Hypothesis draws the same examples on every run (CI must not depend on a lucky draw; a
  failing example found locally stays reproducible).
* Tiers: a test is ``slow`` when it trains, spawns processes, builds a wheel, starts Ray or
  runs closed-loop episodes for seconds. ``make check`` deselects ``slow`` and ``expensive``
  (the edit loop, under a minute on a warm venv); ``make test`` runs everything but
  ``expensive``. The slow ones are listed here, by file or by test name, so the tier of every
  test is visible in one place; a test may also carry ``@pytest.mark.slow`` itself.
"""

import pytest
from hypothesis import settings

settings.register_profile("deterministic", derandomize=True, deadline=None)
settings.load_profile("deterministic")

SLOW_FILES = {
    "test_install.py",  # builds the wheel and a venv, runs bench and train from outside
    "test_workers.py",  # crashing / hanging workers on both backends, Ctrl-C, parent kill
    "test_results_folder.py",  # kill -9 at chosen points, resumed runs
    "test_studies.py",  # every study's quick form
    "test_lagrangian.py",  # PPO-Lagrangian trainings
    "test_tuning.py",  # an Optuna search
    "test_video.py",  # filmed episodes
    "test_highway.py",  # live highway-env traffic and replays
}
SLOW_TESTS = {
    # test_envs.py
    "test_vector_sub_envs_run_the_single_env_episodes_across_autoresets",
    "test_vector_env_matches_batch_semantics_and_autoresets",
    "test_rotated_bodies_and_curved_road_clearance_match_independent_geometry",
    # test_planner.py
    "test_closed_loop_smpc_safer_than_mpc",
    "test_refinement_keeps_the_margin_of_an_accurately_solved_smpc",
    # test_benchmark.py
    "test_same_results_with_two_workers",
    "test_same_results_on_ray",
    "test_killed_run_resumes_to_the_same_table",
    # test_cli.py
    "test_rerun_says_what_it_reused_and_fresh_starts_over",
    "test_multi_seed_training_shows_progress",
    "test_suite_name_records_the_overrides",
    "test_demo_uses_p_0_9_and_prints_its_table_once",
    # test_rl.py
    "test_readme_checkpoint_table_is_reproduced",
}


def pytest_collection_modifyitems(config, items):
    slow = pytest.mark.slow
    for item in items:
        if item.path.name in SLOW_FILES or getattr(item, "originalname", item.name) in SLOW_TESTS:
            item.add_marker(slow)
