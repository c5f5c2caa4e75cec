"""The benchmark: metrics on known trajectories, determinism across workers and backends,
resume after a kill, the report, and refusal of bad suites before any episode runs."""

import csv

import numpy as np
import pytest
import yaml

import smpc_gym  # noqa: F401
from smpc_gym.benchmark import METRICS, episode_metrics, load_suite, run_suite, write_report
from smpc_gym.benchmark.metrics import mean_ci, wilson_ci
from smpc_gym.benchmark.report import TABLE_METRICS

TIMING = {"step_time_median", "step_time_p95", "step_time_max", "real_time_factor"}
SMALL = {"name": "small",
         "scenarios": [{"Short": {"id": "smpc_gym/StaticObstacle-v0",
                                  "kwargs": {"max_episode_steps": 40}}}],
         "agents": ["smpc_p0.9", "lane_keeping"], "seeds": [3, 4, 5]}


def _suite(tmp_path, data=SMALL, name="suite.yaml"):
    p = tmp_path / name
    p.write_text(yaml.safe_dump(data))
    return load_suite(p)


def _table(rows):
    out = {}
    for r in rows:
        out[(r["scenario"], r["agent"], int(r["seed"]))] = {
            k: v for k, v in r.items() if k not in TIMING and k != "plan_status"}
    return out


def _rec(n, **kw):
    base = {k: np.zeros(n) for k in ("cost", "collision", "offroad", "bound", "a_lat", "jerk",
                                     "steer_rate", "reward")}
    base["clearance"] = np.full(n, np.inf)
    base["step_time"] = np.full(n, 1e-3)
    base.update(kw)
    return base


def test_metrics_on_hand_made_trajectories():
    n = 10
    s = np.arange(n + 1) * 1.0
    m = episode_metrics(_rec(n, s=s, e_y=np.full(n + 1, 0.5)), dt=0.05, e_ref=0.0)
    assert m["ey_rms"] == pytest.approx(0.5)
    assert m["path_length"] == pytest.approx(10.0) and m["extra_length"] == pytest.approx(0.0)
    assert m["collision"] == 0 and m["violation_rate"] == 0
    assert m["real_time_factor"] == pytest.approx(50.0)  # 0.05 s simulated per 1 ms
    # a 3-4-5 zig-zag: path 5 per 4 of progress
    ey = np.array([0.0, 3.0] * 5 + [0.0])
    s = np.arange(n + 1) * 4.0
    cost = np.zeros(n)
    cost[[2, 5]] = 1
    a_lat = np.array([1.0, -1.0] * 5)
    m = episode_metrics(_rec(n, s=s, e_y=ey, cost=cost, a_lat=a_lat,
                             collision=np.eye(n)[5], clearance=np.linspace(5, -1, n)),
                        dt=0.05, e_ref=0.0)
    assert m["extra_length"] == pytest.approx(50.0 - 40.0)
    assert m["violation_rate"] == pytest.approx(0.2) and m["any_violation"] == 1
    assert m["collision"] == 1 and m["min_clearance"] == pytest.approx(-1.0)
    assert m["a_lat_max"] == 1.0 and m["a_lat_rms"] == pytest.approx(1.0)
    assert set(METRICS) <= set(m)
    # in a left bend (kappa > 0) a path 1 m left of the reference is shorter by kappa * 1 m
    # per metre of s: the reference path is the comparison, not s
    n = 10
    m = episode_metrics(_rec(n, s=np.arange(n + 1.0), e_y=np.ones(n + 1),
                             kappa=np.full(n + 1, 0.01)), dt=0.05, e_ref=0.0)
    assert m["path_length"] == pytest.approx(9.9) and m["extra_length"] == pytest.approx(-0.1)


def test_confidence_intervals_known_values():
    p, lo, hi = wilson_ci(0, 10)
    assert p == 0 and lo == 0 and hi == pytest.approx(0.2775, abs=1e-3)
    p, lo, hi = wilson_ci(5, 10)
    assert (lo, hi) == pytest.approx((0.2366, 0.7634), abs=1e-3)
    m, lo, hi = mean_ci(np.array([1.0, 2.0, 3.0]))
    assert m == 2.0 and hi - m == pytest.approx(1.96 / np.sqrt(3))


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("ref")
    suite = _suite(out)
    return suite, _table(run_suite(suite, out / "run", workers=1, progress=False)), out / "run"


def test_same_results_with_two_workers(reference, tmp_path):
    suite, ref, _ = reference
    rows = run_suite(suite, tmp_path / "w2", workers=2, progress=False)
    assert _table(rows) == ref
    assert all(r["status"] == "ok" for r in rows) and len(rows) == 6


def test_same_results_on_ray(reference, tmp_path):
    pytest.importorskip("ray")
    suite, ref, _ = reference
    rows = run_suite(suite, tmp_path / "ray", workers=2, backend="ray", progress=False)
    assert _table(rows) == ref


def test_killed_run_resumes_to_the_same_table(reference, tmp_path):
    suite, ref, _ = reference
    out = tmp_path / "resume"
    part = run_suite(suite, out, workers=1, progress=False, max_episodes=2)
    assert len(part) == 2
    rows = run_suite(suite, out, workers=1, progress=False)
    assert _table(rows) == ref
    with open(out / "episodes.csv") as f:
        assert len(list(csv.DictReader(f))) == 6  # nothing re-run, nothing lost


def test_report_has_every_metric_and_figure(reference):
    _, _, run = reference
    written = write_report(run)
    text = (run / "report.md").read_text()
    for m in list(TABLE_METRICS) + list(METRICS):
        assert m in text
    names = {p.name for p in written}
    for fig in ("metrics_Short.png", "trajectories_Short.png", "step_times.png",
                "violation_vs_p.png"):
        assert fig in names and (run / fig).stat().st_size > 5000
        assert f"({fig})" in text


def test_other_suite_is_never_mixed_into_a_resumed_run(reference, tmp_path):
    _, _, run = reference
    other = _suite(tmp_path, {**SMALL, "seeds": [7]})
    with pytest.raises(ValueError, match="another suite or version"):
        run_suite(other, run, progress=False)


def test_bad_suites_are_refused_before_any_episode(tmp_path):
    with pytest.raises(ValueError, match="bad.yaml: unknown agent 'smcp'"):
        _suite(tmp_path, {**SMALL, "agents": ["smcp"]}, "bad.yaml")
    with pytest.raises(ValueError, match="bad2.yaml: unknown scenario 'Nowhere'"):
        _suite(tmp_path, {**SMALL, "scenarios": ["Nowhere"]}, "bad2.yaml")
    with pytest.raises(ValueError, match="bad3.yaml: scenario 'X'.*does not construct"):
        _suite(tmp_path, {**SMALL, "scenarios": [{"X": {"id": "smpc_gym/Crosswind-v0",
                                                        "kwargs": {"wnd": 1}}}]}, "bad3.yaml")
    with pytest.raises(ValueError, match="bad4.yaml: agent 'ppo:/nope.zip' on scenario "
                                         "'Short': no checkpoint '/nope.zip'"):
        _suite(tmp_path, {**SMALL, "agents": ["ppo:/nope.zip"]}, "bad4.yaml")
    (tmp_path / "broken.yaml").write_text("agents: [a\n")
    with pytest.raises(ValueError, match="broken.yaml: malformed YAML"):
        load_suite(tmp_path / "broken.yaml")
    with pytest.raises(ValueError, match="no checkpoint of its own for scenario 'Bend'"):
        _suite(tmp_path, {**SMALL, "scenarios": [{"Bend": {"id": "smpc_gym/CurvedRoad-v0"}}],
                          "agents": ["ppo"]}, "bad5.yaml")


def test_failing_episode_is_recorded_and_the_run_continues(tmp_path, monkeypatch):
    (tmp_path / "flaky_agent.py").write_text(
        "class Flaky:\n"
        "    def __init__(self, env):\n"
        "        self.n = 0\n"
        "    def predict(self, obs, state=None, episode_start=None, deterministic=True):\n"
        "        self.n += 1\n"
        "        if self.n > 5 and obs[4] > -99:\n"
        "            raise RuntimeError('boom at step 6')\n"
        "        return [0.0, 0.0], state\n"
        "def make(env):\n"
        "    return Flaky(env)\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    suite = _suite(tmp_path, {**SMALL, "agents": ["flaky_agent:make", "lane_keeping"]})
    rows = run_suite(suite, tmp_path / "out", workers=2, progress=False)
    failed = [r for r in rows if r["status"] == "failed"]
    assert len(failed) == 3 and all("boom at step 6" in r["error"] for r in failed)
    assert sum(r["status"] == "ok" for r in rows) == 3


def test_shipped_suites_validate():
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent / "benchmarks" / "suites"
    for f in sorted(root.glob("*.yaml")):
        suite = load_suite(f)
        assert suite.tasks(), f
    default = load_suite()
    # 3 scenarios with PPO and SAC checkpoints x 8 agents, the two risk scenes with PPO only
    # x 7, 3 without RL (NGSIM, merge and lane-drop replays) x 6 non-RL agents, 5 seeds each
    assert len(default.tasks()) == (3 * 8 + 2 * 7 + 3 * 6) * 5
    for scene in ("NGSIM", "HighwayMergeReplay"):
        assert not [t for t in default.tasks() if t["scenario"] == scene and t["agent"] == "ppo"]
    for scene in ("StaticObstacle_noisy", "StaticObstacle_bus_gust"):
        assert [t for t in default.tasks() if t["scenario"] == scene and t["agent"] == "ppo"]
        assert not [t for t in default.tasks() if t["scenario"] == scene and t["agent"] == "sac"]


def test_skip_leaves_an_rl_agent_out_on_that_scenario(tmp_path):
    pytest.importorskip("stable_baselines3")
    f = tmp_path / "s.yaml"
    f.write_text("scenarios: [Crosswind, NGSIM]\nagents: [lane_keeping, ppo]\nseeds: [1]\n")
    with pytest.raises(ValueError, match="no checkpoint of its own for scenario 'NGSIM'"):
        load_suite(f)
    f.write_text("scenarios: [Crosswind, NGSIM]\nagents: [lane_keeping, ppo]\nseeds: [1]\n"
                 "checkpoints: {ppo: {NGSIM: skip}}\n")
    runs = {(t["scenario"], t["agent"]) for t in load_suite(f).tasks()}
    assert runs == {("Crosswind", "lane_keeping"), ("Crosswind", "ppo"),
                    ("NGSIM", "lane_keeping")}
    # --envs on the default suite keeps the skips of the scenarios it names
    only = load_suite(None, ["lane_keeping", "ppo"], ["NGSIM"], 1)
    assert [(t["scenario"], t["agent"]) for t in only.tasks()] == [("NGSIM", "lane_keeping")]


def test_a_filtered_agent_is_refused_where_its_policy_is_skipped(tmp_path):
    """ppo+filter runs wherever ppo runs; where the suite skips ppo, the filtered agent must
    be skipped explicitly, and the refusal names both."""
    pytest.importorskip("stable_baselines3")
    f = tmp_path / "s.yaml"
    head = "scenarios: [Crosswind, NGSIM]\nagents: [ppo, ppo+filter]\nseeds: [1]\n"
    f.write_text(head + "checkpoints: {ppo: {NGSIM: skip}}\n")
    with pytest.raises(ValueError, match=r"'ppo\+filter' runs 'ppo'.*skips 'ppo' on \['NGSIM'\]"):
        load_suite(f)
    f.write_text(head + "checkpoints: {ppo: {NGSIM: skip}, ppo+filter: {NGSIM: skip}}\n")
    runs = {(t["scenario"], t["agent"]) for t in load_suite(f).tasks()}
    assert runs == {("Crosswind", "ppo"), ("Crosswind", "ppo+filter")}
    f.write_text(head + "checkpoints: {ppo: {NGSIM: skip}, ppo+filter: {NGSIM: skip, "
                 "Crosswind: skip}}\n")
    with pytest.raises(ValueError, match="runs wherever 'ppo' does"):
        load_suite(f)


def test_envs_picks_a_suites_inline_scenarios_by_name(tmp_path):
    f = tmp_path / "s.yaml"
    f.write_text("scenarios: [Crosswind, {Crosswind_windy: {id: smpc_gym/Crosswind-v0, "
                 "kwargs: {wind: {mean: 9.0}}}}]\nagents: [lane_keeping]\nseeds: [1]\n")
    only = load_suite(f, None, ["crosswind_WINDY"], None)
    assert list(only.scenarios) == ["Crosswind_windy"]
    assert only.scenarios["Crosswind_windy"]["kwargs"] == {"wind": {"mean": 9.0}}
    with pytest.raises(ValueError, match=r"unknown scenario 'Gusty'.*this suite's own "
                                         r"\['Crosswind_windy'\]"):
        load_suite(f, None, ["Gusty"], None)


def test_rl_agent_without_the_rl_extra_is_refused_before_running(tmp_path):
    import subprocess
    import sys

    code = ("import sys; sys.modules['stable_baselines3'] = None\n"
            "from smpc_gym.cli import main\n"
            "sys.exit(main(['bench', '--agents', 'ppo', '--envs', 'Crosswind', '--out', "
            f"{str(tmp_path / 'o')!r}]))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 2
    assert "agent 'ppo'" in out.stderr and "pip install 'smpc-gym[rl]'" in out.stderr
    assert not (tmp_path / "o" / "episodes.csv").exists()


def test_rl_checkpoints_must_match_their_scenario_never_substituted(tmp_path):
    pytest.importorskip("stable_baselines3")
    from smpc_gym.agents.rl import CHECKPOINT_DIR

    cw = str(CHECKPOINT_DIR / "ppo_Crosswind")
    with pytest.raises(ValueError, match="agent 'ppo:.*ppo_Crosswind' on scenario 'Short'.*"
                                         "trained on 'smpc_gym/Crosswind-v1', not "
                                         "'smpc_gym/StaticObstacle-v0'"):
        _suite(tmp_path, {**SMALL, "agents": [f"ppo:{cw}"]})
    with pytest.raises(ValueError, match="'sac' has no checkpoint of its own for scenario "
                                         "'Crosswind_bus'.*vehicle.*checkpoints: "):
        _suite(tmp_path, {**SMALL, "scenarios": ["Crosswind_bus"], "agents": ["sac"]})
    mapped = _suite(tmp_path, {**SMALL, "scenarios": ["Crosswind_bus", "Crosswind"],
                               "agents": ["ppo", f"ppo:{cw}"],
                               "checkpoints": {"ppo": {"Crosswind_bus": "ppo_Crosswind"}}})
    assert mapped.agents["ppo"]["checkpoints"] == {"Crosswind_bus": "ppo_Crosswind",
                                                   "Crosswind": "ppo_Crosswind"}
    with pytest.raises(ValueError, match="checkpoints.ppo names scenario\\(s\\) \\['Nope'\\]"):
        _suite(tmp_path, {**SMALL, "agents": ["lane_keeping"],
                          "checkpoints": {"ppo": {"Nope": "ppo_Crosswind"}}})


def test_held_out_scenes_refuse_a_checkpoint_that_trained_on_them(tmp_path):
    pytest.importorskip("stable_baselines3")
    import json
    import shutil

    from smpc_gym.agents.rl import CHECKPOINT_DIR

    # the shipped checkpoint trained on the training scenes: accepted on both splits
    f = tmp_path / "s.yaml"
    f.write_text("scenarios: [HighwayReplay_train, HighwayReplay_heldout]\nagents: [ppo]\n"
                 "seeds: [1]\ncheckpoints: {ppo: {HighwayReplay_heldout: "
                 "ppo_HighwayReplay_train}}\n")
    assert len(load_suite(f).tasks()) == 2
    # the same weights claiming to have trained on every scene: refused on the held-out ones
    for ext in (".json", ".npz", ".pt"):
        shutil.copy(CHECKPOINT_DIR / f"ppo_HighwayReplay_train{ext}", tmp_path / f"all{ext}")
    meta = json.loads((tmp_path / "all.json").read_text())
    meta["env_kwargs"] = meta["run"]["env_kwargs"] = {}
    (tmp_path / "all.json").write_text(json.dumps(meta))
    f.write_text("scenarios: [HighwayReplay_heldout]\nagents: [ppo]\nseeds: [1]\n"
                 f"checkpoints: {{ppo: {{HighwayReplay_heldout: {tmp_path / 'all'}}}}}\n")
    with pytest.raises(ValueError, match=r"trained on recorded scenes \[40, .*49\] that this "
                                         r"scenario evaluates on"):
        load_suite(f)
