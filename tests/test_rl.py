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
from smpc_gym.benchmark.suite import scenario_entry  # noqa: E402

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


def _run(tmp_path, hp_file, timesteps, out="run", **kw):
    return TrainingRun("ppo", ENV, **{"seed": 0, **kw}, timesteps=timesteps,
                       out=tmp_path / out, eval_freq=2048, eval_seeds=(1, 2, 3),
                       hyperparams=hp_file, env_kwargs=WINDY, progress=False)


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
    # the same scenario in another observation layout: refused, naming both layouts
    with pytest.raises(ValueError, match="trained on observation layout v0 \\(dim 161\\); env "
                                         "smpc_gym/StaticObstacle-v1 observes in layout v1 "
                                         "\\(dim 379\\)"):
        load_rl_agent(tmp_path / "run" / "final", env_id="smpc_gym/StaticObstacle-v1")
    v1 = gym.make("smpc_gym/StaticObstacle-v1")
    with pytest.raises(ValueError, match="observes in layout v1"):
        load_rl_agent(tmp_path / "run" / "final", env=v1)
    load_rl_agent(tmp_path / "run" / "final", env=v1.unwrapped.use_layout("v0"))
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
    run = _run(tmp_path, hp_file, 4096, extend=True)
    run.run()
    steps = [int(r["timesteps"]) for r in csv_rows(tmp_path / "run" / "curve.csv")]
    assert steps[0] == 0 and steps[-1] == 4096 and steps == sorted(steps)
    assert json.loads((tmp_path / "run" / "final.json").read_text())["timesteps"] == 4096
    with pytest.raises(ValueError, match="holds another run \\(env_id: "
                                         "'smpc_gym/StaticObstacle-v0' there, "
                                         "'smpc_gym/Crosswind-v0' here.*refusing to resume"):
        TrainingRun("ppo", "smpc_gym/Crosswind-v0", out=tmp_path / "run", hyperparams=hp_file,
                    progress=False).run()


def test_an_extension_keeps_the_runs_evaluation_schedule(tmp_path, hp_file):
    """The default eval_freq follows the budget (budget // 26): an --extend to a larger budget
    keeps the run's recorded schedule instead of refusing the run as another one; an explicit
    eval_freq that differs is still refused."""
    def run(timesteps, **kw):
        return TrainingRun("ppo", ENV, seed=0, timesteps=timesteps, out=tmp_path / "run",
                           hyperparams=hp_file, env_kwargs=WINDY, progress=False, **kw)

    first = run(52_000)
    assert first.eval_freq == 2000
    (tmp_path / "run" / "checkpoint").mkdir(parents=True)
    (tmp_path / "run" / "checkpoint" / "model.json").write_text(json.dumps(
        {"run": first.identity(), "budget": 52_000, "timesteps": 52_000}))
    longer = run(104_000, extend=True)
    assert longer.previous()["budget"] == 52_000 and longer.eval_freq == 2000
    with pytest.raises(ValueError, match="eval_freq: 2000 there, 3000 here"):
        run(104_000, extend=True, eval_freq=3000).previous()


def test_resume_continues_only_the_same_run_and_a_finished_one_is_not_redone(tmp_path,
                                                                           hp_file):
    _run(tmp_path, hp_file, 2048).run()
    curve = (tmp_path / "run" / "curve.csv").read_text()
    final = (tmp_path / "run" / "final.json").read_text()
    with pytest.raises(ValueError, match="another run \\(seed: 0 there, 1 here\\)"):
        _run(tmp_path, hp_file, 2048, seed=1).run()
    with pytest.raises(ValueError, match="budget of 2048 timesteps \\(2048 done\\); this one "
                                         "asks for 4096: pass --extend"):
        _run(tmp_path, hp_file, 4096).run()
    res = _run(tmp_path, hp_file, 2048).run()  # finished: nothing re-done or appended
    assert (tmp_path / "run" / "curve.csv").read_text() == curve
    assert (tmp_path / "run" / "final.json").read_text() == final
    assert res["return"] == json.loads(final)["evaluation"]["return"]


def test_tensorboard_eval_points_are_the_curve_points(tmp_path, hp_file):
    pytest.importorskip("tensorboard")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    _run(tmp_path, hp_file, 4096).run()
    curve = [(int(r["timesteps"]), float(r["return"]))
             for r in csv_rows(tmp_path / "run" / "curve.csv")]
    points = {}
    for events in (tmp_path / "run" / "tb").rglob("events.out.tfevents.*"):
        acc = EventAccumulator(str(events))
        acc.Reload()
        if "eval/return" in acc.Tags()["scalars"]:
            points.update({e.step: e.value for e in acc.Scalars("eval/return")})
    assert sorted(points) == [t for t, _ in curve] and curve[0][0] == 0
    assert [round(points[t], 3) for t, _ in curve] == [round(v, 3) for _, v in curve]


def test_evaluate_policy_runs_ppo_sac_and_smpc_alike():
    env = gym.make(ENV)
    agents = [RLAgent(PPO("MlpPolicy", env, seed=0, device="cpu")),
              RLAgent(SAC("MlpPolicy", env, seed=0, device="cpu", buffer_size=1000)),
              SMPCAgent(env)]
    for agent in agents:
        mean, std = evaluate_policy(agent, env, n_eval_episodes=1, warn=False)
        assert np.isfinite(mean)


@pytest.mark.parametrize("name", ["ppo_Crosswind", "sac_Crosswind", "ppo_StaticObstacle",
                                  "sac_StaticObstacle", "ppo_HighwayReplay_train",
                                  "sac_HighwayReplay_train", "ppo_lag_HighwayReplay_train",
                                  "ppo_HighwayMergeReplay_train",
                                  "ppo_HighwayLaneDropReplay_train",
                                  "sac_HighwayMergeReplay_train",
                                  "sac_HighwayLaneDropReplay_train", "ppo_NGSIM_US101_train",
                                  "ppo_StaticObstacle_noisy",
                                  "ppo_StaticObstacle_bus_gust"])
def test_shipped_checkpoints_load_and_run(name):
    if not (CHECKPOINT_DIR / f"{name}.json").is_file():
        pytest.fail(f"shipped checkpoint {name} missing from {CHECKPOINT_DIR}")
    agent = load_rl_agent(name)
    env_id, kwargs = agent.meta["env_id"], agent.meta.get("env_kwargs") or {}
    algo = next(a for a in ("ppo_lag", "ppo", "sac") if name.startswith(a + "_"))
    scenario = name[len(algo) + 1:]  # e.g. HighwayReplay_train
    assert agent.meta["algo"] == algo
    _, preset = scenario_entry(scenario)  # the scenario the name says, in any env version
    assert env_id.rsplit("-", 1)[0] == preset["id"].rsplit("-", 1)[0]
    if scenario.endswith("_train"):  # trained on the training scenes only
        assert kwargs == {"episodes": "train"} == preset["kwargs"]
    env = gym.make(env_id, **kwargs)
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


def test_shipped_checkpoints_are_weights_only():
    """Every shipped checkpoint is the weights-only format (no SB3 zip, no pickle), and the
    checkpoint table of docs/training.md covers each
    (test_readme_checkpoint_table_is_reproduced)."""
    names = sorted(p.stem for p in CHECKPOINT_DIR.glob("*.json"))
    assert len(names) >= 10
    for n in names:
        meta = json.loads((CHECKPOINT_DIR / f"{n}.json").read_text())
        assert meta["format"] == "smpc-gym-weights-1", n
        assert (CHECKPOINT_DIR / f"{n}.pt").is_file() and (CHECKPOINT_DIR / f"{n}.npz").is_file()
    assert not list(CHECKPOINT_DIR.glob("*.zip")) and not list(CHECKPOINT_DIR.glob("*.pkl"))


@pytest.mark.expensive
def test_bench_with_shipped_rl_agents_gives_their_recorded_rows(tmp_path):
    from pathlib import Path

    from smpc_gym.benchmark import load_suite, run_suite

    data = Path(__file__).parent / "data"
    rows = run_suite(load_suite(data / "shipped_rl_bench_suite.yaml"), tmp_path / "out",
                     workers=2, progress=False)
    ref = json.loads((data / "shipped_rl_bench_rows.json").read_text())
    got = {f"{r['scenario']}/{r['agent']}": {k: r[k] for k in ref["Crosswind/ppo"]}
           for r in rows}
    assert got == ref


class _Boom:
    """Unpickling this runs os.system (the payload of the malicious files below)."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        import os
        return (os.system, (f"touch {self.marker}",))


def test_malicious_checkpoint_files_are_refused_and_run_nothing(tmp_path, hp_file):
    import base64
    import pickle
    import zipfile

    _run(tmp_path, hp_file, 1024).run()
    marker = tmp_path / "pwned"
    payload = pickle.dumps(_Boom(marker))
    # 1. an SB3 zip whose data entry carries a :serialized: cloudpickle
    bad = tmp_path / "evil"
    with zipfile.ZipFile(bad.with_suffix(".zip"), "w") as z:
        z.writestr("data", json.dumps({"policy_class": {
            ":type:": "<class 'abc.ABCMeta'>",
            ":serialized:": base64.b64encode(payload).decode()}}))
    # with the JSON sidecar an SB3-era checkpoint had (no "format") ...
    meta = json.loads((tmp_path / "run" / "final.json").read_text())
    bad.with_suffix(".json").write_text(json.dumps(
        {k: v for k, v in meta.items() if k not in ("format", "policy")}))
    with pytest.raises(ValueError, match="evil.json: format None.*not loaded: they can run"):
        try:
            load_rl_agent(bad)
        finally:
            assert not marker.exists(), "the zip's pickle ran"
    # ... and without
    bad.with_suffix(".json").unlink()
    with pytest.raises(ValueError, match="stable-baselines3 zip: not loaded"):
        load_rl_agent(bad)
    # 2. a pickle in place of the weights
    final = tmp_path / "run" / "final.pt"
    final.write_bytes(payload)
    with pytest.raises(ValueError, match="final.pt: not a weights-only tensor file"):
        load_rl_agent(tmp_path / "run" / "final")
    # 3. a resume folder with pickles planted in it (the old vecnormalize / replay buffer)
    ck = tmp_path / "run" / "checkpoint"
    for name in ("vecnormalize.pkl", "replay_buffer.pkl", "model.zip"):
        (ck / name).write_bytes(payload)
    run = _run(tmp_path, hp_file, 2048, extend=True)
    run.run()
    (ck / "state.pt").write_bytes(payload)
    with pytest.raises(ValueError, match="state.pt: not a weights-only tensor file"):
        _run(tmp_path, hp_file, 4096, extend=True).run()
    assert not marker.exists()


def test_sac_resume_restores_the_replay_buffer_without_pickles(tmp_path):
    hp = tmp_path / "sac.yaml"
    hp.write_text(yaml.safe_dump({"default": {
        "n_timesteps": 600, "policy": "MlpPolicy", "n_envs": 1, "buffer_size": 2000,
        "batch_size": 64, "learning_starts": 100, "train_freq": 8, "gradient_steps": 1,
        "normalize": "dict(norm_obs=True, norm_reward=False)",
        "policy_kwargs": "dict(net_arch=[32, 32])"}}))

    def run(ts):
        return TrainingRun("sac", ENV, seed=0, timesteps=ts, out=tmp_path / "sac",
                           eval_freq=300, eval_seeds=(1,), hyperparams=hp, progress=False,
                           env_kwargs={"max_episode_steps": 50})

    run(300).run()
    ck = tmp_path / "sac" / "checkpoint"
    assert (ck / "replay_buffer.npz").is_file() and not list(ck.glob("*.pkl"))
    with np.load(ck / "replay_buffer.npz", allow_pickle=False) as z:
        steps = json.loads((ck / "state.json").read_text())["num_timesteps"]
        assert int(z["pos"]) == steps >= 300 and z["observations"].shape[0] == steps
    r = run(600)
    r.extend = True
    r.run()
    assert json.loads((tmp_path / "sac" / "final.json").read_text())["timesteps"] == 600


def _readme_checkpoint_table():
    from pathlib import Path

    text = (Path(__file__).resolve().parent.parent / "docs" / "training.md").read_text()
    block = text.split("<!-- shipped-checkpoints -->")[1].split("<!-- /shipped-checkpoints -->")[0]
    rows = [[c.strip() for c in line.strip("|").split("|")] for line in block.splitlines()
            if line.startswith("| ") and not line.startswith("| checkpoint")]
    return [(r[0], int(r[1]), float(r[2]), float(r[3]), int(r[4])) for r in rows]


def test_readme_checkpoint_table_is_reproduced():
    """Every shipped checkpoint's episodes on the two seeds of docs/training.md's table give
    its numbers (return to 1% + 0.5, cost and length exactly: torch's float32 kernels differ
    by an ulp between CPUs; an episode ended by a crash to 10%), and the table lists every
    shipped checkpoint."""
    table = _readme_checkpoint_table()
    shipped = sorted(p.stem for p in CHECKPOINT_DIR.glob("*.json"))
    assert sorted({r[0] for r in table}) == shipped
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / "benchmarks" / "shipped_checkpoint_table.py"
    spec = importlib.util.spec_from_file_location("shipped_checkpoint_table", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    got = {(n, s): (r, c, k) for n, s, r, c, k in mod.rows()}
    full = {n: max(k for m, _, _, _, k in table if m == n) for n, *_ in table}
    for name, seed, ret, cost, steps in table:
        r, c, k = got[(name, seed)]
        if steps == full[name]:  # ran to the time limit: a stable loop keeps ulps small
            assert abs(r - ret) <= 0.01 * abs(ret) + 0.5, (name, seed, r, ret)
            assert (c, k) == (cost, steps), (name, seed)
        else:  # ended by a crash: the step it happens at may move with an ulp
            assert abs(k - steps) <= 0.1 * steps and abs(r - ret) <= 0.1 * abs(ret) + 5, (
                name, seed, r, ret, k, steps)


def test_learning_curve_band_runs_to_the_longest_seed_and_drops_the_short_ones():
    from smpc_gym.agents.curves import seed_band

    short = {"timesteps": np.array([0.0, 100.0]), "return": np.array([0.0, 10.0])}
    long = {"timesteps": np.array([0.0, 100.0, 300.0]), "return": np.array([2.0, 12.0, 30.0])}
    grid, mu, lo, hi, n = seed_band([short, long], "timesteps", "return", points=7)
    assert grid[-1] == 300.0 and n.tolist() == [2, 2, 2, 1, 1, 1, 1]
    np.testing.assert_allclose(mu[:3], [1.0, 6.0, 11.0])  # both seeds up to the short end
    np.testing.assert_allclose(mu[3:], [16.5, 21.0, 25.5, 30.0])  # the long seed alone after
    np.testing.assert_allclose(lo[:3], [0.0, 5.0, 10.0])
    np.testing.assert_allclose(hi[:3], [2.0, 7.0, 12.0])


def test_learning_curves_are_labelled_by_algorithm_for_scenes_with_underscores(tmp_path):
    """A run of a scene whose name holds an underscore (HighwayReplay_train) is labelled by its
    algorithm (from its checkpoint's JSON, else the longest registered name its folder starts
    with), not by the folder name less its last two parts."""
    import json

    from smpc_gym.agents.curves import plot_learning_curves, run_algorithm

    header = "timesteps,wall_time,return,return_std,cost,collision_rate,length\n"
    for run, algo in (("ppo_HighwayReplay_train_s0", "ppo"),
                      ("ppo_lag_HighwayReplay_train_s0", None)):
        (tmp_path / run).mkdir()
        (tmp_path / run / "curve.csv").write_text(header + "0,0,1,0,0,0,10\n100,1,2,0,0,0,10\n")
        if algo:
            (tmp_path / run / "checkpoint").mkdir()
            (tmp_path / run / "checkpoint" / "model.json").write_text(json.dumps({"algo": algo}))
    assert run_algorithm(tmp_path / "ppo_lag_HighwayReplay_train_s0") == "PPO_LAG"
    assert run_algorithm(tmp_path / "ppo_HighwayReplay_train_s0") == "PPO"
    plot_learning_curves(tmp_path)
    algos = {line.split(",")[0] for line in
             (tmp_path / "curves_summary.csv").read_text().splitlines()[1:]}
    assert algos == {"PPO", "PPO_LAG"}


def test_a_preset_run_is_named_and_recorded_by_its_scenario():
    """A run of a scenario preset that adds kwargs to its id (StaticObstacle_noisy) is named
    by the preset in its folder and its recorded command, so the command reproduces it."""
    from types import SimpleNamespace

    pytest.importorskip("stable_baselines3")
    from smpc_gym.agents.training import TrainingRun, run_name

    assert run_name("smpc_gym/StaticObstacle-v1", "StaticObstacle_noisy") == \
        "StaticObstacle_noisy"
    assert run_name("smpc_gym/StaticObstacle-v1") == "StaticObstacle"
    run = TrainingRun("ppo", "smpc_gym/StaticObstacle-v1", timesteps=1000,
                      env_kwargs={"detection": {"offset_std_ey": 0.5}},
                      scenario="StaticObstacle_noisy")
    assert run.out.name == "ppo_StaticObstacle_noisy_s0"
    command = run.meta(SimpleNamespace(num_timesteps=0))["command"]
    assert command.startswith("smpc-gym train --algo ppo --env StaticObstacle_noisy ")


def test_a_policy_refuses_an_observation_of_another_layout_naming_both():
    pytest.importorskip("stable_baselines3")
    agent = load_rl_agent("ppo_Crosswind")  # trained on layout v1
    with pytest.raises(ValueError, match=r"observes in layout v1 \(379 values\), got an "
                                         r"observation of shape \(161,\) \(layout v0"):
        agent.predict(np.zeros(161, np.float32))
    with pytest.raises(ValueError, match=r"shape \(2, 3, 379\)"):
        agent.predict(np.zeros((2, 3, 379), np.float32))
    assert agent.predict(np.zeros((2, 379), np.float32))[0].shape == (2, 2)


def test_an_extended_run_records_every_budget_in_its_command(tmp_path):
    """A run continued with ``extend`` records the budgets it went through, and its command
    chains the first invocation with one ``--extend`` per larger budget (a single command
    with the last budget would train another run: the learning rate's decay follows the
    budget)."""
    import json
    from types import SimpleNamespace

    pytest.importorskip("stable_baselines3")
    from smpc_gym.agents.training import TrainingRun

    first = TrainingRun("ppo", "smpc_gym/Crosswind-v1", timesteps=2000, eval_freq=500,
                        out=tmp_path)
    assert first.budgets == [2000]
    assert first.command() == ("smpc-gym train --algo ppo --env smpc_gym/Crosswind-v1 "
                               "--seed 0 --n-envs 8 --eval-freq 500 --timesteps 2000")
    (tmp_path / "checkpoint").mkdir()
    (tmp_path / "checkpoint" / "model.json").write_text(
        json.dumps(first.meta(SimpleNamespace(num_timesteps=2000))))
    for budget, chain in ((3000, [2000, 3000]), (4000, [2000, 3000, 4000])):
        run = TrainingRun("ppo", "smpc_gym/Crosswind-v1", timesteps=budget, out=tmp_path,
                          extend=True)
        run.previous()
        assert run.budgets == chain
        meta = run.meta(SimpleNamespace(num_timesteps=budget))
        assert meta["budgets"] == chain
        parts = meta["command"].split(" && ")
        assert parts[0] == first.command()
        assert parts[1:] == [f"{first.command().rsplit(' --timesteps', 1)[0]} --timesteps {b} "
                             "--extend" for b in chain[1:]]
        (tmp_path / "checkpoint" / "model.json").write_text(json.dumps(meta))
    again = TrainingRun("ppo", "smpc_gym/Crosswind-v1", timesteps=4000, out=tmp_path,
                        extend=True)
    again.previous()  # a resume at the recorded budget adds no leg
    assert again.budgets == [2000, 3000, 4000]
    unfinished = {**meta, "timesteps": 3200}  # stopped at 3200 of its 4000
    (tmp_path / "checkpoint" / "model.json").write_text(json.dumps(unfinished))
    with pytest.raises(ValueError, match="budget of 4000 timesteps"):  # never a smaller one
        TrainingRun("ppo", "smpc_gym/Crosswind-v1", timesteps=3500, out=tmp_path,
                    extend=True).previous()
    # a checkpoint written before budgets were recorded: one budget
    old = {k: v for k, v in meta.items() if k != "budgets"}
    (tmp_path / "checkpoint" / "model.json").write_text(json.dumps(old))
    later = TrainingRun("ppo", "smpc_gym/Crosswind-v1", timesteps=5000, out=tmp_path,
                        extend=True)
    later.previous()
    assert later.budgets == [4000, 5000]
    # every leg is a command the CLI takes, the Lagrangian budget written exactly
    from smpc_gym.cli.parser import build_parser

    lag = TrainingRun("ppo_lag", "smpc_gym/Crosswind-v1", timesteps=2000, eval_freq=500,
                      cost_budget=0.1234567, out=tmp_path / "lag")
    for command in (*later.command().split(" && "), lag.command()):
        args = build_parser().parse_args(command.split()[1:])
        assert args.eval_freq == 500 and args.n_envs == 8
    assert build_parser().parse_args(lag.command().split()[1:]).cost_budget == 0.1234567
