"""Guidance: where the team can go: free space, the widest ways through it, whether a mission is feasible.

:mod:`.free_space` (the clearance grid), :mod:`.geodesic` (the references of stalled robots, which
the mission controller applies) and :mod:`.feasibility` (whether every slot can be reached; it
replays the controller's events, so import it as its own module).
"""

from .free_space import FreeSpace, Way
from .geodesic import Guide, StallRule

__all__ = ["FreeSpace", "Guide", "StallRule", "Way"]
