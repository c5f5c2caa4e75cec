"""Agents: SMPCAgent, MPCAgent and the lane-keeping baseline (SB3 ``predict`` protocol)."""

from .baseline import LaneKeepingAgent
from .smpc_agent import MPCAgent, SMPCAgent, decode_observation, load_agent_presets
from .smpc_agent import physical_to_action as physical_to_action

__all__ = ["LaneKeepingAgent", "MPCAgent", "SMPCAgent", "decode_observation",
           "load_agent_presets", "physical_to_action"]
