"""The locked-airframe regression: the CONEX under the JSBSim host held to its trimmed flight must give the
isolated-load tunnel results (conex_jsb.sim.run.simulate_tunnel) of the same rig; then what the free
aircraft changes.

"Locked" (:class:`conex_jsb.host.coupling.SlungLoad` ``lock_airframe=True``): the aircraft is trimmed with
the load's equilibrium hook forces, flies on its autopilot, and JSBSim receives those constant forces instead
of the swinging load's, so the airframe keeps its steady trimmed flight while the load swings under hooks
that JSBSim moves. The tunnel run uses the hook geometry the trimmed airframe actually has (separation and
rear-hook height in E at the trim attitude), the same step (the JSBSim step) and the same perturbation.

    .venv/bin/python -m conex_jsb.host.regression            # the full comparison printed for docs/host.md
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass, field

import numpy as np

from conex_jsb.analysis.lco import half_peak_to_peak as amplitude
from conex_jsb.config import Config, load_config
from conex_jsb.load.model import OUTPUT_NAMES
from conex_jsb.sim.inputs import AirspeedSchedule
from conex_jsb.sim.run import simulate_tunnel
from conex_jsb.units import deg_to_rad, ft_to_in, rad_to_deg

# the channels compared (docs/model.md "Measured quantities"; internal units)
CHANNELS = ("tau_fwd_g", "tau_rear_g", "theta_fwd_rad", "phi_fwd_rad", "theta_rear_rad", "phi_rear_rad",
            "phi_rad", "theta_rad", "psi_rad", "p_radps", "q_radps", "r_radps")


@dataclass
class Comparison:
    airspeed_kt: float
    t_s: np.ndarray
    coupled: dict[str, np.ndarray]
    tunnel: dict[str, np.ndarray]
    hook_separation_in: float
    rear_hook_raise_in: float
    aircraft: dict[str, np.ndarray] = field(default_factory=dict)   # the airframe's own motion (free runs)

    def worst(self) -> dict[str, float]:
        return {c: float(np.max(np.abs(self.coupled[c] - self.tunnel[c]))) for c in CHANNELS}


def dominant_frequency_radps(t_s: np.ndarray, y: np.ndarray) -> float:
    """Mean frequency from the upward zero crossings of ``y`` minus its mean (linear interpolation)."""
    z = y - y.mean()
    i = np.nonzero((z[:-1] < 0.0) & (z[1:] >= 0.0))[0]
    if len(i) < 2:
        return float("nan")
    tc = t_s[i] - z[i] * (t_s[i + 1] - t_s[i]) / (z[i + 1] - z[i])
    return float(2.0 * math.pi * (len(tc) - 1) / (tc[-1] - tc[0]))


def compare(airspeed_kt: float, duration_s: float, perturb: dict[str, float] | None = None,
            cfg: Config | None = None, n_sub: int = 4, lock_airframe: bool = True) -> Comparison:
    """Fly the coupled system (airframe locked or free) and the tunnel, from the same perturbed equilibrium."""
    from conex_jsb.host.flight import FlightLoop, fly_with_load

    cfg = cfg or load_config()
    perturb = dict(perturb or {})
    fdm, _, sl = fly_with_load(airspeed_kt, cfg=cfg, n_sub=n_sub, lock_airframe=lock_airframe)
    hs = sl.hook_state()
    d = hs.r_e_ft[1] - hs.r_e_ft[0]
    sep_in, raise_in = ft_to_in(math.hypot(d[0], d[1])), -ft_to_in(d[2])
    V = sl.airspeed_fps
    dt = fdm.dt_s
    tcfg = cfg.replace({"rig.hook_separation_in": sep_in, "rig.rear_hook_raise_in": raise_in, "sim.dt_s": dt,
                        "sim.sample_rate_hz": 1.0 / dt})
    tun = simulate_tunnel(tcfg, AirspeedSchedule(V), duration_s, perturb=perturb)
    sl.perturb(perturb)
    n = len(tun.t_s)
    rec = np.empty((n, len(OUTPUT_NAMES)))
    ac = np.empty((n, 4))

    def record(k: int) -> None:
        rec[k] = sl.outputs().values
        ac[k] = [fdm.get("phi_rad"), fdm.get("theta_rad"), fdm.get("psi_rad"), fdm.get("h_sl_ft")]

    stopped = FlightLoop(fdm, sl, cfg).run(n - 1, record)       # open loop: load.step(), fdm.run()
    if stopped is not None:
        raise stopped.error
    coupled = {c: rec[:, OUTPUT_NAMES.index(c)] for c in CHANNELS}
    tunnel = {c: tun.output(c) for c in CHANNELS}
    psi = np.unwrap(ac[:, 2])
    aircraft = {"phi_ac_rad": ac[:, 0], "theta_ac_rad": ac[:, 1], "psi_ac_rad": psi - psi[0],
                "h_ac_ft": ac[:, 3]}
    return Comparison(airspeed_kt, tun.t_s, coupled, tunnel, sep_in, raise_in, aircraft)


def _summary(c: Comparison, t_from_s: float) -> dict[str, dict[str, float]]:
    m = c.t_s >= t_from_s
    out = {}
    for name, series in (("coupled", c.coupled), ("tunnel", c.tunnel)):
        out[name] = {
            "psi_amp_deg": rad_to_deg(amplitude(series["psi_rad"][m])),
            "phi_amp_deg": rad_to_deg(amplitude(series["phi_rad"][m])),
            "theta_amp_deg": rad_to_deg(amplitude(series["theta_rad"][m])),
            "psi_freq_radps": dominant_frequency_radps(c.t_s[m], series["psi_rad"][m]),
            "phi_fwd_freq_radps": dominant_frequency_radps(c.t_s[m], series["phi_fwd_rad"][m]),
            "theta_fwd_freq_radps": dominant_frequency_radps(c.t_s[m], series["theta_fwd_rad"][m]),
            "tau_rear_min_g": float(series["tau_rear_g"][m].min()),
            "tau_fwd_mean_g": float(series["tau_fwd_g"][m].mean()),
        }
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration", type=float, default=90.0, help="s, per run")
    ap.add_argument("--n-sub", type=int, default=4)
    a = ap.parse_args(argv)
    cases = [
        ("trim, 78 kt (no perturbation)", 78.0, {}, 10.0, 0.0),
        ("hover, lateral pendulum (y +1 ft)", 0.0, {"y_ft": 1.0}, 30.0, 0.0),
        ("hover, longitudinal pendulum (x +1 ft)", 0.0, {"x_ft": 1.0}, 30.0, 0.0),
        ("LCO, 78 kt (psi +3 deg)", 78.0, {"psi_rad": deg_to_rad(3.0)}, a.duration, a.duration - 30.0),
    ]
    for title, v, pert, dur, t_from in cases:
        for locked in (True, False):
            c = compare(v, dur, pert, n_sub=a.n_sub, lock_airframe=locked)
            print(f"\n== {title}, airframe {'LOCKED' if locked else 'FREE'}; rig of the trimmed airframe: "
                  f"separation {c.hook_separation_in:.2f} in, rear hook raised {c.rear_hook_raise_in:.2f} in")
            w = c.worst()
            print("  worst |coupled - tunnel| over the run: " + ", ".join(
                f"{k} {v:.2e}" for k, v in w.items()))
            s = _summary(c, t_from)
            for k in s["coupled"]:
                cv, tv = s["coupled"][k], s["tunnel"][k]
                rel = abs(cv - tv) / abs(tv) if tv else float("nan")
                print(f"  {k:22s} coupled {cv:10.5f}   tunnel {tv:10.5f}   rel diff {100 * rel:7.3f} %")
            if not locked:
                m = c.t_s >= t_from
                print("  aircraft motion (from t = %.0f s): " % t_from + ", ".join(
                    f"{k} amp {rad_to_deg(amplitude(v[m])) if k.endswith('rad') else amplitude(v[m]):.4f}"
                    + (" deg" if k.endswith("rad") else " ft") for k, v in c.aircraft.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
