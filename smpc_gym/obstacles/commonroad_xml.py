"""A reader for the subset of the CommonRoad XML format that the importer needs.

Why not ``commonroad-io``: its releases from 2022.3 on pin protobuf 3.20.x (ray and
tensorboard here need a newer one; 2023.1 on also numpy < 2), and 2022.1, which installs
beside our pins, would add shapely, rtree, lxml, omegaconf and two more packages to every
install for what is, here, reading points. 2022.1 is the dev extra's peer check of this
reader (tests/test_commonroad.py). This module parses with the
standard library's ``xml.etree`` and understands both obstacle layouts of the format:

* 2020a: ``<dynamicObstacle id=..>`` elements;
* 2018a/2018b: ``<obstacle id=..>`` elements with ``<role>dynamic</role>``.

Read: the header (time step, version, benchmark id, author, affiliation, source), lanelets
(left / right bound polylines, successors, same-direction neighbours) and dynamic obstacles
with a rectangle shape (per time step: position, orientation, velocity). Everything else
(traffic signs, planning problems, static obstacles, intersections) is ignored.
"""

from __future__ import annotations

import gzip
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


class CommonRoadError(ValueError):
    """A file that is not a usable CommonRoad scenario (the message names file and problem)."""


@dataclass(frozen=True)
class Lanelet:
    """One lanelet: bound polylines (n, 2) (m) in the scenario's Cartesian frame."""

    id: int
    left: np.ndarray
    right: np.ndarray
    successors: tuple[int, ...] = ()
    predecessors: tuple[int, ...] = ()
    left_same: int | None = None
    """Adjacent lanelet on the left driving the same way (None: none or oncoming)."""
    right_same: int | None = None
    """Adjacent lanelet on the right driving the same way."""

    @property
    def centre(self) -> np.ndarray:
        """(n, 2) centre line: the mean of the two bounds, point by point (m)."""
        return 0.5 * (self.left + self.right)

    @property
    def width(self) -> np.ndarray:
        """(n,) distance between the bounds at each point pair (m)."""
        return np.hypot(*(self.left - self.right).T)


@dataclass(frozen=True)
class Obstacle:
    """A dynamic obstacle's recorded states at integer time steps ``steps`` (of ``dt``)."""

    id: int
    type: str
    length: float
    width: float
    steps: np.ndarray
    """(n,) integer time steps, increasing."""
    xy: np.ndarray
    """(n, 2) centre position (m)."""
    orientation: np.ndarray
    """(n,) heading (rad, counter-clockwise from x)."""
    velocity: np.ndarray
    """(n,) speed along the heading (m/s)."""


@dataclass(frozen=True)
class Scenario:
    """The parts of a CommonRoad scenario the importer uses."""

    path: str
    dt: float
    version: str
    benchmark_id: str
    header: dict[str, str]
    lanelets: dict[int, Lanelet] = field(default_factory=dict)
    obstacles: tuple[Obstacle, ...] = ()


def _points(path: Path, el: ET.Element | None, what: str) -> np.ndarray:
    if el is None:
        raise CommonRoadError(f"{path}: {what} is missing")
    pts = [(_num(path, p, "x"), _num(path, p, "y")) for p in el.findall("point")]
    if len(pts) < 2:
        raise CommonRoadError(f"{path}: {what} has {len(pts)} points (needs >= 2)")
    return np.array(pts, float)


def _num(path: Path, el: ET.Element, tag: str) -> float:
    txt = el.findtext(tag)
    try:
        v = float(txt)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise CommonRoadError(f"{path}: <{el.tag}> lacks a number in <{tag}> "
                              f"(got {txt!r})") from None
    if not np.isfinite(v):
        raise CommonRoadError(f"{path}: <{el.tag}>/<{tag}> is not finite ({txt!r})")
    return v


def _exact(path: Path, state: ET.Element, tag: str, default: float | None = None) -> float:
    el = state.find(tag)
    if el is None:
        if default is None:
            raise CommonRoadError(f"{path}: a state lacks <{tag}>")
        return default
    if el.find("exact") is not None:
        return _num(path, el, "exact")
    if el.find("intervalStart") is not None:  # an interval: its midpoint
        return 0.5 * (_num(path, el, "intervalStart") + _num(path, el, "intervalEnd"))
    raise CommonRoadError(f"{path}: <{tag}> has neither <exact> nor an interval")


def _ref(el: ET.Element | None) -> int | None:
    if el is None or el.get("drivingDir", "same") != "same":
        return None
    return int(el.get("ref"))


def _obstacle(path: Path, o: ET.Element) -> Obstacle | None:
    rect = o.find("shape/rectangle")
    if rect is None:  # circles / polygons: not a vehicle body this importer handles
        return None
    states = [o.find("initialState")] + o.findall("trajectory/state")
    if states[0] is None:
        raise CommonRoadError(f"{path}: obstacle {o.get('id')} has no <initialState>")
    rows = []
    for st in states:
        pos = st.find("position/point")
        if pos is None:
            raise CommonRoadError(f"{path}: obstacle {o.get('id')}: a state has no "
                                  "<position><point>")
        rows.append((_exact(path, st, "time"), _num(path, pos, "x"), _num(path, pos, "y"),
                     _exact(path, st, "orientation"), _exact(path, st, "velocity", 0.0)))
    a = np.array(sorted(rows))
    steps = np.round(a[:, 0]).astype(np.int64)
    if np.any(np.diff(steps) <= 0):
        raise CommonRoadError(f"{path}: obstacle {o.get('id')} repeats a time step")
    return Obstacle(int(o.get("id")), o.findtext("type", "unknown"),
                    _num(path, rect, "length"), _num(path, rect, "width"), steps,
                    a[:, 1:3].copy(), np.unwrap(a[:, 3]), a[:, 4].copy())


def read_scenario(path: str | Path) -> Scenario:
    """Parse a CommonRoad XML file (``.xml`` or gzip-compressed ``.xml.gz``); raise
    :class:`CommonRoadError` naming the file and the problem (not XML, not CommonRoad, no
    lanelets, no dynamic obstacles, malformed values)."""
    path = Path(path)
    if not path.is_file():
        raise CommonRoadError(f"{path}: no such file")
    try:
        if path.suffix == ".gz":
            with gzip.open(path) as f:
                root = ET.parse(f).getroot()
        else:
            root = ET.parse(path).getroot()
    except (ET.ParseError, OSError, EOFError) as exc:
        raise CommonRoadError(f"{path}: not an XML file ({exc})") from None
    if root.tag != "commonRoad":
        raise CommonRoadError(f"{path}: not a CommonRoad scenario (root element <{root.tag}>, "
                              "expected <commonRoad>)")
    try:
        dt = float(root.get("timeStepSize", "nan"))
    except ValueError:
        dt = float("nan")
    if not (np.isfinite(dt) and dt > 0):
        raise CommonRoadError(f"{path}: timeStepSize must be a positive number, got "
                              f"{root.get('timeStepSize')!r}")
    lanelets = {}
    for ll in root.findall("lanelet"):
        lid = int(ll.get("id"))
        left = _points(path, ll.find("leftBound"), f"lanelet {lid} leftBound")
        right = _points(path, ll.find("rightBound"), f"lanelet {lid} rightBound")
        if left.shape != right.shape:
            raise CommonRoadError(f"{path}: lanelet {lid} has {len(left)} left and "
                                  f"{len(right)} right bound points")
        lanelets[lid] = Lanelet(
            lid, left, right, tuple(int(s.get("ref")) for s in ll.findall("successor")),
            tuple(int(s.get("ref")) for s in ll.findall("predecessor")),
            _ref(ll.find("adjacentLeft")), _ref(ll.find("adjacentRight")))
    if not lanelets:
        raise CommonRoadError(f"{path}: empty scenario: it has no lanelets")
    elems = root.findall("dynamicObstacle") + [
        o for o in root.findall("obstacle") if o.findtext("role") == "dynamic"]
    obstacles = tuple(ob for ob in (_obstacle(path, o) for o in elems) if ob is not None)
    if not obstacles:
        raise CommonRoadError(f"{path}: empty scenario: it has no dynamic obstacle with a "
                              "rectangle shape")
    header = {k: root.get(k, "") for k in ("author", "affiliation", "source", "date")}
    return Scenario(str(path), dt, root.get("commonRoadVersion", ""),
                    root.get("benchmarkID", path.stem), header, lanelets, obstacles)
