"""Simulated worlds behind the RobotIO/Clock boundary, and the engines that run a mission on them."""

from .engine import ENGINES, simulate
from .result import SimulationResult, start_poses

__all__ = ["ENGINES", "SimulationResult", "simulate", "start_poses"]
