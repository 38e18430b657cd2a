"""A mission as a Gymnasium environment: the API's contract, the reward against closed forms, termination at a contact."""

from __future__ import annotations

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

from nsbcontrol import Mission, World, load_mission  # noqa: E402
from nsbcontrol.learning import MissionEnv  # noqa: E402
from nsbcontrol.mission import parse_mission  # noqa: E402


def test_the_environment_keeps_gymnasiums_contract() -> None:
    from gymnasium.utils.env_checker import check_env

    env = MissionEnv(load_mission("paper").model_copy(update={"duration": 2.0}))
    check_env(env, skip_render_check=True)
    a, _ = env.reset(seed=5)
    b, _ = env.reset(seed=5)
    np.testing.assert_array_equal(a, b)                       # a seed is a start, as nsb run --seed
    np.testing.assert_array_equal(a, World("paper", seed=5).poses())


def test_the_reward_is_the_goal_tasks_error_the_law_drives_to_zero() -> None:
    """The paper's mission driven by its own controller through the environment: each reward is
    −T (‖σ̃_b‖ + ‖σ̃_f‖), computed here from the observation (the steered points 4 cm ahead, the
    line of five at 0.3 m and −25° about the target (0.8, 1.5)), and the episode runs to its end."""
    env = MissionEnv("paper")
    obs, _ = env.reset(seed=3)
    controller = env.world.controller()
    c, s = np.cos(np.deg2rad(-25.0)), np.sin(np.deg2rad(-25.0))
    line = np.outer(np.arange(5) * 0.3 - 0.6, [c, s])
    total, steps, terminated, truncated = 0.0, 0, False, False
    while not (terminated or truncated):
        obs, reward, terminated, truncated, info = env.step(controller.commands(obs))
        steps += 1
        total += reward
        if info["t"] < 50.0 - 1e-9:       # before the inversion
            p = obs[:, :2] + 0.04 * np.column_stack([np.cos(obs[:, 2]), np.sin(obs[:, 2])])
            bary = np.hypot(*(p.mean(axis=0) - [0.8, 1.5]))
            form = np.linalg.norm(line - (p - p.mean(axis=0)))
            assert reward == pytest.approx(-0.2 * (bary + form), rel=1e-9, abs=1e-12)
    assert not terminated and steps == 500 and info["contacts"] == 0
    assert max(info["errors"].values()) < 0.02                 # the inverted line, reached
    assert -total < 0.2 * 500 * 2.0


def test_an_episode_ends_at_the_first_contact() -> None:
    """Two robots driven straight at each other (the others still): terminated, with the contact."""
    env = MissionEnv(_two_facing())
    env.reset(seed=0)
    ahead = np.array([[0.1, 0.0], [0.1, 0.0]])
    for _ in range(100):
        _, _, terminated, truncated, info = env.step(ahead)
        if terminated or truncated:
            break
    assert terminated and not truncated and info["contacts"] >= 1
    gap = np.hypot(*(env.world.truth()[0, :2] - env.world.truth()[1, :2]))
    assert gap < 2 * env.world.model.body_radius + 0.1 * 0.2      # within a period's travel of touching


def _two_facing() -> Mission:

    return parse_mission({"duration": 20.0, "sensing": {"noise": {"kind": "none"}},
                          "robots": {"model": "khepera2", "count": 2,
                                     "initial": {"poses": [[0.0, 0.0, 0.0], [0.5, 0.0, 180.0]]}},
                          "tasks": [{"barycenter": {"target": [0.25, 0.0]}}]})
