"""Modes tracked across airspeed (paper Fig. 15) and the airspeed where a mode turns unstable."""

from __future__ import annotations

from dataclasses import dataclass

from scipy.optimize import brentq

from ..config import Config
from ..load.model import LoadModel
from ..load.linearize import linearize
from .modes import Mode, find_mode, modes
from .trim import trim_sweep


@dataclass
class ModalPoint:
    airspeed_kt: float
    modes: list[Mode]
    rear_slack: bool


def modal_sweep(cfg: Config, airspeeds_kt) -> list[ModalPoint]:
    """Trim, linearize and eigen-analyse at each airspeed (trims continued from one speed to the next)."""
    model = LoadModel(cfg)
    points = []
    for tp in trim_sweep(cfg, airspeeds_kt):
        lin = linearize(cfg, tp.airspeed_kt, x_trim=tp.x, model=model)
        points.append(ModalPoint(tp.airspeed_kt, modes(lin), tp.rear_strain_min <= 0.0))
    return points


def onset_airspeed_kt(cfg: Config, name: str, sweep: list[ModalPoint]) -> float | None:
    """The lowest airspeed where mode ``name`` crosses into the right half plane (Brent's method between the
    sweep's grid points); None if it never does on the sweep."""
    model = LoadModel(cfg)
    prev = None
    for p in sweep:
        try:
            re = find_mode(p.modes, name).real_rad_s
        except KeyError:
            prev = None
            continue
        if prev is not None and prev[1] < 0.0 <= re:
            return float(brentq(lambda v: find_mode(modes(linearize(cfg, v, model=model)), name).real_rad_s,
                                prev[0], p.airspeed_kt, xtol=1e-4))
        prev = (p.airspeed_kt, re)
    return None


def locus_table(sweep: list[ModalPoint]) -> dict[str, list[tuple[float, float, float]]]:
    """Mode name -> [(airspeed_kt, real, imag), ...] for plotting the root locus against airspeed."""
    table: dict[str, list[tuple[float, float, float]]] = {}
    for p in sweep:
        for m in p.modes:
            table.setdefault(m.name, []).append((p.airspeed_kt, m.real_rad_s, m.imag_rad_s))
    return table
