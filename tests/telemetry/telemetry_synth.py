"""Synthetic runs for the telemetry tests (docs/model.md column names)."""
from __future__ import annotations

import math
import socket


def synthetic_sample(t_s: float, lco_amp_deg: float = 3.0, rear_slack_after_s: float | None = None,
                     ach_on_after_s: float | None = None, aircraft: bool = False) -> dict[str, float]:
    """A plausible sample with docs/model.md column names: a roll-yaw oscillation,
    cable tensions about a quarter of a 2000 lb load each."""
    w = 2 * math.pi * 0.4
    phi = lco_amp_deg * math.sin(w * t_s)
    psi = 1.5 * lco_amp_deg * math.sin(w * t_s - 0.8)
    t_rear = 0.0 if rear_slack_after_s is not None and t_s >= rear_slack_after_s else 480.0 + 40 * math.sin(w * t_s)
    s = {
        "t_s": t_s, "airspeed_kt": 60.0, "y_hook_fwd_ft": 0.1 * math.sin(0.5 * t_s), "y_cmd_ft": 0.1 * math.sin(0.5 * t_s),
        "phi_deg": phi, "theta_deg": 2.0, "psi_deg": psi,
        "p_dps": lco_amp_deg * w * math.cos(w * t_s), "q_dps": 0.0, "r_dps": 0.5 * w * math.cos(w * t_s),
        "tau_fwd_g": 0.55 + 0.02 * math.sin(w * t_s), "tau_rear_g": 0.48, "theta_fwd_deg": 8.0, "phi_fwd_deg": phi / 3,
        "theta_rear_deg": 6.0, "phi_rear_deg": phi / 4,
        "T1_lb": t_rear, "T2_lb": t_rear, "T3_lb": 520.0, "T4_lb": 510.0,
        "x_ft": -6.7, "y_ft": 0.2 * math.sin(w * t_s), "z_ft": 19.0, "u_fps": 0.0, "v_fps": 0.0, "w_fps": 0.0,
    }
    if ach_on_after_s is not None:
        s["ach_on"] = 1.0 if t_s >= ach_on_after_s else 0.0
        s["ach_y_cmd_ft"] = 0.05 * phi if t_s >= ach_on_after_s else 0.0
    if aircraft:
        s.update({"lat_deg": 35.0 + 1e-6 * t_s, "lon_deg": -117.0, "alt_ft": 500.0, "ac_phi_deg": 1.0,
                  "ac_theta_deg": 3.0, "ac_psi_deg": 90.0, "ac_airspeed_kt": 60.0, "ac_vs_fps": 0.0})
    return s


def synthetic_run(duration_s: float, rate_hz: float = 100.0, **kw):
    n = int(round(duration_s * rate_hz))
    return [synthetic_sample(i / rate_hz, **kw) for i in range(n + 1)]


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


