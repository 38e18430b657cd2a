"""What a mission may ask of the machine: step counts and the log's size, checked before allocating.

``nsb validate`` and ``nsb run`` read the same schema, so both refuse the same missions, with the
figure and its reason. The log keeps every control step of every robot in memory (the figures
and the summary read it whole), so its size is bounded by the machine's memory; the physics loop
runs every physics step, so their count is bounded by what finishes in reasonable time.
"""

from __future__ import annotations

import math
import os

#: Physics steps per control period at most: a finer step only costs time.
MAX_PHYSICS_PER_CONTROL = 100_000
#: Physics steps of a run at most (about a day of computing at the loop's speed).
MAX_PHYSICS_STEPS = 2_000_000_000
#: The log may take at most this share of the machine's memory.
MEMORY_SHARE = 0.5
#: Bytes the log keeps per robot and control step, besides its tasks' (poses, measurements,
#: commands, wheel speeds and units, flags, ages: 25 numbers; active obstacle records).
BYTES_PER_ROBOT_STEP = 8 * 25 + 64
#: Bytes per task, robot and control step (its error and the robot's, true and measured).
BYTES_PER_TASK_ROBOT_STEP = 8 * 4


def machine_memory() -> int | None:
    """The machine's physical memory, bytes (None where the system does not say)."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, ValueError, OSError):
        return None


def physics_steps(duration: float, physics_step: float) -> float:
    """Physics steps of a run of ``duration`` (s), as the engines count them (a float: it may be
    beyond any integer a machine holds)."""
    ratio = duration / physics_step
    return float(round(ratio)) if ratio < 2**62 else ratio


def control_steps(duration: float, control_period: float, physics_step: float) -> int:
    """Control steps of a run, as the engines count them: every control period that begins
    within its physics steps."""
    per = round(control_period / physics_step)
    return math.ceil(physics_steps(duration, physics_step) / per)


def log_bytes(steps: int, robots: int, tasks: int) -> int:
    """About how many bytes the log of a run takes."""
    return steps * robots * (BYTES_PER_ROBOT_STEP + tasks * BYTES_PER_TASK_ROBOT_STEP)


def gib(n: float) -> str:
    return f"{n / 2**30:.3g} GiB"
