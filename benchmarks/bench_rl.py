"""RL baselines on this machine: training throughput (env steps per second of ``model.learn``
with 1 torch thread) for the shipped presets and for the SAC replay ratios the preset was
chosen from, and the plateau rule (:mod:`smpc_gym.agents.plateau`) on the training curves
under a folder.

    python benchmarks/bench_rl.py                        # throughput table
    python benchmarks/bench_rl.py --plateau docs/rl      # plateau of every */*/curve.csv

``--plateau FOLDER`` prints one row per run (``FOLDER/<scene>/<algo>_<scene>_s<k>/curve.csv``)
and one per (folder, algorithm) pair, and writes the same tables with the date and commit as
a page (``--page``, default ``FOLDER/plateau.md``).
"""

from __future__ import annotations

import argparse
import csv
import datetime
import json
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

import torch
import yaml

import smpc_gym  # noqa: F401
from smpc_gym import registry
from smpc_gym.agents.plateau import (
    COLLAPSE_SD,
    MIN_EPISODES,
    MIN_PER_FIFTH,
    MIN_SEEDS,
    RELATIVE_TOLERANCE,
    Plateau,
    pair_verdict,
    plateau_test,
)
from smpc_gym.agents.training import TrainingRun

SAC_RATIOS = ({"n_envs": 1, "train_freq": 1, "gradient_steps": 1},
              {"n_envs": 1, "train_freq": 8, "gradient_steps": 4},
              {"n_envs": 4, "train_freq": 4, "gradient_steps": 2},
              {"n_envs": 8, "train_freq": 4, "gradient_steps": 2})


def _suite_seeds(*names: str) -> frozenset[int]:
    """Episode seeds of the suites ``benchmarks/suites/<name>.yaml``."""
    out: set[int] = set()
    for name in names:
        seeds = yaml.safe_load((SUITES / f"{name}.yaml").read_text())["seeds"]
        out |= set(range(seeds["start"], seeds["start"] + seeds["count"])
                   if isinstance(seeds, dict) else seeds)
    return frozenset(out)


SUITES = Path(__file__).resolve().parent / "suites"
BENCHMARK_SEEDS = _suite_seeds("rl", "rl_shift")
"""The RL suites' evaluation seeds: a curve evaluated on any of them is flagged."""


def throughput(algo: str, steps: int, env_id: str = "smpc_gym/Crosswind-v0",
               **override) -> float:
    """Env steps/s of ``steps`` steps of learning (SAC: after its warm-up)."""
    torch.set_num_threads(1)
    n_envs = override.pop("n_envs", None)
    run = TrainingRun(algo, env_id, seed=0, timesteps=steps, progress=False, n_envs=n_envs)
    venv = run.make_env()
    cls = registry.algorithm(algo).model_class()
    kw = {**run.algo_kwargs, **override}
    if registry.algorithm(algo).base == "sac":
        kw["learning_starts"] = 0  # steady-state training, not the warm-up
    model = cls(run.policy, venv, seed=0, device="cpu", verbose=0, **kw)
    t = time.perf_counter()
    model.learn(steps)
    return steps / (time.perf_counter() - t)


def finished(run: Path) -> bool:
    """Whether a run folder's checkpoint has spent its budget (else no plateau verdict)."""
    meta = run / "checkpoint" / "model.json"
    if not meta.is_file():
        return (run / "final.json").is_file()
    m = json.loads(meta.read_text())
    return int(m.get("timesteps", 0)) >= int(m.get("budget", 1 << 62))


@dataclass(frozen=True)
class RunPlateau:
    """The plateau rule on one run folder's ``curve.csv``."""

    folder: str
    """The folder of runs it sits in (a scene, or a scene's variant)."""
    algo: str
    seed: int
    seeds: tuple[int, ...] | None
    """The seeds of its evaluations, one episode each (None: not recorded)."""
    finished: bool
    result: Plateau


def _run_identity(run: Path) -> tuple[str, int, tuple[int, ...] | None]:
    """(algorithm, seed, evaluation seeds) of a run folder: from its checkpoint's metadata,
    else (algorithm and seed) from the folder's name ``<algo>_<scene>_s<seed>``."""
    meta_path = run / "checkpoint" / "model.json"
    meta = json.loads(meta_path.read_text()) if meta_path.is_file() else {}
    stem, _, seed = run.name.rpartition("_s")
    algo = meta.get("algo") or max((a for a in registry.algorithm_names()
                                    if stem.startswith(a + "_")), key=len, default=stem)
    seeds = (meta.get("run") or {}).get("eval_seeds")
    return algo, int(meta.get("seed", seed)), (tuple(int(x) for x in seeds) if seeds else None)


def run_plateaus(folder: str | Path) -> list[RunPlateau]:
    """The plateau rule on every ``folder/<scene>/<run>/curve.csv``, sorted by path."""
    out = []
    for c in sorted(Path(folder).glob("*/*/curve.csv")):
        with c.open(newline="") as f:
            rows = list(csv.DictReader(f))
        if not rows:
            continue
        res = plateau_test([float(r["timesteps"]) for r in rows],
                           [float(r["return"]) for r in rows], strict=False)
        algo, seed, seeds = _run_identity(c.parent)
        out.append(RunPlateau(c.parent.parent.name, algo, seed, seeds, finished(c.parent),
                              res))
    return out


def _seeds(r: RunPlateau) -> str:
    """``10 (10000-10009)``: the count and range of a run's evaluation seeds."""
    if r.seeds is None:
        return "?"
    lo, hi = min(r.seeds), max(r.seeds)
    span = f"{lo}-{hi}" if len(set(r.seeds)) == hi - lo + 1 else f"{lo}..{hi}"
    return f"{len(r.seeds)} ({span})"


def _verdict(r: RunPlateau) -> str:
    return r.result.verdict if r.finished else f"running ({r.result.verdict})"


def _final(p: Plateau) -> str:
    """The final evaluation's return, and the collapse flag with what it was measured against."""
    text = f"{p.final:.1f}"
    if p.ends_in_collapse:
        text += f" (collapse: the rest of the last fifth {p.rest_mean:.1f}, SD {p.rest_sd:.1f})"
    return text


def plateau_tables(runs: list[RunPlateau]) -> str:
    """Markdown: one row per run, then one per (folder, algorithm) pair."""
    lines = ["| folder | algorithm | seed | env steps | episodes / evaluation (seeds) | "
             "evaluations (60-80% / 80-100%) | mean 60-80% | mean 80-100% | difference | 2 SE | "
             "threshold | verdict | final evaluation |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in runs:
        p = r.result
        lines.append(f"| {r.folder} | {r.algo} | {r.seed} | {p.budget:,.0f} | {_seeds(r)} | "
                     f"{p.n_before} / {p.n_last} | {p.mean_before:.1f} | {p.mean_last:.1f} | "
                     f"{p.difference:+.1f} | {p.two_se:.1f} | {p.threshold:.1f} | "
                     f"{_verdict(r)} | {_final(p)} |")
    pairs: dict[tuple[str, str], list[RunPlateau]] = {}
    for r in runs:
        pairs.setdefault((r.folder, r.algo), []).append(r)
    lines += ["", "| folder | algorithm | seeds | verdict |", "|---|---|---|---|"]
    for (folder, algo), rs in pairs.items():
        verdict = pair_verdict([r.result for r in rs])
        if not all(r.finished for r in rs):
            verdict = f"running ({verdict})"
        few = sorted({len(r.seeds) for r in rs if r.seeds is not None
                      and len(r.seeds) < MIN_EPISODES})
        held_out = any(r.seeds is not None and set(r.seeds) & BENCHMARK_SEEDS for r in rs)
        if few:
            verdict += (f"; evaluations of {', '.join(map(str, few))} episodes (the rule "
                        f"asks for {MIN_EPISODES})")
        if held_out:
            verdict += "; on the benchmark's evaluation seeds"
        if any(r.seeds is None for r in rs):
            verdict += "; evaluation seeds not recorded"
        collapsed = [str(r.seed) for r in rs if r.result.ends_in_collapse]
        if collapsed:
            verdict += (f"; seed {collapsed[0]} ends in a collapse" if len(collapsed) == 1
                        else f"; seeds {', '.join(collapsed)} end in a collapse")
        lines.append(f"| {folder} | {algo} | {', '.join(str(r.seed) for r in rs)} | "
                     f"{verdict} |")
    return "\n".join(lines) + "\n"


def _commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, check=True, cwd=Path(__file__).parent).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def plateau_page(folder: str | Path, tables: str) -> str:
    """The generated page: date, commit, the rule in brief, then :func:`plateau_tables`."""
    today = datetime.date.today().isoformat()
    return f"""# Plateau of the RL training curves

Generated on {today} at commit `{_commit()}` by
`python benchmarks/bench_rl.py --plateau {Path(folder).as_posix()}`; do not edit by hand.

The rule (`smpc_gym.agents.plateau`): a run is on its plateau when the mean evaluation return
over the last fifth of its budget (after 80% of the env steps of its last evaluation) exceeds
the mean over the fifth before (after 60%, up to 80%) by no more than the threshold,
max({RELATIVE_TOLERANCE:.0%} of the magnitude of the earlier mean, 2 SE), where SE =
sqrt(s1^2/n1 + s2^2/n2) from the per-evaluation returns of each fifth. With fewer than
{MIN_PER_FIFTH} evaluations in either fifth the rule does not judge. An (algorithm, folder)
pair is on its plateau when at least {MIN_SEEDS} seeds were judged and all are on theirs; one
rising seed makes the pair rising. The rule is stated for evaluations of at least
{MIN_EPISODES} episodes on validation seeds, none of them the benchmark's evaluation seeds
(10000-10049); the episodes column gives each run's count and seeds (from its checkpoint's
record; "?": not recorded). A fall between the two fifths passes the rule: it asks whether a
curve is still rising. So does a collapse in the final evaluation, which is flagged beside the
verdict when the final return lies more than {COLLAPSE_SD:g} SD (and more than
{RELATIVE_TOLERANCE:.0%}) below the mean of the last fifth's other evaluations, given at least
{MIN_PER_FIFTH - 1} of them: the shipped model is the final one.

{tables}"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plateau", default=None, help="folder of <scenario>/<run>/curve.csv")
    ap.add_argument("--page", default=None,
                    help="with --plateau: the page to write (default FOLDER/plateau.md)")
    args = ap.parse_args()
    if args.plateau:
        tables = plateau_tables(run_plateaus(args.plateau))
        print(tables, end="")
        page = Path(args.page) if args.page else Path(args.plateau) / "plateau.md"
        page.write_text(plateau_page(args.plateau, tables))
        return
    print("| algorithm | settings | env steps/s (Crosswind-v0, 1 torch thread) |")
    print("|---|---|---|")
    print(f"| PPO | preset (8 envs, n_steps 256, batch 512, 20 epochs) | "
          f"{throughput('ppo', 32768):,.0f} |", flush=True)
    print(f"| PPO-Lagrangian | preset (as PPO) | {throughput('ppo_lag', 32768):,.0f} |",
          flush=True)
    for r in SAC_RATIOS:
        ratio = r["gradient_steps"] / (r["n_envs"] * r["train_freq"])
        print(f"| SAC | {r['n_envs']} envs, train_freq {r['train_freq']}, gradient_steps "
              f"{r['gradient_steps']} (ratio 1/{1 / ratio:.0f}) | "
              f"{throughput('sac', 4000, **dict(r)):,.0f} |", flush=True)


if __name__ == "__main__":
    main()
