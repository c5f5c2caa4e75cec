"""The report leads each scenario with a short table (at-fault collisions, off road, return,
min clearance, step time p95, each with its interval) and its trajectory figure, keeps every
metric below it, and writes the full table as summary.csv."""

import csv

import pytest
from test_report import _row, _write

from smpc_gym.benchmark.report import LEAD_METRICS, TABLE_METRICS, write_report


@pytest.mark.slow  # draws the report's figures
def test_each_scenario_leads_with_the_short_table_and_the_full_one_follows(tmp_path):
    rows = [_row(scen, agent, s, collision_at_fault=float(agent == "lane_keeping"),
                 collision=float(agent == "lane_keeping"), min_clearance=0.5 + 0.1 * s,
                 step_time_p95=1.0 + s)
            for scen in ("A", "B") for agent in ("mpc", "lane_keeping") for s in range(3)]
    _write(tmp_path, rows)
    written = {p.name for p in write_report(tmp_path)}
    text = (tmp_path / "report.md").read_text()
    results, full = text.index("## Results"), text.index("## All metrics")
    lead = text[results:full]
    for scen in ("A", "B"):
        block = lead[lead.index(f"### {scen}"):]
        header = block.splitlines()[2]
        assert header.startswith("| agent | n | at-fault collisions | off road | return | "
                                 "min clearance m | step time p95 ms |")
        first, second = block.splitlines()[4:6]
        assert first.startswith("| mpc | 3 | 0.00 [") and second.startswith("| lane_keeping |")
        assert f"(trajectories_{scen}.png)" in block.split("### ")[1]
    assert "collision (Wilson)" in text[full:]  # the full table is still there
    assert "summary.csv" in written
    with open(tmp_path / "summary.csv", newline="") as f:
        table = list(csv.DictReader(f))
    assert [(r["scenario"], r["agent"]) for r in table] == [
        ("A", "mpc"), ("A", "lane_keeping"), ("B", "mpc"), ("B", "lane_keeping")]
    for m in TABLE_METRICS:
        assert {m, f"{m}_lo", f"{m}_hi"} <= set(table[0])
    assert float(table[0]["min_clearance"]) == 0.6  # mean of 0.5, 0.6, 0.7
    assert set(LEAD_METRICS) <= set(TABLE_METRICS)
