"""Trim of the isolated load against airspeed (paper Fig. 6) and the rear-cable slack airspeed.

Each airspeed's static equilibrium is continued from the previous one. The slack airspeed is the root of
the smaller rear-cable strain, found by Brent's method (not by the grid step).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from ..config import Config
from ..frames import dcm_l_to_e
from ..load.equilibrium import static_equilibrium
from ..load.model import LoadModel
from ..units import DEG_PER_RAD, kt_to_fps


@dataclass
class TrimPoint:
    airspeed_kt: float
    x: np.ndarray
    outputs: dict[str, float]
    rear_strain_min: float

    def record(self) -> dict:
        o = self.outputs
        d = DEG_PER_RAD
        return {
            "airspeed_kt": self.airspeed_kt,
            "tau_fwd_g": o["tau_fwd_g"], "tau_rear_g": o["tau_rear_g"],
            "theta_fwd_deg": o["theta_fwd_rad"] * d, "phi_fwd_deg": o["phi_fwd_rad"] * d,
            "theta_rear_deg": o["theta_rear_rad"] * d, "phi_rear_deg": o["phi_rear_rad"] * d,
            "T1_lb": o["T1_lb"], "T2_lb": o["T2_lb"], "T3_lb": o["T3_lb"], "T4_lb": o["T4_lb"],
            "phi_deg": o["phi_rad"] * d, "theta_deg": o["theta_rad"] * d, "psi_deg": o["psi_rad"] * d,
            "x_ft": o["x_ft"], "y_ft": o["y_ft"], "z_ft": o["z_ft"],
            "rear_cable_strain_min": self.rear_strain_min,
        }


def cable_strains(model: LoadModel, x: np.ndarray) -> np.ndarray:
    """Strain (d - L0)/L0 of cables 1..4 at state ``x`` (negative = slack), fixed hooks."""
    rot = dcm_l_to_e(x[3], x[4], x[5])
    kp = model.params
    out = np.empty(4)
    for c in range(4):
        hook = model.hooks.r0_e_ft[kp.cable_hook[c]].copy()
        if kp.cable_hook[c] == 0:
            hook = hook + model.hooks.lat_axis_e * x[-1]
        d = np.linalg.norm(x[9:12] + rot @ kp.r_lift_l_ft[c] - hook)
        out[c] = (d - model.length_ft[c]) / model.length_ft[c]
    return out


def trim_point(model: LoadModel, airspeed_kt: float, guess: np.ndarray | None = None) -> TrimPoint:
    v = kt_to_fps(airspeed_kt)
    x = static_equilibrium(model, v, guess=guess)
    strains = cable_strains(model, x)
    rear = [c for c in range(4) if model.params.cable_hook[c] == 1]
    return TrimPoint(float(airspeed_kt), x, model.outputs(x, (0.0, v)).as_dict(), float(strains[rear].min()))


def trim_sweep(cfg: Config, airspeeds_kt) -> list[TrimPoint]:
    """Trim at each airspeed (ascending continuation)."""
    model = LoadModel(cfg)
    points: list[TrimPoint] = []
    guess = None
    for v in airspeeds_kt:
        p = trim_point(model, float(v), guess)
        guess = p.x
        points.append(p)
    return points


def slack_airspeed_kt(cfg: Config, v_max_kt: float = 250.0) -> float | None:
    """The airspeed where the first rear cable's strain reaches zero; None if it stays taut up to ``v_max_kt``."""
    model = LoadModel(cfg)
    points = trim_sweep(cfg, np.arange(0.0, v_max_kt + 1e-9, 10.0))
    for lo, hi in zip(points[:-1], points[1:]):
        if lo.rear_strain_min > 0.0 >= hi.rear_strain_min:
            cache = {lo.airspeed_kt: lo.x}

            def strain(v_kt):
                nearest = min(cache, key=lambda k: abs(k - v_kt))
                p = trim_point(model, v_kt, cache[nearest])
                cache[v_kt] = p.x
                return p.rear_strain_min

            return float(brentq(strain, lo.airspeed_kt, hi.airspeed_kt, xtol=1e-6))
    return None


def parse_range(text: str) -> np.ndarray:
    """``'0:150:5'`` -> 0, 5, ..., 150 (inclusive); ``'40,78,91'`` -> those."""
    try:
        if ":" in text:
            parts = [float(p) for p in text.split(":")]
            if len(parts) != 3 or parts[2] <= 0 or parts[1] < parts[0]:
                raise ValueError
            n = int(math.floor((parts[1] - parts[0]) / parts[2] + 1e-9)) + 1
            return parts[0] + parts[2] * np.arange(n)
        return np.array([float(p) for p in text.split(",")])
    except ValueError:
        raise ValueError(f"airspeed list '{text}' must read START:STOP:STEP (STEP > 0, STOP >= START) or "
                         f"V1,V2,...") from None
