"""Agents: SMPCAgent, MPCAgent, the lane-keeping baseline and the PPO / SAC checkpoints, all
with SB3's ``predict`` protocol; :func:`rollout` runs any of them for one seeded episode."""

from ..envs.actuators import input_to_command as physical_to_action
from ..envs.rollout import Episode, rollout
from .baseline import LaneKeepingAgent
from .rl import RLAgent, load_rl_agent
from .safety_filter import SafetyFilterAgent
from .smpc_agent import MPCAgent, SMPCAgent, decode_observation, load_agent_presets
from .tracking import DetectionTracker, TrackingSettings

__all__ = ["DetectionTracker", "Episode", "LaneKeepingAgent", "MPCAgent", "RLAgent",
           "SafetyFilterAgent", "SMPCAgent", "TrackingSettings", "decode_observation",
           "load_agent_presets", "load_rl_agent", "physical_to_action", "rollout"]
