"""A finished simulation (mission, log, summary) and the random streams a run draws from."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..mission.build import initial_poses, resolve_layout, run_streams
from ..mission.schema import Mission
from ..run.log import Log
from ..run.summary import RunSummary

FloatArray = NDArray[np.float64]


@dataclass
class SimulationResult:
    """A finished run: the mission, the control-rate log and the summary (metrics).

    In a notebook it shows its verdict, summary and paths inline; :meth:`to_pandas` gives the log
    as a DataFrame (one row per robot per control step, the columns of log.parquet), and
    :meth:`figure` / :meth:`figures` draw the run's figures without writing it. ``engine`` says
    which simulator made it: "loop" or "batch".
    """

    mission: Mission
    log: Log
    summary: RunSummary
    engine: str = "loop"

    def to_pandas(self) -> Any:
        """The log as a pandas DataFrame (needs pandas)."""
        return self.log.table().to_pandas()

    def figure(self, name: str) -> Any:
        """One of the figures ``nsb run`` writes, drawn from this result with no folder on disk: a
        matplotlib Figure. ``name`` is its file stem ("fig5_paths") or a part that names it alone
        ("fig5", "paths", "task_errors")."""
        from ..run.folder import RunData
        from ..viz.figures import FIGURES, figure_stem

        return FIGURES[figure_stem(name)](RunData.from_result(self))

    def figures(self) -> dict[str, Any]:
        """Every figure ``nsb run`` writes, by file stem, in the report's order (matplotlib Figures)."""
        from ..run.folder import RunData
        from ..viz.figures import FIGURES

        run = RunData.from_result(self)
        return {stem: make(run) for stem, make in FIGURES.items()}

    def _repr_html_(self) -> str:
        from ..viz.inline import result_html

        return result_html(self)


def start_poses(mission: Mission, rng: np.random.Generator | None = None) -> FloatArray:
    """The initial poses (n, 3) that ``simulate(mission, rng)`` starts from — for a dry run of
    emulated robots that matches the simulation."""
    streams = run_streams(mission, rng)
    return initial_poses(resolve_layout(mission, streams[3]), streams[0])
