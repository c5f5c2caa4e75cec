"""The thesis's studies, each one command (``smpc-gym study NAME``), deterministic given its
seeds: a figure, a CSV and a write-up in ``docs/studies/``. Full-size configs ship with the
package (``smpc_gym/presets/studies/<name>.yaml``, linked from the checkout's
``benchmarks/studies/``), so an installed package and the checkout run the same study;
``--quick`` runs the reduced form the tests use."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ..options import refuse_unknown
from ..presets import PRESET_DIR
from . import accuracy, calibration, crosswind, forms, horizon, location, risk, uncertainty

STUDIES = {"risk": (risk.run, risk.RiskConfig), "location": (location.run,
                                                             location.LocationConfig),
           "crosswind": (crosswind.run, crosswind.CrosswindConfig),
           "uncertainty": (uncertainty.run, uncertainty.UncertaintyConfig),
           "forms": (forms.run, forms.FormsConfig),
           "accuracy": (accuracy.run, accuracy.AccuracyConfig),
           "calibration": (calibration.run, calibration.CalibrationConfig),
           "horizon": (horizon.run, horizon.HorizonConfig)}
QUICK: dict[str, dict[str, Any]] = {
    "risk": {"ps": (0.5, 0.9, 0.99), "boundary_distances": (20.0, 40.0),
             "boundary_scales": (1.0, 8.0), "boundary_ps": (0.5, 0.9, 0.99)},
    "location": {"distances": (25.0, 45.0, 65.0), "offsets": (0.0,)},
    "crosswind": {"vehicles": ("bus",), "cp_ahead": (False,), "profiles": ("gust",),
                  "seeds": (0,), "steps": 200},
    "uncertainty": {"scales": (0.5, 4.0), "seeds": (0, 1)},
    "forms": {"distances": (40.0,), "offsets": (0.0,), "rh_seeds": (0,)},
    "accuracy": {"scenarios": ("Crosswind",), "refine_budgets": (0, 500), "seeds": (10003,)},
    "calibration": {"ps": (0.9,), "scenarios": ("StaticObstacle",), "vehicles": ("car",),
                    "samples": 2000, "open_loop_seeds": (10000, 10001),
                    "closed_loop_ps": (0.9,), "closed_loop_scenarios": ("StaticObstacle",),
                    "closed_loop_seeds": 4, "workers": 1},
    "horizon": {"ps": (0.9,), "cells": (("Crosswind", "bus"),), "seeds": (98003, 98004),
                "samples": 300, "workers": 1},
}


STUDY_CONFIG_DIR = PRESET_DIR / "studies"
"""The full-size study configs (package data)."""


def shipped_config(name: str) -> dict[str, Any]:
    """The full-size config of study ``name`` (``{}`` where none ships)."""
    import yaml

    if name not in STUDIES:
        raise ValueError(f"unknown study {name!r}; allowed: {sorted(STUDIES)}")
    path = STUDY_CONFIG_DIR / f"{name}.yaml"
    return (yaml.safe_load(path.read_text()) or {}) if path.is_file() else {}


def run_study(name: str, out: str | Path = "out/studies", quick: bool = False,
              config: dict[str, Any] | None = None):
    """Run a study and write its CSV, figure and Markdown into ``out`` (the committed write-ups
    are in docs/studies: replace them only with ``out="docs/studies"``)."""
    if name not in STUDIES:
        raise ValueError(f"unknown study {name!r}; allowed: {sorted(STUDIES)}")
    fn, cls = STUDIES[name]
    overrides = dict(QUICK[name] if quick else {}) | dict(config or {})
    refuse_unknown(cls, overrides, where=f" for study {name!r}")
    cfg = cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in overrides.items()})
    res = fn(cfg, Path(out))
    res.write(Path(out))
    return res
