"""highway-env traffic as obstacle streams (re-exports; the code lives in three modules).

* :mod:`.highway_scene`: frames (:func:`to_highway`, :func:`from_highway`), the scene options
  (:class:`HighwayScene`) and the spawn layout with the ego inside the traffic.
* :mod:`.highway_live`: :class:`HighwayLiveStream`, the live co-simulation (reactive).
* :mod:`.recording` and :mod:`.replay`: :func:`record_traffic`, :class:`TrafficRecording` and
  :class:`ReplayStream` (recorded, non-reactive).
"""

from .highway_live import HighwayLiveStream, overlapping_pairs
from .highway_scene import (
    HighwayScene,
    _Scene,
    from_highway,
    make_highway_env,
    populate,
    spawn_counts,
    to_highway,
)
from .recording import RECORDING_FORMAT, TrafficRecording, record_traffic
from .replay import ReplayStream

__all__ = ["RECORDING_FORMAT", "HighwayLiveStream", "HighwayScene", "ReplayStream",
           "TrafficRecording", "_Scene", "from_highway", "make_highway_env",
           "overlapping_pairs", "populate", "record_traffic", "spawn_counts", "to_highway"]
