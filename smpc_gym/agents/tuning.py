"""``smpc-gym tune``: a small Optuna search of PPO / SAC hyperparameters with our own env.

Each trial is one :class:`~.training.TrainingRun` with sampled hyperparameters, evaluated on
*validation* seeds (disjoint from the benchmark's evaluation seeds, so the search never sees
the seeds the tables are measured on). The objective is the mean evaluation return over the
last three evaluations (it rewards a policy that stays good, not one lucky evaluation); a
median pruner stops trials that fall behind. Several processes may run the same study at once:
the storage is Optuna's journal file, safe under concurrent writers.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import yaml

from .rl import load_hyperparams
from .training import TrainingRun

VALIDATION_SEEDS = tuple(range(20000, 20010))
"""Seeds of the search's evaluations (the benchmark evaluates on ``EVAL_SEEDS``, 10000+)."""


def sample_ppo(trial) -> dict[str, Any]:
    """PPO search space (rl-zoo's, narrowed to what matters for a 163-dim, 2-input task)."""
    n_steps = trial.suggest_categorical("n_steps", [128, 256, 512])
    return {
        "learning_rate": trial.suggest_float("learning_rate", 1e-4, 1e-3, log=True),
        "n_steps": n_steps,
        "batch_size": trial.suggest_categorical("batch_size", [128, 256, 512]),
        "n_epochs": trial.suggest_categorical("n_epochs", [5, 10, 20]),
        "gamma": trial.suggest_categorical("gamma", [0.98, 0.99, 0.995]),
        "gae_lambda": trial.suggest_categorical("gae_lambda", [0.9, 0.95, 0.98]),
        "clip_range": trial.suggest_categorical("clip_range", [0.1, 0.2, 0.3]),
        "ent_coef": trial.suggest_float("ent_coef", 1e-8, 1e-2, log=True),
        "policy_kwargs": "dict(net_arch=[{0}, {0}], log_std_init={1})".format(
            trial.suggest_categorical("width", [64, 128, 256]),
            trial.suggest_categorical("log_std_init", [-2.0, -1.0, 0.0])),
    }


def sample_sac(trial) -> dict[str, Any]:
    """SAC search space; the replay ratio (n_envs, train_freq, gradient_steps) is fixed by the
    preset from measured throughput, so the search cannot buy return with compute. The reward
    prices steering rate and jerk, so white exploration noise is expensive here: the space
    includes gSDE (state-dependent, temporally correlated noise) and a lower entropy target.
    Trials keep the preset's ``env_wrapper`` (the input-rate action); the shipped search ran
    before it, on the env's absolute commands."""
    target = trial.suggest_categorical("target_entropy", ["auto", "-4", "-8"])
    return {
        "learning_rate": trial.suggest_float("learning_rate", 1e-4, 1e-3, log=True),
        "batch_size": trial.suggest_categorical("batch_size", [128, 256]),
        "gamma": trial.suggest_categorical("gamma", [0.98, 0.99]),
        "tau": trial.suggest_categorical("tau", [0.005, 0.02]),
        "ent_coef": trial.suggest_categorical("ent_coef", ["auto", "auto_0.1"]),
        "target_entropy": target if target == "auto" else float(target),
        "use_sde": trial.suggest_categorical("use_sde", [False, True]),
        "policy_kwargs": "dict(net_arch=[{0}, {0}], log_std_init={1})".format(
            trial.suggest_categorical("width", [64, 128]),
            trial.suggest_categorical("log_std_init", [-3.0, -1.0])),
    }


SAMPLERS = {"ppo": sample_ppo, "sac": sample_sac}


class _PrunedRun(TrainingRun):
    """A training run that reports each evaluation to the trial and stops when pruned."""

    def __init__(self, trial, **kwargs: Any):
        super().__init__(**kwargs)
        self.trial, self.returns = trial, []

    def evaluate(self, model) -> dict[str, float]:
        import optuna

        res = super().evaluate(model)
        self.returns.append(res["return"])
        step = int(res["timesteps"])
        if step > 0:
            self.trial.report(res["return"], step)
            if self.trial.should_prune():
                raise optuna.TrialPruned()
        return res


def trials_table(study) -> str:
    """The study's trials as a markdown table: state, objective (a pruned trial: its last
    report), env steps reached and the sampled parameters."""
    keys = sorted({k for t in study.trials for k in t.params})
    lines = ["| trial | state | objective | env steps reached | " + " | ".join(keys) + " |",
             "|" + "---|" * (4 + len(keys))]
    for t in study.trials:
        step = max(t.intermediate_values) if t.intermediate_values else 0
        value = "" if t.value is None else f"{t.value:.1f}"
        if t.state.name == "PRUNED" and t.intermediate_values:
            value = f"{t.intermediate_values[step]:.1f} (last report)"
        params = [f"{v:.3g}" if isinstance(v, float) else str(v)
                  for v in (t.params.get(k, "") for k in keys)]
        lines.append(f"| {t.number} | {t.state.name.lower()} | {value} | {step:,} | "
                     + " | ".join(params) + " |")
    return "\n".join(lines) + "\n"


def tune(algo: str, env_id: str, trials: int, timesteps: int, out: str | Path,
         env_kwargs: dict | None = None, seed: int = 0) -> dict[str, Any]:
    """Run trials of the study in ``out`` until it holds ``trials`` finished or pruned ones
    (other processes may share it); write ``out/best.yaml``, ``out/best.json`` and
    ``out/trials.md`` and return the best entry."""
    import optuna  # imported here: the module loads without it, tune() needs it
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    storage = JournalStorage(JournalFileBackend(str(out / "journal.log")))
    study = optuna.create_study(
        study_name=f"{algo}_{env_id}", storage=storage, direction="maximize",
        load_if_exists=True, sampler=optuna.samplers.TPESampler(n_startup_trials=5),
        pruner=optuna.pruners.MedianPruner(n_startup_trials=4, n_warmup_steps=timesteps // 3))
    base = load_hyperparams(algo, env_id)

    def objective(trial) -> float:
        hp = {**base, **SAMPLERS[algo](trial), "n_timesteps": timesteps}
        folder = out / f"trial_{trial.number:03d}"
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / "hyperparams.yaml"
        path.write_text(yaml.safe_dump({env_id: hp}))
        run = _PrunedRun(trial, algo=algo, env_id=env_id, seed=seed, out=folder,
                         eval_freq=max(timesteps // 8, 1000), eval_seeds=VALIDATION_SEEDS,
                         hyperparams=path, env_kwargs=env_kwargs, progress=False)
        run.run()
        return float(sum(run.returns[-3:]) / len(run.returns[-3:]))

    counted = (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED)
    study.optimize(objective, callbacks=[optuna.study.MaxTrialsCallback(trials, states=counted)])
    best = study.best_trial
    entry = yaml.safe_load((out / f"trial_{best.number:03d}" / "hyperparams.yaml").read_text())
    summary = {"algo": algo, "env_id": env_id, "timesteps_per_trial": timesteps,
               "trials": len([t for t in study.trials if t.state in counted]),
               "best_value": best.value, "best_params": best.params, "best_trial": best.number,
               "validation_seeds": list(VALIDATION_SEEDS)}
    (out / "best.json").write_text(json.dumps(summary, indent=1))
    (out / "best.yaml").write_text(yaml.safe_dump(entry))
    (out / "trials.md").write_text(trials_table(study))
    return {**summary, "entry": entry[env_id]}
