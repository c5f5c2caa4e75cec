"""Entry points given as callables or ``"module:attr"`` strings, resolved where they are used
(the registries of :mod:`smpc_gym.registry` and :mod:`smpc_gym.planning.backends`). This module
imports nothing of smpc-gym."""

from __future__ import annotations

import importlib
import re
from collections.abc import Callable
from typing import Any

REGISTERED_NAME = re.compile(r"[a-z][a-z0-9_.-]*")
"""What a registered name (algorithm, agent kind, solver) may be: lower case letters, digits,
'_', '.' or '-', starting with a letter."""

def resolve_entry_point(target: str | Callable[..., Any], what: str) -> Callable[..., Any]:
    """``target`` itself when callable, else the attribute ``attr`` of module ``module`` in
    ``"module:attr"``; refuses one that does not import or is not callable, naming it."""
    if callable(target):
        return target
    mod, sep, attr = str(target).partition(":")
    if not sep or not mod or not attr:
        raise ValueError(f"{what} {target!r} must be a callable or a 'module:attr' string")
    try:
        obj = getattr(importlib.import_module(mod), attr)
    except (ImportError, AttributeError) as exc:
        raise ValueError(f"{what} {target!r} is not importable: {exc}") from None
    if not callable(obj):
        raise ValueError(f"{what} {target!r} is not callable")
    return obj
