"""Test-suite settings: hypothesis draws the same examples on every run (CI must not depend
on a lucky draw; a failing example found locally stays reproducible)."""

from hypothesis import settings

settings.register_profile("deterministic", derandomize=True, deadline=None)
settings.load_profile("deterministic")
