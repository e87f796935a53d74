"""The hard limits of eq. 2 on an air-velocity command: what a UAV can fly next step.

A command is an air velocity (the wind adds to it over the ground). From the UAV's air
velocity ``v_prev`` the heading may change by at most ``max_turn = phi_max dt`` per
control step, when the UAV moves (below :data:`REST_SPEED` its heading is free), and the
airspeed is at most ``v_max``. The safety filter, the escape look-ahead and the loop all
limit through :func:`limit_command`, so what they check is what is flown.
"""

from __future__ import annotations

import numpy as np

#: Below this airspeed (m/s) a UAV's heading is free (it can turn on the spot).
REST_SPEED = 0.5


def limit_command(v_cmd: np.ndarray, v_prev: np.ndarray, v_max: float,
                  max_turn: float) -> np.ndarray:
    """Hard limits (eq. 2) on air-velocity commands (N, 2): heading change <= ``max_turn``
    from ``v_prev`` (N, 2) (when moving), speed <= ``v_max``; along the allowed heading
    the speed is the command's component there (a command behind the UAV gives 0)."""
    speed = np.linalg.norm(v_cmd, axis=1)
    h_cmd = np.arctan2(v_cmd[:, 1], v_cmd[:, 0])
    moving = np.linalg.norm(v_prev, axis=1) >= REST_SPEED
    h_old = np.arctan2(v_prev[:, 1], v_prev[:, 0])
    dh = np.clip(np.mod(h_cmd - h_old + np.pi, 2 * np.pi) - np.pi, -max_turn, max_turn)
    h = np.where(moving, h_old + dh, h_cmd)
    # Speed along the allowed heading (no faster than commanded in that direction).
    along = np.where(moving, speed * np.cos(h - h_cmd), speed)
    s = np.clip(along, 0.0, v_max)
    return s[:, None] * np.stack([np.cos(h), np.sin(h)], axis=1)


__all__ = ["REST_SPEED", "limit_command"]
