"""The one check every options dict goes through before it becomes a settings dataclass."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable


def refuse_unknown(cls, given: Iterable[str], what: str = "option", where: str = "") -> None:
    """Raise ``ValueError("unknown <what>(s) [...]<where>; allowed: [...]")`` if ``given``
    names a field the dataclass ``cls`` does not have."""
    allowed = sorted(f.name for f in dataclasses.fields(cls))
    bad = sorted(set(given) - set(allowed))
    if bad:
        raise ValueError(f"unknown {what}(s) {bad}{where}; allowed: {allowed}")
