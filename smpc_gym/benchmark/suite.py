"""Benchmark suites: which scenarios, agents and seeds; validated before any episode runs.

A suite file (YAML)::

    name: default
    scenarios: [StaticObstacle, Crosswind, HighwayReplay]   # keys of envs/scenarios.yaml,
      # or inline: - Short: {id: smpc_gym/Crosswind-v0, kwargs: {max_episode_steps: 100}}
    agents: [smpc_p0.9, mpc, lane_keeping, ppo, sac]        # see AGENT KINDS below
    seeds: {start: 10000, count: 5}                          # or a list of ints

Names: a scenario is its short name (a key of ``envs/scenarios.yaml``) or its full id
(``smpc_gym/Crosswind-v0``), in any case; agents likewise (``smpc`` is SMPCAgent's default).

Agent kinds: a key of ``agents/smpc.yaml`` (an SMPC planner preset; ``mpc`` is p = 0.5 with
Sigma = 0), ``smpc`` (SMPCAgent's defaults), ``lane_keeping`` (the LQR baseline), ``ppo`` /
``sac`` / ``ppo_lag`` (PPO-Lagrangian) (the shipped checkpoint trained on that scenario,
``<algo>_<Scenario>``, or the one
the suite maps it to under ``checkpoints: {ppo: {Scenario: name-or-path}}``; never a
substitute; ``skip`` there leaves that agent out on that scenario), or ``ppo:<path>`` /
``sac:<path>`` (a checkpoint, refused on a scenario of
another env id or layout), or ``package.module:factory`` (your own agent: ``factory(env)``
returns an object with SB3's ``predict`` and optionally ``reset``; this is code and runs as
such), or a name registered with :func:`smpc_gym.registry.register_agent` (built with its
entry point) or :func:`~smpc_gym.registry.register_algorithm` (as ``ppo``). Any of them
followed by ``+filter`` (``ppo+filter``, ``lane_keeping+filter``) runs behind
the SMPC predictive safety filter (planner preset ``smpc_p0.9``).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import yaml

from .. import registry
from ..envs import versionless
from ..envs.config import EVAL_SEEDS
from ..presets import AGENT_FILE, SCENARIO_FILE

BUILTIN_AGENTS = (*registry.agent_names(), *registry.algorithm_names())
"""The agents and RL algorithms built into smpc-gym (:mod:`smpc_gym.registry`); suites also
accept whatever is registered later (:func:`known_agents`)."""
RL_ALGOS = registry.algorithm_names()
"""The built-in RL algorithms (:func:`smpc_gym.registry.algorithm_names` has those
registered later too)."""
FILTER_SUFFIX = "+filter"
"""``<agent>+filter``: that agent behind the SMPC safety filter (agents/safety_filter.py) with
the planner preset ``FILTER_PRESET``."""
FILTER_PRESET = "smpc_p0.9"
SKIP = "skip"
"""``checkpoints: {ppo: {Scenario: skip}}``: no checkpoint for that scenario, the RL agent is
not run on it (RL checkpoints are per env id)."""

DEFAULT_SUITE: dict[str, Any] = {
    "name": "default",
    # the two risk scenes last: there the deterministic MPC collides or leaves the bounds
    # in 20-30% of episodes, so a rate shows what p buys (docs/risk.md)
    "scenarios": ["StaticObstacle", "Crosswind", "HighwayReplay", "NGSIM",
                  "HighwayMergeReplay", "HighwayLaneDropReplay", "StaticObstacle_noisy",
                  "StaticObstacle_bus_gust"],
    "agents": ["smpc_p0.9", "smpc_p0.99", "smpc_blind", "smpc_realtime", "mpc", "lane_keeping",
               "ppo", "sac"],
    "seeds": list(EVAL_SEEDS[:5]),
    # RL on HighwayReplay: the checkpoints trained on the recording's 40 training scenes (the
    # 5 default seeds play scenes 0-4 of them); PPO on the risk scenes: its own checkpoints
    "checkpoints": {algo: {s: SKIP for s in ("NGSIM", "HighwayMergeReplay",
                                             "HighwayLaneDropReplay") + risk}
                    | {"HighwayReplay": f"{algo}_HighwayReplay_train"}
                    for algo, risk in (("ppo", ()), ("sac", ("StaticObstacle_noisy",
                                                             "StaticObstacle_bus_gust")))},
}
"""What ``smpc-gym bench`` (and ``make demo``) runs without a suite file: a few minutes here."""


@dataclass(frozen=True)
class Suite:
    """A resolved, validated suite."""

    name: str
    scenarios: dict[str, dict[str, Any]]
    """name -> {"id": env id, "kwargs": {...}}"""
    agents: dict[str, dict[str, Any]]
    """name -> {"kind": "smpc" | "lane_keeping" | "rl" | "factory" | "filter" | another
    registered kind, ...} (:func:`smpc_gym.registry.build_agent` builds it)"""
    seeds: tuple[int, ...]

    @property
    def digest(self) -> str:
        """Hash of everything that defines the episodes (resume refuses other digests)."""
        return hashlib.sha1(json.dumps(asdict(self), sort_keys=True).encode()).hexdigest()[:16]

    def runs(self, scenario: str, agent: str) -> bool:
        """Whether the agent runs on the scenario (False: an RL agent mapped to ``skip``)."""
        spec = policy_spec(self.agents[agent])  # a filtered agent runs where its policy runs
        return spec.get("kind") != "rl" or spec["checkpoints"].get(scenario) is not None

    def tasks(self) -> list[dict[str, Any]]:
        """One task per (scenario, agent, seed) that runs, in a fixed order."""
        return [{"scenario": s, "env": self.scenarios[s], "agent": a,
                 "agent_spec": self.agents[a], "seed": int(seed)}
                for s in self.scenarios for a in self.agents if self.runs(s, a)
                for seed in self.seeds]


def _read_yaml(path: Path, what: str) -> dict[str, Any]:
    try:
        data = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise FileNotFoundError(f"{what} file {path} not found") from None
    except yaml.YAMLError as exc:
        raise ValueError(f"{path}: malformed YAML: {exc}") from None
    except (UnicodeDecodeError, IsADirectoryError) as exc:
        raise ValueError(f"{what} file {path} is not a text file ({exc})") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a mapping, got {type(data).__name__}")
    return data


def scenario_presets() -> dict[str, dict[str, Any]]:
    """The named scenarios of ``envs/scenarios.yaml``: name -> {id, kwargs}."""
    return _read_yaml(SCENARIO_FILE, "scenario preset")


def _version(name: str) -> str | None:
    """"v0" of ``smpc_gym/Crosswind-v0`` or ``Crosswind-v0``; None without a version."""
    base, sep, version = name.strip().rpartition("-v")
    return f"v{version}" if sep and base and version.isdigit() else None


def resolve_scenario(name: str, presets: dict[str, Any] | None = None) -> str:
    """The preset name of ``name``: a short name or a full env id of any version, in any case
    (``crosswind``, ``Crosswind``, ``smpc_gym/Crosswind-v1``, ``Crosswind-v0``). A full id
    names the preset of that scenario without overrides (:func:`scenario_entry` keeps the
    id's version)."""
    presets = scenario_presets() if presets is None else presets
    if not isinstance(name, str) or not name.strip():
        raise ValueError(f"scenario name must be a non-empty string, got {name!r}; allowed: "
                         f"{sorted(presets)} or their ids")
    key = name.strip().lower()
    for k in presets:
        if k.lower() == key:
            return k
    plain = [k for k, e in presets.items() if not (e or {}).get("kwargs")]
    for k in plain:
        eid = versionless(presets[k]["id"].lower())
        if versionless(key) in (eid, eid.split("/")[-1]):
            return k
    raise ValueError(f"unknown scenario {name!r}; allowed (short name or full id, any case): "
                     f"{sorted(presets)} (from {SCENARIO_FILE}) or "
                     f"{sorted({presets[k]['id'] for k in plain})} (any version -v0, -v1)")


def scenario_entry(name: str, presets: dict[str, Any] | None = None
                   ) -> tuple[str, dict[str, Any]]:
    """(preset name, {"id", "kwargs"}) of ``name`` (:func:`resolve_scenario`); a name with a
    version (``Crosswind-v0``) gets the preset's id in that version."""
    presets = scenario_presets() if presets is None else presets
    key = resolve_scenario(name, presets)
    entry = {"id": presets[key]["id"], "kwargs": dict(presets[key].get("kwargs") or {})}
    version = _version(name)
    if version is not None:
        entry["id"] = f"{versionless(entry['id'])}-{version}"
    return key, entry


def known_agents() -> tuple[str, ...]:
    """The agent names registered now (:mod:`smpc_gym.registry`): agent kinds, then RL
    algorithms."""
    return (*registry.agent_names(), *registry.algorithm_names())


def _algos_text(sep: str = " / ") -> str:
    return sep.join(registry.algorithm_names())


def _paths_text() -> str:
    return " / ".join(f"{a}:<path>" for a in registry.algorithm_names()[:2])


def resolve_agent(name: str, smpc_presets: dict[str, Any] | None = None) -> str:
    """The canonical name of agent ``name`` (case-insensitive for presets and built-ins;
    ``ppo:<path>`` and ``package.module:factory`` keep their path / module as given)."""
    smpc_presets = _read_yaml(AGENT_FILE, "agent preset") if smpc_presets is None \
        else smpc_presets
    if not isinstance(name, str) or not name.strip():
        raise ValueError(f"agent name must be a non-empty string, got {name!r}; allowed: "
                         f"{sorted(smpc_presets)}, {list(known_agents())}, "
                         f"{_paths_text().replace(' / ', ', ')} or package.module:factory")
    name = name.strip()
    if name.lower().endswith(FILTER_SUFFIX):
        return resolve_agent(name[:-len(FILTER_SUFFIX)], smpc_presets) + FILTER_SUFFIX
    head, sep, rest = name.partition(":")
    if sep:
        return f"{head.lower()}:{rest}" if registry.is_algorithm(head.lower()) else name
    for k in (*smpc_presets, *known_agents()):
        if k.lower() == name.lower():
            return k
    return name  # _resolve_agent refuses it with the list of allowed names


def _check_scenario(name: str, entry: dict[str, Any], where: str) -> None:
    """Construct the env once, so a bad id or option fails before any episode runs."""
    import gymnasium as gym

    import smpc_gym  # noqa: F401

    try:
        gym.make(entry["id"], **entry["kwargs"]).close()
    except Exception as exc:  # noqa: BLE001 - reported with the entry's name
        raise ValueError(f"{where}: scenario {name!r} ({SCENARIO_FILE}) does not construct: "
                         f"{type(exc).__name__}: {exc}") from None


def _checkpoint_for(ref: str, scenario: str, entry: dict[str, Any], agent: str,
                    where: str) -> str:
    """Validate that checkpoint ``ref`` was trained on the scenario (its env id up to the
    version) in a known layout: the runner lets it observe in that layout (the same
    episodes, :func:`smpc_gym.benchmark.runner.agent_layout`)."""
    from ..agents.rl import check_checkpoint, checkpoint_layout, checkpoint_meta

    try:
        prefix, meta = checkpoint_meta(ref)
        check_checkpoint(meta, str(prefix), entry["id"], checkpoint_layout(meta, str(prefix)))
    except (ValueError, FileNotFoundError) as exc:
        raise ValueError(f"{where}: agent {agent!r} on scenario {scenario!r}: {exc}") from None
    seen = _scenes_seen_in_training(meta, entry)
    if seen:
        raise ValueError(f"{where}: agent {agent!r} on scenario {scenario!r}: checkpoint {ref!r} "
                         f"was trained on recorded scenes {seen} that this scenario evaluates "
                         f"on (its episodes={entry['kwargs']['episodes']!r}); train on a "
                         f"disjoint split, e.g. the HighwayReplay_train preset")
    return ref


def _scenes_seen_in_training(meta: dict[str, Any], entry: dict[str, Any]) -> list[int]:
    """Recording episodes a replay scenario with its own ``episodes`` split (e.g. held-out
    scenes) evaluates on that the checkpoint's training env also played; [] when the scenario
    has no split or plays exactly the training scenes (a nominal evaluation)."""
    if "episodes" not in entry["kwargs"]:
        return []
    import gymnasium as gym

    def played(kwargs: dict[str, Any]) -> set[int]:
        env = gym.make(entry["id"], **kwargs)
        try:
            return {int(e) for e in env.unwrapped.stream.episodes}
        finally:
            env.close()

    trained = played(dict(meta.get("env_kwargs") or {}))
    evaluated = played({k: v for k, v in entry["kwargs"].items() if k != "max_episode_steps"})
    return [] if trained == evaluated else sorted(trained & evaluated)


def _resolve_rl(name: str, algo: str, path: str, scenarios: dict[str, Any],
                mapping: dict[str, Any], where: str) -> dict[str, Any]:
    """``ppo:<path>`` (one checkpoint for every scenario, each checked against its env) or
    ``ppo`` (per scenario: the suite's ``checkpoints`` mapping, else the shipped
    ``<algo>_<scenario>`` trained on that very env and kwargs; never a substitute)."""
    from ..agents.rl import CHECKPOINT_DIR, checkpoint_meta, require_sb3

    try:
        require_sb3()
    except ImportError as exc:
        raise ValueError(f"{where}: agent {name!r}: {exc}") from None
    if path:
        return {"kind": "rl", "algo": algo, "checkpoints": {
            s: _checkpoint_for(path, s, e, name, where) for s, e in scenarios.items()}}
    ck = {}
    own = mapping.get(algo, {}) or {}
    for s, entry in scenarios.items():
        if s in own:
            ck[s] = None if own[s] == SKIP else _checkpoint_for(str(own[s]), s, entry, name,
                                                                  where)
            continue
        shipped = CHECKPOINT_DIR / f"{algo}_{s}"
        kwargs = {k: v for k, v in entry["kwargs"].items() if k != "max_episode_steps"}
        meta = checkpoint_meta(shipped)[1] if shipped.with_suffix(".json").is_file() else {}
        same_id = versionless(str(meta.get("env_id"))) == versionless(entry["id"])
        if not same_id or (meta.get("env_kwargs") or {}) != kwargs:
            raise ValueError(
                f"{where}: agent {name!r} has no checkpoint of its own for scenario {s!r} "
                f"({entry['id']} with {kwargs}); shipped {shipped.name!r} is "
                f"{(meta.get('env_id'), meta.get('env_kwargs')) if meta else 'absent'}. Train "
                f"one (`smpc-gym train --algo {algo} --env {entry['id']}`) and map it in the "
                f"suite: `checkpoints: {{{algo}: {{{s}: <name or path>}}}}`")
        ck[s] = _checkpoint_for(shipped.name, s, entry, name, where)
    return {"kind": "rl", "algo": algo, "checkpoints": ck}


def policy_spec(spec: dict[str, Any]) -> dict[str, Any]:
    """The resolved entry whose policy an agent entry runs: a filtered agent's inner agent,
    else the entry itself."""
    return spec["inner"] if spec.get("kind") == "filter" else spec


def _check_filter_skips(name: str, inner: dict[str, Any], own: dict[str, Any],
                        where: str) -> None:
    """``ppo+filter`` runs wherever ``ppo`` runs; where the suite skips ``ppo`` the filtered
    agent must be skipped explicitly (``checkpoints: {ppo+filter: {Scenario: skip}}``)."""
    policy = name[:-len(FILTER_SUFFIX)]
    skipped = sorted(s for s, c in inner["checkpoints"].items() if c is None)
    bad = sorted(s for s, v in own.items() if v != SKIP)
    if bad:
        raise ValueError(f"{where}: checkpoints.{name} may only map scenarios to {SKIP!r} (the "
                         f"filtered agent uses {policy!r}'s checkpoint); got {bad}")
    missing = [s for s in skipped if s not in own]
    if missing:
        raise ValueError(
            f"{where}: agent {name!r} runs {policy!r} behind the safety filter, but the suite "
            f"skips {policy!r} on {missing} (checkpoints.{policy}); skip {name!r} there too "
            f"(`checkpoints: {{{name}: {{{missing[0]}: {SKIP}}}}}`) or leave it out")
    ran = sorted(s for s in own if s not in skipped)
    if ran:
        raise ValueError(f"{where}: checkpoints.{name} skips {ran}, where {policy!r} runs: "
                         f"{name!r} runs wherever {policy!r} does")


def _resolve_agent(name: str, smpc_presets: dict[str, Any], scenarios: dict[str, Any],
                   where: str, mapping: dict[str, Any] | None = None) -> dict[str, Any]:
    if name.endswith(FILTER_SUFFIX):
        inner = _resolve_agent(name[:-len(FILTER_SUFFIX)], smpc_presets, scenarios, where,
                               mapping)
        if inner["kind"] == "filter":
            raise ValueError(f"{where}: agent {name!r}: one safety filter is enough")
        if inner["kind"] == "rl":
            _check_filter_skips(name, inner, (mapping or {}).get(name) or {}, where)
        return {"kind": "filter", "inner": inner,
                "config": dict(smpc_presets.get(FILTER_PRESET) or {})}
    if name in smpc_presets:  # a planner preset: the SMPC agent with its settings
        cfg = dict(smpc_presets.get(name) or {})
        try:
            registry.agent_kind("smpc").validate(cfg)
        except (ValueError, TypeError) as exc:
            raise ValueError(f"{AGENT_FILE}: preset {name!r}: {exc}") from None
        return {"kind": "smpc", "config": cfg}
    if registry.is_agent(name):
        return _resolve_registered(name, smpc_presets, where)
    algo, _, path = name.partition(":")
    if path and not registry.is_algorithm(algo):  # "package.module:factory", factory(env)
        try:
            registry.resolve_entry_point(name, "agent factory")
        except ValueError as exc:
            raise ValueError(f"{where}: {exc}") from None
        return {"kind": "factory", "factory": name}
    if registry.is_algorithm(algo):
        return _resolve_rl(name, algo, path, scenarios, mapping or {}, where)
    raise ValueError(f"{where}: unknown agent {name!r}; allowed (any case): "
                     f"{sorted(smpc_presets)} (from {AGENT_FILE}), {list(known_agents())}, "
                     f"{_paths_text()}, or package.module:factory; any of them as "
                     f"<agent>+filter behind the SMPC safety filter (ppo+filter)")


def _resolve_registered(name: str, smpc_presets: dict[str, Any], where: str
                        ) -> dict[str, Any]:
    """``{"kind": name, "config": settings}`` of a registered agent kind (no ``config`` for
    one without a preset), its settings checked by the kind's ``check``."""
    kind = registry.agent_kind(name)
    if kind.preset is None:
        return {"kind": name}
    if isinstance(kind.preset, str):
        if kind.preset not in smpc_presets:
            raise ValueError(f"{where}: agent {name!r}: preset {kind.preset!r} is not one of "
                             f"{sorted(smpc_presets)} (from {AGENT_FILE})")
        cfg = dict(smpc_presets[kind.preset] or {})
    else:
        cfg = dict(kind.preset)
    try:
        kind.validate(cfg)
    except (ValueError, TypeError) as exc:
        raise ValueError(f"{where}: agent {name!r}: settings {cfg}: {exc}") from None
    return {"kind": name, "config": cfg}


def load_suite(path: str | Path | None = None, agents: list[str] | None = None,
               envs: list[str] | None = None, episodes: int | None = None) -> Suite:
    """Read (or take the default) suite, apply CLI overrides, validate every entry. With
    overrides the suite's name records them (``default[agents=mpc,smpc; episodes=6]``); an
    empty override list is refused."""
    where = str(path) if path else "the default suite"
    raw = dict(DEFAULT_SUITE) if path is None else _read_yaml(Path(path), "suite")
    unknown = sorted(set(raw) - {"name", "scenarios", "agents", "seeds", "checkpoints"})
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {unknown}; allowed: name, scenarios, "
                         "agents, seeds, checkpoints")
    mapping = raw.get("checkpoints") or {}
    if not isinstance(mapping, dict) or not all(
            registry.is_algorithm(a.removesuffix(FILTER_SUFFIX)) and isinstance(m, dict)
            for a, m in mapping.items()):
        raise ValueError(f"{where}: checkpoints must map {_algos_text()} (or their "
                         f"+filter agents) to {{scenario: checkpoint or {SKIP!r}}}, got "
                         f"{mapping!r}")
    for flag, given in (("--agents", agents), ("--envs", envs)):
        if given is not None and not [g for g in given if str(g).strip()]:
            raise ValueError(f"{flag} is empty; give comma-separated names (see `smpc-gym "
                             "bench --help`), or leave it out for the suite's own list")
    if agents is not None:
        raw["agents"] = agents
    for key in ("scenarios", "agents"):
        if not isinstance(raw.get(key) or [], list):
            raise ValueError(f"{where}: {key!r} must be a list, got {raw[key]!r}")
    inline_names = {n.lower(): {n: e} for s in raw.get("scenarios") or [] if isinstance(s, dict)
                    for n, e in s.items()}
    if envs is not None:  # a suite's inline scenario is picked by its name (any case)
        raw["scenarios"] = [inline_names.get(str(e).lower(), e) for e in envs]
    for key in ("scenarios", "agents"):
        if not isinstance(raw.get(key), list) or not raw[key]:
            raise ValueError(f"{where}: {key!r} must be a non-empty list")
    seeds = raw.get("seeds", list(EVAL_SEEDS))
    if isinstance(seeds, dict):
        if set(seeds) != {"start", "count"}:
            raise ValueError(f"{where}: seeds must be a list or {{start, count}}")
        seeds = list(range(int(seeds["start"]), int(seeds["start"]) + int(seeds["count"])))
    if not isinstance(seeds, list) or not all(isinstance(s, int) for s in seeds) or not seeds:
        raise ValueError(f"{where}: seeds must be a non-empty list of integers")
    if episodes is not None:
        if episodes < 1:
            raise ValueError(f"--episodes must be >= 1, got {episodes}")
        seeds = list(range(seeds[0], seeds[0] + episodes))
    presets = scenario_presets()
    scenarios: dict[str, dict[str, Any]] = {}
    for s in raw["scenarios"]:
        if isinstance(s, dict):  # inline: {name: {id: ..., kwargs: {...}}}
            if len(s) != 1 or not isinstance(next(iter(s.values())), dict) or "id" not in next(
                    iter(s.values())):
                raise ValueError(f"{where}: inline scenario {s!r} must be {{name: {{id: ..., "
                                 "kwargs: {...}}}}")
            name, entry = next(iter(s.items()))
            entry = {"id": entry["id"], "kwargs": dict(entry.get("kwargs") or {})}
        else:
            try:
                name, entry = scenario_entry(s, presets)
            except ValueError as exc:
                own = sorted(next(iter(v)) for v in inline_names.values())
                own = f" or this suite's own {own}" if own else ""
                raise ValueError(f"{where}: {exc}{own}") from None
        if name in scenarios:
            raise ValueError(f"{where}: scenario {name!r} is listed twice")
        scenarios[name] = entry
        _check_scenario(name, entry, where)
    if envs is not None:  # --envs replaced the list: the mapping keeps its scenarios only
        mapping = {a: {s: c for s, c in m.items() if s in scenarios} for a, m in mapping.items()}
    for algo, m in mapping.items():
        extra = sorted(set(m) - set(scenarios))
        if extra:
            raise ValueError(f"{where}: checkpoints.{algo} names scenario(s) {extra} that are "
                             f"not in the suite; scenarios: {sorted(scenarios)}")
    smpc_presets = _read_yaml(AGENT_FILE, "agent preset")
    resolved: dict[str, dict[str, Any]] = {}
    for given in raw["agents"]:
        a = resolve_agent(given, smpc_presets)
        if a in resolved:
            raise ValueError(f"{where}: agent {a!r} is listed twice")
        resolved[a] = _resolve_agent(a, smpc_presets, scenarios, where, mapping)
    name = str(raw.get("name", "custom"))
    changed = [f"agents={','.join(resolved)}" if agents is not None else "",
               f"envs={','.join(scenarios)}" if envs is not None else "",
               f"episodes={episodes}" if episodes is not None else ""]
    if any(changed):
        name += "[" + "; ".join(c for c in changed if c) + "]"
    return Suite(name, scenarios, resolved, tuple(seeds))
