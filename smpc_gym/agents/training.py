"""``smpc-gym train``: reproducible SB3 training with seeded evaluation, resumable checkpoints
and learning curves against the SMPC and MPC on the same evaluation seeds."""

from __future__ import annotations

import csv
import json
import os
import shutil
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from .. import registry
from ..envs.wrappers import InputRateAction
from .curves import CURVE_FIELDS, CURVE_SEEDS, plot_learning_curves, reference_lines
from .rl import (
    EpisodeCost,
    RLAgent,
    env_layout,
    evaluate_on_seeds,
    layout_signature,
    literal_call,
    load_hyperparams,
    require_sb3,
    split_hyperparams,
    uses_rate_action,
)

RUN_FILES = {"curve.csv", "checkpoint", "checkpoint.tmp", "checkpoint.old", "final.json",
             "final.pt", "final.npz", "tb"}
"""What a training run writes into its folder."""
EVALUATIONS = 26
"""Periodic evaluations over a run's budget by default (``eval_freq = budget // EVALUATIONS``).
The plateau rule (:mod:`.plateau`) needs 5 in each of the budget's last two fifths; 26 rather
than 25 keeps the fifths' boundaries between two evaluations, so an evaluation delayed to the
end of its rollout does not cross one."""
MIN_EVAL_FREQ = 1000
"""The default ``eval_freq`` is at least this many env steps: a budget below
``EVALUATIONS * MIN_EVAL_FREQ`` is evaluated fewer times (cheap test-sized runs)."""


def _obs_stats(venv) -> tuple[np.ndarray | None, np.ndarray | None, float, float, float | None]:
    from stable_baselines3.common.vec_env import VecNormalize

    if isinstance(venv, VecNormalize):
        return (venv.obs_rms.mean.copy(), venv.obs_rms.var.copy(), float(venv.clip_obs),
                float(venv.epsilon), float(venv.obs_rms.count))
    return None, None, 10.0, 1e-8, None


def _callback_class():
    from stable_baselines3.common.callbacks import BaseCallback

    class SeededEvaluation(BaseCallback):
        """Every ``eval_freq`` env steps: evaluate deterministically on fixed seeds, log to
        TensorBoard (eval/return, eval/cost, eval/collision_rate), append to the curve CSV,
        and write a resumable checkpoint (model, normalisation, replay buffer for SAC)."""

        def __init__(self, run, eval_freq: int):
            super().__init__()
            self.run, self.eval_freq = run, eval_freq
            self._next = 0

        def _on_training_start(self) -> None:
            self._next = (self.num_timesteps // self.eval_freq + 1) * self.eval_freq

        def _on_rollout_start(self) -> None:  # after the previous update
            if self.num_timesteps >= self._next:
                while self._next <= self.num_timesteps:
                    self._next += self.eval_freq
                self.run.evaluate(self.model)
                self.run.checkpoint(self.model)

        def _on_step(self) -> bool:
            return True

    return SeededEvaluation


class TrainingRun:
    """One (algo, env, seed) training run writing into ``out``. It evaluates the untrained
    policy, then every ``eval_freq`` env steps (default: ``timesteps // EVALUATIONS``, at least
    ``MIN_EVAL_FREQ``; each after the update of the rollout in which it falls due) and at the
    end, each time one deterministic episode per seed of ``eval_seeds`` (default
    :data:`~smpc_gym.agents.curves.CURVE_SEEDS`)."""

    def __init__(self, algo: str, env_id: str, seed: int = 0, timesteps: int | None = None,
                 n_envs: int | None = None, out: str | Path | None = None,
                 eval_freq: int | None = None, eval_seeds: tuple[int, ...] = CURVE_SEEDS,
                 hyperparams: str | Path | None = None, env_kwargs: dict | None = None,
                 progress: bool = True, extend: bool = False,
                 cost_budget: float | None = None, scenario: str | None = None):
        require_sb3()
        hp = load_hyperparams(algo, env_id, hyperparams)
        spec = registry.algorithm(algo)
        lagrangian = " / ".join(registry.lagrangian_algorithms())
        if cost_budget is not None:  # PPO-Lagrangian: the budget replaces the preset's
            if not spec.lagrangian:
                quoted = " / ".join(repr(a) for a in registry.lagrangian_algorithms())
                raise ValueError(f"cost_budget is for algo {quoted}, not {algo!r}")
            lag = hp.get("lagrangian") or {}
            lag = literal_call(lag) if isinstance(lag, str) else dict(lag)
            hp["lagrangian"] = {**lag, "cost_budget": float(cost_budget)}
        self.algo_kwargs, n_ts, n_env, self.norm_kw = split_hyperparams(hp)
        self.policy = self.algo_kwargs.pop("policy", "MlpPolicy")
        lag = self.algo_kwargs.pop("lagrangian", None)
        self.multiplier = None
        if spec.lagrangian:
            from .lagrangian import LagrangianSettings, PIDLagrangian

            self.multiplier = PIDLagrangian(LagrangianSettings(**(lag or {})))
        elif lag is not None:
            raise ValueError(f"'lagrangian' settings are for --algo {lagrangian}, not "
                             f"{algo!r}")
        self.algo, self.env_id, self.seed = algo, env_id, int(seed)
        for name, v in (("timesteps", timesteps), ("n_envs", n_envs), ("eval_freq", eval_freq)):
            if v is not None and (isinstance(v, bool) or int(v) != v or v < 1):
                raise ValueError(f"{name} must be an integer >= 1 (or None for the preset's), "
                                 f"got {v!r}")
        self.timesteps = int(n_ts if timesteps is None else timesteps)
        self.n_envs = int(n_env if n_envs is None else n_envs)
        self.env_kwargs = dict(env_kwargs or {})
        self.eval_seeds = tuple(eval_seeds)
        self.eval_freq = int(eval_freq if eval_freq is not None else
                             max(self.timesteps // EVALUATIONS, MIN_EVAL_FREQ))
        self._eval_freq_given = eval_freq is not None
        self.scenario = scenario
        """The scenario name the run was asked for (a preset may add ``env_kwargs`` to its
        id); None: the id itself. It names the run in ``command`` and the default folder."""
        name = run_name(env_id, scenario)
        self.out = Path(out or f"runs/{algo}_{name}_s{seed}")
        self.progress = progress
        self.extend = bool(extend)
        self.hp = hp
        self.cost_budget = cost_budget
        self.hyperparams_file = None if hyperparams is None else str(hyperparams)
        self.budgets = [self.timesteps]
        """The budgets the run was trained to, in order: one, or one more per ``extend``
        (read from the checkpoint by :meth:`previous`)."""
        self.rate_action = uses_rate_action(hp)
        self._writer = None
        self._t_wall = 0.0
        self._t0 = 0.0

    # --- pieces ---------------------------------------------------------------------------
    def make_env(self):
        from stable_baselines3.common.env_util import make_vec_env
        from stable_baselines3.common.vec_env import VecNormalize

        import smpc_gym  # noqa: F401 - registry

        venv = make_vec_env(_CostEnvFactory(self.env_id), n_envs=self.n_envs, seed=self.seed,
                            env_kwargs=self.env_kwargs,
                            wrapper_class=InputRateAction if self.rate_action else None,
                            monitor_kwargs={"info_keywords": ("episode_cost",
                                                              "episode_collision")})
        self.penalty_env = None
        if self.multiplier is not None:  # below the normalisation: it sees the env's reward
            from .lagrangian import wrap_cost_penalty

            venv = self.penalty_env = wrap_cost_penalty(venv)
        if self.norm_kw is not None:
            venv = VecNormalize(venv, **self.norm_kw)
        return venv

    def agent_view(self, model) -> RLAgent:
        venv = model.get_env()
        mean, var, clip, eps, count = _obs_stats(venv)
        rates = venv.get_attr("rates", [0])[0] if self.rate_action else None
        return RLAgent(model, mean, var, clip, eps, obs_count=count, input_rates=rates)

    def evaluate(self, model) -> dict[str, float]:
        res = evaluate_on_seeds(self.agent_view(model).predict, self.env_id, self.eval_seeds,
                                self.env_kwargs)
        buf = list(getattr(model, "ep_info_buffer", []) or [])
        res["train_return"] = float(np.mean([e["r"] for e in buf])) if buf else float("nan")
        res["train_cost"] = float(np.mean([e.get("episode_cost", np.nan) for e in buf])) \
            if buf else float("nan")
        res["timesteps"] = int(model.num_timesteps)
        res["lagrange_multiplier"] = (self.multiplier.value if self.multiplier is not None
                                      else float("nan"))
        res["wall_time"] = self._t_wall + (time.perf_counter() - self._t0)
        self._log_tensorboard(res)
        path = self.out / "curve.csv"
        new = not path.is_file()
        with path.open("a", newline="") as f:
            w = csv.DictWriter(f, fieldnames=CURVE_FIELDS, extrasaction="ignore")
            if new:
                w.writeheader()
            w.writerow(res)
            f.flush()
            os.fsync(f.fileno())
        return res

    def _log_tensorboard(self, res: dict[str, Any]) -> None:
        """eval/* scalars at exactly the curve's timesteps (own writer under tb/eval, so they
        are neither delayed to SB3's next dump nor missing the first and last points)."""
        try:
            from torch.utils.tensorboard import SummaryWriter
        except ImportError:  # tensorboard not installed: curve.csv only
            return
        if self._writer is None:
            self._writer = SummaryWriter(str(self.out / "tb" / "eval"))
        for k in ("return", "cost", "collision_rate", "train_cost"):
            self._writer.add_scalar(f"eval/{k}", res[k], res["timesteps"])
        self._writer.flush()

    def identity(self) -> dict[str, Any]:
        """What makes two invocations the same run (a resume must match all of it)."""
        return {"algo": self.algo, "env_id": self.env_id, "seed": self.seed,
                "env_kwargs": self.env_kwargs, "hyperparams": self.hp, "n_envs": self.n_envs,
                "eval_freq": self.eval_freq, "eval_seeds": list(self.eval_seeds),
                "layout": layout_signature(env_layout(self.env_id))}

    def previous(self) -> dict[str, Any] | None:
        """The checkpoint's metadata if ``out`` holds this same run; refuses another run (naming
        what differs) and another budget unless ``extend`` asks for a larger one. An
        extension without an explicit ``eval_freq`` keeps the run's evaluation schedule (the
        default one follows the budget)."""
        path = self.out / "checkpoint" / "model.json"
        if not path.is_file():
            return None
        meta = json.loads(path.read_text())
        old = meta.get("run") or {}
        recorded = old.get("eval_freq")
        if (self.extend and not self._eval_freq_given and isinstance(recorded, int)
                and not isinstance(recorded, bool) and recorded >= 1):
            self.eval_freq = recorded
        new = json.loads(json.dumps(self.identity()))
        diffs = [f"{k}: {old.get(k)!r} there, {new[k]!r} here" for k in new
                 if old.get(k) != new[k]]
        if diffs:
            raise ValueError(f"{self.out} holds another run ({'; '.join(diffs)}); refusing to "
                             "resume it: use another --out")
        budget, done = int(meta.get("budget", -1)), int(meta.get("timesteps", 0))
        if budget != self.timesteps:
            if not self.extend or self.timesteps < max(done, budget):
                raise ValueError(f"{self.out} is a run with a budget of {budget} timesteps "
                                 f"({done} done); this one asks for {self.timesteps}: pass "
                                 "--extend to continue it to a larger budget, or use another "
                                 "--out")
        # a checkpoint written before ``budgets`` was recorded counts as one budget
        earlier = [int(b) for b in meta.get("budgets") or [budget]]
        self.budgets = earlier + ([self.timesteps] if self.timesteps != earlier[-1] else [])
        return meta

    def command(self) -> str:
        """The ``smpc-gym train`` invocations that train the run's budgets in order: the first
        budget, then one ``--extend`` per larger budget it was continued to, joined by ``&&``,
        each with the run's ``--eval-freq`` and ``--n-envs``. They give the run's learning-rate
        schedule and evaluations (default evaluation seeds and ``--out``; a leg interrupted
        and resumed restarts its envs, so its episodes differ). ``env_kwargs`` reach the CLI
        only through a scenario preset: a run built with ``env_kwargs`` and no ``scenario``
        has no CLI equivalent, its kwargs are in the metadata."""
        base = (f"smpc-gym train --algo {self.algo} --env {self.scenario or self.env_id} "
                f"--seed {self.seed} --n-envs {self.n_envs} --eval-freq {self.eval_freq}")
        if self.cost_budget is not None:
            base += f" --cost-budget {float(self.cost_budget)!r}"
        if self.hyperparams_file is not None:
            base += f" --hyperparams {self.hyperparams_file}"
        first, *later = self.budgets
        return " && ".join([f"{base} --timesteps {first}",
                            *(f"{base} --timesteps {b} --extend" for b in later)])

    def meta(self, model) -> dict[str, Any]:
        import stable_baselines3

        return {"algo": self.algo, "env_id": self.env_id, "seed": self.seed,
                "run": self.identity(), "budget": self.timesteps,
                "timesteps": int(model.num_timesteps), "env_kwargs": self.env_kwargs,
                "hyperparams": self.hp, "sb3": stable_baselines3.__version__,
                **({"lagrangian": self.multiplier.state()} if self.multiplier else {}),
                "wall_time": self._t_wall + (time.perf_counter() - self._t0),
                "budgets": list(self.budgets), "command": self.command()}

    def checkpoint(self, model) -> None:
        """Resumable, weights-only state in ``out/checkpoint`` (:mod:`.weights`): written to a
        temporary folder, then renamed."""
        from .weights import save_state

        tmp = self.out / "checkpoint.tmp"
        shutil.rmtree(tmp, ignore_errors=True)
        self.agent_view(model).save(tmp / "model", self.meta(model))
        save_state(tmp, self.algo, model)
        final = self.out / "checkpoint"
        if final.exists():
            old = self.out / "checkpoint.old"
            shutil.rmtree(old, ignore_errors=True)
            final.rename(old)
            tmp.rename(final)
            shutil.rmtree(old, ignore_errors=True)
        else:
            tmp.rename(final)

    def _new_model(self, venv):
        cls = registry.algorithm(self.algo).model_class()
        return cls(self.policy, venv, seed=self.seed, device="cpu", verbose=0,
                   tensorboard_log=str(self.out / "tb"), **self.algo_kwargs)

    def _resume(self, venv):
        """Rebuild the model from our hyperparameters and load the checkpoint's tensors and
        counters into it (nothing is unpickled; a ``*.pkl`` in the folder is ignored)."""
        from .weights import load_checkpoint, load_state

        ck = self.out / "checkpoint"
        if self.previous() is None:
            return None, venv
        policy, meta, stats = load_checkpoint(ck / "model")
        if (stats is None) != (self.norm_kw is None):
            raise ValueError(f"{ck}: observation normalisation "
                             f"{'off' if stats is None else 'on'} in the checkpoint, "
                             f"{'off' if self.norm_kw is None else 'on'} in this run")
        if stats is not None:
            venv.obs_rms.mean, venv.obs_rms.var = stats["mean"], stats["var"]
            venv.obs_rms.count = float(stats.get("count", 1e4))
        model = self._new_model(venv)
        model.policy.load_state_dict(policy.state_dict())
        load_state(ck, self.algo, model)
        self._t_wall = float(meta.get("wall_time", 0.0))
        if self.multiplier is not None and "lagrangian" in meta:
            self.multiplier.load(meta["lagrangian"])
        # the curve keeps only rows up to the checkpoint (later ones are re-done)
        path = self.out / "curve.csv"
        if path.is_file():
            with path.open() as f:
                rows = [r for r in csv.DictReader(f) if int(r["timesteps"]) <= model.num_timesteps]
            with path.open("w", newline="") as f:
                w = csv.DictWriter(f, fieldnames=CURVE_FIELDS, restval="nan")
                w.writeheader()
                w.writerows(rows)
        return model, venv

    # --- the run --------------------------------------------------------------------------
    def run(self) -> dict[str, Any]:
        """Train (resuming from ``out/checkpoint`` if present); returns the final evaluation.
        The run folder is held exclusively (:class:`~smpc_gym.benchmark.store.FolderLock`):
        a second run into it is refused, naming the first."""
        from ..benchmark.store import FolderLock, refuse_foreign

        with FolderLock(self.out, "train"):
            refuse_foreign(self.out, RUN_FILES, ignore=(".trial.lock", "hyperparams.yaml"),
                           what="training run")
            return self._run()

    def _run(self) -> dict[str, Any]:
        import torch

        torch.set_num_threads(1)
        prev = self.previous()
        final_path = self.out / "final.json"
        if prev is not None and prev.get("timesteps", 0) >= self.timesteps and \
                final_path.is_file():
            done = json.loads(final_path.read_text())
            if "evaluation" in done and done.get("timesteps", -1) >= self.timesteps:
                print(f"{self.out}: already finished ({done['timesteps']} timesteps); nothing "
                      "to do (pass --extend with a larger --timesteps to continue)",
                      file=sys.stderr)
                return dict(done["evaluation"])
        self.out.mkdir(parents=True, exist_ok=True)
        venv = self.make_env()
        model, venv = self._resume(venv)
        resumed = model is not None
        if model is None:
            model = self._new_model(venv)
            # a run that died before its first checkpoint starts over: its curve too
            (self.out / "curve.csv").unlink(missing_ok=True)
        self._t0 = time.perf_counter()
        remaining = self.timesteps - model.num_timesteps
        if not resumed:
            self.evaluate(model)  # the untrained policy: the curve's first point
        if remaining > 0:
            cb = [_callback_class()(self, self.eval_freq)]
            if self.multiplier is not None:
                from .lagrangian import multiplier_callback

                cb.append(multiplier_callback(self.multiplier, self.penalty_env))
            model.learn(remaining, callback=cb, reset_num_timesteps=not resumed,
                        tb_log_name="run", progress_bar=self.progress)
        final = self.evaluate(model)
        final["steps_per_s"] = model.num_timesteps / max(self._t_wall + time.perf_counter()
                                                          - self._t0, 1e-9)
        self.agent_view(model).save(self.out / "final", {**self.meta(model),
                                                         "evaluation": final})
        self.checkpoint(model)
        venv.close()
        if self._writer is not None:
            self._writer.close()
            self._writer = None
        return final


class _CostEnvFactory:
    """Picklable ``make_vec_env`` factory: the env with :class:`EpisodeCost` under Monitor."""

    def __init__(self, env_id: str):
        self.env_id = env_id

    def __call__(self, **kwargs: Any):
        import gymnasium as gym

        import smpc_gym  # noqa: F401

        return EpisodeCost(gym.make(self.env_id, **kwargs))


def train_task(kwargs: dict[str, Any]) -> dict[str, Any]:
    """Executor task: one training run (module-level so process pools and Ray can ship it)."""
    return TrainingRun(**kwargs).run()


def _steps_done(folder: Path) -> int:
    """Env steps of the latest evaluation in ``folder/curve.csv`` (0 before the first)."""
    try:
        with (folder / "curve.csv").open(newline="") as f:
            rows = list(csv.DictReader(f))
        return int(rows[-1]["timesteps"]) if rows else 0
    except (OSError, KeyError, ValueError):
        return 0


def run_name(env_id: str, scenario: str | None = None) -> str:
    """The name of a run's scenario in folder names: the scenario preset's (``StaticObstacle_
    noisy``) when given, else the id's without namespace and version (``StaticObstacle``)."""
    if scenario:
        return scenario.split("/")[-1].split("-v")[0]
    return env_id.split("/")[-1].split("-")[0]


def train_many(algo: str, env_id: str, seeds: list[int], out: str | Path, workers: int = 1,
               backend: str = "process", references: bool = True, progress: bool = True,
               poll_s: float = 2.0, **kwargs: Any) -> list[dict[str, Any]]:
    """Several seeds through the shared executor, then the learning-curve figures. A progress
    bar in env steps (summed over the runs, read from each run's ``curve.csv`` at every
    evaluation) runs while they train. ``out`` is held exclusively, as is each run's folder
    inside it; a seed given twice is refused (both runs would write one folder)."""
    from ..benchmark.store import FolderLock, refuse_foreign

    dup = sorted({s for s in seeds if list(seeds).count(s) > 1})
    if dup:
        raise ValueError(f"seeds {dup} given more than once: each seed is one run folder; "
                         "give each seed once")
    out = Path(out)
    with FolderLock(out, "train"):
        refuse_foreign(out, {"references.json", "curves_summary.csv",
                             "learning_curves_vs_steps.png", "learning_curves_vs_time.png",
                             *(p.parent.name for p in out.glob("*/curve.csv")),
                             *(p.parent.name for p in out.glob("*/.lock"))},
                       what="learning-curve")
        return _train_many(algo, env_id, seeds, out, workers, backend, references, progress,
                           poll_s, **kwargs)


def _train_many(algo: str, env_id: str, seeds: list[int], out: Path, workers: int,
                backend: str, references: bool, progress: bool, poll_s: float,
                **kwargs: Any) -> list[dict[str, Any]]:
    from concurrent.futures import FIRST_COMPLETED, wait

    from tqdm import tqdm

    from ..executor import make_executor

    name = run_name(env_id, kwargs.get("scenario"))
    tasks = [dict(algo=algo, env_id=env_id, seed=s, out=out / f"{algo}_{name}_s{s}",
                  progress=False, **kwargs) for s in seeds]
    per_run = kwargs.get("timesteps") or split_hyperparams(
        load_hyperparams(algo, env_id, kwargs.get("hyperparams")))[1]
    bar = tqdm(total=int(per_run) * len(tasks), unit="step", unit_scale=True,
               desc=f"train {algo} {name} x{len(tasks)} seeds", disable=not progress,
               file=sys.stderr)
    ex = make_executor(backend, workers)
    try:
        futures = {ex.submit(train_task, t): t for t in tasks}
        results: dict[int, dict[str, Any]] = {}
        pending = set(futures)
        while pending:
            done, pending = wait(pending, timeout=poll_s, return_when=FIRST_COMPLETED)
            for fut in done:
                t = futures[fut]
                res = results[t["seed"]] = fut.result()
                bar.write(f"seed {t['seed']}: return {res['return']:.1f}, cost "
                          f"{res['cost']:.1f}, collisions {res['collision_rate']:.2f}, "
                          f"{res['steps_per_s']:.0f} steps/s", file=sys.stderr)
            steps = sum(int(per_run) if results.get(t["seed"]) else _steps_done(t["out"])
                        for t in tasks)
            bar.update(min(steps, bar.total) - bar.n)
    finally:
        ex.shutdown()
        bar.close()
    if references and not (out / "references.json").is_file():
        refs = reference_lines(env_id, kwargs.get("eval_seeds", CURVE_SEEDS),
                               kwargs.get("env_kwargs"))
        (out / "references.json").write_text(json.dumps(refs, indent=1))
    plot_learning_curves(out)
    return [results[t["seed"]] for t in tasks]
