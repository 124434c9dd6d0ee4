"""Forward-hook command signals ``Y_cmd(t)`` [ft] and airspeed schedules ``V(t)`` [ft/s] (pure functions)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config import preset_section

INPUT_KINDS = ("none", "step", "doublet", "sweep", "csv")


@dataclass(frozen=True)
class HookInput:
    """A forward-hook lateral command. ``kind`` one of INPUT_KINDS; times in s, amplitude in ft. A shape value
    left at None is the preset's (``[inputs]`` of defaults.toml)."""

    kind: str = "none"
    start_s: float | None = None
    amplitude_ft: float | None = None
    doublet_width_s: float | None = None
    sweep_omega_start_rad_s: float | None = None
    sweep_omega_end_rad_s: float | None = None
    sweep_duration_s: float | None = None
    table_t_s: np.ndarray | None = None      # kind "csv": samples of a user command
    table_y_cmd_ft: np.ndarray | None = None

    def __post_init__(self):
        preset = preset_section("inputs")
        for name in preset:
            if getattr(self, name) is None:
                object.__setattr__(self, name, preset[name])
        if self.kind not in INPUT_KINDS:
            raise ValueError(f"input kind '{self.kind}' is unknown; allowed: {', '.join(INPUT_KINDS)}")
        if self.kind == "csv" and (self.table_t_s is None or self.table_y_cmd_ft is None):
            raise ValueError("input kind 'csv' needs table_t_s and table_y_cmd_ft")

    def sweep_phase_rad(self, tau_s: np.ndarray) -> np.ndarray:
        """Phase of Tischler's exponential sweep: omega = w0 + K (w1 - w0), K = C2 (exp(C1 t/T) - 1)."""
        c1, c2 = 4.0, 0.0187
        w0, w1, T = self.sweep_omega_start_rad_s, self.sweep_omega_end_rad_s, self.sweep_duration_s
        # integral of omega over [0, tau]
        return w0 * tau_s + (w1 - w0) * c2 * (T / c1 * (np.exp(c1 * tau_s / T) - 1.0) - tau_s)

    def __call__(self, t_s) -> np.ndarray:
        t = np.asarray(t_s, dtype=float)
        tau = t - self.start_s
        a = self.amplitude_ft
        if self.kind == "none":
            return np.zeros_like(t)
        if self.kind == "step":
            return np.where(tau >= 0.0, a, 0.0)
        if self.kind == "doublet":
            w = self.doublet_width_s
            return np.where((tau >= 0) & (tau < w), a, np.where((tau >= w) & (tau < 2 * w), -a, 0.0))
        if self.kind == "sweep":
            on = (tau >= 0.0) & (tau <= self.sweep_duration_s)
            return np.where(on, a * np.sin(self.sweep_phase_rad(np.clip(tau, 0.0, self.sweep_duration_s))), 0.0)
        return np.interp(t, self.table_t_s, self.table_y_cmd_ft)


@dataclass(frozen=True)
class AirspeedSchedule:
    """Constant airspeed, or a linear ramp from ``start_fps`` to ``end_fps`` between ``ramp_start_s`` and
    ``ramp_end_s`` (the paper's airspeed sweeps, Figs. 2-3)."""

    start_fps: float
    end_fps: float | None = None
    ramp_start_s: float = 0.0
    ramp_end_s: float = 0.0

    def __call__(self, t_s) -> np.ndarray:
        t = np.asarray(t_s, dtype=float)
        if self.end_fps is None or self.ramp_end_s <= self.ramp_start_s:
            return np.full_like(t, self.start_fps)
        f = np.clip((t - self.ramp_start_s) / (self.ramp_end_s - self.ramp_start_s), 0.0, 1.0)
        return self.start_fps + f * (self.end_fps - self.start_fps)
