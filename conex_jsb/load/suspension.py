"""The sling: hooks, lift points and what the hooks measure (docs/model.md "Rigging", "Measured quantities").

Cables 1, 2 hang from the rear hook (index 1), cables 3, 4 from the forward hook (index 0).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..units import in_to_ft

FWD, REAR = 0, 1
CABLE_HOOK = np.array([REAR, REAR, FWD, FWD], dtype=np.int64)


@njit(cache=True)
def hook_force_angles(fx, fy, fz):
    """(theta_h, phi_h) in rad of a hook force F_h in E: theta_h = atan2(-F_x, F_z), phi_h = atan2(F_y, |F_xz|)."""
    return math.atan2(-fx, fz), math.atan2(fy, math.sqrt(fx * fx + fz * fz))


def tunnel_hook_positions_e_ft(hook_separation_in: float, rear_hook_raise_in: float) -> np.ndarray:
    """(2, 3) nominal hook positions in the tunnel frame E: forward hook at the origin, rear hook aft and raised."""
    return np.array([[0.0, 0.0, 0.0], [-in_to_ft(hook_separation_in), 0.0, -in_to_ft(rear_hook_raise_in)]])
