"""Ellipse obstacles and obstacle streams (static, scripted; traffic sources plug in here)."""

from .ellipse import ellipse_level, signed_distance
from .streams import (
                      DetectionNoise,
                      ObstacleFrame,
                      ObstacleSpec,
                      ObstacleStream,
                      ScriptedStream,
                      waypoint_positions,
)

__all__ = [
    "DetectionNoise", "ObstacleFrame", "ObstacleSpec", "ObstacleStream", "ScriptedStream",
    "ellipse_level", "signed_distance", "waypoint_positions",
]
