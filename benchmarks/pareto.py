"""Return against at-fault collision rate, one point per agent and scenario, from benchmark
results folders: the Pareto view of a comparison in which no agent wins on both axes.

    python benchmarks/pareto.py out/traffic out/rl --out docs/img/pareto [--envs A,B]

x: the at-fault collision rate (the scene's collision rate where nothing is attributed) with
its Wilson 95 % interval; y: the mean return with its bootstrap 95 % interval. Agents on the
front (no other agent has at least their return at no more risk, and strictly better on one
axis) are drawn filled. One figure per scenario, ``pareto_<scenario>.png``, and a table on
stdout; its last two columns set each agent against ``--reference`` (default the SMPC,
``smpc_p0.9``) on each axis: "higher" / "lower" where the two 95 % intervals do not overlap,
"=" where they do (the two cannot be told apart on these seeds). A later folder's cell
(scenario, agent) replaces an earlier folder's; ``--envs`` keeps those scenarios, in that
order.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from smpc_gym.benchmark.figures import agent_color
from smpc_gym.benchmark.metrics import aggregate
from smpc_gym.benchmark.report import cells_of


def read_cells(folders: list[Path]) -> dict[str, dict[str, list[dict]]]:
    """{scenario: {agent: [episode rows]}} of the finished episodes (status ``ok``)."""
    cells: dict[str, dict[str, list[dict]]] = {}
    for (scen, agent), rows in cells_of(folders).items():
        cells.setdefault(scen, {})[agent] = rows
    return cells


def front(points: dict[str, tuple[float, float]]) -> set[str]:
    """Agents no other agent dominates: (risk, return) with lower risk and higher return
    better; ties on both axes keep both."""
    keep = set()
    for a, (ra, ga) in points.items():
        if not any((rb <= ra and gb >= ga) and (rb < ra or gb > ga)
                   for b, (rb, gb) in points.items() if b != a):
            keep.add(a)
    return keep


def versus(a: tuple[float, float, float], b: tuple[float, float, float]) -> str:
    """"higher" / "lower" when interval ``a`` = (value, lo, hi) lies wholly above / below
    ``b``, "=" when they overlap."""
    if a[1] > b[2]:
        return "higher"
    if a[2] < b[1]:
        return "lower"
    return "="


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("folders", nargs="+", type=Path)
    ap.add_argument("--out", type=Path, default=Path("out/pareto"))
    ap.add_argument("--reference", default="smpc_p0.9",
                    help="the agent every other is set against (default smpc_p0.9)")
    ap.add_argument("--envs", help="comma-separated scenarios to keep, in this order "
                                   "(default: every scenario of the folders)")
    args = ap.parse_args()
    cells = read_cells(args.folders)
    if args.envs:
        keep = [e.strip() for e in args.envs.split(",") if e.strip()]
        missing = [e for e in keep if e not in cells]
        if missing:
            raise SystemExit(f"--envs: no results for {missing}; the folders hold "
                             f"{sorted(cells)}")
        cells = {e: cells[e] for e in keep}
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    args.out.mkdir(parents=True, exist_ok=True)
    ref = args.reference
    print(f"| scenario | agent | n | at-fault rate [95 %] | return [95 %] | on the front | "
          f"at-fault vs {ref} | return vs {ref} |")
    print("|---|---|---|---|---|---|---|---|")
    for scen, agents in cells.items():
        stats = {a: (aggregate(rows, "collision_at_fault"), aggregate(rows, "return"))
                 for a, rows in agents.items()}
        best = front({a: (r[0], g[0]) for a, (r, g) in stats.items()})
        fig, ax = plt.subplots(figsize=(6.0, 4.2))
        for a, ((r, rlo, rhi), (g, glo, ghi)) in sorted(stats.items()):
            c = agent_color(a)
            ax.errorbar([r], [g], xerr=[[r - rlo], [rhi - r]], yerr=[[g - glo], [ghi - g]],
                        fmt="o", color=c, mfc=c if a in best else "white", capsize=3, label=a)
            ax.annotate(a, (r, g), textcoords="offset points", xytext=(6, 4), fontsize=7,
                        color=c)
            vs = ((versus((r, rlo, rhi), stats[ref][0]), versus((g, glo, ghi), stats[ref][1]))
                  if ref in stats and a != ref else ("", ""))
            print(f"| {scen} | {a} | {len(agents[a])} | {r:.2f} [{rlo:.2f}, {rhi:.2f}] | "
                  f"{g:.0f} [{glo:.0f}, {ghi:.0f}] | {'yes' if a in best else ''} | "
                  f"{vs[0]} | {vs[1]} |")
        ax.set_xlabel("at-fault collision rate (Wilson 95 %)")
        ax.set_ylabel("return (bootstrap 95 %)")
        ax.set_title(f"{scen}: filled = on the front")
        ax.set_xlim(left=-0.02)
        ax.legend(fontsize=7, loc="best")
        fig.tight_layout()
        fig.savefig(args.out / f"pareto_{scen}.png", dpi=110)
        plt.close(fig)


if __name__ == "__main__":
    main()
