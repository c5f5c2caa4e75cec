"""stable-baselines3 baselines: hyperparameters, seeded evaluation, checkpoints, RL agents.

The RL agents read the same observation as the SMPC (no privileged features). A checkpoint is
weights-only (:mod:`.weights`): the policy's tensors (``.pt``), observation-normalisation
statistics (``.npz``) and a JSON naming the algorithm, policy, env id, observation layout and
the command that made it; loading unpickles nothing and refuses a checkpoint of another env id
or layout.

torch and stable-baselines3 come with the ``rl`` extra; they are imported lazily.
"""

from __future__ import annotations

import ast
import hashlib
import json
from collections.abc import Callable, Iterable
from importlib import resources
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from .. import registry
from ..envs import versionless
from ..envs.layout import LAYOUTS, layout_named, layout_of
from ..envs.wrappers import InputRates, rate_to_command
from ..presets import PRESET_DIR  # packaged copies of agents/<algo>.yaml

ALGOS = registry.algorithm_names()
"""The built-in algorithms (``ppo_lag``: PPO-Lagrangian on ``info[\"cost\"]``,
:mod:`.lagrangian`); :func:`smpc_gym.registry.algorithm_names` has those registered later
too."""
CHECKPOINT_DIR = Path(str(resources.files("smpc_gym") / "data" / "checkpoints"))
"""Where the shipped checkpoints live (``<algo>_<Scenario>.pt`` + ``.npz`` + ``.json``)."""


def layout_signature(name: str = "v0") -> str:
    """Short hash of observation layout ``name``; a checkpoint is only valid for the same one."""
    return hashlib.sha1(layout_named(name).signature.encode()).hexdigest()[:12]


def env_layout(env_id: str) -> str:
    """The observation layout of a registered id (its ``observation_layout``; "v0" where the
    id does not set one)."""
    spec = gym.spec(env_id)
    return str((spec.kwargs or {}).get("observation_layout", "v0"))


def checkpoint_layout(meta: dict[str, Any], name: str = "checkpoint") -> str:
    """The name of the layout a checkpoint was trained on (from its recorded signature)."""
    for lay in LAYOUTS:
        if meta.get("layout") == layout_signature(lay) and meta.get("obs_dim") == LAYOUTS[
                lay].dim:
            return lay
    raise ValueError(f"{name} records observation layout {meta.get('layout')} (dim "
                     f"{meta.get('obs_dim')}), none of this smpc-gym's: "
                     + ", ".join(f"{n} {layout_signature(n)} (dim {lay.dim})"
                                 for n, lay in LAYOUTS.items()))


def require_sb3():
    """Import stable_baselines3, or fail with one line naming the extra."""
    try:
        import stable_baselines3
    except ImportError as exc:
        raise ImportError("RL baselines need stable-baselines3 and torch: "
                          "pip install 'smpc-gym[rl]'") from exc
    return stable_baselines3


# --- hyperparameters --------------------------------------------------------------------
def literal_call(text: str) -> Any:
    """Parse rl-zoo's ``"dict(net_arch=[64, 64], ...)"`` strings without ``eval``."""
    node = ast.parse(text, mode="eval").body
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "dict":
        if node.args:
            raise ValueError(f"only keyword arguments are supported in {text!r}")
        return {kw.arg: ast.literal_eval(kw.value) for kw in node.keywords}
    return ast.literal_eval(node)


def load_hyperparams(algo: str, env_id: str, path: str | Path | None = None) -> dict[str, Any]:
    """The rl-zoo entry for ``env_id`` (else ``default``) of ``path``, by default the
    registered algorithm's file (``agents/<algo>.yaml``); ValueError naming the registered
    algorithms for another ``algo``."""
    import yaml

    spec = registry.algorithm(algo)
    path = Path(path) if path else spec.hyperparams or PRESET_DIR / f"{algo}.yaml"
    if not path.is_file():
        raise FileNotFoundError(f"hyperparameter file {path} not found (pass --hyperparams)")
    data = yaml.safe_load(path.read_text()) or {}
    entry = data.get(env_id)
    if entry is None:  # another version of the same scenario, else the default
        same = [k for k in data if isinstance(k, str) and versionless(k) == versionless(env_id)]
        entry = data.get(same[0]) if same else data.get("default")
    if not isinstance(entry, dict):
        raise ValueError(f"{path}: no entry for {env_id!r} and no 'default'")
    return dict(entry)


class LinearSchedule:
    """rl-zoo's ``lin_<value>``: ``value * progress_remaining`` (1 -> 0 over the budget)."""

    def __init__(self, value: float):
        self.value = float(value)

    def __call__(self, progress_remaining: float) -> float:
        return self.value * progress_remaining

    def __repr__(self) -> str:
        return f"lin_{self.value:g}"


ENV_WRAPPERS = ("smpc_gym.envs.wrappers.InputRateAction",)
"""The ``env_wrapper`` values a preset may name (rl-zoo's key); the agent applies the same
action conversion at evaluation (:class:`RLAgent`)."""


def uses_rate_action(hp: dict[str, Any]) -> bool:
    """Whether an rl-zoo entry trains on :class:`~smpc_gym.envs.wrappers.InputRateAction`;
    refuses any other ``env_wrapper``, naming the allowed ones."""
    w = hp.get("env_wrapper")
    if w is None:
        return False
    if not isinstance(w, str) or w not in ENV_WRAPPERS:
        raise ValueError(f"env_wrapper {w!r} is not supported; allowed: one of "
                         f"{list(ENV_WRAPPERS)} as a single string (no list or keyword form), "
                         "or none")
    return True


def split_hyperparams(hp: dict[str, Any]) -> tuple[dict[str, Any], int, int, dict | None]:
    """rl-zoo entry -> (algorithm kwargs, n_timesteps, n_envs, VecNormalize kwargs or None);
    ``env_wrapper`` is checked and dropped (:func:`uses_rate_action`)."""
    uses_rate_action(hp)
    hp = {k: v for k, v in hp.items() if k != "env_wrapper"}
    n_timesteps = int(float(hp.pop("n_timesteps", 1e5)))
    n_envs = int(hp.pop("n_envs", 1))
    norm = hp.pop("normalize", False)
    if isinstance(norm, str):
        norm = literal_call(norm)
    norm_kw = None if norm is False else ({"norm_obs": True, "norm_reward": False}
                                          if norm is True else dict(norm))
    for k in ("policy_kwargs", "lagrangian"):
        if isinstance(hp.get(k), str):
            hp[k] = literal_call(hp[k])
    for k in ("learning_rate", "clip_range"):  # rl-zoo's linear schedules: "lin_3e-4"
        if isinstance(hp.get(k), str) and hp[k].startswith("lin_"):
            hp[k] = LinearSchedule(float(hp[k][4:]))
    for k in ("learning_rate", "buffer_size", "batch_size", "learning_starts"):
        if isinstance(hp.get(k), str):
            hp[k] = float(hp[k])
    for k in ("buffer_size", "batch_size", "learning_starts", "n_steps", "n_epochs",
              "train_freq", "gradient_steps"):
        if k in hp and not isinstance(hp[k], (list, tuple)):
            hp[k] = int(hp[k])
    return hp, n_timesteps, n_envs, norm_kw


# --- the episode-cost wrapper and seeded evaluation -------------------------------------
class EpisodeCost(gym.Wrapper):
    """Adds ``info["episode_cost"]`` (running sum of ``info["cost"]``) and
    ``info["episode_collision"]`` (a collision so far): SB3's ``Monitor(info_keywords=...)``
    records the values at the episode's last step."""

    def reset(self, **kwargs):
        self._cost, self._hit = 0.0, False
        return self.env.reset(**kwargs)

    def step(self, action):
        obs, r, te, tr, info = self.env.step(action)
        self._cost += float(info.get("cost", 0.0))
        self._hit = self._hit or bool(info.get("collision", False))
        info["episode_cost"], info["episode_collision"] = self._cost, float(self._hit)
        return obs, r, te, tr, info


def evaluate_on_seeds(predict: Callable, env_id: str, seeds: Iterable[int],
                      env_kwargs: dict | None = None, reset: Callable | None = None
                      ) -> dict[str, float]:
    """Run one deterministic episode per seed; mean return, cost, collision rate, length."""
    from types import SimpleNamespace

    from ..envs.rollout import rollout

    env = gym.make(env_id, **(env_kwargs or {}))
    agent = SimpleNamespace(predict=lambda obs, deterministic=True: predict(obs))
    if reset is not None:
        agent.reset = reset
    eps = [rollout(env, agent, seed, info_keys=("cost", "collision")) for seed in seeds]
    env.close()
    rets = [ep.ret for ep in eps]
    return {"return": float(np.mean(rets)), "return_std": float(np.std(rets)),
            "cost": float(np.mean([ep.infos["cost"].sum() for ep in eps])),
            "collision_rate": float(np.mean([ep.infos["collision"].any() for ep in eps])),
            "length": float(np.mean([ep.length for ep in eps])), "episodes": len(eps)}


# --- agents and checkpoints -------------------------------------------------------------
def _layout_words(dim: int) -> str:
    try:
        return f"layout {layout_of(int(dim)).name} ({dim} values)"
    except ValueError:
        return f"{dim} values per observation"


class RLAgent:
    """A trained SB3 model or policy behind the same ``predict`` protocol as the SMPC agents,
    with its observation normalisation applied (so it runs on a raw env, e.g. in
    ``evaluate_policy``). ``input_rates``: the policy acts on input rates
    (:class:`~smpc_gym.envs.wrappers.InputRateAction`); ``predict`` returns the env's command."""

    def __init__(self, model, obs_mean: np.ndarray | None = None,
                 obs_var: np.ndarray | None = None, clip_obs: float = 10.0,
                 epsilon: float = 1e-8, meta: dict | None = None,
                 obs_count: float | None = None, input_rates: InputRates | None = None):
        self.model = model
        self.obs_mean, self.obs_var, self.obs_count = obs_mean, obs_var, obs_count
        self.clip_obs, self.epsilon = clip_obs, epsilon
        self.meta = meta or {}
        self.input_rates = input_rates

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        """The observation as the policy saw it in training: ``(obs - mean) / sqrt(var + eps)``
        with the checkpoint's running statistics, clipped to +-``clip_obs``, float32 (the
        observation unchanged for a checkpoint without normalisation)."""
        if self.obs_mean is None:
            return obs
        z = (obs - self.obs_mean) / np.sqrt(self.obs_var + self.epsilon)
        return np.clip(z, -self.clip_obs, self.clip_obs).astype(np.float32)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """SB3 ``PolicyPredictor`` protocol (single or batched observations)."""
        raw = np.asarray(observation, dtype=np.float32)
        dim = int(self.model.observation_space.shape[-1])
        if raw.ndim not in (1, 2) or raw.shape[-1] != dim:
            got = raw.shape[-1] if raw.ndim in (1, 2) else None
            raise ValueError(
                f"this policy (trained on {self.meta.get('env_id')!r}) observes in "
                f"{_layout_words(dim)}, got an observation of shape {raw.shape}"
                + (f" ({_layout_words(got)})" if got is not None else "")
                + ": make the env in the checkpoint's layout (env.unwrapped.use_layout or its "
                "env id), or pass env= to load_rl_agent to check one")
        action, state = self.model.predict(self.normalize(raw), state=state,
                                           episode_start=episode_start,
                                           deterministic=deterministic)
        if self.input_rates is not None:
            action = rate_to_command(raw, action, self.input_rates)
        return action, state

    def for_env(self, env: gym.Env) -> RLAgent:
        """Convert input rates with ``env``'s actuator limits (another vehicle, say); no-op for a
        policy on the env's own commands. Returns ``self``."""
        if self.input_rates is not None:
            self.input_rates = InputRates.of_env(env)
        return self

    def reset(self) -> None:
        """Stateless (MLP policies)."""

    def save(self, prefix: str | Path, meta: dict[str, Any]) -> Path:
        """Write the weights-only checkpoint ``prefix.pt`` / ``.npz`` / ``.json``."""
        from .weights import save_checkpoint

        stats = None
        if self.obs_mean is not None:
            stats = {"mean": self.obs_mean, "var": self.obs_var, "clip_obs": self.clip_obs,
                     "epsilon": self.epsilon}
            if self.obs_count is not None:
                stats["count"] = self.obs_count
        lay = layout_of(int(self.model.observation_space.shape[-1]))
        full = {**meta, "obs_dim": lay.dim, "layout": layout_signature(lay.name)}
        if self.input_rates is not None:
            full["input_rates"] = self.input_rates.as_dict()
        path = save_checkpoint(Path(prefix), meta["algo"], self.model, stats, full)
        self.meta = json.loads(path.read_text())
        return path


SUFFIXES = (".json", ".pt", ".npz", ".zip")


def checkpoint_prefix(name_or_path: str | Path) -> Path:
    """A shipped checkpoint name (``ppo_Crosswind``, any case) or a path (with or without a
    suffix)."""
    p = Path(name_or_path)
    if p.suffix in SUFFIXES:
        p = p.with_suffix("")
    if p.with_suffix(".json").is_file():
        return p
    if p.with_suffix(".zip").is_file():
        raise ValueError(f"{p.with_suffix('.zip')} is a stable-baselines3 zip: not loaded, "
                         "since its pickled entries can run code; convert a trusted one with "
                         "benchmarks/convert_sb3_checkpoints.py")
    shipped = CHECKPOINT_DIR / p.name
    if shipped.with_suffix(".json").is_file():
        return shipped
    names = sorted(f.stem for f in CHECKPOINT_DIR.glob("*.json")) if CHECKPOINT_DIR.is_dir() \
        else []
    for stem in names:  # a shipped name in any case: ppo_crosswind
        if stem.lower() == p.name.lower():
            return CHECKPOINT_DIR / stem
    raise FileNotFoundError(f"no checkpoint {name_or_path!r}: not a file, and shipped ones "
                            f"are {names}")


def checkpoint_meta(name_or_path: str | Path) -> tuple[Path, dict[str, Any]]:
    """(prefix, JSON) of a checkpoint, without loading its weights."""
    prefix = checkpoint_prefix(name_or_path)
    meta_path = prefix.with_suffix(".json")
    try:
        return prefix, json.loads(meta_path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{meta_path}: not valid JSON ({exc})") from None


def checkpoint_digest(name_or_path: str | Path) -> str:
    """Hash of a checkpoint's files (its ``.json``, ``.npz`` and ``.pt``): what a results
    folder records, so that rows made by other weights behind the same name are not reused."""
    prefix = checkpoint_prefix(name_or_path)
    h = hashlib.sha256()
    for ext in (".json", ".npz", ".pt"):
        f = prefix.with_suffix(ext)
        if f.is_file():
            h.update(ext.encode())
            h.update(f.read_bytes())
    return h.hexdigest()[:16]


def check_checkpoint(meta: dict[str, Any], name: str, env_id: str | None,
                     layout: str | None = None) -> None:
    """Refuse a checkpoint of another scenario (env id up to its version) or of another
    observation layout than ``layout`` (default: ``env_id``'s), naming both."""
    if env_id is not None and versionless(str(meta.get("env_id"))) != versionless(env_id):
        raise ValueError(f"checkpoint {name} was trained on {meta.get('env_id')!r}, "
                         f"not {env_id!r}")
    trained = checkpoint_layout(meta, f"checkpoint {name}")
    if layout is None:
        layout = env_layout(env_id) if env_id is not None else trained
    if trained != layout:
        where = f"env {env_id}" if env_id is not None else "the env"
        raise ValueError(f"checkpoint {name} was trained on observation layout {trained} (dim "
                         f"{LAYOUTS[trained].dim}); {where} observes in layout {layout} (dim "
                         f"{LAYOUTS[layout].dim}): run it on the -{trained} id, or retrain")


def load_rl_agent(name_or_path: str | Path, env_id: str | None = None,
                  device: str = "cpu", env: gym.Env | None = None) -> RLAgent:
    """Load a weights-only checkpoint (nothing is unpickled); refuse one trained for another
    env id or observation layout. A policy on input rates converts them with ``env``'s
    actuator limits when given (e.g. another vehicle), else with its training env's."""
    require_sb3()
    from .weights import load_checkpoint

    prefix, meta = checkpoint_meta(name_or_path)
    if env_id is None and env is not None and env.spec is not None:
        env_id = env.spec.id
    layout = getattr(getattr(env, "unwrapped", None), "layout", None)
    check_checkpoint(meta, prefix.name, env_id, layout.name if layout is not None else None)
    if uses_rate_action(meta.get("hyperparams") or {}) and "input_rates" not in meta:
        raise ValueError(f"checkpoint {prefix.name} was trained on input rates (env_wrapper) "
                         "but its JSON has no 'input_rates': refusing to run it as a command "
                         "policy")
    policy, meta, stats = load_checkpoint(prefix)
    policy = policy.to(device)
    rates = InputRates.from_dict(meta["input_rates"]) if "input_rates" in meta else None
    if stats is None:
        agent = RLAgent(policy, meta=meta, input_rates=rates)
    else:
        agent = RLAgent(policy, stats["mean"], stats["var"], float(stats["clip_obs"]),
                        float(stats["epsilon"]), meta, input_rates=rates)
    return agent.for_env(env) if env is not None else agent
