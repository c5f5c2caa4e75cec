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

Physics and units are checked while reading, each refusal naming the element and the allowed
range: the time step (:data:`DT_RANGE`), vehicle sizes (:data:`LENGTH_RANGE`,
:data:`WIDTH_RANGE`), speeds (:data:`SPEED_RANGE`, and their agreement with the recorded
positions: speeds in km/h or coordinates in mm disagree), the number of time steps,
lanelets, points and obstacles, and the size of the (decompressed) XML
(:data:`MAX_XML_BYTES`) and its number of elements (:data:`MAX_ELEMENTS`), read in
bounded chunks.
"""

from __future__ import annotations

import gzip
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


class CommonRoadError(ValueError):
    """A file that is not a usable CommonRoad scenario (the message names file and problem)."""


DT_RANGE = (0.01, 1.0)
"""Allowed ``timeStepSize`` (s)."""
LENGTH_RANGE = (0.5, 30.0)
"""Allowed vehicle rectangle length (m)."""
WIDTH_RANGE = (0.3, 5.0)
"""Allowed vehicle rectangle width (m)."""
SPEED_RANGE = (0.0, 70.0)
"""Allowed recorded speed (m/s); a reversing vehicle (negative speed) is not a highway's."""
SPEED_TOLERANCE = 0.5
"""m/s below 0 still read as standing (measurement noise)."""
SPEED_RATIO = (0.5, 2.0)
"""Allowed median ratio of the recorded speed to the speed of the recorded positions
(moving vehicles): outside it, speeds and positions are in different units."""
MAX_XML_BYTES = 100_000_000
"""Largest XML text read (after decompression)."""
MAX_TIME_STEPS = 100_000
"""Largest time step index of a state (with the time step: the recording's length)."""
MAX_ELEMENTS = 3_000_000
"""Most XML elements read (each costs memory in the parsed tree)."""
MAX_LANELETS = 10_000
MAX_OBSTACLES = 10_000
MAX_POINTS = 100_000
"""Largest number of points of one bound polyline."""


class _Bounded:
    """A binary stream that raises once more than ``limit`` bytes were read from it."""

    def __init__(self, f, limit: int, path: Path):
        self.f, self.limit, self.path, self.n = f, limit, path, 0

    def read(self, size: int = -1) -> bytes:
        chunk = self.f.read(65536 if size is None or size < 0 else min(size, 1 << 20))
        self.n += len(chunk)
        if self.n > self.limit:
            raise CommonRoadError(f"{self.path}: the XML is larger than {self.limit:,} bytes "
                                  "(after decompression); refusing to read it")
        return chunk


def _int(path: Path, el: ET.Element, attr: str, what: str) -> int:
    """An integer attribute, or an error naming the element and the attribute."""
    txt = el.get(attr)
    try:
        return int(txt)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise CommonRoadError(f"{path}: {what} <{el.tag}> needs an integer {attr}=\"...\" "
                              f"(got {txt!r})") from None


def _in_range(path: Path, what: str, v: float, rng: tuple[float, float], unit: str) -> None:
    if not rng[0] <= v <= rng[1]:
        raise CommonRoadError(f"{path}: {what} is {v:g} {unit}; allowed [{rng[0]:g}, "
                              f"{rng[1]:g}] {unit} (CommonRoad uses SI units: m, s, m/s)")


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
    found = el.findall("point")
    if len(found) > MAX_POINTS:
        raise CommonRoadError(f"{path}: {what} has {len(found)} points; at most {MAX_POINTS}")
    pts = [(_num(path, p, "x"), _num(path, p, "y")) for p in found]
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


def _ref(path: Path, el: ET.Element | None, what: str) -> int | None:
    if el is None or el.get("drivingDir", "same") != "same":
        return None
    return _int(path, el, "ref", what)


def _obstacle(path: Path, o: ET.Element) -> Obstacle | None:
    rect = o.find("shape/rectangle")
    if rect is None:  # circles / polygons: not a vehicle body this importer handles
        return None
    oid = _int(path, o, "id", "an obstacle")
    states = [o.find("initialState")] + o.findall("trajectory/state")
    if states[0] is None:
        raise CommonRoadError(f"{path}: obstacle {oid} has no <initialState>")
    if len(states) > MAX_TIME_STEPS:
        raise CommonRoadError(f"{path}: obstacle {oid} has {len(states)} states; at most "
                              f"{MAX_TIME_STEPS}")
    length, width = _num(path, rect, "length"), _num(path, rect, "width")
    _in_range(path, f"obstacle {oid} <rectangle><length>", length, LENGTH_RANGE, "m")
    _in_range(path, f"obstacle {oid} <rectangle><width>", width, WIDTH_RANGE, "m")
    rows = []
    for st in states:
        pos = st.find("position/point")
        if pos is None:
            raise CommonRoadError(f"{path}: obstacle {o.get('id')}: a state has no "
                                  "<position><point>")
        rows.append((_exact(path, st, "time"), _num(path, pos, "x"), _num(path, pos, "y"),
                     _exact(path, st, "orientation"), _exact(path, st, "velocity", 0.0)))
    a = np.array(sorted(rows))
    if a[0, 0] < 0 or a[-1, 0] > MAX_TIME_STEPS:
        raise CommonRoadError(f"{path}: obstacle {oid} has a <time> of {a[0, 0]:g} .. "
                              f"{a[-1, 0]:g}; allowed time step indices [0, {MAX_TIME_STEPS}]")
    steps = np.round(a[:, 0]).astype(np.int64)
    if np.any(np.diff(steps) <= 0):
        raise CommonRoadError(f"{path}: obstacle {oid} repeats a time step")
    v = a[:, 4]
    bad = np.flatnonzero((v < SPEED_RANGE[0] - SPEED_TOLERANCE) | (v > SPEED_RANGE[1]))
    if bad.size:
        raise CommonRoadError(f"{path}: obstacle {oid} <velocity> at time step "
                              f"{steps[bad[0]]} is {v[bad[0]]:g} m/s; allowed "
                              f"[{SPEED_RANGE[0]:g}, {SPEED_RANGE[1]:g}] m/s (CommonRoad uses "
                              "m/s, not km/h)")
    return Obstacle(oid, o.findtext("type", "unknown"), length, width, steps,
                    a[:, 1:3].copy(), np.unwrap(a[:, 3]), np.maximum(v, 0.0))


def _check_units(path: Path, dt: float, obstacles: tuple[Obstacle, ...]) -> None:
    """Refuse speeds that disagree with the recorded positions (km/h, mm, a wrong time
    step): the median ratio over moving vehicles must lie in :data:`SPEED_RATIO`."""
    ratios = []
    for o in obstacles:
        if o.steps.size < 2:
            continue
        moved = np.hypot(*np.diff(o.xy, axis=0).T) / (np.diff(o.steps) * dt)
        v = 0.5 * (o.velocity[1:] + o.velocity[:-1])
        ok = (moved > 1.0) & (v > 1.0)
        ratios.extend(v[ok] / moved[ok])
    if len(ratios) < 3:
        return
    r = float(np.median(ratios))
    if not SPEED_RATIO[0] <= r <= SPEED_RATIO[1]:
        raise CommonRoadError(
            f"{path}: the recorded <velocity> values are {r:.3g} times the speed of the "
            f"recorded positions (timeStepSize {dt:g} s); allowed [{SPEED_RATIO[0]:g}, "
            f"{SPEED_RATIO[1]:g}]: speeds, coordinates and time step must be in m/s, m and s "
            "(km/h speeds give about 3.6, mm coordinates about 0.001)")


def read_scenario(path: str | Path) -> Scenario:
    """Parse a CommonRoad XML file (``.xml`` or gzip-compressed ``.xml.gz``); raise
    :class:`CommonRoadError` naming the file and the problem (not XML, not CommonRoad, no
    lanelets, no dynamic obstacles, malformed values)."""
    path = Path(path)
    if not path.is_file():
        raise CommonRoadError(f"{path}: no such file")
    size = os.path.getsize(path)
    if size > MAX_XML_BYTES:
        raise CommonRoadError(f"{path}: {size:,} bytes; at most {MAX_XML_BYTES:,}")
    try:
        with (gzip.open(path) if path.suffix == ".gz" else path.open("rb")) as f:
            events = ET.iterparse(_Bounded(f, MAX_XML_BYTES, path), events=("start",))
            for n, _ in enumerate(events, 1):
                if n > MAX_ELEMENTS:
                    raise CommonRoadError(f"{path}: more than {MAX_ELEMENTS:,} XML elements; "
                                          "refusing to read further")
            root = events.root
    except (ET.ParseError, OSError, EOFError) as exc:
        raise CommonRoadError(f"{path}: not an XML file ({exc})") from None
    if root.tag != "commonRoad":
        raise CommonRoadError(f"{path}: not a CommonRoad scenario (root element <{root.tag}>, "
                              "expected <commonRoad>)")
    try:
        dt = float(root.get("timeStepSize", "nan"))
    except ValueError:
        dt = float("nan")
    if not (np.isfinite(dt) and DT_RANGE[0] <= dt <= DT_RANGE[1]):
        raise CommonRoadError(f"{path}: <commonRoad timeStepSize> must be a number in "
                              f"[{DT_RANGE[0]:g}, {DT_RANGE[1]:g}] s, got "
                              f"{root.get('timeStepSize')!r}")
    lanelets = {}
    found = root.findall("lanelet")
    if len(found) > MAX_LANELETS:
        raise CommonRoadError(f"{path}: {len(found)} lanelets; at most {MAX_LANELETS}")
    for ll in found:
        lid = _int(path, ll, "id", "a lanelet")
        if lid in lanelets:
            raise CommonRoadError(f"{path}: lanelet id {lid} appears twice")
        left = _points(path, ll.find("leftBound"), f"lanelet {lid} leftBound")
        right = _points(path, ll.find("rightBound"), f"lanelet {lid} rightBound")
        if left.shape != right.shape:
            raise CommonRoadError(f"{path}: lanelet {lid} has {len(left)} left and "
                                  f"{len(right)} right bound points")
        what = f"lanelet {lid}"
        lanelets[lid] = Lanelet(
            lid, left, right,
            tuple(_int(path, s, "ref", what) for s in ll.findall("successor")),
            tuple(_int(path, s, "ref", what) for s in ll.findall("predecessor")),
            _ref(path, ll.find("adjacentLeft"), what),
            _ref(path, ll.find("adjacentRight"), what))
    if not lanelets:
        raise CommonRoadError(f"{path}: empty scenario: it has no lanelets")
    elems = root.findall("dynamicObstacle") + [
        o for o in root.findall("obstacle") if o.findtext("role") == "dynamic"]
    if len(elems) > MAX_OBSTACLES:
        raise CommonRoadError(f"{path}: {len(elems)} dynamic obstacles; at most "
                              f"{MAX_OBSTACLES}")
    obstacles = tuple(ob for ob in (_obstacle(path, o) for o in elems) if ob is not None)
    if not obstacles:
        raise CommonRoadError(f"{path}: empty scenario: it has no dynamic obstacle with a "
                              "rectangle shape")
    _check_units(path, dt, obstacles)
    header = {k: root.get(k, "") for k in ("author", "affiliation", "source", "date")}
    return Scenario(str(path), dt, root.get("commonRoadVersion", ""),
                    root.get("benchmarkID", path.stem), header, lanelets, obstacles)
