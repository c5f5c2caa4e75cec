"""The report on hand-made rows: intervals inside each metric's domain (Wilson for rates at
0 and 1 for every n, bootstrap percentile otherwise), status counts summed over episodes,
failures first, one colour per agent in every figure."""

import json

import numpy as np
import pytest

from smpc_gym.benchmark.figures import AGENT_COLORS, NEUTRAL, agent_color
from smpc_gym.benchmark.metrics import METRICS, RATES, aggregate, bootstrap_ci, wilson_ci
from smpc_gym.benchmark.report import write_report
from smpc_gym.benchmark.runner import COLUMNS


def _row(scenario, agent, seed, **kw):
    r = {c: "" for c in COLUMNS}
    r.update({m: 0.0 for m in METRICS}, scenario=scenario, agent=agent, seed=seed, status="ok",
             steps=40, nominal_risk="")
    r.update(kw)
    return r


def _write(folder, rows):
    import csv

    with (folder / "episodes.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)


@pytest.mark.parametrize("n", range(1, 51))
def test_wilson_bounds_contain_the_rate_at_0_and_1(n):
    for k in (0, n):
        p, lo, hi = wilson_ci(k, n)
        assert 0.0 <= lo <= p <= hi <= 1.0
    assert wilson_ci(n, n)[2] == 1.0 and wilson_ci(0, n)[1] == 0.0


def test_bootstrap_interval_stays_in_the_range_of_the_data():
    rng = np.random.default_rng(1)
    for n in (1, 2, 3, 5, 20):
        x = np.abs(rng.standard_normal(n)) * 2  # a non-negative metric, e.g. ey_rms
        m, lo, hi = bootstrap_ci(x)
        assert x.min() <= lo <= m <= hi <= x.max()
    # the old normal interval of this sample went below zero
    x = np.array([0.01, 0.02, 3.0])
    assert bootstrap_ci(x)[1] >= 0.0


def test_the_bootstrap_interval_does_not_depend_on_the_order_of_the_episodes():
    x = np.random.default_rng(3).normal(280.0, 30.0, 50)
    assert bootstrap_ci(x) == bootstrap_ci(x[::-1]) == bootstrap_ci(np.random.default_rng(
        4).permutation(x))
    assert bootstrap_ci(x) == bootstrap_ci(x)  # seeded: a report is reproducible


def test_report_with_rates_at_0_and_1_does_not_crash(tmp_path):
    # a lane keeper that collides in every episode once crashed the report (rates at 0 and 1)
    rows = []
    for n_seed in (1, 6):
        for s in range(n_seed):
            rows.append(_row(f"S{n_seed}", "lane_keeping", s, collision=1.0, any_violation=1.0,
                             offroad=0.0, ey_rms=3.0 if s == 0 else 0.01,
                             violation_rate=1.0 / 40))
            rows.append(_row(f"S{n_seed}", "smpc_p0.9", s, nominal_risk=0.1, ey_rms=0.5 + s,
                             plan_status=json.dumps({"optimal": 10, "brake": s})))
    _write(tmp_path, rows)
    written = write_report(tmp_path)
    text = (tmp_path / "report.md").read_text()
    assert "violation_vs_p.png" in {p.name for p in written}
    assert "collision (Wilson)" in text and "ey_rms (bootstrap)" in text
    assert "-0." not in text  # no negative bound anywhere: every metric here is >= 0
    for scen, n in (("S1", 1), ("S6", 6)):
        rs = [r for r in rows if r["scenario"] == scen and r["agent"] == "lane_keeping"]
        for m in RATES:
            p, lo, hi = aggregate(rs, m)
            assert 0 <= lo <= p <= hi <= 1
        # status counts are summed over all episodes, not the first row
        brakes = sum(range(n))
        assert f"{scen} / smpc_p0.9 ({n} episodes): brake {brakes}, optimal {10 * n}" in text


def test_failures_come_first_with_their_error(tmp_path):
    rows = [_row("S", "mpc", s, status="failed", error="RuntimeError: solver exploded")
            for s in range(3)]
    _write(tmp_path, rows)
    write_report(tmp_path)
    text = (tmp_path / "report.md").read_text()
    assert text.index("## Failed episodes") < text.index("## Results")
    assert "3 of 3 episodes failed" in text and "RuntimeError: solver exploded" in text
    assert "No episode finished." in text


def test_palette_is_fixed_by_name_and_leaves_neutrals_to_the_scene():
    assert agent_color("sac") == agent_color("SAC") == AGENT_COLORS["sac"]
    assert agent_color("ppo:runs/x.zip") == agent_color("ppo")
    assert agent_color("my.module:factory") == agent_color("my.module:factory")
    assert not set(AGENT_COLORS.values()) & set(NEUTRAL.values())


def test_one_agent_has_the_same_colour_in_two_figures(tmp_path, monkeypatch):
    import matplotlib.colors as mcolors

    from smpc_gym.benchmark import figures

    # the agents come in another order in each scenario: positions must not pick colours
    order = {"A": ("sac", "mpc", "lane_keeping"), "B": ("lane_keeping", "sac", "mpc")}
    groups = {sc: {a: [_row(sc, a, s) for s in range(2)] for a in names}
              for sc, names in order.items()}
    (tmp_path / "trajectories").mkdir()
    for sc, agents in groups.items():
        for a, rs in agents.items():
            for r in rs:
                np.savez(tmp_path / "trajectories" / f"{sc}__{a}__{r['seed']}.npz",
                         s=np.arange(5.0), e_y=np.zeros(5), step_time=np.full(4, 1e-3),
                         bounds=np.array([-1.0, 1.0]), e_ref=0.0)
    figs = {}

    def keep(plt, fig, path):
        figs[path.name] = fig
        return path

    monkeypatch.setattr(figures, "_save", keep)
    figures.benchmark_figures(tmp_path, groups)
    colours: dict[str, set] = {}
    for name in ("trajectories_A.png", "trajectories_B.png"):
        for ln in figs[name].axes[0].get_lines():
            colours.setdefault(ln.get_label(), set()).add(mcolors.to_hex(ln.get_color()))
    for ax in figs["step_times.png"].axes:
        for patch in ax.patches:
            colours.setdefault(patch.get_label(), set()).add(
                mcolors.to_hex(patch.get_edgecolor()))
    for a in ("sac", "mpc", "lane_keeping"):
        assert colours[a] == {mcolors.to_hex(agent_color(a))}


def test_agents_are_ranked_on_at_fault_collisions(tmp_path):
    """An agent rear-ended in every episode (collisions, none at fault) ranks above one that
    caused a collision once; the total collision rate breaks ties."""
    rows = []
    for s in range(4):
        rows.append(_row("S", "causes_one", s, collision=float(s == 0),
                         collision_at_fault=float(s == 0)))
        rows.append(_row("S", "rear_ended", s, collision=1.0, collision_at_fault=0.0))
        rows.append(_row("S", "clean", s))
    _write(tmp_path, rows)
    write_report(tmp_path)
    text = (tmp_path / "report.md").read_text()
    order = [text.index(f"| {a} |") for a in ("clean", "rear_ended", "causes_one")]
    assert order == sorted(order)
    assert "collision_at_fault (Wilson)" in text


def test_cells_of_several_folders_lets_a_later_cell_replace_an_earlier_one(tmp_path):
    from smpc_gym.benchmark.report import cells_of

    head = "scenario,agent,seed,status,return\n"
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    (a / "episodes.csv").write_text(head + "S,x,0,ok,1\nS,x,1,failed,\nS,y,0,ok,2\n")
    (b / "episodes.csv").write_text(head + "S,x,0,ok,5\nS,x,1,ok,6\n")
    cells = cells_of([a, b])
    assert sorted(cells) == [("S", "x"), ("S", "y")]
    assert [r["return"] for r in cells[("S", "x")]] == ["5", "6"]
    assert [r["return"] for r in cells[("S", "y")]] == ["2"]
    assert [r["return"] for r in cells_of([a])[("S", "x")]] == ["1"]  # the failed row dropped
    with pytest.raises(FileNotFoundError, match="episodes.csv not found"):
        cells_of([tmp_path])


def test_folders_judged_by_different_at_fault_rules_are_not_merged(tmp_path):
    import json

    from smpc_gym.benchmark.report import at_fault_rule, cells_of
    from smpc_gym.envs.attribution import RULE

    head = "scenario,agent,seed,status,collision_at_fault\n"
    old, new, same = tmp_path / "old", tmp_path / "new", tmp_path / "same"
    for folder in (old, new, same):
        folder.mkdir()
        (folder / "episodes.csv").write_text(head + "S,x,0,ok,1\n")
    (old / "manifest.json").write_text(json.dumps({"digest": "d"}))  # before rules had numbers
    for folder in (new, same):
        (folder / "manifest.json").write_text(json.dumps({"at_fault_rule": RULE}))
    assert at_fault_rule(old) == 1 and at_fault_rule(new) == RULE > 1
    assert len(cells_of([new, same])[("S", "x")]) == 1
    with pytest.raises(ValueError, match=f"old: rule 1, .*new: rule {RULE}"):
        cells_of([old, new])
