"""``smpc-gym train`` and ``smpc-gym tune``: RL training runs and the hyperparameter search."""

from __future__ import annotations

import argparse
import json
import sys


def _rl_scenario(cmd: str, env: str) -> tuple[str, str, dict] | None:
    """(short name, env id, kwargs) of ``--env``, or None after printing why not (a bad name,
    or the rl extra missing)."""
    import smpc_gym  # noqa: F401

    from ..benchmark.suite import scenario_entry

    try:
        name, entry = scenario_entry(env)
        from ..agents.rl import require_sb3

        require_sb3()
    except ValueError as exc:
        print(f"{cmd}: --env: {exc}", file=sys.stderr)
        return None
    except ImportError as exc:
        print(exc, file=sys.stderr)
        return None
    return name, entry["id"], entry["kwargs"]


def train(args: argparse.Namespace) -> int:
    found = _rl_scenario("train", args.env)
    if found is None:
        return 2
    from ..agents.training import TrainingRun, train_many
    from ..agents.validation import check_hyperparams_file, parse_seeds
    from ..benchmark.store import FolderLocked

    name, env_id, env_kwargs = found
    common = dict(timesteps=args.timesteps, n_envs=args.n_envs, eval_freq=args.eval_freq,
                  hyperparams=args.hyperparams, env_kwargs=env_kwargs, scenario=name)
    if args.cost_budget is not None:
        common["cost_budget"] = args.cost_budget
    try:
        if args.hyperparams:
            check_hyperparams_file(args.hyperparams, env_id)
        if args.seeds:
            seeds = parse_seeds(args.seeds)
            train_many(args.algo, env_id, seeds, args.out or f"runs/curves_{args.algo}_{name}",
                       workers=args.workers, backend=args.backend,
                       progress=not args.no_progress, extend=args.extend, **common)
            return 0
        run = TrainingRun(args.algo, env_id, seed=args.seed,
                          out=args.out or f"runs/{args.algo}_{name}_s{args.seed}",
                          progress=not args.no_progress, extend=args.extend, **common)
        res = run.run()
    except (ValueError, FileNotFoundError, ImportError, ConnectionError, FolderLocked) as exc:
        print(f"train: {exc}", file=sys.stderr)
        return 2
    print(f"{args.algo} on {name} ({env_id}): eval return {res['return']:.1f} +- "
          f"{res['return_std']:.1f}, cost {res['cost']:.1f}, collision rate "
          f"{res['collision_rate']:.2f}, {res['steps_per_s']:.0f} env steps/s -> {run.out}")
    return 0


def tune(args: argparse.Namespace) -> int:
    found = _rl_scenario("tune", args.env)
    if found is None:
        return 2
    try:
        import optuna  # noqa: F401

        from ..agents.tuning import tune
    except ImportError as exc:
        print(f"tune needs optuna: pip install 'smpc-gym[rl]' ({exc})", file=sys.stderr)
        return 2
    from ..benchmark.store import FolderLocked

    name, env_id, env_kwargs = found
    try:
        res = tune(args.algo, env_id, args.trials, args.timesteps,
                   args.out or f"runs/tune_{args.algo}_{name}", env_kwargs=env_kwargs,
                   log=lambda m: print(m, file=sys.stderr))
    except (ValueError, FileNotFoundError, FolderLocked) as exc:
        print(f"tune: {exc}", file=sys.stderr)
        return 2
    print(json.dumps({k: v for k, v in res.items() if k != "entry"}, indent=1))
    return 0
