"""RL baselines: training improves on fixed seeds, checkpoints round-trip and are validated,
resume, evaluate_policy runs every agent alike, shipped checkpoints run."""

import json
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
import yaml

import smpc_gym  # noqa: F401

pytest.importorskip("stable_baselines3")
from stable_baselines3 import PPO, SAC  # noqa: E402
from stable_baselines3.common.evaluation import evaluate_policy  # noqa: E402

from smpc_gym.agents import SMPCAgent  # noqa: E402
from smpc_gym.agents.rl import CHECKPOINT_DIR, RLAgent, load_rl_agent  # noqa: E402
from smpc_gym.agents.training import TrainingRun  # noqa: E402

ENV = "smpc_gym/StaticObstacle-v0"
#: a fast task where the untrained policy fails: steady 8 m/s crosswind, no obstacle, so
#: steering straight drifts off the road and a counter-steering bias must be learnt
WINDY = {"obstacles": [], "wind": {"mean": 8.0, "turbulence_std": 0.0, "components": []}}
HP = {"default": {"n_timesteps": 6144, "policy": "MlpPolicy", "n_envs": 4, "n_steps": 256,
                  "batch_size": 256, "n_epochs": 10, "learning_rate": 1e-3,
                  "normalize": "dict(norm_obs=True, norm_reward=False)",
                  "policy_kwargs": "dict(net_arch=[64, 64], log_std_init=-1.0)"}}


@pytest.fixture
def hp_file(tmp_path):
    path = tmp_path / "ppo.yaml"
    path.write_text(yaml.safe_dump(HP))
    return path


def _run(tmp_path, hp_file, timesteps, out="run"):
    return TrainingRun("ppo", ENV, seed=0, timesteps=timesteps, out=tmp_path / out,
                       eval_freq=2048, eval_seeds=(1, 2, 3), hyperparams=hp_file,
                       env_kwargs=WINDY, progress=False)


def test_short_training_improves_on_fixed_seeds(tmp_path, hp_file):
    run = _run(tmp_path, hp_file, 6144)
    final = run.run()
    rows = list(csv_rows(tmp_path / "run" / "curve.csv"))
    untrained = float(rows[0]["return"])
    assert int(rows[0]["timesteps"]) == 0
    assert final["return"] > untrained + 100.0, (untrained, final["return"])
    assert final["length"] > float(rows[0]["length"])


def csv_rows(path):
    import csv
    with open(path) as f:
        yield from csv.DictReader(f)


def test_saved_model_reloads_and_predicts_identically(tmp_path, hp_file):
    _run(tmp_path, hp_file, 1024).run()
    agent = load_rl_agent(tmp_path / "run" / "final", env_id=ENV)
    again = load_rl_agent(tmp_path / "run" / "final.zip")
    env = gym.make(ENV, **WINDY)
    obs, _ = env.reset(seed=4)
    batch = np.stack([obs] * 3)
    a1, _ = agent.predict(batch)
    a2, _ = again.predict(batch)
    np.testing.assert_array_equal(a1, a2)
    assert agent.obs_mean is not None  # normalisation travelled with the checkpoint


def test_checkpoint_for_other_env_or_layout_is_refused(tmp_path, hp_file):
    _run(tmp_path, hp_file, 1024).run()
    with pytest.raises(ValueError, match="trained on 'smpc_gym/StaticObstacle-v0', not "
                                         "'smpc_gym/Crosswind-v0'"):
        load_rl_agent(tmp_path / "run" / "final", env_id="smpc_gym/Crosswind-v0")
    meta_path = tmp_path / "run" / "final.json"
    meta = json.loads(meta_path.read_text())
    meta["layout"], meta["obs_dim"] = "0123456789ab", 99
    meta_path.write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="layout 0123456789ab \\(dim 99\\)"):
        load_rl_agent(tmp_path / "run" / "final")
    with pytest.raises(FileNotFoundError, match="no checkpoint 'nope'"):
        load_rl_agent("nope")


def test_stopped_run_resumes_from_its_checkpoint(tmp_path, hp_file):
    _run(tmp_path, hp_file, 2048).run()  # "stopped" after 2048 steps
    run = _run(tmp_path, hp_file, 4096)
    run.run()
    steps = [int(r["timesteps"]) for r in csv_rows(tmp_path / "run" / "curve.csv")]
    assert steps[0] == 0 and steps[-1] == 4096 and steps == sorted(steps)
    assert json.loads((tmp_path / "run" / "final.json").read_text())["timesteps"] == 4096
    with pytest.raises(ValueError, match="refusing to resume"):
        TrainingRun("ppo", "smpc_gym/Crosswind-v0", out=tmp_path / "run", hyperparams=hp_file,
                    progress=False).run()


def test_evaluate_policy_runs_ppo_sac_and_smpc_alike():
    env = gym.make(ENV)
    agents = [RLAgent(PPO("MlpPolicy", env, seed=0, device="cpu")),
              RLAgent(SAC("MlpPolicy", env, seed=0, device="cpu", buffer_size=1000)),
              SMPCAgent(env)]
    for agent in agents:
        mean, std = evaluate_policy(agent, env, n_eval_episodes=1, warn=False)
        assert np.isfinite(mean)


@pytest.mark.parametrize("name", ["ppo_Crosswind", "sac_Crosswind", "ppo_StaticObstacle",
                                  "sac_StaticObstacle", "ppo_HighwayReplay",
                                  "sac_HighwayReplay"])
def test_shipped_checkpoints_load_and_run(name):
    if not (CHECKPOINT_DIR / f"{name}.zip").is_file():
        pytest.fail(f"shipped checkpoint {name} missing from {CHECKPOINT_DIR}")
    agent = load_rl_agent(name)
    env_id = agent.meta["env_id"]
    assert env_id.endswith(name.split("_", 1)[1] + "-v0")
    env = gym.make(env_id)
    obs, _ = env.reset(seed=0)
    for _ in range(50):
        a, _ = agent.predict(obs)
        assert env.action_space.contains(np.asarray(a, np.float32))
        obs, _, te, tr, _ = env.step(a)
        if te or tr:
            break


def test_missing_rl_extra_gives_one_clear_line(tmp_path):
    code = ("import sys; sys.modules['stable_baselines3'] = None\n"
            "from smpc_gym.cli import main\n"
            "sys.exit(main(['train', '--algo', 'ppo', '--env', 'smpc_gym/Crosswind-v0']))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, cwd=tmp_path)
    assert out.returncode == 2
    assert "pip install 'smpc-gym[rl]'" in out.stderr
    assert "Traceback" not in out.stderr
