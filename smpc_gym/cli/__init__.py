"""The ``smpc-gym`` command line: the parser (:mod:`.parser`) and one module per group of
commands (:mod:`.rl`, :mod:`.bench`, :mod:`.data`), each command a function of the parsed
arguments returning the exit code."""

from __future__ import annotations

import argparse
from collections.abc import Callable

from . import bench, data, rl
from .parser import build_parser

COMMANDS: dict[str, Callable[[argparse.Namespace], int]] = {
    "demo": data.demo, "estimate-noise": data.estimate_noise, "train": rl.train,
    "tune": rl.tune, "bench": bench.bench, "study": bench.study, "plot": bench.plot,
    "render": bench.render, "record-traffic": data.record_traffic,
    "import-commonroad": data.import_commonroad}
"""Each command of :func:`build_parser` and the function that runs it."""

__all__ = ["COMMANDS", "build_parser", "main"]


def main(argv: list[str] | None = None) -> int:
    """Run the ``smpc-gym`` command line; returns the exit code."""
    args = build_parser().parse_args(argv)
    return COMMANDS[args.cmd](args)
