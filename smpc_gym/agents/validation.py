"""Checks of user input that would otherwise fail deep inside a library with a message that
names neither the input nor what is allowed: hyperparameter files, seed lists, observations
handed to ``predict`` and network sizes read from a checkpoint."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

MAX_BATCH = 4096
"""Most observation rows one ``predict`` call takes (each row is one planner QP)."""
MAX_OBS_MAGNITUDE = 1e6
"""Largest |value| an observation may hold: positions, speeds and curvatures of a road
scene are far below it; beyond it the planner's matrices lose all precision."""
MAX_NET_WIDTH = 4096
"""Widest hidden layer a checkpoint may declare."""
MAX_NET_PARAMS = 50_000_000
"""Most weights (sum of the layer products) a checkpoint's network may have."""
MAX_HYPERPARAMS_BYTES = 1_000_000


def check_hyperparams_file(path: str | Path, env_id: str) -> None:
    """Refuse a ``--hyperparams`` file that is not an rl-zoo YAML mapping of env ids (or
    ``default``) to option mappings, naming the file and what it holds instead."""
    import yaml

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"hyperparameter file {path} not found")
    if path.stat().st_size > MAX_HYPERPARAMS_BYTES:
        raise ValueError(f"hyperparameter file {path} is {path.stat().st_size} bytes; an "
                         f"rl-zoo YAML is at most {MAX_HYPERPARAMS_BYTES} bytes")
    try:
        data = yaml.safe_load(path.read_text())
    except (UnicodeDecodeError, yaml.YAMLError) as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ValueError(f"hyperparameter file {path} is not YAML ({first})") from None
    if not isinstance(data, dict):
        raise ValueError(f"hyperparameter file {path} holds a {type(data).__name__}, not an "
                         "rl-zoo mapping of env ids (or 'default') to option mappings")
    entry = data.get(env_id, data.get("default"))
    if not isinstance(entry, dict):
        raise ValueError(f"hyperparameter file {path}: no mapping for {env_id!r} and no "
                         f"'default' (its keys: {sorted(map(str, data))[:10]})")


def parse_seeds(text: str) -> list[int]:
    """``"0,1,2"`` -> [0, 1, 2]; refuses a non-integer, an empty list and a repeated seed
    (each seed is one run folder)."""
    parts = [p.strip() for p in str(text).split(",") if p.strip()]
    try:
        seeds = [int(p) for p in parts]
    except ValueError:
        raise ValueError(f"--seeds must be comma-separated integers, e.g. 0,1,2; got "
                         f"{text!r}") from None
    if not seeds:
        raise ValueError(f"--seeds is empty ({text!r}); give e.g. 0,1,2")
    dup = sorted({s for s in seeds if seeds.count(s) > 1})
    if dup:
        raise ValueError(f"--seeds repeats {dup}: each seed is one run folder, so the runs "
                         "would write the same folder; give each seed once")
    return seeds


def check_observation(observation: Any, obs: np.ndarray, episode_start: Any = None) -> None:
    """Checks of a ``predict`` input beyond its shape and finiteness (``obs``: it as a float
    array of a valid shape): numbers, not text or objects converted to numbers; 1 to
    :data:`MAX_BATCH` rows; |values| <= :data:`MAX_OBS_MAGNITUDE`; ``episode_start`` None or
    one bool per row. Raises ``ValueError`` naming the type, batch size or value and what is
    allowed."""
    kind = np.asarray(observation).dtype.kind if not isinstance(observation, np.ndarray) \
        else observation.dtype.kind
    if kind not in "biuf":
        raise ValueError(f"observation must hold numbers (bool, int or float), got a "
                         f"{type(observation).__name__} of dtype kind {kind!r}")
    n = 1 if obs.ndim == 1 else obs.shape[0]
    if not 1 <= n <= MAX_BATCH:
        raise ValueError(f"observation batch must hold 1 to {MAX_BATCH} rows, got {n} "
                         f"(shape {obs.shape})")
    if episode_start is not None:
        starts = np.atleast_1d(np.asarray(episode_start))
        if starts.dtype.kind not in "biu" or starts.ndim != 1 or starts.size != n:
            raise ValueError(f"episode_start must be None or one bool per observation row "
                             f"({n}), got {episode_start!r}")
    rows = obs.reshape(n, -1)
    big = np.abs(rows) > MAX_OBS_MAGNITUDE
    if np.any(big):
        cols = np.flatnonzero(big.any(axis=0))
        raise ValueError(f"observation values must be within +-{MAX_OBS_MAGNITUDE:g}; index "
                         f"{cols[:10].tolist()} holds {rows[big][0]:g} (layout: "
                         "smpc_gym/envs/layout.py)")


def check_net_arch(net_arch: Any, obs_dim: int, act_dim: int, where: str) -> None:
    """Refuse a checkpoint network whose layer sizes are not positive integers up to
    :data:`MAX_NET_WIDTH`, or whose weights would exceed :data:`MAX_NET_PARAMS`, before any
    tensor is allocated."""
    if net_arch is None:
        return
    layers: list[Any] = []
    if isinstance(net_arch, dict):
        for k, v in net_arch.items():
            if not isinstance(v, (list, tuple)):
                raise ValueError(f"{where}: net_arch[{k!r}] must be a list of layer sizes, "
                                 f"got {v!r}")
            layers.append(list(v))
    elif isinstance(net_arch, (list, tuple)):
        flat = [x for x in net_arch if not isinstance(x, dict)]
        layers.append(flat)
        for d in (x for x in net_arch if isinstance(x, dict)):
            layers.extend(list(v) for v in d.values() if isinstance(v, (list, tuple)))
    else:
        raise ValueError(f"{where}: net_arch must be a list of layer sizes, got {net_arch!r}")
    total = 0
    for sizes in layers:
        for w in sizes:
            if isinstance(w, bool) or not isinstance(w, (int, np.integer)) or not \
                    1 <= w <= MAX_NET_WIDTH:
                raise ValueError(f"{where}: net_arch layer sizes must be integers in [1, "
                                 f"{MAX_NET_WIDTH}], got {w!r} in {net_arch!r}")
        dims = [obs_dim, *map(int, sizes), act_dim]
        total += sum(a * b for a, b in zip(dims[:-1], dims[1:], strict=False))
    if total > MAX_NET_PARAMS:
        raise ValueError(f"{where}: net_arch {net_arch!r} has {total:,} weights; at most "
                         f"{MAX_NET_PARAMS:,}")


MAX_OBS_SIZE = 100_000
"""Most observation entries a checkpoint's policy may declare."""


def check_policy_spec(spec: Any, where: str) -> None:
    """Refuse a checkpoint's policy description before any tensor is allocated: shapes of
    positive integers (at most :data:`MAX_OBS_SIZE` entries), finite action bounds of one
    length, a ``kwargs`` mapping whose ``net_arch`` passes :func:`check_net_arch`."""
    if not isinstance(spec, dict):
        raise ValueError(f"{where}: 'policy' must be a mapping, got {type(spec).__name__}")
    missing = [k for k in ("observation_shape", "action_low", "action_high", "kwargs")
               if k not in spec]
    if missing:
        raise ValueError(f"{where}: policy lacks {missing}")
    shape = spec["observation_shape"]
    if not isinstance(shape, list) or not shape or not all(
            isinstance(n, int) and not isinstance(n, bool) and n >= 1 for n in shape) or \
            int(np.prod(shape)) > MAX_OBS_SIZE:
        raise ValueError(f"{where}: observation_shape must be positive integers with at most "
                         f"{MAX_OBS_SIZE} entries, got {shape!r}")
    try:
        low = np.asarray(spec["action_low"], dtype=float)
        high = np.asarray(spec["action_high"], dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{where}: action_low / action_high must be lists of numbers") from None
    if low.ndim != 1 or low.shape != high.shape or not 1 <= low.size <= 64 or not (
            np.all(np.isfinite(low)) and np.all(np.isfinite(high)) and np.all(low <= high)):
        raise ValueError(f"{where}: action_low / action_high must be finite lists of one "
                         f"length (1-64) with low <= high, got {spec['action_low']!r} / "
                         f"{spec['action_high']!r}")
    kwargs = spec["kwargs"]
    if not isinstance(kwargs, dict):
        raise ValueError(f"{where}: policy kwargs must be a mapping, got {kwargs!r}")
    check_net_arch(kwargs.get("net_arch"), int(np.prod(shape)), int(low.size), where)
