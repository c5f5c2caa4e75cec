"""The registries of RL algorithms, agent kinds and QP solvers: every list of them in smpc-gym
reads these.

Three tables, filled with the built-ins when this module is imported:

* **RL algorithms** (:func:`register_algorithm`): ``ppo``, ``sac`` and ``ppo_lag``
  (PPO-Lagrangian). An algorithm names its stable-baselines3 class, the SB3 algorithm whose
  policy, optimisers and weights-only checkpoint format it shares (``base``: ``"ppo"`` or
  ``"sac"``), whether it trains a Lagrange multiplier on ``info["cost"]``, its rl-zoo
  hyperparameter file and, optionally, its Optuna search space. ``smpc-gym train`` / ``tune``
  take their ``--algo`` choices from it, suites accept its names as agents (``ppo``,
  ``ppo:<path>``) and as keys of ``checkpoints``, checkpoints are rebuilt from it.
* **Agent kinds** (:func:`register_agent`): ``smpc`` (SMPCAgent, the presets of
  ``agents/smpc.yaml`` included) and ``lane_keeping`` (the LQR baseline). A registered name
  is an agent of every suite, ``--agents`` list and ``+filter`` wrapper; the benchmark
  builds it with its entry point.
* **QP solvers** (:func:`register_solver`): ``hybrid``, ``osqp``, ``piqp`` and ``daqp``. A
  solver is a factory ``factory(qp, settings) -> backend`` returning a
  :class:`~smpc_gym.planning.backends.QPBackend`; ``PlannerSettings.solver`` accepts every
  registered name, and the planner builds one backend per QP with it. The table lives with
  the backends (:mod:`smpc_gym.planning.backends`, so that the planner does not import this
  module); its functions are re-exported here.

The benchmark's structural kinds, which a suite derives from a name's form rather than from
the name itself, are built here too (:func:`build_agent`): ``rl`` (an algorithm's
checkpoint), ``factory`` (``package.module:factory``) and ``filter`` (``<agent>+filter``, the
SMPC safety filter around another agent). Their names are reserved.

Names are lower case (suites match them in any case) and may not hold ``:``, ``+`` or
spaces, which carry meaning in agent names. Lookups of an unknown name raise ``ValueError``
listing the known ones. :func:`isolated` restores all three tables on exit (for tests).
A benchmark worker process starts with the built-ins and adopts the registrations of the
process that runs the suite (:func:`added`, :func:`adopt`), so entry points must be
``"module:attr"`` strings or module-level callables (they are pickled, by reference).

This module imports neither the benchmark nor the agents: entry points given as
``"module:attr"`` strings, and the built-ins' classes, are imported when first used.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .entry_points import REGISTERED_NAME, resolve_entry_point
from .planning.backends import (
    Solver,
    added_solvers,
    adopt_solvers,
    register_solver,
    restore_solver_table,
    solver,
    solver_names,
    solver_table,
    unregister_solver,
)

__all__ = ["Algorithm", "AgentKind", "Registrations", "Solver", "adopt", "added", "agent_kind",
           "agent_names", "algorithm", "algorithm_names", "build_agent", "is_agent",
           "is_algorithm", "isolated", "lagrangian_algorithms", "register_agent",
           "register_algorithm", "register_solver", "resolve_entry_point", "solver",
           "solver_names", "tunable_algorithms", "unregister", "unregister_solver"]

EntryPoint = Callable[[Any, str, dict[str, Any]], Any]
"""``entry_point(env, scenario, config) -> agent``: ``env`` the scenario's env (built, not
reset), ``scenario`` its name in the suite, ``config`` the agent's settings (a copy of its
preset; ``{}`` without one). The agent has SB3's ``predict`` and optionally ``reset``."""

BASES = {"ppo": "ActorCriticPolicy", "sac": "SACPolicy"}
"""SB3 algorithms an RL algorithm may be based on, and the policy class of each; the
weights-only checkpoint format (:mod:`smpc_gym.agents.weights`) rebuilds these two."""
STRUCTURAL_KINDS = ("rl", "factory", "filter")
"""Kinds the benchmark derives from an agent name's form (``ppo:<path>``,
``package.module:factory``, ``<agent>+filter``); reserved, never agent names."""


@dataclass(frozen=True)
class Algorithm:
    """A registered RL algorithm (:func:`register_algorithm`)."""

    name: str
    model: str | Callable[..., Any]
    """The stable-baselines3 class (or a factory with its signature:
    ``model(policy, env, seed=..., device=..., verbose=..., tensorboard_log=..., **hp)``), or
    ``"module:attr"`` naming it."""
    base: str
    """``"ppo"`` or ``"sac"``: the SB3 algorithm whose policy class, optimisers and
    checkpoint format this one shares."""
    lagrangian: bool = False
    """Whether training adapts a Lagrange multiplier on ``info["cost"]`` (the preset's
    ``lagrangian`` settings and ``--cost-budget`` are accepted only then)."""
    hyperparams: Path | None = None
    """Its rl-zoo hyperparameter file; None: the packaged ``presets/<name>.yaml``."""
    search_space: str | Callable[..., Any] | None = None
    """``sample(trial) -> {hyperparameter: value}`` for ``smpc-gym tune`` (or
    ``"module:attr"``); None: not tunable."""

    @property
    def policy_class(self) -> str:
        """The name of the SB3 policy class its checkpoints hold."""
        return BASES[self.base]

    def model_class(self) -> Callable[..., Any]:
        """The SB3 class (imported on the first call)."""
        return resolve_entry_point(self.model, f"algorithm {self.name!r}: model")

    def sampler(self) -> Callable[..., Any]:
        """The Optuna search space; ValueError when the algorithm has none."""
        if self.search_space is None:
            raise ValueError(f"algorithm {self.name!r} has no search space; tunable: "
                             f"{tunable_algorithms()}")
        return resolve_entry_point(self.search_space, f"algorithm {self.name!r}: search space")


@dataclass(frozen=True)
class AgentKind:
    """A registered agent kind (:func:`register_agent`)."""

    name: str
    entry_point: str | EntryPoint
    """``entry_point(env, scenario, config) -> agent`` (:data:`EntryPoint`), or
    ``"module:attr"`` naming it."""
    preset: str | Mapping[str, Any] | None = None
    """Its settings: a mapping, or the name of a planner preset of ``agents/smpc.yaml``
    (read when a suite is loaded); None: no settings (the suite entry has no ``config``)."""
    check: str | Callable[[dict[str, Any]], Any] | None = None
    """``check(config)`` raising ValueError or TypeError on bad settings, called when a suite
    is loaded, before any episode (or ``"module:attr"``); None: no check."""

    def build(self, env: Any, scenario: str, config: Mapping[str, Any] | None) -> Any:
        """The agent for ``env`` (the entry point on a copy of ``config``)."""
        fn = resolve_entry_point(self.entry_point, f"agent {self.name!r}: entry point")
        return fn(env, scenario, dict(config or {}))

    def validate(self, config: Mapping[str, Any]) -> None:
        """Run :attr:`check` on ``config`` (nothing without one)."""
        if self.check is not None:
            resolve_entry_point(self.check, f"agent {self.name!r}: check")(dict(config))


_ALGORITHMS: dict[str, Algorithm] = {}
_AGENTS: dict[str, AgentKind] = {}
_BUILDERS: dict[str, str] = {}
"""The structural kinds' builders ``builder(spec, env, scenario) -> agent``, as
``"module:attr"``."""
_BUILTIN: dict[str, Algorithm | AgentKind] = {}


@dataclass(frozen=True)
class Registrations:
    """The entries registered in a process beyond the built-ins (:func:`added`), for
    another process to :func:`adopt`: a worker process starts with the built-ins only."""

    algorithms: tuple[Algorithm, ...] = ()
    agents: tuple[AgentKind, ...] = ()
    solvers: tuple[Solver, ...] = ()


def _check_name(name: object, what: str) -> str:
    if not isinstance(name, str) or not REGISTERED_NAME.fullmatch(name):
        raise ValueError(f"{what} name {name!r} must be lower case letters, digits, '_', '.' "
                         "or '-', starting with a letter (no ':', '+' or spaces)")
    if name in STRUCTURAL_KINDS:
        raise ValueError(f"{what} name {name!r} is reserved: {list(STRUCTURAL_KINDS)} are "
                         "the benchmark's structural kinds")
    if name in _ALGORITHMS or name in _AGENTS:
        other = "an RL algorithm" if name in _ALGORITHMS else "an agent"
        raise ValueError(f"{what} name {name!r} is already registered as {other}; "
                         f"unregister({name!r}) first")
    return name


def register_algorithm(name: str, model: str | Callable[..., Any], *, base: str,
                       lagrangian: bool = False, hyperparams: str | Path | None = None,
                       search_space: str | Callable[..., Any] | None = None) -> Algorithm:
    """Register RL algorithm ``name``: ``model`` its SB3 class (or ``"module:attr"``),
    ``base`` the SB3 algorithm it shares policy and checkpoint format with (``"ppo"`` /
    ``"sac"``), ``lagrangian`` whether it trains on ``info["cost"]`` with a multiplier,
    ``hyperparams`` its rl-zoo file (None: ``presets/<name>.yaml``), ``search_space`` its
    Optuna sampler. Returns the entry. Refuses a malformed, reserved or taken name (any
    registered algorithm or agent) and an unknown ``base``; nothing is imported here."""
    _check_name(name, "algorithm")
    if base not in BASES:
        raise ValueError(f"algorithm {name!r}: base must be one of {list(BASES)}, got {base!r}")
    algo = Algorithm(name, model, base, bool(lagrangian),
                     None if hyperparams is None else Path(hyperparams), search_space)
    _ALGORITHMS[name] = algo
    return algo


def register_agent(name: str, entry_point: str | EntryPoint,
                   preset: str | Mapping[str, Any] | None = None, *,
                   check: str | Callable[[dict[str, Any]], Any] | None = None) -> AgentKind:
    """Register agent kind ``name``: ``entry_point(env, scenario, config) -> agent`` (or
    ``"module:attr"``), ``preset`` its settings (a JSON-able mapping, or the name of a
    planner preset of ``agents/smpc.yaml``), ``check`` a validation of those settings run
    when a suite is loaded. Afterwards ``name`` (any case) is an agent of suites, of
    ``smpc-gym bench --agents`` and of ``name+filter``; a suite resolves it to
    ``{"kind": name, "config": <settings>}`` (no ``config`` when ``preset`` is None).
    Returns the entry. Refuses a malformed, reserved or taken name (any registered
    algorithm or agent) and settings JSON cannot hold (they enter the suite's digest)."""
    _check_name(name, "agent")
    if preset is not None and not isinstance(preset, str):
        if not isinstance(preset, Mapping):
            raise ValueError(f"agent {name!r}: preset must be a mapping, a preset name or "
                             f"None, got {type(preset).__name__}")
        try:
            json.dumps(dict(preset), allow_nan=False)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"agent {name!r}: preset must hold JSON values only: "
                             f"{exc}") from None
        preset = dict(preset)
    kind = AgentKind(name, entry_point, preset, check)
    _AGENTS[name] = kind
    return kind


def unregister(name: str) -> None:
    """Remove algorithm or agent ``name``; ValueError when neither is registered."""
    if name in _ALGORITHMS:
        del _ALGORITHMS[name]
    elif name in _AGENTS:
        del _AGENTS[name]
    else:
        raise ValueError(f"nothing registered as {name!r}; algorithms: {algorithm_names()}, "
                         f"agents: {agent_names()}")


@contextmanager
def isolated() -> Iterator[None]:
    """All tables as they were on entry, again on exit: registrations made inside (a test's)
    do not outlive the block, and built-ins removed inside come back."""
    algos, agents, solvers = dict(_ALGORITHMS), dict(_AGENTS), solver_table()
    try:
        yield
    finally:
        for table, saved in ((_ALGORITHMS, algos), (_AGENTS, agents)):
            table.clear()
            table.update(saved)
        restore_solver_table(solvers)


def added() -> Registrations:
    """What this process registered beyond the built-ins. It pickles when every entry point,
    model and check is a ``"module:attr"`` string or a module-level callable (what a
    benchmark worker process needs: :func:`smpc_gym.benchmark.run_suite` sends it along with
    each episode)."""
    return Registrations(
        tuple(a for n, a in _ALGORITHMS.items() if _BUILTIN.get(n) is not a),
        tuple(k for n, k in _AGENTS.items() if _BUILTIN.get(n) is not k),
        added_solvers())


def adopt(registrations: Registrations | None) -> None:
    """Register the entries of ``registrations`` (another process's :func:`added`) in this
    process, replacing entries of the same names; None: nothing."""
    if registrations is None:
        return
    for a in registrations.algorithms:
        _AGENTS.pop(a.name, None)
        _ALGORITHMS[a.name] = a
    for k in registrations.agents:
        _ALGORITHMS.pop(k.name, None)
        _AGENTS[k.name] = k
    adopt_solvers(registrations.solvers)


def algorithm_names() -> tuple[str, ...]:
    """The registered RL algorithms, in registration order (built-ins first)."""
    return tuple(_ALGORITHMS)


def lagrangian_algorithms() -> tuple[str, ...]:
    """The registered algorithms that train a Lagrange multiplier on ``info["cost"]``."""
    return tuple(a.name for a in _ALGORITHMS.values() if a.lagrangian)


def tunable_algorithms() -> tuple[str, ...]:
    """The registered algorithms with an Optuna search space (``smpc-gym tune``)."""
    return tuple(a.name for a in _ALGORITHMS.values() if a.search_space is not None)


def is_algorithm(name: object) -> bool:
    """Whether ``name`` is a registered RL algorithm (exact, lower-case name)."""
    return isinstance(name, str) and name in _ALGORITHMS


def algorithm(name: str) -> Algorithm:
    """The registered algorithm ``name``; ValueError naming the known ones otherwise."""
    try:
        return _ALGORITHMS[name]
    except (KeyError, TypeError):
        raise ValueError(f"algo must be one of {list(_ALGORITHMS)}, got {name!r}") from None


def agent_names() -> tuple[str, ...]:
    """The registered agent kinds, in registration order (built-ins first)."""
    return tuple(_AGENTS)


def is_agent(name: object) -> bool:
    """Whether ``name`` is a registered agent kind (exact, lower-case name)."""
    return isinstance(name, str) and name in _AGENTS


def agent_kind(name: str) -> AgentKind:
    """The registered agent kind ``name``; ValueError naming the known ones otherwise."""
    try:
        return _AGENTS[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown agent kind {name!r}; registered: {list(_AGENTS)}, and the "
                         f"structural kinds {list(STRUCTURAL_KINDS)}") from None


def build_agent(spec: Mapping[str, Any], env: Any, scenario: str) -> Any:
    """The agent of a resolved suite entry ``spec`` (``{"kind": ..., ...}``, see
    :class:`smpc_gym.benchmark.suite.Suite`) for ``env`` on ``scenario``: a structural kind
    by its builder, a registered kind by its entry point on ``spec["config"]``. ValueError
    naming the known kinds for any other."""
    kind = spec.get("kind")
    if kind in _BUILDERS:
        build = resolve_entry_point(_BUILDERS[kind], f"structural kind {kind!r}")
        return build(dict(spec), env, scenario)
    if not is_agent(kind):
        raise ValueError(f"unknown agent kind {kind!r}; registered: {list(_AGENTS)}, and the "
                         f"structural kinds {list(STRUCTURAL_KINDS)}")
    return _AGENTS[kind].build(env, scenario, spec.get("config"))


# --- the built-ins ----------------------------------------------------------------------
_BUILTINS = "smpc_gym.agents.builtins"
"""The module holding the built-in kinds' entry points (imported when one is first used)."""


def _register_builtins() -> None:
    """The built-in algorithms and agents, in the order the lists show them."""
    register_algorithm("ppo", "stable_baselines3:PPO", base="ppo",
                       search_space="smpc_gym.agents.tuning:sample_ppo")
    register_algorithm("sac", "stable_baselines3:SAC", base="sac",
                       search_space="smpc_gym.agents.tuning:sample_sac")
    # PPO-Lagrangian: PPO on a penalised reward (agents/lagrangian.py)
    register_algorithm("ppo_lag", "stable_baselines3:PPO", base="ppo", lagrangian=True)
    register_agent("smpc", f"{_BUILTINS}:smpc", {}, check=f"{_BUILTINS}:check_smpc")
    register_agent("lane_keeping", f"{_BUILTINS}:lane_keeping")
    _BUILDERS.update(rl=f"{_BUILTINS}:rl", factory=f"{_BUILTINS}:factory",
                     filter=f"{_BUILTINS}:safety_filter")
    _BUILTIN.update(_ALGORITHMS)
    _BUILTIN.update(_AGENTS)


_register_builtins()
