"""One naming scheme: every scenario by its short name or full id in any case, every agent
preset in any case, in suites, the CLI and Python; public names importable as documented."""

import gymnasium as gym
import pytest
import yaml

import smpc_gym
from smpc_gym.benchmark.suite import (
    AGENT_FILE,
    BUILTIN_AGENTS,
    load_suite,
    resolve_agent,
    resolve_scenario,
    scenario_entry,
    scenario_presets,
)

PRESETS = scenario_presets()
AGENT_PRESETS = yaml.safe_load(AGENT_FILE.read_text())


@pytest.mark.parametrize("key", sorted(PRESETS))
def test_every_scenario_by_short_name_in_any_case(key):
    for given in (key, key.lower(), key.upper(), f"  {key.swapcase()} "):
        assert resolve_scenario(given) == key


def test_every_registered_id_names_its_plain_preset():
    ids = [i for i in gym.registry if i.startswith("smpc_gym/")]
    assert ids
    for env_id in ids:  # every version: the presets hold the -v1 ids
        key = resolve_scenario(env_id)
        assert PRESETS[key]["id"] == env_id.rsplit("-", 1)[0] + "-v1"
        assert not PRESETS[key].get("kwargs")
        assert resolve_scenario(env_id.lower()) == key == resolve_scenario(env_id.upper())
        assert resolve_scenario(env_id.split("/")[1]) == key  # Crosswind-v0
        assert scenario_entry(env_id)[1]["id"] == env_id  # the version given is kept


def test_unknown_scenario_names_what_is_allowed():
    with pytest.raises(ValueError, match=r"unknown scenario 'Crosswnd'.*Crosswind"):
        resolve_scenario("Crosswnd")


@pytest.mark.parametrize("name", sorted(AGENT_PRESETS) + list(BUILTIN_AGENTS))
def test_every_agent_name_in_any_case(name):
    for given in (name, name.upper(), name.swapcase()):
        assert resolve_agent(given) == name
    assert resolve_agent("PPO:runs/My.zip") == "ppo:runs/My.zip"


def test_suite_accepts_any_spelling_and_smpc_is_the_default_preset():
    suite = load_suite(None, ["SMPC", "MPC"], ["crosswind", "smpc_gym/StaticObstacle-v0"], 1)
    assert list(suite.scenarios) == ["Crosswind", "StaticObstacle"]
    assert suite.scenarios["StaticObstacle"]["id"] == "smpc_gym/StaticObstacle-v0"
    assert suite.scenarios["Crosswind"]["id"] == "smpc_gym/Crosswind-v1"
    assert list(suite.agents) == ["smpc", "mpc"]
    assert suite.agents["smpc"] == {"kind": "smpc", "config": {}}
    assert suite.name == "default[agents=smpc,mpc; envs=Crosswind,StaticObstacle; episodes=1]"
    with pytest.raises(ValueError, match="listed twice"):
        load_suite(None, ["mpc", "MPC"], ["Crosswind"], 1)


@pytest.mark.parametrize("flag", ["agents", "envs"])
def test_empty_override_is_refused(flag):
    with pytest.raises(ValueError, match=f"--{flag} is empty"):
        load_suite(None, **{flag: []})


def test_public_names_import_from_the_package_and_agents():
    from smpc_gym import (
        LaneKeepingAgent,
        MPCAgent,
        SafetyFilterAgent,
        SMPCAgent,
        load_rl_agent,
        rollout,
    )
    from smpc_gym.agents import SafetyFilterAgent as sfa
    from smpc_gym.agents import load_rl_agent as lra
    from smpc_gym.agents import rollout as ro

    assert lra is load_rl_agent and ro is rollout and sfa is SafetyFilterAgent
    assert {SMPCAgent, MPCAgent, LaneKeepingAgent}
    env = smpc_gym.make("crosswind_bus", obstacles=[])
    assert env.unwrapped.config.params.name == "bus" and env.spec.id == "smpc_gym/Crosswind-v1"
    env.close()
    old = smpc_gym.make("Crosswind-v0")
    assert old.spec.id == "smpc_gym/Crosswind-v0" and old.unwrapped.layout.name == "v0"
    old.close()


def test_shipped_checkpoint_name_in_any_case():
    from smpc_gym.agents.rl import checkpoint_prefix

    assert checkpoint_prefix("PPO_crosswind").name == "ppo_Crosswind"
