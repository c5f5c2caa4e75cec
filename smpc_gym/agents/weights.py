"""Checkpoints that load without unpickling anything.

A checkpoint ``<prefix>`` is three files: ``.pt`` (the policy's ``state_dict``, read with
``torch.load(weights_only=True)``), ``.npz`` (observation-normalisation statistics, read with
``allow_pickle=False``) and ``.json`` (algorithm, policy class and keyword arguments, action
bounds, observation shape, env id, layout, hyperparameters). The policy is rebuilt from the
JSON with our own classes, then the tensors are loaded into it: a crafted file can at worst
give wrong weights, never run code. stable-baselines3 ``.zip`` files (whose ``data`` entry is
cloudpickled) are not read; ``benchmarks/convert_sb3_checkpoints.py`` converts trusted ones.

Training state for ``smpc-gym train`` resume is stored the same way (:func:`save_state`):
optimiser ``state_dict`` s in ``state.pt``, counters in ``state.json``, SAC's replay buffer
in ``replay_buffer.npz``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from .. import registry

FORMAT = "smpc-gym-weights-1"


def policy_classes() -> dict[str, str]:
    """The policy class a checkpoint of each registered algorithm holds (its base's:
    :attr:`smpc_gym.registry.Algorithm.policy_class`)."""
    return {a: registry.algorithm(a).policy_class for a in registry.algorithm_names()}


def base_algo(algo: str) -> str:
    """The SB3 algorithm under registered algorithm ``algo`` (PPO-Lagrangian: ``"ppo"``, PPO
    on a penalised reward); ValueError naming the registered ones for another."""
    return registry.algorithm(algo).base


def _policy_class(algo: str):
    from stable_baselines3.common.policies import ActorCriticPolicy
    from stable_baselines3.sac.policies import SACPolicy

    return {"ppo": ActorCriticPolicy, "sac": SACPolicy}[base_algo(algo)]


def policy_spec(algo: str, model) -> dict[str, Any]:
    """What rebuilds ``model.policy``: class, JSON-able keyword arguments and spaces."""
    kwargs = dict(getattr(model, "policy_kwargs", {}) or {})
    if base_algo(algo) == "ppo":
        kwargs.setdefault("use_sde", bool(getattr(model, "use_sde", False)))
    try:
        json.dumps(kwargs, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"policy_kwargs {kwargs!r} cannot be stored in the weights-only "
                         f"format (only JSON values: numbers, strings, lists): {exc}") from None
    act = model.policy.action_space
    return {"class": registry.algorithm(algo).policy_class, "kwargs": kwargs,
            "observation_shape": list(model.policy.observation_space.shape),
            "action_low": act.low.tolist(), "action_high": act.high.tolist()}


def build_policy(algo: str, spec: dict[str, Any], where: str):
    """A fresh policy of ``spec`` (our classes, our arguments; nothing read is executed)."""
    from gymnasium import spaces

    allowed = policy_classes()
    if algo not in allowed or spec.get("class") != allowed[algo]:
        raise ValueError(f"{where}: policy class {spec.get('class')!r} for algo {algo!r}; "
                         f"allowed: {allowed}")
    from .validation import check_policy_spec

    check_policy_spec(spec, where)  # sizes bounded before any tensor is allocated
    obs = spaces.Box(-np.inf, np.inf, tuple(int(n) for n in spec["observation_shape"]),
                     np.float32)
    act = spaces.Box(np.array(spec["action_low"], np.float32),
                     np.array(spec["action_high"], np.float32))
    try:
        return _policy_class(algo)(obs, act, lambda _: 0.0, **spec["kwargs"])
    except TypeError as exc:
        raise ValueError(f"{where}: policy kwargs {spec['kwargs']!r} rejected: {exc}") from None


def load_tensors(path: Path) -> Any:
    """``torch.load(path, weights_only=True)``: tensors and plain containers only."""
    import pickle

    import torch

    if not path.is_file():
        raise FileNotFoundError(f"{path} not found")
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except (pickle.UnpicklingError, RuntimeError, EOFError, ValueError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ValueError(f"{path}: not a weights-only tensor file, refused ({first})") from None


def save_checkpoint(prefix: Path, algo: str, model, stats: dict[str, Any] | None,
                    meta: dict[str, Any]) -> Path:
    """Write ``prefix.pt`` / ``.npz`` (when ``stats``) / ``.json``; returns the ``.json``."""
    import torch

    prefix = Path(prefix)
    prefix.parent.mkdir(parents=True, exist_ok=True)
    torch.save(model.policy.state_dict(), prefix.with_suffix(".pt"))
    if stats is not None:
        np.savez(prefix.with_suffix(".npz"), **stats)
    full = {"format": FORMAT, **meta, "algo": algo, "policy": policy_spec(algo, model),
            "normalized": stats is not None}
    prefix.with_suffix(".json").write_text(json.dumps(full, indent=1))
    return prefix.with_suffix(".json")


def load_checkpoint(prefix: Path) -> tuple[Any, dict[str, Any], dict[str, Any] | None]:
    """(policy in eval mode, meta, normalisation stats or None) of a weights-only checkpoint."""
    prefix = Path(prefix)
    meta_path = prefix.with_suffix(".json")
    try:
        meta = json.loads(meta_path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{meta_path}: not valid JSON ({exc})") from None
    if meta.get("format") != FORMAT:
        raise ValueError(f"{meta_path}: format {meta.get('format')!r}, expected {FORMAT!r} "
                         "(stable-baselines3 zips are not loaded: they can run code; convert "
                         "trusted ones with benchmarks/convert_sb3_checkpoints.py)")
    policy = build_policy(meta.get("algo"), meta.get("policy", {}), str(meta_path))
    state = load_tensors(prefix.with_suffix(".pt"))
    try:
        policy.load_state_dict(state)
    except (RuntimeError, TypeError, AttributeError) as exc:
        raise ValueError(f"{prefix.with_suffix('.pt')}: weights do not fit the policy of "
                         f"{meta_path.name}: {str(exc).splitlines()[0]}") from None
    policy.set_training_mode(False)
    stats = None
    if meta.get("normalized"):
        with np.load(prefix.with_suffix(".npz"), allow_pickle=False) as z:
            stats = {k: z[k] for k in z.files}
    return policy, meta, stats


# --- resumable training state ----------------------------------------------------------
def _optimizers(algo: str, model) -> dict[str, Any]:
    if base_algo(algo) == "ppo":
        return {"policy": model.policy.optimizer}
    opts = {"actor": model.actor.optimizer, "critic": model.critic.optimizer}
    if getattr(model, "ent_coef_optimizer", None) is not None:
        opts["ent_coef"] = model.ent_coef_optimizer
    return opts


def save_state(folder: Path, algo: str, model) -> None:
    """Optimisers, the step count and (SAC) the replay buffer, weights-only, into ``folder``."""
    import torch

    state: dict[str, Any] = {k: o.state_dict() for k, o in _optimizers(algo, model).items()}
    if getattr(model, "log_ent_coef", None) is not None:
        state["log_ent_coef"] = model.log_ent_coef.detach().clone()
    torch.save(state, folder / "state.pt")
    # SB3's update and episode counters are private (they only feed its logger): not kept
    counters = {"num_timesteps": int(model.num_timesteps)}
    (folder / "state.json").write_text(json.dumps(counters))
    buf = getattr(model, "replay_buffer", None)
    if buf is not None:
        n = buf.buffer_size if buf.full else buf.pos
        arrays = {k: getattr(buf, k)[:n] for k in ("observations", "next_observations",
                                                   "actions", "rewards", "dones", "timeouts")
                  if getattr(buf, k, None) is not None}
        np.savez(folder / "replay_buffer.npz", pos=buf.pos, full=buf.full, **arrays)


def load_state(folder: Path, algo: str, model) -> None:
    """Restore what :func:`save_state` wrote into a freshly built ``model``."""
    import torch

    state = load_tensors(folder / "state.pt")
    for k, opt in _optimizers(algo, model).items():
        opt.load_state_dict(state[k])
    if "log_ent_coef" in state and getattr(model, "log_ent_coef", None) is not None:
        with torch.no_grad():
            model.log_ent_coef.copy_(state["log_ent_coef"])
    counters = json.loads((folder / "state.json").read_text())
    model.num_timesteps = int(counters["num_timesteps"])
    buf = getattr(model, "replay_buffer", None)
    path = folder / "replay_buffer.npz"
    if buf is not None and path.is_file():
        with np.load(path, allow_pickle=False) as z:
            for k in z.files:
                if k not in ("pos", "full"):
                    getattr(buf, k)[: len(z[k])] = z[k]
            buf.pos, buf.full = int(z["pos"]), bool(z["full"])
