"""Planar angles: wrapping and the robot-follower misalignment (paper Tbl. 1).

Shared by the simulator (data) and the features (model), hence on the ground floor.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "wrap_angle",
    "misalignment",
]


def wrap_angle(a):
    """Wrap angles to [-pi, pi) radians (elementwise)."""
    return (np.asarray(a, dtype=float) + np.pi) % (2.0 * np.pi) - np.pi


def misalignment(robot_x, robot_y, robot_theta, goal_x, goal_y):
    """The robot's misalignment to the goal, ``theta = |wrap(bearing - heading)|``.

    Parameters
    ----------
    robot_x, robot_y : array_like, metres
    robot_theta : array_like, radians CCW from +x (any winding)
    goal_x, goal_y : array_like, metres
        Broadcast together.

    Returns
    -------
    ndarray, radians in [0, pi]
        0 = facing the goal, pi = facing away. Absolute value (a decision, docs/method.md
        "Variables"): a decrease means rotating toward the goal, whichever side the goal is
        on.
    """
    bearing = np.arctan2(np.asarray(goal_y, float) - robot_y, np.asarray(goal_x, float) - robot_x)
    return np.abs(wrap_angle(bearing - robot_theta))
