"""The SMPC safety filter's cost and effect: step time (median / p99, policy included; wall
clock and the thread's CPU time, which a shared machine disturbs less), per step outcome, and
how often and how much it changes the wrapped policy's action, next to the SMPC alone, on the
same seeds in one run (the agents' episodes interleaved per seed).

    python benchmarks/bench_safety_filter.py [--seeds 10] [--start 10000]
        [--envs StaticObstacle,Crosswind] [--agents smpc,ppo+filter,lane_keeping+filter]
        [--ref REV] [--rev REV] [--by-outcome]
    python benchmarks/bench_safety_filter.py --agents ppo+filter,ppo+filter@horizon=40

Scenes are the suite's scenario presets (``HighwayReplay_heldout``, ``HighwayMerge``, ...);
``ppo`` / ``sac`` are the checkpoints the benchmark suites run on the scene (their
``checkpoints`` mappings: a ``*_heldout`` split runs those of its ``*_train`` split), observed
in their own layout; a scene without a checkpoint skips that agent. ``--ref REV`` runs the same
episodes a second time with the package as it is at git revision ``REV`` (``git archive`` into
``out/bench_cache/``), one worker process per side, the two sides alternating per episode
(never both busy at once): an A/B in one run on one host state, with the seeds whose collision
or bound-violation outcome differs listed. ``--rev REV`` takes the measured side from a
revision too (default: the checkout's package); either may also name a directory that holds a
``smpc_gym``. An SMPC or a filter takes :class:`~smpc_gym.planning.PlannerSettings` fields
after ``@`` (``ppo+filter@horizon=40``, pairs joined by ``:``), so two settings of one filter
run side by side on the same seeds. ``--by-outcome`` splits the passing steps into
"certified" (the certificate passed the proposal, no QP solved) and "pass" (the pinned solve
did), and gives each outcome's CPU time and QP solves per step (``SMPCPlanner.solves``,
discarded trials included). Every figure comes from this run; the first step of an episode
(the single-horizon plan) is left out of the step times.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tarfile
import time
from io import BytesIO
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
CACHE = ROOT / "out" / "bench_cache"
INFO = ("collision", "collision_at_fault", "bound_violation")
OUTCOMES = ("certified", "pass", "filtered", "fallback", "non_finite")
"""Step outcomes; "certified" is a pass on the certificate (no QP solve), "pass" one on the
pinned solve."""
PASSED = ("certified", "pass")


# --- the worker: one process per package version --------------------------------------------
class Timed:
    """An agent whose ``predict`` records its thread CPU time and wall time (s) and, behind a
    filter, the outcome of each step."""

    def __init__(self, agent):
        self.agent = agent
        self.cpu: list[float] = []
        self.kinds: list[str] = []
        self.solves: list[float] = []

    def reset(self):
        self.agent.reset()

    @property
    def last_plan(self):
        return getattr(self.agent, "last_plan", None)

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        stats = getattr(self.agent, "stats", None)
        before = dict(stats) if stats is not None else None
        certified, solves = self._certified(), self._solves()
        t = time.thread_time()
        out = self.agent.predict(obs, state, episode_start, deterministic)
        self.cpu.append(time.thread_time() - t)
        self.solves.append(self._solves() - solves)
        if before is not None:
            changed = [k for k in stats if stats[k] != before.get(k, 0)]
            kind = changed[0] if changed else "?"
            if kind == "pass" and self._certified() > certified:
                kind = "certified"  # a pass on the certificate, no QP solved
            self.kinds.append(kind)
        return out

    def _solves(self) -> float:
        """QP solves so far, discarded trials included: the agent's planners and, behind a
        filter, those of the policy it wraps (an SMPC); NaN for a package that does not count
        them."""
        planners = [*getattr(self.agent, "planners", []),
                    *getattr(getattr(self.agent, "policy", None), "planners", [])]
        if not all(hasattr(p, "solves") for p in planners):
            return float("nan")
        return sum(p.solves for p in planners)

    def _certified(self) -> int:
        """Certified plans so far (the solver event; 0 for a package without it)."""
        return sum(p.solver_counts.get("certified", 0)
                   for p in getattr(self.agent, "planners", []))


def planner_settings(agent: str) -> tuple[str, dict]:
    """``"ppo+filter@horizon=40:p=0.8"`` -> ``("ppo+filter", {"horizon": 40, "p": 0.8})``:
    the agent's name and the keyword arguments of its SMPC agent: the filter's
    (:class:`~smpc_gym.agents.SafetyFilterAgent`: ``certify``, ``filter_weight`` and the
    :class:`~smpc_gym.planning.PlannerSettings` fields) or the SMPC's own. Values are read as
    YAML scalars (``true``, ``40``, ``0.8``; write ``1.0e-4``, as YAML reads ``1e-4`` as a
    string)."""
    import yaml

    name, _, rest = agent.partition("@")
    settings = {}
    for item in filter(None, rest.split(":")):
        key, eq, value = item.partition("=")
        if not eq or not key:
            raise ValueError(f"{agent!r}: planner settings go as key=value pairs joined by "
                             f"':' after '@' (e.g. ppo+filter@horizon=40), got {item!r}")
        settings[key] = yaml.safe_load(value)
    return name, settings


AGENT_KEYWORDS = ("tracking", "vehicle", "lane_choice", "algorithm", "dt")
"""Keyword arguments of an SMPC agent besides the planner settings."""
FILTER_KEYWORDS = ("certify", "filter_weight")
"""Those a safety filter adds."""


def settings_problem(settings: dict, filtered: bool) -> str | None:
    """Why ``settings`` (from :func:`planner_settings`) cannot build the agent, or None: an
    unknown key, or a :class:`~smpc_gym.planning.PlannerSettings` field's value it refuses."""
    from dataclasses import fields

    from smpc_gym.planning import PlannerSettings

    planner = {f.name for f in fields(PlannerSettings)}
    allowed = planner | set(AGENT_KEYWORDS) | (set(FILTER_KEYWORDS) if filtered else set())
    unknown = sorted(set(settings) - allowed)
    if unknown:
        keywords = AGENT_KEYWORDS + (FILTER_KEYWORDS if filtered else ())
        return (f"unknown setting(s) {', '.join(unknown)}: PlannerSettings fields, "
                f"{', '.join(keywords)}")
    try:
        PlannerSettings(**{k: v for k, v in settings.items() if k in planner})
    except (TypeError, ValueError) as e:
        return str(e)
    return None


def _checkpoint(algo: str, scenario: str) -> str | None:
    """The checkpoint the benchmark suites run for ``algo`` on ``scenario`` (their
    ``checkpoints`` mappings: a recording's held-out split runs the policy trained on its
    training split), from the first suite that holds the scene: ``traffic.yaml``,
    ``rl_heldout.yaml``, then the default suite; None where none runs it."""
    from smpc_gym.benchmark.suite import load_suite

    for path in (ROOT / "benchmarks" / "suites" / "traffic.yaml",
                 ROOT / "benchmarks" / "suites" / "rl_heldout.yaml", None):
        try:
            suite = load_suite(path, agents=[algo], envs=[scenario])
        except ValueError:  # the scene is not in this suite, or the agent has no checkpoint
            continue
        return suite.agents[algo]["checkpoints"].get(scenario)
    return None


class Worker:
    """Builds each (scene, agent) once and runs its episodes on request."""

    def __init__(self):
        import smpc_gym  # noqa: F401 - the registry

        self.cells: dict[tuple[str, str], tuple] = {}

    def _cell(self, scenario: str, agent: str):
        key = (scenario, agent)
        if key in self.cells:
            return self.cells[key]
        import gymnasium as gym

        from smpc_gym.agents import LaneKeepingAgent, SafetyFilterAgent, SMPCAgent, rollout
        from smpc_gym.agents.rl import checkpoint_layout, checkpoint_meta, load_rl_agent
        from smpc_gym.benchmark.suite import scenario_entry

        _, spec = scenario_entry(scenario)
        env = gym.make(spec["id"], **spec["kwargs"])
        name, settings = planner_settings(agent)  # checked by main() before any episode
        filtered = name.endswith("+filter")
        inner = name.removesuffix("+filter")
        if inner in ("ppo", "sac"):
            ck = _checkpoint(inner, scenario)
            if ck is None:
                self.cells[key] = None
                return None
            env.unwrapped.use_layout(checkpoint_layout(checkpoint_meta(ck)[1], ck))
            policy = load_rl_agent(ck, env=env)
        elif inner == "lane_keeping":
            policy = LaneKeepingAgent(env)
        elif inner == "smpc":
            policy = SMPCAgent(env, **({} if filtered else settings))
        else:
            raise ValueError(f"unknown agent {agent!r}")
        built = SafetyFilterAgent(policy, env, **settings) if filtered else policy
        timed = Timed(built)
        rollout(env, timed, 95999)  # compile the kernels and load the policy outside the timing
        self.cells[key] = (env, built, timed)
        return self.cells[key]

    def episode(self, scenario: str, agent: str, seed: int) -> dict | None:
        from smpc_gym.agents import rollout

        cell = self._cell(scenario, agent)
        if cell is None:
            return None
        env, built, timed = cell
        timed.cpu, timed.kinds, timed.solves = [], [], []
        counts0 = dict(getattr(built, "status_counts", {}))
        d0 = len(getattr(built, "distances", []))
        ep = rollout(env, timed, seed, info_keys=INFO)
        counts = getattr(built, "status_counts", {})
        plans = sum(counts.values()) - sum(counts0.values())
        return {"seed": seed, "steps": ep.length, "wall": list(ep.step_times[1:]),
                "cpu": timed.cpu[1:],
                "kinds": timed.kinds[1:], "solves": timed.solves[1:], "plans": plans,
                "distances": list(getattr(built, "distances", [])[d0:]),
                **{k: bool(np.any(ep.infos[k])) for k in INFO}, "ret": float(ep.ret)}


def serve() -> None:
    """Worker loop: one JSON request per line on stdin, one JSON answer per line on stdout."""
    w = Worker()
    out = sys.stdout
    sys.stdout = sys.stderr  # library prints must not corrupt the answers
    for line in sys.stdin:
        req = json.loads(line)
        if req.get("hello"):  # which package this worker imported
            import smpc_gym

            out.write(json.dumps({"ok": str(Path(smpc_gym.__file__).parent)}) + "\n")
            out.flush()
            continue
        try:
            ans = {"ok": w.episode(req["scenario"], req["agent"], req["seed"])}
        except Exception as e:  # noqa: BLE001 - reported to the parent
            ans = {"error": f"{type(e).__name__}: {e}"}
        out.write(json.dumps(ans) + "\n")
        out.flush()


# --- the parent ----------------------------------------------------------------------------
def package_at(rev: str) -> Path:
    """A directory holding ``smpc_gym`` as at git revision ``rev`` (extracted once), or
    ``rev`` itself if it is such a directory."""
    if (Path(rev) / "smpc_gym" / "__init__.py").is_file():
        return Path(rev).resolve()
    sha = subprocess.run(["git", "rev-parse", "--short=10", rev], cwd=ROOT, check=True,
                         capture_output=True, text=True).stdout.strip()
    dest = CACHE / sha
    if not (dest / "smpc_gym" / "__init__.py").exists():
        data = subprocess.run(["git", "archive", sha, "smpc_gym"], cwd=ROOT, check=True,
                              capture_output=True).stdout
        dest.mkdir(parents=True, exist_ok=True)
        with tarfile.open(fileobj=BytesIO(data)) as tar:
            tar.extractall(dest, filter="data")
    return dest


class Side:
    """One worker process: the checkout's package (``path`` None) or an extracted one."""

    def __init__(self, label: str, path: Path | None):
        self.label = label
        env = dict(os.environ)
        if path is not None:
            env["PYTHONPATH"] = str(path) + os.pathsep + env.get("PYTHONPATH", "")
        self.proc = subprocess.Popen([sys.executable, str(Path(__file__).resolve()),
                                      "--worker"], env=env,
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                                     cwd=str(path) if path is not None else None)

    def ask(self, req: dict):
        self.proc.stdin.write(json.dumps(req) + "\n")
        self.proc.stdin.flush()
        return json.loads(self.proc.stdout.readline())

    def run(self, scenario: str, agent: str, seed: int) -> dict | None:
        ans = self.ask({"scenario": scenario, "agent": agent, "seed": seed})
        if "error" in ans:
            raise RuntimeError(f"{self.label}: {scenario} / {agent} / seed {seed}: "
                               f"{ans['error']}")
        return ans["ok"]

    def close(self) -> None:
        self.proc.stdin.close()
        self.proc.wait(timeout=60)


def _ms(x) -> np.ndarray:
    return np.asarray(x, float) * 1e3


def _row(scenario: str, agent: str, label: str, eps: list[dict], outcomes: bool) -> list[str]:
    cpu, wall = _ms([t for e in eps for t in e["cpu"]]), _ms([t for e in eps for t in e["wall"]])
    kinds = [k for e in eps for k in e["kinds"]]
    n_eps, steps = len(eps), sum(e["steps"] for e in eps)
    plans = sum(e["plans"] for e in eps)
    filt = planner_settings(agent)[0].endswith("+filter")
    mod = f"{np.mean([k not in PASSED for k in kinds]):.1%}" if filt else "-"
    fb = f"{np.mean([k == 'fallback' for k in kinds]):.1%}" if filt else "-"
    dist = [d for e in eps for d in e["distances"]]
    change = f"{np.mean(dist):.3f}" if dist else "-"
    lines = [f"| {scenario} | {agent} | {label} | {np.median(wall):.2f} | "
             f"{np.percentile(wall, 99):.2f} | {np.median(cpu):.2f} | "
             f"{np.percentile(cpu, 99):.2f} | {mod} | {fb} | {change} | "
             f"{sum(e['collision'] for e in eps)}/{n_eps} | "
             f"{sum(e['collision_at_fault'] for e in eps)}/{n_eps} | "
             f"{sum(e['bound_violation'] for e in eps)}/{n_eps} | "
             f"{np.mean([e['ret'] for e in eps]):.1f} | {plans}/{steps} |"]
    if outcomes and filt:
        solves = [m for e in eps for m in e["solves"]]
        for kind in OUTCOMES:
            c = np.array([t for t, k in zip(cpu, kinds, strict=True) if k == kind])
            if not c.size:
                continue
            per_step = np.array([m for m, k in zip(solves, kinds, strict=True) if k == kind])
            count = ("" if np.isnan(per_step).any() else
                     f"; QP solves median {np.median(per_step):g}, max {per_step.max():g}")
            lines.append(f"| | {kind} steps ({c.size}{count}) | {label} | | | "
                         f"{np.median(c):.2f} | {np.percentile(c, 99):.2f} | | | | | | | | |")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("--seeds", type=int, default=10, help="number of evaluation seeds")
    ap.add_argument("--start", type=int, default=10000, help="first seed")
    ap.add_argument("--envs", default="StaticObstacle,Crosswind",
                    help="scenario presets, comma-separated")
    ap.add_argument("--agents", default="smpc,ppo+filter,lane_keeping+filter",
                    help="smpc, ppo, sac, lane_keeping, each optionally +filter; an SMPC or "
                         "filter may take planner settings after '@' (smpc@horizon=40, "
                         "ppo+filter@horizon=40:p=0.8)")
    ap.add_argument("--ref", help="git revision to run the same episodes with (A/B)")
    ap.add_argument("--rev", help="git revision of the measured side (default: the checkout)")
    ap.add_argument("--by-outcome", action="store_true",
                    help="CPU time and QP solves per step outcome (certified / pass / "
                         "filtered / fallback) too")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        serve()
        return
    scenes, agents = args.envs.split(","), args.agents.split(",")
    for agent in agents:  # refused before any episode runs, not once per episode
        try:
            name, settings = planner_settings(agent)
        except ValueError as e:
            ap.error(str(e))
        inner = name.removesuffix("+filter")
        if inner not in ("smpc", "ppo", "sac", "lane_keeping"):
            ap.error(f"unknown agent {agent!r}: smpc, ppo, sac or lane_keeping, each "
                     "optionally +filter")
        if settings and not (name.endswith("+filter") or inner == "smpc"):
            ap.error(f"{agent!r}: settings after '@' need an SMPC or a filter")
        problem = settings_problem(settings, name.endswith("+filter"))
        if problem:
            ap.error(f"{agent!r}: {problem}")
    sides = [Side("this" if args.rev is None else args.rev,
                  None if args.rev is None else package_at(args.rev))]
    if args.ref:
        sides.append(Side(args.ref, package_at(args.ref)))
    seeds = range(args.start, args.start + args.seeds)
    results: dict[tuple[str, str, str], list[dict]] = {}
    failed: set[tuple[str, str, int]] = set()  # episodes that raised on some side
    print(f"{len(seeds)} seeds from {args.start}; sides: "
          + ", ".join(f"{s.label} ({s.ask({'hello': True})['ok']})" for s in sides), flush=True)
    try:
        for scenario in scenes:
            for i, seed in enumerate(seeds):
                for agent in agents:
                    order = sides if i % 2 == 0 else sides[::-1]  # alternate who goes first
                    for side in order:
                        try:
                            ep = side.run(scenario, agent, seed)
                        except RuntimeError as e:  # that episode's error, named; go on
                            print(f"failed: {e}", flush=True)
                            failed.add((scenario, agent, seed))
                            continue
                        if ep is not None:
                            results.setdefault((scenario, agent, side.label), []).append(ep)
    finally:
        for side in sides:
            side.close()
    print("| scenario | agent | code | step median ms | step p99 ms | CPU median ms | "
          "CPU p99 ms | modified steps | fallback steps | mean change (modified, inf-norm "
          "of the normalised action) | collisions | at fault | bound violations | return | "
          "plans / steps |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for scenario in scenes:
        for agent in agents:
            for side in sides:
                eps = results.get((scenario, agent, side.label))
                if eps:
                    print("\n".join(_row(scenario, agent, side.label, eps, args.by_outcome)))
    if args.ref:
        print("\nCPU time ratio (this / ref) per cell: median, p99")
        this, ref = sides[0].label, sides[1].label
        for scenario in scenes:
            for agent in agents:
                a, b = results.get((scenario, agent, this)), results.get((scenario, agent, ref))
                if a and b:
                    ca = _ms([t for e in a for t in e["cpu"]])
                    cb = _ms([t for e in b for t in e["cpu"]])
                    print(f"- {scenario} / {agent}: {np.median(ca) / np.median(cb):.2f}, "
                          f"{np.percentile(ca, 99) / np.percentile(cb, 99):.2f}")
                    by_seed = {e["seed"]: e for e in b}
                    for ea in a:
                        eb = by_seed.get(ea["seed"])
                        if eb is None:
                            continue
                        diff = [f"{k} {int(ea[k])} vs {int(eb[k])}" for k in INFO
                                if ea[k] != eb[k]]
                        if diff:
                            print(f"  - seed {ea['seed']}: " + ", ".join(diff))
    if failed:
        print(f"\n{len(failed)} episodes failed on a side (named above); the cells above hold "
              "each side's completed episodes")
        if not results:
            sys.exit("every episode failed")


if __name__ == "__main__":
    main()
