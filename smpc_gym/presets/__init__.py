"""Packaged copies of the presets: ``scenarios.yaml`` (from the checkout's ``envs/``) and
``smpc.yaml``, ``ppo.yaml``, ``sac.yaml`` (from ``agents/``). The top-level files are the
documented, editable ones; ``tests/test_presets.py`` asserts these copies are identical.
``studies/`` holds the full-size study configs once (the checkout's ``benchmarks/studies`` is
a link to it)."""

from importlib import resources
from pathlib import Path

PRESET_DIR = Path(str(resources.files(__name__)))
SCENARIO_FILE = PRESET_DIR / "scenarios.yaml"
AGENT_FILE = PRESET_DIR / "smpc.yaml"

__all__ = ["AGENT_FILE", "PRESET_DIR", "SCENARIO_FILE"]
