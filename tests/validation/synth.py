"""Synthetic "measured" runs for the validation tests: the project's simulator with a hidden change of the
truth (written here as plain config overrides or array transforms, independent of the effect library),
plus coloured (AR(1)) sensor noise. The command ``y_cmd`` is recorded exactly (no sensor transform, no
noise), as a rig records its own output. The sidecar declares only the baseline."""

from __future__ import annotations

from pathlib import Path
from typing import Callable, Mapping

import numpy as np

from conex_jsb.config import load_config
from conex_jsb.runfile import columns_from_internal, write_run
from conex_jsb.sim.inputs import AirspeedSchedule, HookInput
from conex_jsb.sim.job import channels_by_quantity
from conex_jsb.sim.run import simulate_tunnel
from conex_jsb.units import kt_to_fps

# 1-sigma of the coloured noise per quantity, internal units (rad, rad/s, g, lb, ft)
NOISE = {"phi": 0.05, "theta": 0.05, "psi": 0.05, "p": 0.1, "q": 0.1, "r": 0.1,
         "theta_fwd": 0.1, "phi_fwd": 0.1, "theta_rear": 0.1, "phi_rear": 0.1}
NOISE = {k: np.radians(v) for k, v in NOISE.items()}
NOISE.update({"tau_fwd": 0.003, "tau_rear": 0.003, "y_hook_fwd": 0.005, "airspeed": 0.3})
RECORDED = ("airspeed", "y_cmd", "y_hook_fwd", "phi", "theta", "psi", "p", "q", "r", "tau_fwd", "tau_rear",
            "theta_fwd", "phi_fwd", "theta_rear", "phi_rear")
BASELINE = {"cable.model": "table", "aero.model": "static"}


def coloured_noise(n: int, dt_s: float, sigma: float, corr_time_s: float, rng: np.random.Generator) -> np.ndarray:
    a = np.exp(-dt_s / corr_time_s)
    w = rng.standard_normal(n) * sigma * np.sqrt(1 - a * a)
    out = np.empty(n)
    out[0] = rng.standard_normal() * sigma
    for i in range(1, n):
        out[i] = a * out[i - 1] + w[i]
    return out


def sweep(duration_s: float) -> HookInput:
    return HookInput(kind="sweep", start_s=1.0, amplitude_ft=0.6, sweep_omega_start_rad_s=0.8,
                     sweep_omega_end_rad_s=8.0, sweep_duration_s=duration_s - 2.0)


def make_run(path: Path, *, truth: Mapping = {}, declared: Mapping = BASELINE, airspeed_kt: float = 40.0,
             duration_s: float = 30.0, hook: HookInput | None = None, sensor: Callable | None = None,
             noise_scale: float = 1.0, corr_time_s: float = 0.15, seed: int = 1, recorded=RECORDED,
             wind: Callable | None = None, airspeed_recorded_scale: float = 1.0) -> Path:
    """Write ``path`` (+ sidecar) and return it. ``truth`` overrides apply on top of ``declared``."""
    cfg = load_config("conex-2k", overrides={**declared, **truth})
    hook = hook or sweep(duration_s)
    if wind is None:
        res = simulate_tunnel(cfg, AirspeedSchedule(kt_to_fps(airspeed_kt)), duration_s, hook)
    else:
        res = wind(cfg, kt_to_fps(airspeed_kt), duration_s, hook)
    ch = channels_by_quantity(res)
    t = ch.pop("t")
    ch = {k: v for k, v in ch.items() if k in recorded}
    ch["airspeed"] = ch["airspeed"] * airspeed_recorded_scale
    # the command is the rig's own output, recorded exactly: no sensor transform, no noise
    cmd = {"y_cmd": ch.pop("y_cmd")} if "y_cmd" in ch else {}
    if sensor is not None:
        ch = sensor(t, ch)
    rng = np.random.default_rng(seed)
    dt = float(t[1] - t[0])
    for k in ch:
        ch[k] = ch[k] + coloured_noise(t.size, dt, NOISE.get(k, 0.0) * noise_scale, corr_time_s, rng)
    ch.update(cmd)
    cols = {"t_s": t, **columns_from_internal(ch)}
    side = {"run": {"description": "synthetic run", "load": "conex-2k", "scale": 1, "airspeed_kt": airspeed_kt}}
    for dotted, value in declared.items():
        sec, _, key = dotted.rpartition(".")
        node = side
        for part in sec.split("."):
            node = node.setdefault(part, {})
        node[key] = value
    write_run(path, cols, side)
    return path
