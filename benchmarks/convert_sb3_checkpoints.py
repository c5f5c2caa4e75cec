"""Convert stable-baselines3 ``.zip`` checkpoints (+ ``.npz`` + ``.json``) to smpc-gym's
weights-only format (``.pt`` + ``.npz`` + ``.json``).

This UNPICKLES the zip (SB3's ``load``): run it only on files you trust (your own training
runs). ``python benchmarks/convert_sb3_checkpoints.py PREFIX [PREFIX ...]`` writes next to
each ``PREFIX.zip`` and leaves the zip in place (delete it once converted).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np


def convert(prefix: Path) -> Path:
    from stable_baselines3 import PPO, SAC

    from smpc_gym.agents.weights import save_checkpoint

    prefix = prefix.with_suffix("") if prefix.suffix == ".zip" else prefix
    meta = json.loads(prefix.with_suffix(".json").read_text())
    if meta.get("format"):
        return prefix.with_suffix(".json")
    algo = meta["algo"]
    model = {"ppo": PPO, "sac": SAC}[algo].load(prefix.with_suffix(".zip"), device="cpu")
    stats = None
    if meta.get("normalized"):
        with np.load(prefix.with_suffix(".npz"), allow_pickle=False) as z:
            stats = {k: z[k] for k in z.files}
    meta = {k: v for k, v in meta.items() if k != "normalized"}
    return save_checkpoint(prefix, algo, model, stats, meta)


if __name__ == "__main__":
    for arg in sys.argv[1:]:
        print(convert(Path(arg)))
