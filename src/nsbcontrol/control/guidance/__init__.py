"""Guidance: where the team can go: free space, the widest ways through it, whether a mission is feasible."""

from .feasibility import Feasibility, Unreachable, check, feasibility_record, phase_slots
from .free_space import FreeSpace, Way

__all__ = ["Feasibility", "FreeSpace", "Unreachable", "Way", "check", "feasibility_record", "phase_slots"]
