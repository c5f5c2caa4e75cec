"""The plateau rule: a rising curve is rising, a flat noisy one is on its plateau, too few
evaluations are refused; training's default evaluations are enough for it, on validation seeds
the benchmark never uses."""

import csv
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from smpc_gym.agents.plateau import (
    MIN_EPISODES,
    MIN_PER_FIFTH,
    ON_PLATEAU,
    RISING,
    TooFewEvaluations,
    pair_verdict,
    plateau_test,
)

ROOT = Path(__file__).resolve().parent.parent
BUDGET = 1_000_000


def _grid(n: int = 30) -> np.ndarray:
    """The untrained evaluation at 0, then ``n`` evenly over the budget."""
    return np.linspace(0.0, BUDGET, n + 1)


def test_a_steadily_rising_curve_is_rising():
    # +0.6% of the level per evaluation: the mean of the last fifth is within 2% of the best
    # evaluation (the best sits 2 evaluations above it), but 3% above the fifth before
    ts = _grid()
    ret = 300.0 * (1.0 + 0.006 * np.arange(ts.size))
    res = plateau_test(ts, ret)
    assert res.on_plateau is False and res.verdict == RISING
    assert (res.n_before, res.n_last) == (6, 6)
    assert res.difference == pytest.approx(6 * 0.006 * 300.0)
    assert res.difference > res.threshold


def test_a_flat_noisy_curve_is_on_its_plateau():
    # noise of 5% per evaluation (one collision in ten episodes): the best of 30 sits about
    # 2 sigma above the level, far more than 2% of it
    rng = np.random.default_rng(0)
    ts = _grid()
    ret = 300.0 + rng.normal(0.0, 15.0, ts.size)
    res = plateau_test(ts, ret)
    assert ret.max() - ret[ts > 0.8 * BUDGET].mean() > 0.02 * ret.max()
    assert res.on_plateau is True and res.verdict == ON_PLATEAU
    assert res.threshold == res.two_se > 0.02 * abs(res.mean_before)


def test_flat_noisy_curves_are_rarely_called_rising():
    """Two standard errors: about 1 in 30 flat curves of 6 evaluations a fifth rises by chance."""
    ts = _grid()
    rng = np.random.default_rng(3)
    verdicts = [plateau_test(ts, 300.0 + rng.normal(0.0, 15.0, ts.size)).on_plateau
                for _ in range(400)]
    assert 0.9 < np.mean(verdicts) < 1.0


def test_the_two_se_come_from_the_per_evaluation_returns():
    ts = _grid(10)[1:]  # 10 evaluations, 2 per fifth: too few, but the numbers are there
    ret = np.array([0, 1, 2, 3, 4, 5, 7, 6, 9, 13], float)
    res = plateau_test(ts, ret, strict=False)
    before, last = ret[6:8], ret[8:]  # (0.6, 0.8] and (0.8, 1] of the budget
    se = math.sqrt(before.var(ddof=1) / 2 + last.var(ddof=1) / 2)
    assert res.two_se == pytest.approx(2.0 * se)
    assert (res.mean_before, res.mean_last) == (6.5, 11.0) and res.difference == 4.5
    assert res.threshold == pytest.approx(max(0.02 * 6.5, 2.0 * se))


def test_a_small_rise_over_a_quiet_curve_passes_within_2_percent():
    ts = _grid()
    ret = np.where(ts > 0.8 * BUDGET, 301.5, 300.0)  # +0.5%, no spread at all
    res = plateau_test(ts, ret)
    assert res.two_se == 0.0 and res.threshold == pytest.approx(6.0)
    assert res.on_plateau is True


def test_a_falling_curve_passes():
    """The rule asks whether a curve is still rising."""
    ts = _grid()
    assert plateau_test(ts, 400.0 - ts / 1e4).on_plateau is True


def test_a_collapse_in_the_final_evaluation_passes_the_rule_and_is_flagged():
    """SAC on StaticObstacle's seed 0 at 600k: flat for the whole last fifth, then a final
    evaluation far below it. The two-fifths rule passes it; the flag beside it does not."""
    rng = np.random.default_rng(1)
    ts = _grid()
    ret = 250.0 + rng.normal(0.0, 5.0, ts.size)
    steady = plateau_test(ts, ret)
    assert steady.on_plateau is True and not steady.ends_in_collapse
    ret[-1] = 40.0
    res = plateau_test(ts, ret)
    assert res.on_plateau is True and res.ends_in_collapse
    assert res.final == 40.0 and res.rest_mean == pytest.approx(ret[-6:-1].mean())
    # the evaluations may come in any order: the final one is the last in env steps
    shuffled = rng.permutation(ts.size)
    assert plateau_test(ts[shuffled], ret[shuffled]).ends_in_collapse
    # two evaluations at the last step: the higher is the final one, in any order
    tied_ts, tied = np.append(ts, ts[-1]), np.append(ret, 250.0)
    assert not plateau_test(tied_ts, tied).ends_in_collapse
    a, b = plateau_test(tied_ts, tied), plateau_test(tied_ts[::-1], tied[::-1])
    assert (a.final, a.ends_in_collapse) == (b.final, b.ends_in_collapse) == (250.0, False)
    assert a.rest_mean == pytest.approx(b.rest_mean) and a.rest_sd == pytest.approx(b.rest_sd)
    # a final evaluation within the last fifth's spread is not a collapse
    ret[-1] = steady.rest_mean - 1.5 * steady.rest_sd
    assert not plateau_test(ts, ret).ends_in_collapse


def test_too_few_evaluations_per_fifth_are_refused():
    ts = np.arange(0, BUDGET + 1, 50_000)  # 20 evaluations: 4 per fifth
    ret = np.full(ts.size, 300.0)
    with pytest.raises(TooFewEvaluations, match=r"at least 5 evaluations .* has 4 after 60% "
                                                r"and up to 80%, and 4 after 80%"):
        plateau_test(ts, ret)
    res = plateau_test(ts, ret, strict=False)
    assert res.on_plateau is None and not res.judged
    assert res.verdict == "too few evaluations (4 and 4 in the last two fifths; needs 5 each)"
    assert (res.n_before, res.n_last) == (4, 4) and res.mean_last == 300.0
    # one fifth short is enough to refuse
    ts2 = np.concatenate([ts, [BUDGET * 0.9]])
    assert plateau_test(ts2, np.full(ts2.size, 1.0), strict=False).n_last == 5
    with pytest.raises(TooFewEvaluations):
        plateau_test(ts2, np.full(ts2.size, 1.0))


def test_fifths_are_half_open_and_the_result_is_frozen():
    ts = _grid(10)
    res = plateau_test(ts, np.arange(ts.size, dtype=float), strict=False)
    # 0.8 and 0.6 of the budget belong to the fifth below them; step 0 to neither
    assert (res.n_before, res.n_last) == (2, 2) and res.budget == BUDGET
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.on_plateau = True  # type: ignore[misc]
    shuffled = np.random.default_rng(1).permutation(ts.size)
    assert plateau_test(ts[shuffled], np.arange(ts.size, dtype=float)[shuffled],
                        strict=False) == res


@pytest.mark.parametrize("ts, ret", [([], []), ([1.0, 2.0], [1.0]), ([1.0], [float("nan")])])
def test_a_malformed_curve_is_refused(ts, ret):
    with pytest.raises(ValueError):
        plateau_test(ts, ret)


def test_a_pair_is_on_its_plateau_when_its_3_seeds_are():
    ts, rng = _grid(), np.random.default_rng(2)
    flat = [plateau_test(ts, 300.0 + rng.normal(0.0, 5.0, ts.size)) for _ in range(3)]
    rising = plateau_test(ts, 300.0 * (1.0 + 0.006 * np.arange(ts.size)))
    few = plateau_test(ts[::2], np.full(ts[::2].size, 1.0), strict=False)
    assert pair_verdict(flat) == ON_PLATEAU
    assert pair_verdict(flat[:2]) == "too few seeds (2; needs 3)"
    assert pair_verdict([*flat, rising]) == "rising (1 of 4 seeds)"
    assert pair_verdict([rising]) == "rising (1 of 1 seeds)"
    assert pair_verdict([*flat, few]) == "too few evaluations (1 of 4 seeds not judged)"


# --- training's defaults meet the rule's evaluation part ----------------------------------
def _schedule(budget: int, eval_freq: int, rollout: int) -> list[int]:
    """Env steps of a TrainingRun's evaluations: the untrained one, one at the first rollout
    start at or after each multiple of ``eval_freq`` (SeededEvaluation), one at the end."""
    out, t, nxt = [0], 0, eval_freq
    while t < budget:
        if t >= nxt:
            while nxt <= t:
                nxt += eval_freq
            out.append(t)
        t += rollout
    return [*out, t]


def _presets():
    for algo in ("ppo", "sac", "ppo_lag"):
        data = yaml.safe_load((ROOT / "agents" / f"{algo}.yaml").read_text())
        for env_id, hp in data.items():
            rollout = hp["n_envs"] * (hp["n_steps"] if "n_steps" in hp else hp["train_freq"])
            yield algo, env_id, rollout, int(float(hp["n_timesteps"]))


@pytest.mark.parametrize("algo, env_id, rollout, preset_budget", list(_presets()))
def test_default_evaluations_give_the_rule_5_per_fifth(algo, env_id, rollout, preset_budget):
    pytest.importorskip("stable_baselines3")
    from smpc_gym.agents.training import TrainingRun

    env = "smpc_gym/StaticObstacle-v0" if env_id == "default" else env_id
    for budget in {preset_budget, 300_000, 600_000, 1_000_000, 2_000_000}:
        run = TrainingRun(algo, env, timesteps=budget, progress=False)
        ts = _schedule(budget, run.eval_freq, rollout)
        assert len(ts) - 1 >= 25, (budget, len(ts))
        res = plateau_test(ts, np.ones(len(ts)))  # strict: raises with fewer than 5 a fifth
        assert min(res.n_before, res.n_last) >= MIN_PER_FIFTH


def test_default_evaluation_seeds_are_validation_seeds():
    pytest.importorskip("stable_baselines3")
    from smpc_gym.agents.training import CURVE_SEEDS, TrainingRun
    from smpc_gym.agents.tuning import VALIDATION_SEEDS
    from smpc_gym.envs.config import EVAL_SEEDS

    run = TrainingRun("ppo", "smpc_gym/Crosswind-v0", progress=False)
    assert run.eval_seeds == CURVE_SEEDS and len(set(run.eval_seeds)) >= MIN_EPISODES
    assert run.eval_freq == 1_000_000 // 26
    benchmark = set(EVAL_SEEDS)
    for suite in (ROOT / "benchmarks" / "suites").glob("*.yaml"):
        seeds = yaml.safe_load(suite.read_text()).get("seeds")
        if isinstance(seeds, dict) and suite.stem != "risk":  # risk: the SMPC's p study
            seeds = range(seeds["start"], seeds["start"] + seeds["count"])
            benchmark |= set(seeds)
        elif isinstance(seeds, list):
            benchmark |= set(seeds)
    assert benchmark >= set(range(10_000, 10_050))
    assert not benchmark & set(CURVE_SEEDS)
    assert set(VALIDATION_SEEDS) <= set(CURVE_SEEDS)


def test_a_short_run_with_the_default_schedule_has_5_evaluations_per_fifth(tmp_path,
                                                                          monkeypatch):
    pytest.importorskip("stable_baselines3")
    import smpc_gym.agents.training as training

    monkeypatch.setattr(training, "MIN_EVAL_FREQ", 1)  # the default schedule at a test budget
    hp = tmp_path / "ppo.yaml"
    hp.write_text(yaml.safe_dump({"default": {
        "n_timesteps": 26 * 128, "policy": "MlpPolicy", "n_envs": 1, "n_steps": 128,
        "batch_size": 128, "n_epochs": 1, "policy_kwargs": "dict(net_arch=[8])"}}))
    run = training.TrainingRun("ppo", "smpc_gym/StaticObstacle-v1", out=tmp_path / "run",
                               eval_seeds=(1,), hyperparams=hp, progress=False)
    assert run.eval_freq == 128
    run.run()
    with (tmp_path / "run" / "curve.csv").open() as f:
        ts = [int(r["timesteps"]) for r in csv.DictReader(f)]
    assert ts == _schedule(26 * 128, 128, 128)
    res = plateau_test(ts, np.ones(len(ts)))
    assert (res.n_before, res.n_last) == (5, 6)


def _bench_rl(monkeypatch):
    import importlib.util
    import sys

    path = ROOT / "benchmarks" / "bench_rl.py"
    spec = importlib.util.spec_from_file_location("bench_rl", path)
    mod = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, "bench_rl", mod)  # its dataclasses look themselves up
    spec.loader.exec_module(mod)
    return mod


def _write_curve(folder: Path, ts: np.ndarray, ret: np.ndarray) -> None:
    folder.mkdir(parents=True)
    with (folder / "curve.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["timesteps", "wall_time", "return", "return_std"])
        w.writerows([t, 0.0, r, 0.0] for t, r in zip(ts, ret, strict=True))
    (folder / "final.json").write_text("{}")


def test_bench_rl_prints_and_writes_the_plateau_table(tmp_path, monkeypatch, capsys):
    pytest.importorskip("stable_baselines3")
    bench = _bench_rl(monkeypatch)
    ts, rng = _grid(), np.random.default_rng(4)
    for k in range(3):
        _write_curve(tmp_path / "Flat" / f"ppo_lag_Flat_s{k}", ts,
                     300.0 + rng.normal(0.0, 5.0, ts.size))
    _write_curve(tmp_path / "Flat" / "sac_Flat_s0", ts, 300.0 * (1 + 0.006 * np.arange(ts.size)))
    _write_curve(tmp_path / "Short" / "ppo_Short_s0", ts[::2], np.ones(ts[::2].size))
    crash = np.full(ts.size, 250.0) + rng.normal(0.0, 5.0, ts.size)
    crash[-1] = 40.0
    _write_curve(tmp_path / "Crash" / "sac_Crash_s0", ts, crash)
    monkeypatch.setattr("sys.argv", ["bench_rl.py", "--plateau", str(tmp_path)])
    bench.main()
    out = capsys.readouterr().out
    assert "| Flat | ppo_lag | 0, 1, 2 | on plateau; evaluation seeds not recorded |" in out
    assert "| Flat | sac | 0 | rising (1 of 1 seeds); evaluation seeds not recorded |" in out
    assert "| Short | ppo | 0 | 1,000,000 | ? | 3 / 3 |" in out
    assert "too few evaluations (3 and 3 in the last two fifths; needs 5 each) |" in out
    assert ("| Crash | sac | 0 | too few seeds (1; needs 3); evaluation seeds not recorded; "
            "seed 0 ends in a collapse |") in out
    assert "| on plateau | 40.0 (collapse: the rest of the last fifth 2" in out
    page = (tmp_path / "plateau.md").read_text()
    assert page.startswith("# Plateau of the RL training curves\n\nGenerated on ")
    assert " at commit `" in page.splitlines()[2] and out in page
