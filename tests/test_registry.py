"""The registries of agents and RL algorithms: a registered agent runs in a suite (in the
benchmark's worker processes too), a registered algorithm is a suite agent and a CLI choice,
unknown names list the known ones, registrations never outlive their test, and the Python
blocks of docs/extending.md run as written."""

import re
from pathlib import Path

import numpy as np
import pytest
import yaml

import smpc_gym  # noqa: F401
from smpc_gym import registry
from smpc_gym.benchmark import load_suite, run_suite

EXTENDING = Path(__file__).resolve().parents[1] / "docs" / "extending.md"
SHORT = {"Short": {"id": "smpc_gym/StaticObstacle-v0", "kwargs": {"max_episode_steps": 20}}}


class ConstantAgent:
    """One normalised command [steering, acceleration] at every step."""

    def __init__(self, action):
        self.action = np.asarray(action, dtype=np.float32)

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        obs = np.asarray(obs)
        if obs.ndim > 1:
            return np.tile(self.action, (len(obs), 1)), state
        return self.action.copy(), state


def constant_agent(env, scenario, config):
    """Entry point: module-level, so a benchmark worker process unpickles it by name."""
    return ConstantAgent(config["action"])


@pytest.fixture(autouse=True)
def restored_registry():
    """Every test here sees the built-ins only and leaves them as it found them."""
    with registry.isolated():
        yield
    assert registry.agent_names() == ("smpc", "lane_keeping")
    assert registry.algorithm_names() == ("ppo", "sac", "ppo_lag")
    assert registry.solver_names() == ("hybrid", "osqp", "piqp", "daqp")


def _suite_file(tmp_path, **fields):
    path = tmp_path / "suite.yaml"
    path.write_text(yaml.safe_dump({"name": "toy", "scenarios": [SHORT], "seeds": [3],
                                    **fields}))
    return path


def test_a_registered_agent_runs_in_a_suite(tmp_path):
    registry.register_agent("constant", constant_agent, preset={"action": [0.0, 0.2]})
    suite = load_suite(_suite_file(tmp_path, agents=["Constant"]))
    assert suite.agents == {"constant": {"kind": "constant", "config": {"action": [0.0, 0.2]}}}
    rows = run_suite(suite, tmp_path / "run", workers=1, progress=False)  # a worker process
    assert [(r["agent"], r["status"], int(r["steps"])) for r in rows] == [("constant", "ok", 20)]
    wrapped = load_suite(_suite_file(tmp_path, agents=["constant+filter"])).agents
    assert wrapped["constant+filter"]["kind"] == "filter"
    assert wrapped["constant+filter"]["inner"] == suite.agents["constant"]


def test_an_entry_point_workers_cannot_import_is_refused_before_any_episode(tmp_path):
    registry.register_agent("constant", lambda env, scenario, config: ConstantAgent([0, 0]))
    suite = load_suite(_suite_file(tmp_path, agents=["constant"]))
    with pytest.raises(ValueError, match=r"registrations \['constant'\] cannot reach the "
                                         "worker processes"):
        run_suite(suite, tmp_path / "run", workers=1, progress=False)
    assert not (tmp_path / "run").exists()


def test_a_registered_agent_is_built_from_a_module_attr_string_and_checked(tmp_path):
    def refuse_fast(config):
        if config["action"][1] > 0.5:
            raise ValueError("acceleration over 0.5")

    registry.register_agent("constant", f"{__name__}:constant_agent",
                            preset={"action": [0.0, 0.9]}, check=refuse_fast)
    with pytest.raises(ValueError, match=r"agent 'constant': settings .*acceleration over"):
        load_suite(_suite_file(tmp_path, agents=["constant"]))
    agent = registry.build_agent({"kind": "constant", "config": {"action": [0.1, 0.0]}},
                                 None, "Short")
    assert agent.predict(np.zeros(3))[0].tolist() == pytest.approx([0.1, 0.0])


def test_unknown_names_list_the_known_ones(tmp_path):
    with pytest.raises(ValueError, match=r"unknown agent kind 'nope'; registered: "
                                         r"\['smpc', 'lane_keeping'\]"):
        registry.agent_kind("nope")
    with pytest.raises(ValueError, match=r"unknown agent kind 'nope'; registered: "):
        registry.build_agent({"kind": "nope"}, None, "Short")
    with pytest.raises(ValueError, match=r"algo must be one of \['ppo', 'sac', 'ppo_lag'\], "
                                         r"got 'nope'"):
        registry.algorithm("nope")
    with pytest.raises(ValueError, match=r"unknown agent 'constant'; allowed .*'smpc', "
                                         r"'lane_keeping', 'ppo', 'sac', 'ppo_lag'"):
        load_suite(_suite_file(tmp_path, agents=["constant"]))
    with pytest.raises(ValueError, match="nothing registered as 'nope'"):
        registry.unregister("nope")


def test_a_registered_algorithm_is_a_suite_agent_and_a_cli_choice(tmp_path):
    pytest.importorskip("stable_baselines3")
    from smpc_gym.agents.rl import load_hyperparams
    from smpc_gym.cli import build_parser

    skip_toy = {"checkpoints": {"toy": {"Short": "skip"}}, "agents": ["lane_keeping", "TOY"]}
    with pytest.raises(ValueError, match="checkpoints must map ppo / sac / ppo_lag"):
        load_suite(_suite_file(tmp_path, **skip_toy))
    hp = tmp_path / "toy.yaml"
    hp.write_text(yaml.safe_dump({"default": {"policy": "MlpPolicy", "n_timesteps": 1000}}))
    registry.register_algorithm("toy", "stable_baselines3:A2C", base="ppo", hyperparams=hp)
    suite = load_suite(_suite_file(tmp_path, **skip_toy))
    assert suite.agents["toy"] == {"kind": "rl", "algo": "toy", "checkpoints": {"Short": None}}
    assert [t["agent"] for t in suite.tasks()] == ["lane_keeping"]  # skipped where mapped so
    with pytest.raises(ValueError, match="agent 'toy:/nope' on scenario 'Short': no checkpoint"):
        load_suite(_suite_file(tmp_path, agents=["Toy:/nope"]))
    assert load_hyperparams("toy", "smpc_gym/StaticObstacle-v0")["n_timesteps"] == 1000
    assert registry.algorithm("toy").model_class().__name__ == "A2C"
    args = build_parser().parse_args(["train", "--algo", "toy", "--env", "StaticObstacle"])
    assert args.algo == "toy"
    with pytest.raises(SystemExit):  # no search space: not a choice of `tune`
        build_parser().parse_args(["tune", "--algo", "toy", "--env", "StaticObstacle"])


@pytest.mark.parametrize("name, kwargs, message", [
    ("ppo", {}, "'ppo' is already registered as an RL algorithm"),
    ("lane_keeping", {}, "'lane_keeping' is already registered as an agent"),
    ("rl", {}, "'rl' is reserved"),
    ("My:agent", {}, "must be lower case"),
    ("x+filter", {}, "must be lower case"),
    ("const", {"preset": {"action": np.zeros(2)}}, "preset must hold JSON values only"),
])
def test_bad_registrations_are_refused(name, kwargs, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        registry.register_agent(name, constant_agent, **kwargs)


def test_a_bad_algorithm_base_is_refused():
    with pytest.raises(ValueError, match=r"base must be one of \['ppo', 'sac'\], got 'td3'"):
        registry.register_algorithm("td3", "stable_baselines3:TD3", base="td3")


def test_isolated_restores_registrations_and_unregistered_built_ins():
    with registry.isolated():
        registry.register_agent("constant", constant_agent)
        registry.unregister("lane_keeping")
        assert registry.agent_names() == ("smpc", "constant")
        assert registry.added().agents == (registry.agent_kind("constant"),)
    assert registry.agent_names() == ("smpc", "lane_keeping")
    assert registry.added() == registry.Registrations()


BLOCKS = re.findall(r"^```python\n(.*?)^```", EXTENDING.read_text(), flags=re.S | re.M)


def test_extending_has_registration_snippets():
    assert any("register_agent" in b for b in BLOCKS)
    assert any("register_algorithm" in b for b in BLOCKS)
    assert any("register_solver" in b for b in BLOCKS)


@pytest.mark.parametrize("i", range(len(BLOCKS)))
def test_extending_snippet_runs(i, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    exec(compile(BLOCKS[i], f"docs/extending.md python block {i + 1}", "exec"),
         {"__name__": "extending"})


def test_the_registry_imports_no_agent_and_the_built_ins_resolve():
    # dependencies flow one way: the agents import the registry, never the reverse (not even
    # inside a function); the built-ins are "module:attr" strings resolved on first use
    import ast

    tree = ast.parse(Path(registry.__file__).read_text())
    imported = [(n.level, n.module or "") for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)]
    imported += [(0, a.name) for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
    assert not [m for lvl, m in imported
                if m.startswith(("agents", "benchmark", "smpc_gym.agents", "smpc_gym.benchmark"))]
    for name in registry.agent_names():
        assert callable(registry.resolve_entry_point(registry.agent_kind(name).entry_point,
                                                     name))
