"""Add a task of your own as a plug-in: sigma and J in one file, a spec for mission files, one register call.

Here robot 0 is a leader that must reach a given x (m), placed between the barycenter and the
formation. The base class supplies eq. (5) and the projector from ``sigma`` and ``jacobian``;
``Spec`` and ``from_spec`` let mission files use it as ``leader_x:`` (see ``examples/leader.yaml``)::

    nsb run examples/leader.yaml        # its `plugins: [custom_task.py]` imports this file

An installed package makes the plug-in permanent through the ``nsbcontrol.tasks`` entry point
(``leader_x = custom_task:LeaderX`` in its ``pyproject.toml``), with no ``--plugin``.

Run as a script, it shows the difference between the paper's eq. (6), which projects each level
only onto the null space of the level directly above — so the formation can still pull the leader
back through the barycenter's null space and they settle at a compromise — and the strict scheme
(``composition="strict"``), which protects every higher level and meets the leader's task.
"""

from __future__ import annotations

import numpy as np
from pydantic import Field

from nsbcontrol import compose, formations
from nsbcontrol.registry import register_task
from nsbcontrol.spec import Finite, Positive, TaskSpecBase
from nsbcontrol.tasks import Barycenter, RigidFormation, Task, TaskContext


class LeaderXSpec(TaskSpecBase):
    """The leader task in a mission file."""

    x: Finite = Field(description="Desired x of robot 0, m.")
    gain: Positive = Field(1.0, description="λ, 1/s.")


@register_task
class LeaderX(Task):
    """Robot 0's x coordinate: sigma = x_1 (m), J = [1, 0, …, 0] (1, 2n)."""

    kind = "leader_x"
    Spec = LeaderXSpec

    @classmethod
    def from_spec(cls, spec: LeaderXSpec, ctx: TaskContext) -> LeaderX:
        return cls(gain=spec.gain, target=[spec.x], name=spec.name)

    @classmethod
    def example(cls, rng: np.random.Generator) -> tuple[LeaderX, np.ndarray]:
        """A random instance and positions, for the contract tests (finite-difference Jacobian)."""
        n = int(rng.integers(1, 8))
        return cls(gain=rng.uniform(0.1, 2.0), target=[rng.uniform(-1, 1)]), rng.uniform(-1, 1, (n, 2))

    def sigma(self, p: np.ndarray) -> np.ndarray:
        return p[:1, 0].copy()

    def jacobian(self, p: np.ndarray) -> np.ndarray:
        J = np.zeros((1, 2 * len(p)))
        J[0, 0] = 1.0
        return J


def main() -> None:
    stack = [Barycenter((0.5, 0.5)), LeaderX(gain=1.0, target=[1.2]),
             RigidFormation(formations.line(3, 0.3), gain=1.0)]
    for composition in ("nsb", "strict"):
        p = np.array([[0.0, 0.0], [0.3, 0.0], [0.6, 0.0]])
        print(f"composition={composition!r}  (task error norms, m)")
        for step in range(60):
            r = compose(stack, p, composition=composition)
            p = p + 0.2 * r.velocity
            if step % 20 == 0 or step == 59:
                errors = ", ".join(f"{lv.name} {lv.error_norm:.3f}" for lv in r.levels)
                print(f"  step {step:2d}: {errors}")


if __name__ == "__main__":
    main()
