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
    "test_failing_episode_is_recorded_and_the_run_continues",
    "test_report_has_every_metric_and_figure",
    # test_report.py
    "test_report_with_rates_at_0_and_1_does_not_crash",
    "test_one_agent_has_the_same_colour_in_two_figures",
    "test_agents_are_ranked_on_at_fault_collisions",
    # test_rl.py
    "test_readme_checkpoint_table_is_reproduced",
    "test_short_training_improves_on_fixed_seeds",
    "test_stopped_run_resumes_from_its_checkpoint",
    "test_sac_resume_restores_the_replay_buffer_without_pickles",
    "test_tensorboard_eval_points_are_the_curve_points",
    "test_saved_model_reloads_and_predicts_identically",
    "test_checkpoint_for_other_env_or_layout_is_refused",
    "test_malicious_checkpoint_files_are_refused_and_run_nothing",
    "test_resume_continues_only_the_same_run_and_a_finished_one_is_not_redone",
    "test_missing_rl_extra_gives_one_clear_line",
    "test_shipped_checkpoints_load_and_run",  # every shipped checkpoint, one episode each
    "test_rl_agent_without_the_rl_extra_is_refused_before_running",  # a subprocess
    # test_rate_action.py
    "test_rate_policy_checkpoint_round_trip",
    # test_safety_filter.py
    "test_a_random_policy_behind_the_filter_collides_no_more_than_the_smpc",
    "test_an_action_into_the_obstacle_is_modified_into_a_feasible_plan",
    "test_a_safe_action_passes_bit_for_bit",
    # test_faults.py
    "test_fresh_deletes_only_what_the_bench_wrote",
    "test_a_corrupt_manifest_is_a_named_error",
    "test_sb3_reaches_the_rounded_budget_exactly_for_every_sampled_rollout",
    "test_fresh_on_a_folder_in_use_deletes_nothing",
    # test_vehicle.py
    "test_shipped_mismatch_files_regenerate",
    # test_inputs.py
    "test_a_reused_smpc_agent_acts_like_a_fresh_one_without_reset",
    # test_traffic.py
    "test_follower_brakes_when_the_ego_brakes",
    "test_estimate_noise_writes_under_out_and_never_into_the_package",
    # test_benchmark.py (a fixture runs a suite), test_planner.py, test_envs.py, test_geometry.py,
    # test_vehicle.py, test_rl.py: Monte Carlo and brute-force references
    "test_other_suite_is_never_mixed_into_a_resumed_run",
    "test_shipped_suites_validate",
    "test_correlated_forecast_error_propagation_matches_monte_carlo",
    "test_evaluate_policy_runs_ppo_sac_and_smpc_alike",
    "test_forecast_std_covers_every_error_the_env_draws",
    "test_overlap_matches_highway_env_sat_near_touching",
    "test_signed_distance_matches_minkowski_difference_brute_force",
    "test_linearisation_error_small_and_growing_quadratically",
    # test_readme.py: the first block loads a PPO checkpoint and runs four episodes
    "test_readme_snippet_runs",
}


def _warm_kernels() -> None:
    """Call the compiled kernels most tests need once: the env step in both observation
    layouts, the lane keeper, the SMPC's stage pass and QP helpers, the vector env."""
    import warnings

    import gymnasium as gym
    import numpy as np

    import smpc_gym  # noqa: F401
    from smpc_gym.agents import LaneKeepingAgent, SMPCAgent, rollout

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for version in ("v0", "v1"):
            env = gym.make(f"smpc_gym/StaticObstacle-{version}", max_episode_steps=5)
            rollout(env, LaneKeepingAgent(env), seed=0)
            rollout(env, SMPCAgent(env), seed=0)
            env.close()
        venv = gym.make_vec("smpc_gym/StaticObstacle-v1", num_envs=2,
                            vectorization_mode="vector_entry_point")
        venv.reset(seed=0)
        venv.step(np.zeros((2, 2), np.float32))
        venv.close()


@pytest.fixture(scope="session", autouse=True)
def _compiled_kernels(tmp_path_factory):
    """Compile the numba kernels once per run, before the tests. On a fresh clone they are
    not cached yet (numba ``cache=True`` writes them next to the sources): with parallel
    workers (pytest-xdist) every worker would compile the same kernels at once. One worker
    compiles under a lock shared by the run's workers; the others then load the cache. On a
    warm cache this takes a few seconds. A failure here is left to the tests to report."""
    import fcntl

    lock = tmp_path_factory.getbasetemp().parent / "numba-kernels.lock"
    with open(lock, "w") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            _warm_kernels()
        except Exception:  # noqa: BLE001 - the tests that need the kernels report it
            pass
    yield


def pytest_collection_modifyitems(config, items):
    slow = pytest.mark.slow
    for item in items:
        if item.path.name in SLOW_FILES or getattr(item, "originalname", item.name) in SLOW_TESTS:
            item.add_marker(slow)
