"""Unit conversions and Froude scaling: the only place they happen.

Internal units are the paper's English units: ft, s, slug, lb, rad. Column and
key names carry their unit as a suffix (``phi_deg``, ``T1_lb``); ``to_internal``
and ``from_internal`` convert such a suffix at the boundary.
"""

from __future__ import annotations

import math

import numpy as np

FT_PER_M = 1.0 / 0.3048
LB_PER_N = 0.224808943099710
FPS_PER_KT = 1852.0 / 0.3048 / 3600.0
DEG_PER_RAD = 180.0 / math.pi
RAD_PER_DEG = math.pi / 180.0       # the factor math.radians and np.radians multiply by (not 1 / DEG_PER_RAD)
IN_PER_FT = 12.0
FT_PER_IN = 1.0 / IN_PER_FT

# suffix -> (quantity kind, factor that turns the value into internal units)
_SUFFIX: dict[str, tuple[str, float]] = {
    "s": ("time", 1.0),
    "ft": ("length", 1.0),
    "m": ("length", FT_PER_M),
    "in": ("length", FT_PER_IN),
    "deg": ("angle", 1.0 / DEG_PER_RAD),
    "rad": ("angle", 1.0),
    "dps": ("angular_rate", 1.0 / DEG_PER_RAD),
    "radps": ("angular_rate", 1.0),
    "kt": ("velocity", FPS_PER_KT),
    "mps": ("velocity", FT_PER_M),
    "fps": ("velocity", 1.0),
    "lb": ("force", 1.0),
    "N": ("force", LB_PER_N),
    "g": ("force_ratio", 1.0),
}
ALLOWED_UNITS = tuple(_SUFFIX)

# Froude scaling, model = full / N**power (docs/model.md "Scaling").
_FROUDE_POWER: dict[str, float] = {
    "length": 1.0, "time": 0.5, "velocity": 0.5, "angular_rate": -0.5, "frequency": -0.5,
    "mass": 3.0, "force": 3.0, "moment": 4.0, "inertia": 5.0, "angle": 0.0, "force_ratio": 0.0,
}


def unit_kind(unit: str) -> str:
    """The quantity kind of a unit suffix (``'deg'`` -> ``'angle'``); ValueError naming the allowed units."""
    try:
        return _SUFFIX[unit][0]
    except KeyError:
        raise ValueError(f"unit '{unit}' is not allowed; allowed: {', '.join(ALLOWED_UNITS)}") from None


def to_internal(value, unit: str):
    """Convert ``value`` given in ``unit`` into internal units (ft, s, lb, rad, rad/s, ft/s, g)."""
    unit_kind(unit)
    return np.asarray(value, dtype=float) * _SUFFIX[unit][1] if not np.isscalar(value) else value * _SUFFIX[unit][1]


def from_internal(value, unit: str):
    """Convert ``value`` in internal units into ``unit``."""
    unit_kind(unit)
    f = _SUFFIX[unit][1]
    return np.asarray(value, dtype=float) / f if not np.isscalar(value) else value / f


def rad_to_deg(x):
    """Radians to degrees: ``x * DEG_PER_RAD``, the product math.degrees and np.degrees take (bit-identical).
    A scalar gives a float, a list or array an array."""
    return float(x) * DEG_PER_RAD if np.isscalar(x) else np.asarray(x, dtype=float) * DEG_PER_RAD


def deg_to_rad(x):
    """Degrees to radians: ``x * RAD_PER_DEG``, the product math.radians and np.radians take (bit-identical).
    A scalar gives a float, a list or array an array."""
    return float(x) * RAD_PER_DEG if np.isscalar(x) else np.asarray(x, dtype=float) * RAD_PER_DEG


def in_to_ft(x_in):
    """Inches to feet: ``x_in / 12`` (a division, as the JSBSim structural frame's inches were always turned
    into feet here; bit-identical to it)."""
    return x_in / IN_PER_FT


def ft_to_in(x_ft):
    """Feet to inches: ``x_ft * 12`` (bit-identical to it)."""
    return x_ft * IN_PER_FT


def kt_to_fps(v_kt):
    return v_kt * FPS_PER_KT


def fps_to_kt(v_fps):
    return v_fps / FPS_PER_KT


def froude_factor(kind: str, scale_n: float) -> float:
    """Multiplier turning a model-scale value of ``kind`` into full scale (N = ``scale_n``)."""
    if kind not in _FROUDE_POWER:
        raise ValueError(f"Froude quantity kind '{kind}' is unknown; allowed: {', '.join(_FROUDE_POWER)}")
    if not (scale_n > 0 and math.isfinite(scale_n)):
        raise ValueError(f"Froude scale N = {scale_n!r} must be a finite number > 0")
    return float(scale_n) ** _FROUDE_POWER[kind]


def model_to_full(value, kind: str, scale_n: float):
    """Froude-scale a model-scale value to full scale."""
    return value * froude_factor(kind, scale_n)


def full_to_model(value, kind: str, scale_n: float):
    """Froude-scale a full-scale value to model scale."""
    return value / froude_factor(kind, scale_n)
