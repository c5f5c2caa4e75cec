"""The ``smpc-gym`` argument parser: every command, its options, their types and ranges."""

from __future__ import annotations

import argparse

DESCRIPTION = "The ``smpc-gym`` command line."


def _number(kind: type, low: float, high: float | None = None, low_open: bool = False):
    """argparse ``type=``: a finite ``kind`` in [low, high] (``(low, ...`` with ``low_open``),
    else a usage error naming the value and the range."""
    import math

    def parse(text: str):
        try:
            v = kind(text)
        except ValueError:
            v = None
        ok = v is not None and math.isfinite(v) and (v > low if low_open else v >= low) and (
            high is None or v <= high)
        if not ok:
            rng = f"{'>' if low_open else '>='} {low:g}" + (f" and <= {high:g}" if high else "")
            what = "an integer" if kind is int else "a number"
            raise argparse.ArgumentTypeError(f"must be {what} {rng}, got {text!r}")
        return v

    parse.__name__ = kind.__name__  # argparse names the type in its messages
    return parse


POS_INT = _number(int, 1)
POS_FLOAT = _number(float, 0, low_open=True)


class _Formatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Defaults in every option's help; descriptions keep their line breaks."""


def build_parser() -> argparse.ArgumentParser:
    """The ``smpc-gym`` parser (every option has a help line; --help shows the defaults)."""
    from .. import __version__, registry

    ap = argparse.ArgumentParser(prog="smpc-gym", description=DESCRIPTION,
                                 formatter_class=_Formatter)
    ap.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = ap.add_subparsers(dest="cmd", required=True, metavar="COMMAND")

    def cmd(name: str, help: str) -> argparse.ArgumentParser:
        return sub.add_parser(name, help=help, description=help, formatter_class=_Formatter)

    d = cmd("demo", "SMPC (p = 0.9), MPC and lane keeping on StaticObstacle and Crosswind: a "
            "table and one figure per scenario")
    d.add_argument("--out", default="out/demo", help="folder for demo_table.md and the figures")
    d.add_argument("--seeds", type=POS_INT, default=3, help="episodes per agent and scenario")
    n = cmd("estimate-noise", "fit the LPV model-mismatch noise (thesis 3.1.8)")
    n.add_argument("--vehicle", default="all", help="vehicle preset name or 'all'")
    n.add_argument("--dt", type=_number(float, 0, 1.0, low_open=True), default=0.05,
                   help="control step (s)")
    n.add_argument("--samples", type=_number(int, 100), default=20000,
                   help="state samples to fit on")
    n.add_argument("--seed", type=int, default=0, help="seed of the samples")
    n.add_argument("--discretisation", choices=["exact", "euler"], default="exact",
                   help="of the LPV model: zero-order hold, or the thesis's Euler (eq. 3.7)")
    n.add_argument("--out", default="out/noise", help="folder (the shipped files are never "
                   "overwritten; copy a result into smpc_gym/data by hand)")
    r = cmd("record-traffic", "record seeded highway-env scenes for replay")
    r.add_argument("--episodes", type=POS_INT, default=8, help="scenes to record")
    r.add_argument("--seed", type=int, default=1000, help="first highway-env seed")
    r.add_argument("--duration", type=POS_FLOAT, default=40.0, help="seconds per episode")
    r.add_argument("--dt", type=_number(float, 0, 1.0, low_open=True), default=0.05,
                   help="recording step (s)")
    r.add_argument("--scene", choices=["highway", "merge", "lane_drop"], default="highway",
                   help="highway: the straight network (HighwayScene options); merge / "
                   "lane_drop: the ramp scenes (RampScene options; the ego in lane 1)")
    r.add_argument("--traffic", default="{}", help="JSON of HighwayScene (RampScene) options")
    r.add_argument("--ego-lane", type=_number(int, 0), default=1,
                   help="our lane index (0 = rightmost)")
    r.add_argument("--out", default="traffic.npz", help="recording file")
    c = cmd("import-commonroad", "convert a CommonRoad scenario (XML) into a traffic recording "
            "in the road-aligned frame of a lanelet path (the ego replaces a recorded vehicle)")
    c.add_argument("file", help="CommonRoad scenario (.xml or .xml.gz)")
    c.add_argument("--lanelet", type=int, default=None, help="first lanelet of the reference "
                   "path (followed by its successors); default: the lanelet without "
                   "predecessor whose path holds the most recorded vehicle states")
    c.add_argument("--dt", type=_number(float, 0.005, 0.5), default=0.05,
                   help="env step to resample to (s)")
    c.add_argument("--start-every", type=POS_FLOAT, default=1.5,
                   help="spacing of the start times tried per recorded vehicle (s)")
    c.add_argument("--min-duration", type=POS_FLOAT, default=3.0,
                   help="least recording an episode must have left (s)")
    c.add_argument("--min-speed", type=_number(float, 1.0), default=3.0,
                   help="least speed of the replaced vehicle at an episode's start (m/s)")
    c.add_argument("--min-path-time", type=POS_FLOAT, default=None,
                   help="keep the episodes whose ego, at its reference speed, stays on the "
                   "lanelet path (the recorded stretch) at least this long (s)")
    c.add_argument("--conflict-headway", type=POS_FLOAT, default=None,
                   help="keep the episodes in which driving on in the start lane at the "
                   "reference speed comes within this time headway (s) of a recorded vehicle "
                   "ahead")
    c.add_argument("--origin", default="commonroad-io",
                   help="repository the file comes from, naming the licence recorded in the "
                   "provenance (commonroad-io, commonroad-route-planner)")
    c.add_argument("--out", required=True, help="recording file (.npz)")
    t = cmd("train", "train a stable-baselines3 baseline (PPO, SAC or PPO-Lagrangian)")
    t.add_argument("--algo", choices=registry.algorithm_names(), required=True,
                   help="algorithm (ppo_lag: PPO-Lagrangian on info['cost'])")
    t.add_argument("--cost-budget", type=_number(float, 0), default=None,
                   help="ppo_lag: episode cost budget; None: the preset's (agents/ppo_lag.yaml)")
    t.add_argument("--env", required=True, help="scenario: short name or full id, any case "
                   "(Crosswind, crosswind, smpc_gym/Crosswind-v1)")
    t.add_argument("--timesteps", type=POS_INT, default=None,
                   help="env steps to train; None: the preset's n_timesteps")
    t.add_argument("--seed", type=int, default=0, help="training seed (one run)")
    t.add_argument("--seeds", default=None,
                   help="several seeds, e.g. 0,1,2: one run each, then learning curves")
    t.add_argument("--n-envs", type=POS_INT, default=None,
                   help="parallel envs per run; None: the preset's")
    t.add_argument("--eval-freq", type=POS_INT, default=None,
                   help="env steps between evaluations; None: --timesteps / 26 (at least "
                   "1000), or the run's own with --extend")
    t.add_argument("--workers", type=POS_INT, default=1, help="runs in parallel (with --seeds)")
    t.add_argument("--backend", choices=["process", "ray"], default="process",
                   help="executor for --seeds")
    t.add_argument("--hyperparams", default=None,
                   help="rl-zoo yaml; None: agents/<algo>.yaml")
    t.add_argument("--out", default=None, help="output folder; None: runs/<algo>_<env>_s<seed> "
                   "(runs/curves_<algo>_<env> with --seeds)")
    t.add_argument("--no-progress", action="store_true", help="no progress bar")
    t.add_argument("--extend", action="store_true",
                   help="continue a finished or stopped run in --out to a larger --timesteps")
    tu = cmd("tune", "a small Optuna search of PPO / SAC hyperparameters (validation seeds)")
    tu.add_argument("--algo", choices=registry.tunable_algorithms(), required=True,
                    help="algorithm")
    tu.add_argument("--env", required=True, help="scenario: short name or full id, any case")
    tu.add_argument("--trials", type=POS_INT, default=8,
                    help="trials in the study (counted over every process sharing --out)")
    tu.add_argument("--timesteps", type=POS_INT, default=100_000,
                    help="env steps per trial (rounded up to a multiple of every trial's "
                    "update size, so all trials train the same budget)")
    tu.add_argument("--out", default=None, help="study folder; None: runs/tune_<algo>_<env>")
    b = cmd("bench", "the SMPC-vs-RL benchmark (default suite: a few minutes)")
    b.add_argument("suite", nargs="?", default=None,
                   help="suite YAML; None: the built-in default suite")
    b.add_argument("--agents", default=None, help="comma-separated agent names (any case), "
                   "replacing the suite's: presets of agents/smpc.yaml, "
                   f"{', '.join((*registry.agent_names(), *registry.algorithm_names()))}, "
                   "ppo:<path>, package.module:factory")
    b.add_argument("--envs", default=None, help="comma-separated scenarios (short name or full "
                   "id, any case), replacing the suite's")
    b.add_argument("--episodes", type=POS_INT, default=None,
                   help="seeds per (scenario, agent), from the suite's first seed")
    b.add_argument("--workers", type=POS_INT, default=1, help="episodes in parallel")
    b.add_argument("--backend", choices=["process", "ray"], default="process",
                   help="executor: a local process pool or a Ray cluster")
    b.add_argument("--out", default="out/bench", help="results folder (resumed if it exists)")
    b.add_argument("--fresh", action="store_true",
                   help="delete the results in --out first instead of resuming")
    b.add_argument("--episode-timeout", type=POS_FLOAT, default=None,
                   help="seconds before a running episode is killed and recorded as failed; "
                   "None: 20x the scenario's simulated time, at least 300 s (a worker's first "
                   "episode compiles the kernels)")
    b.add_argument("--video", type=_number(int, 0), default=0, metavar="N",
                   help="record the first N episodes of each (scenario, agent) as MP4 in "
                   "--out/videos (needs the video extra)")
    st = cmd("study", "reproduce one of the thesis's studies")
    st.add_argument("name", help="risk, location, crosswind, uncertainty, forms, accuracy, "
                    "calibration or horizon")
    st.add_argument("--config", default=None, help="YAML of the study's options; None: the "
                    "shipped full-size config (smpc_gym/presets/studies/<name>.yaml, linked "
                    "as benchmarks/studies/) if present")
    st.add_argument("--quick", action="store_true", help="the reduced form the tests run")
    st.add_argument("--out", default="out/studies", help="folder for the figure, CSV and text "
                    "(the committed write-ups in docs/studies are only replaced with --out "
                    "docs/studies)")
    pl = cmd("plot", "regenerate report and figures from a results folder")
    pl.add_argument("folder", help="a bench results folder or a train --seeds folder")
    rd = cmd("render", "render a stored bench episode to MP4 or GIF (no agent is re-run)")
    rd.add_argument("folder", help="a bench results folder")
    rd.add_argument("--scenario", required=True, help="scenario name in that folder (any case)")
    rd.add_argument("--agent", required=True, help="agent name in that folder (any case)")
    rd.add_argument("--seed", type=int, default=None, help="episode seed; None: the first")
    rd.add_argument("--out", default=None, help="output .mp4 or .gif; None: "
                    "FOLDER/videos/<scenario>__<agent>__<seed>.mp4")
    rd.add_argument("--fps", type=_number(float, 0, 240, low_open=True), default=None,
                    help="frames per second, in (0, 240]; None: 1 / dt")
    return ap
