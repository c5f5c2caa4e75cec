"""A regular (non-editable) install works: build the wheel, install it into a fresh venv (its
dependencies are borrowed from the running interpreter's site-packages, without any editable
smpc_gym), then run ``smpc-gym bench`` on a tiny suite and ``smpc-gym train`` for a few hundred
steps from a folder outside the checkout (about 40 s here, so it runs in ``make test``)."""

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import venv
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parent.parent


CLEAN = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}


def _run(cmd, **kw):
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=900, env=CLEAN, **kw)
    assert out.returncode == 0, f"{cmd}\n{out.stdout[-3000:]}\n{out.stderr[-3000:]}"
    return out


def test_wheel_installs_and_runs_bench_and_train_outside_the_checkout(tmp_path):
    pytest.importorskip("setuptools")
    src = tmp_path / "src"  # setuptools writes build/ and *.egg-info next to the sources
    shutil.copytree(ROOT / "smpc_gym", src / "smpc_gym",
                    ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    for f in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / f, src / f)
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
          "-w", str(tmp_path / "dist"), str(src)])
    wheel = next((tmp_path / "dist").glob("smpc_gym-*.whl"))
    env_dir = tmp_path / "venv"
    venv.EnvBuilder(with_pip=False).create(env_dir)
    py = env_dir / "bin" / "python"
    site = Path(_run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()"
                      "['purelib'])"]).stdout.strip())
    # the dependencies, as a plain path entry: its .pth files (an editable smpc_gym) are
    # not processed, so only the wheel can provide smpc_gym
    (site / "deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    _run([str(py), "-m", "pip", "install", "--no-deps", "-q", str(wheel)])
    work = tmp_path / "elsewhere"
    work.mkdir()
    where = _run([str(py), "-c", "import smpc_gym; print(smpc_gym.__file__)"], cwd=work)
    assert where.stdout.strip().startswith(str(site)), where.stdout
    cli = env_dir / "bin" / "smpc-gym"
    (work / "tiny.yaml").write_text(yaml.safe_dump({
        "name": "tiny", "scenarios": [{"Short": {"id": "smpc_gym/Crosswind-v0",
                                                 "kwargs": {"max_episode_steps": 20}}}],
        "agents": ["smpc_p0.9", "lane_keeping", "ppo:ppo_Crosswind"], "seeds": [1]}))
    bench = _run([str(cli), "bench", "tiny.yaml", "--out", "b"], cwd=work)
    assert "3 episodes (0 failed" in bench.stdout, bench.stdout + bench.stderr
    train = _run([str(cli), "train", "--algo", "ppo", "--env", "smpc_gym/StaticObstacle-v0",
                  "--timesteps", "256", "--n-envs", "1", "--eval-freq", "256",
                  "--no-progress", "--out", "t"], cwd=work)
    assert (work / "t" / "final.json").is_file(), train.stderr
    # the same study configs as the checkout, from any working directory
    shipped = _run([str(py), "-c", "import json; from smpc_gym.studies import STUDIES, "
                    "shipped_config; print(json.dumps({n: shipped_config(n) for n in STUDIES}))"],
                   cwd=work)
    checkout = {n: (yaml.safe_load(f.read_text()) if (f := ROOT / "benchmarks" / "studies" /
                                                      f"{n}.yaml").is_file() else {})
                for n in json.loads(shipped.stdout)}
    assert json.loads(shipped.stdout) == checkout
    assert sum(1 for c in checkout.values() if c) >= 7
